//! impactobs-lcm: the impactobs observers as an LCM node for C/C++ lab
//! software. liblcm through bindgen ([`sys`]) and a small safe wrapper
//! ([`lcm`], [`eventlog`]); the message types generated at build time from
//! `lcmtypes/*.lcm` ([`types`], wire format in [`codec`]); the node logic
//! ([`node`]) shared by the live node and the offline replay ([`replay`],
//! over the damage-tolerant log reader and writer of [`logfile`]).

#![deny(missing_docs)]

/// liblcm's C API as bindgen writes it from lcm/lcm.h (the names and
/// meanings are liblcm's).
#[allow(non_camel_case_types, non_upper_case_globals, non_snake_case, dead_code, missing_docs)]
pub mod sys {
    include!(concat!(env!("OUT_DIR"), "/lcm_sys.rs"));
}

pub mod codec;

/// Message types generated from `lcmtypes/*.lcm` by build.rs.
pub mod types {
    #![allow(clippy::all)]
    use crate::codec;
    include!(concat!(env!("OUT_DIR"), "/lcmtypes.rs"));
}

/// The generator's test type (tests/lcmtypes/), compiled so that the tests
/// can check every feature of the generator against lcm-gen.
#[doc(hidden)]
pub mod test_types {
    #![allow(clippy::all)]
    use crate::codec;
    include!(concat!(env!("OUT_DIR"), "/test_lcmtypes.rs"));
}

pub mod eventlog;
pub mod lcm;
pub mod live;
pub mod logfile;

pub use types::{Measurement, StateEstimate};
pub mod config;
pub mod node;
pub mod numfmt;
pub mod outfile;
pub mod replay;
