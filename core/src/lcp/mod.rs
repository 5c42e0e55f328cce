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
//!
//! # Example
//!
//! An LCP with a positive definite (hence P-) matrix has exactly one
//! solution, so it must be the one complementary basis that is feasible;
//! here all 2³ bases are tried by hand against [`solve_lcp`]:
//!
//! ```
//! use impactobs_core::lcp::{solve_lcp, LcpSolver};
//! use nalgebra::{DMatrix, DVector};
//!
//! let m = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.0, 1.0, 3.0, 1.0, 0.0, 1.0, 2.0]);
//! let q = DVector::from_vec(vec![-1.0, 2.0, -3.0]);
//! let (z, w) = solve_lcp(&m, &q)?;
//! assert!(z.iter().chain(w.iter()).all(|&x| x >= 0.0));
//! assert!((&w - (&m * &z + &q)).amax() <= 1e-12 && z.dot(&w).abs() <= 1e-12);
//!
//! let mut feasible_bases = 0;
//! for basis in 0u32..8 {
//!     let a: Vec<usize> = (0..3).filter(|&i| basis & (1 << i) != 0).collect();
//!     // z_a solves M_aa z_a = −q_a, the other z are 0.
//!     let m_aa = DMatrix::from_fn(a.len(), a.len(), |r, c| m[(a[r], a[c])]);
//!     let rhs = DVector::from_fn(a.len(), |r, _| -q[a[r]]);
//!     let z_a = if a.is_empty() { rhs } else { m_aa.lu().solve(&rhs).expect("M_aa is regular") };
//!     let mut zb = DVector::zeros(3);
//!     for (r, &i) in a.iter().enumerate() {
//!         zb[i] = z_a[r];
//!     }
//!     if zb.iter().chain((&m * &zb + &q).iter()).all(|&x| x >= -1e-12) {
//!         feasible_bases += 1;
//!         assert!((&zb - &z).amax() <= 1e-12);
//!     }
//! }
//! assert_eq!(feasible_bases, 1);
//!
//! // The reusable solver: allocates once, then nothing per solve.
//! let mut solver = LcpSolver::new(3);
//! let (mut z2, mut w2) = (DVector::zeros(3), DVector::zeros(3));
//! solver.solve(&m, &q, &mut z2, &mut w2)?;
//! assert_eq!(z2, z);
//! # Ok::<(), impactobs_core::lcp::LcpError>(())
//! ```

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
