//! The exact discrete linear complementarity system (LCS) that the
//! Paoli–Schatzman scheme (6.4)–(6.5) is, eqs. (6.6)–(6.14):
//!
//! ```text
//! x_{k+1} = A x_k + B P_k + E f_k              (6.14a)
//! ζ_k     = C x_k + D P_k + F f_k + c0         (6.14b)
//! 0 <= ζ_k ⟂ P_k >= 0                          (6.14c)
//! y_k     = G x_k                              (6.14d)
//! ```
//!
//! with x = (q, u). Generalisations over the seed, all exact: one
//! restitution ε_i per constraint (ε = diag ε_i), inputs f through the
//! model's `force_input` matrix (E and F include it), and the constant
//! c0 = (I + ε)·offset that affine gaps g = Wᵀq + offset add to ζ.
//! Friction is not part of the LCS (chapter 6 is frictionless).

use crate::model::Model;
use nalgebra::{DMatrix, DVector};

#[derive(Clone, Debug)]
pub struct DiscreteLcs {
    pub dt: f64,
    /// (6.9), 2n×2n.
    pub a: DMatrix<f64>,
    /// (6.10), 2n×m.
    pub b: DMatrix<f64>,
    /// (6.12), m×2n.
    pub c: DMatrix<f64>,
    /// (6.13), m×m: Δt·WᵀM⁻¹W, the scaled Delassus matrix (SPD).
    pub d: DMatrix<f64>,
    /// (6.10) times force_input, 2n×s.
    pub e: DMatrix<f64>,
    /// (6.10) itself, 2n×n: how a generalised force held over the step
    /// enters x_{k+1} (E = e_force · force_input); the Kalman design's
    /// per-DOF model-error channel.
    pub e_force: DMatrix<f64>,
    /// (6.13) times force_input, m×s.
    pub f: DMatrix<f64>,
    /// Constant term of ζ from the offsets, (I + ε)·offset (m).
    pub c0: DVector<f64>,
    /// Output matrix G, p×2n.
    pub g: DMatrix<f64>,
}

impl DiscreteLcs {
    /// Builds (6.9)–(6.13) for `model` at step `dt` (> 0).
    pub fn new(model: &Model, dt: f64) -> DiscreteLcs {
        assert!(dt > 0.0 && dt.is_finite(), "time step must be positive and finite");
        let n = model.dof();
        let minv = model.mass.clone().cholesky().expect("validated model has SPD mass").inverse();
        let minv_k = &minv * &model.stiffness;
        let minv_d = &minv * &model.damping;
        let eye = DMatrix::<f64>::identity(n, n);
        let w = model.w_matrix();
        let eps = DMatrix::from_diagonal(&model.restitutions());
        let m = model.num_constraints();
        let eye_m = DMatrix::<f64>::identity(m, m);

        let mut a = DMatrix::zeros(2 * n, 2 * n);
        a.view_mut((0, 0), (n, n)).copy_from(&(&eye - &minv_k * (dt * dt)));
        a.view_mut((0, n), (n, n)).copy_from(&((&eye - &minv_d * dt) * dt));
        a.view_mut((n, 0), (n, n)).copy_from(&(&minv_k * (-dt)));
        a.view_mut((n, n), (n, n)).copy_from(&(&eye - &minv_d * dt));

        let minv_w = &minv * &w;
        let mut b = DMatrix::zeros(2 * n, m);
        b.view_mut((0, 0), (n, m)).copy_from(&(&minv_w * dt));
        b.view_mut((n, 0), (n, m)).copy_from(&minv_w);

        let wt = w.transpose();
        let mut c = DMatrix::zeros(m, 2 * n);
        c.view_mut((0, 0), (m, n)).copy_from(&((&eye_m + &eps) * &wt - &wt * &minv_k * (dt * dt)));
        c.view_mut((0, n), (m, n)).copy_from(&(((&eye_m - &eps) * &wt - &wt * &minv_d * dt) * dt));

        let d = &wt * &minv_w * dt;
        let mut e_gen = DMatrix::zeros(2 * n, n);
        e_gen.view_mut((0, 0), (n, n)).copy_from(&(&minv * (dt * dt)));
        e_gen.view_mut((n, 0), (n, n)).copy_from(&(&minv * dt));
        let e = &e_gen * &model.force_input;
        let f = &wt * &minv * (dt * dt) * &model.force_input;
        let c0 = (&eye_m + &eps) * model.offsets();
        DiscreteLcs { dt, a, b, c, d, e, e_force: e_gen, f, c0, g: model.output.clone() }
    }

    /// State dimension 2n.
    pub fn states(&self) -> usize {
        self.a.nrows()
    }
}
