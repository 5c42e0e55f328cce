//! Linear complementarity problems: find z with
//!
//! ```text
//! w = M z + q,   0 <= z ⟂ w >= 0.
//! ```
//!
//! These are the LCPs of the time-stepping schemes (the discrete LCS
//! (6.14b–c)) and of the moving-window observer (6.24). The general
//! solver is Lemke's complementary pivoting method (Lemke 1965; Cottle,
//! Pang & Stone, *The Linear Complementarity Problem*, §4.4) with the
//! lexicographic minimum-ratio rule, so degenerate problems cannot cycle.
//! Exact fast paths handle q >= 0, n = 1 and diagonal M without pivoting.
//!
//! [`LcpSolver`] preallocates everything for one dimension, so repeated
//! solves at a fixed size allocate nothing (except the message of an
//! error). Every answer is verified against the original data before it
//! is returned; a basis whose solution fails the check is reported as an
//! error, never returned as a solution.

// `!(x >= t)` on purpose: NaN must fail these checks.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod enumerate;
mod lemke;
mod siconos;
mod solver;
mod types;
mod verify;

pub use siconos::{parse_siconos_lcp, LCP_FILE_MAX_BYTES, LCP_MAX_DIM};
pub use solver::solve_lcp;
pub use types::{LcpError, LcpInfo, LcpMethod, LcpSolver, ENUMERATION_MAX_DIM};
