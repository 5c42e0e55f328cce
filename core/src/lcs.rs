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
//!
//! [`DiscreteLcs::new`] is the seed's frictionless LCS (chapter 6 has no
//! friction). [`DiscreteLcs::with_friction`] adds each Coulomb contact of
//! the model as one more channel, so that the LCS is the plant's
//! Paoli–Schatzman step with friction (docs/discrete-friction.md):
//!
//! ```text
//! w = (P_N, P_T),  B = (Δt M⁻¹J; M⁻¹J),  J = [W_N W_T],  D = Δt JᵀM⁻¹J,
//! z_T = Δt W_Tᵀu_{k+1},   −w_T,i ∈ c_i Sign(z_T,i),  c_i = μ_i N_i Δt.
//! ```

use crate::model::Model;
use nalgebra::{DMatrix, DVector};

#[derive(Clone, Debug)]
/// The discrete LCS (6.14) of a model at step Δt: x⁺ = A x + B w + E v, ζ = C x + D w + F v + c0, 0 <= ζ ⟂ w >= 0, y = G x.
pub struct DiscreteLcs {
    /// Step Δt (s).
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
    /// (6.13) times force_input, m×s.
    pub f: DMatrix<f64>,
    /// Constant term of ζ from the offsets, (I + ε)·offset (m).
    pub c0: DVector<f64>,
    /// (6.10) itself, for a generalized force on every DOF
    /// (E = e_dof · force_input), 2n×n: how an unmodelled force enters
    /// (the model-error channel of the Kalman and robust designs).
    pub e_dof: DMatrix<f64>,
    /// (6.13) likewise, m×n: Δt²WᵀM⁻¹.
    pub f_dof: DMatrix<f64>,
    /// Output matrix G, p×2n.
    pub g: DMatrix<f64>,
    /// Channels 0..normal are the constraints' (0 <= z ⟂ w >= 0); the
    /// rest are friction channels.
    pub normal: usize,
    /// Friction bounds c_i = μ_i N_i Δt of the friction channels
    /// (empty without friction): −w_T,i ∈ c_i Sign(z_T,i).
    pub friction_bound: DVector<f64>,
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
        let f_dof = &wt * &minv * (dt * dt);
        let f = &f_dof * &model.force_input;
        let c0 = (&eye_m + &eps) * model.offsets();
        DiscreteLcs { dt, a, b, c, d, e, f, c0, e_dof: e_gen, f_dof, g: model.output.clone(), normal: m, friction_bound: DVector::zeros(0) }
    }

    /// The LCS of the Paoli–Schatzman step with the model's Coulomb
    /// contacts as friction channels m..m+nf (module docs). Without friction
    /// contacts it is [`DiscreteLcs::new`]; the constraint channels are
    /// always those of `new`, bit for bit.
    pub fn with_friction(model: &Model, dt: f64) -> DiscreteLcs {
        let base = DiscreteLcs::new(model, dt);
        let nf = model.num_friction();
        if nf == 0 {
            return base;
        }
        let n = model.dof();
        let m = base.normal;
        let nc = m + nf;
        let minv = model.mass.clone().cholesky().expect("validated model has SPD mass").inverse();
        let wt_f = model.w_friction();
        let minv_wt = &minv * &wt_f;
        let mut b = DMatrix::zeros(2 * n, nc);
        b.columns_mut(0, m).copy_from(&base.b);
        b.view_mut((0, m), (n, nf)).copy_from(&(&minv_wt * dt));
        b.view_mut((n, m), (n, nf)).copy_from(&minv_wt);
        // z_T = Δt W_Tᵀu_{k+1}, with u_{k+1} the lower block row of (6.14a).
        let wtt = wt_f.transpose();
        let u_next_x = base.a.rows(n, n).into_owned();
        let mut c = DMatrix::zeros(nc, 2 * n);
        c.rows_mut(0, m).copy_from(&base.c);
        c.rows_mut(m, nf).copy_from(&(&wtt * &u_next_x * dt));
        // D = Δt JᵀM⁻¹J; the N–N block is D of (6.13) unchanged.
        let w = model.w_matrix();
        let mut d = DMatrix::zeros(nc, nc);
        d.view_mut((0, 0), (m, m)).copy_from(&base.d);
        let d_nt = w.transpose() * &minv_wt * dt;
        d.view_mut((0, m), (m, nf)).copy_from(&d_nt);
        d.view_mut((m, 0), (nf, m)).copy_from(&d_nt.transpose());
        let d_tt = &wtt * &minv_wt * dt;
        d.view_mut((m, m), (nf, nf)).copy_from(&((&d_tt + d_tt.transpose()) * 0.5));
        let mut f = DMatrix::zeros(nc, base.f.ncols());
        f.rows_mut(0, m).copy_from(&base.f);
        f.rows_mut(m, nf).copy_from(&(&wtt * base.e.rows(n, n) * dt));
        let mut c0 = DVector::zeros(nc);
        c0.rows_mut(0, m).copy_from(&base.c0);
        let mut f_dof = DMatrix::zeros(nc, n);
        f_dof.rows_mut(0, m).copy_from(&base.f_dof);
        f_dof.rows_mut(m, nf).copy_from(&(&wtt * base.e_dof.rows(n, n) * dt));
        let friction_bound = DVector::from_iterator(nf, model.friction.iter().map(|fc| fc.max_force() * dt));
        DiscreteLcs { b, c, d, f, c0, f_dof, friction_bound, ..base }
    }

    /// The LCS a set of passivity gains was designed for: with friction
    /// channels if L2 has one row per constraint and friction contact
    /// (and the model has friction), else the frictionless (6.14). Use it
    /// to certify given gains ([`crate::analysis::certify`]).
    pub fn for_gains(model: &Model, dt: f64, gains: &crate::gains::Gains) -> DiscreteLcs {
        if DiscreteLcs::gains_use_friction(model, gains.l2.nrows()) {
            DiscreteLcs::with_friction(model, dt)
        } else {
            DiscreteLcs::new(model, dt)
        }
    }

    /// The rule of [`DiscreteLcs::for_gains`] on the row count of L2 alone
    /// (the FMU's parameter layout knows only that).
    pub fn gains_use_friction(model: &Model, l2_rows: usize) -> bool {
        let nf = model.num_friction();
        nf > 0 && l2_rows == model.num_constraints() + nf
    }

    /// Number of friction channels.
    pub fn friction(&self) -> usize {
        self.friction_bound.len()
    }

    /// Number of channels (constraints plus friction contacts): the
    /// columns of B and the rows of C, D, F (and of the gains L2, L4, L6).
    pub fn channels(&self) -> usize {
        self.b.ncols()
    }

    /// State dimension 2n.
    pub fn states(&self) -> usize {
        self.a.nrows()
    }
}
