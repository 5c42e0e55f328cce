//! The LCM code generator of impactobs-lcm, run by its build script: the
//! `.lcm` files (the single source of truth for the message layout) become
//! Rust structs with LCM encode/decode and lcm-gen's fingerprints, and the
//! `.lcm` comments become their doc comments.
//!
//! Layers, each using only those before it: [`lex`] (tokens and comments
//! with positions) → [`mod@parse`] (the syntax tree, with errors naming file
//! and line) → [`mod@fingerprint`] (lcm-gen's hash) and [`emit`] (the Rust
//! code, which needs the fingerprint).
//!
//! Supported: primitive members (int8_t .. int64_t, byte, float, double,
//! boolean, string), fixed and variable dimensions (any number), numeric
//! constants. Nested struct members and enums are rejected with a clear
//! message.

#![deny(missing_docs)]

pub mod emit;
pub mod fingerprint;
pub mod lex;
pub mod parse;

pub use emit::generate;
pub use fingerprint::{base_hash, fingerprint};
pub use parse::{parse, Const, Dim, LcmFile, LcmStruct, Member};
