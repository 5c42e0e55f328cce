//! Observability analysis of the discrete LCS (6.15)–(6.28) and the
//! solver-independent check of passivity certificates (6.40) / (6.44).
//!
//! Needs no BLAS/LAPACK (plain nalgebra), so the FMU can refuse gains that
//! are not certified for its current parameters.
//!
//! Tolerances are relative throughout: the window matrices of the §6.5
//! example are badly conditioned (cond O ≈ 1e10 at Δt = 1e-4) and their
//! principal minors are tiny (~1e-19) yet clearly signed.
//!
//! # Example
//!
//! The seed's §6.5 table for the two-mass oscillator: rank O = 4 in all
//! three cases, M̄ − Ō O† M a P-matrix for y = q and y = q1 but not for
//! y = q2 − q1. Two uncoupled masses with only q1 measured are not
//! observable, and the rank says so; the rank of O is also checked
//! against the stack G A^i built here:
//!
//! ```
//! use impactobs_core::analysis::{numerical_rank, observability, PMatrixTest};
//! use impactobs_core::{DiscreteLcs, Model};
//! use nalgebra::DMatrix;
//!
//! let g = |rows: usize, v: &[f64]| DMatrix::from_row_slice(rows, 4, v);
//! for (output, p_matrix) in [
//!     (g(2, &[1., 0., 0., 0., 0., 1., 0., 0.]), PMatrixTest::Yes), // case I, y = q
//!     (g(1, &[1., 0., 0., 0.]), PMatrixTest::Yes),                 // case II, y = q1
//!     (g(1, &[-1., 1., 0., 0.]), PMatrixTest::No),                 // case III, y = q2 − q1
//! ] {
//!     let lcs = DiscreteLcs::new(&Model::two_mass(Some(output)), 1e-3);
//!     let obs = observability(&lcs)?;
//!     assert_eq!((obs.rank, obs.states, obs.p_matrix), (4, 4, p_matrix));
//! }
//!
//! let mut model = Model::uncoupled(2);
//! model.output = g(1, &[1., 0., 0., 0.]);
//! let lcs = DiscreteLcs::new(&model, 1e-3);
//! assert_eq!(observability(&lcs)?.rank, 2);
//! let mut o = DMatrix::zeros(4, 4);
//! let mut a_i = DMatrix::<f64>::identity(4, 4);
//! for i in 0..4 {
//!     o.rows_mut(i, 1).copy_from(&(&lcs.g * &a_i));
//!     a_i = &lcs.a * a_i;
//! }
//! assert_eq!(numerical_rank(&o)?, 2);
//! # Ok::<(), String>(())
//! ```
//!
//! The certificate check ([`certify`]) has its example in the
//! `impactobs-design` crate, next to the designs it checks.

mod certificate;
mod modes;
mod rank;
mod window;

pub use certificate::{
    certify, certify_l2, error_dynamics, l2_dissipation_matrix, noise_channels, passivity_matrix, scaled_max_eigenvalue, try_scaled_max_eigenvalue,
    step_uniquely_solvable, symmetric_part_positive_definite, Certificate, ErrorDynamics, L2Certificate, CERT_TOL,
};
pub use modes::{active_mode, mode_channels, mode_maps, mode_radii, spectral_radius, ModeRadii, MAX_MODE_CHANNELS, NEUTRAL_TOL, STICK_TOL};
pub use rank::{
    numerical_rank, p_matrix_test, pseudo_inverse, rank_tolerance, singular_values, PMatrixReport, PMatrixTest,
    MINOR_RTOL, P_MATRIX_EXACT_MAX,
};
pub use crate::model::output_is_position_only;
pub use window::{back_propagation, extended_output, observability, DeadbeatWindow, Observability};
