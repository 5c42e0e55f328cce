//! The velocity at t_k from the Paoli–Schatzman state (docs/estimate-instant.md).
//!
//! The scheme's velocity u_k = (q_k − q_{k−1})/Δt of (6.4) is the mean
//! velocity over (t_{k−1}, t_k], a second-order estimate of u(t_k − Δt/2),
//! not of u(t_k). The chapter-6 observers keep that state (their error
//! dynamics and the certificate (6.40) are about it) and output
//!
//! ```text
//! û(t_k) = u_k + (Δt/2) M⁻¹(B f_k − D u_k − K q_k)        (E1 of the doc)
//! ```
//!
//! half a step of the model's smooth forces, the same ones the scheme
//! applies on its next step. Error O(Δt²) between impacts; q_k is the
//! position at t_k as it is (O(Δt²) too). After a step whose percussion
//! was non-zero u_k is already the post-impact mean velocity, so (E1)
//! applies unchanged: the scheme places an impact at the sample that
//! starts the step, and the estimate after it is on the post-impact side.

use crate::model::Model;
use nalgebra::DMatrix;

/// The output map (E1), precomputed for one model and Δt; applying it
/// allocates nothing.
pub(crate) struct InstantVelocity {
    n: usize,
    /// −(Δt/2) M⁻¹K, I − (Δt/2) M⁻¹D, (Δt/2) M⁻¹ force_input (column-major).
    half_q: DMatrix<f64>,
    half_u: DMatrix<f64>,
    half_f: DMatrix<f64>,
    out: Vec<f64>,
}

impl InstantVelocity {
    /// Precomputes (E1) for `model` at step `dt`.
    pub fn new(model: &Model, dt: f64) -> Self {
        let n = model.dof();
        let minv = model.mass.clone().cholesky().expect("validated model has SPD mass").inverse();
        let h = 0.5 * dt;
        InstantVelocity {
            n,
            half_q: &minv * &model.stiffness * (-h),
            half_u: DMatrix::identity(n, n) - &minv * &model.damping * h,
            half_f: &minv * &model.force_input * h,
            out: vec![0.0; n],
        }
    }

    /// û(t_k) of (E1) from the scheme state (q_k, u_k) and the input f_k.
    pub fn apply(&mut self, q: &[f64], u: &[f64], f: &[f64]) {
        debug_assert_eq!(q.len(), self.n);
        self.out.fill(0.0);
        crate::linalg::mat_vec_acc(&mut self.out, &self.half_u, u, 1.0);
        crate::linalg::mat_vec_acc(&mut self.out, &self.half_q, q, 1.0);
        crate::linalg::mat_vec_acc(&mut self.out, &self.half_f, f, 1.0);
    }

    /// Output = u as given (before the first update: the initial estimate).
    pub fn set(&mut self, u: &[f64]) {
        self.out.copy_from_slice(u);
    }

    /// The output, writable (restoring a saved state).
    pub fn get_mut(&mut self) -> &mut [f64] {
        &mut self.out
    }

    /// The current output û(t_k) (n).
    pub fn get(&self) -> &[f64] {
        &self.out
    }
}
