//! Observability analysis of the discrete LCS (6.15)–(6.28) and the
//! solver-independent check of passivity certificates (6.40) / (6.44).
//!
//! Needs no BLAS/LAPACK (plain nalgebra), so the FMU can refuse gains that
//! are not certified for its current parameters.
//!
//! Tolerances are relative throughout: the window matrices of the §6.5
//! example are badly conditioned (cond O ≈ 1e10 at Δt = 1e-4) and their
//! principal minors are tiny (~1e-19) yet clearly signed.

mod certificate;
mod rank;
mod window;

pub use certificate::{
    certify, certify_l2, error_dynamics, l2_dissipation_matrix, noise_channels, passivity_matrix, scaled_max_eigenvalue, try_scaled_max_eigenvalue,
    step_uniquely_solvable, symmetric_part_positive_definite, Certificate, ErrorDynamics, L2Certificate, CERT_TOL,
};
pub use rank::{
    numerical_rank, p_matrix_test, pseudo_inverse, rank_tolerance, singular_values, PMatrixReport, PMatrixTest,
    MINOR_RTOL, P_MATRIX_EXACT_MAX,
};
pub use crate::model::output_is_position_only;
pub use window::{back_propagation, extended_output, observability, DeadbeatWindow, Observability};
