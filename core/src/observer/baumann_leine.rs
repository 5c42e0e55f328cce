//! Baumann & Leine: switched unilateral constraints (§5.1).
//!
//! A copy of the model (5.8) whose contact laws are switched by the
//! measured contact flags χ (5.9) instead of its own gaps, with the
//! friction of the known normal forces (5.13) and the position jumps of
//! Remark 5.2 (5.19). Time-stepped like Moreau's scheme (3.59)–(3.62):
//! sample k's flags ("contact occurred during (t_{k−1}, t_k]") make the
//! contact law of that step active.

use super::midpoint::{check_finite_estimate, MoreauStep};
use crate::linalg::solve_spd_in_place;
use super::api::{check_sample_dims, midpoint_force, model_dims, Observer, ObserverConfig, ObserverError, Sample};
use super::state::{StateReader, StateWriter};
use crate::gains::ObserverKind;
use crate::model::Model;
use nalgebra::{DMatrix, DVector};

/// The Baumann & Leine observer: the nominal model stepped with contact switched by the measured flags.
pub struct BaumannLeineObserver {
    dt: f64,
    dims: [u32; 4],
    scheme: MoreauStep,
    /// K⁻¹ W_N (n×m) of (5.19).
    kinv_w: DMatrix<f64>,
    /// W_Nᵀ K⁻¹ W_N (m×m).
    w_kinv_w: DMatrix<f64>,
    q: DVector<f64>,
    u: DVector<f64>,
    f_prev: Vec<f64>,
    started: bool,
    // work space
    q_m: DVector<f64>,
    u_free: DVector<f64>,
    q_next: DVector<f64>,
    u_next: DVector<f64>,
    f_mid: Vec<f64>,
    gaps: Vec<f64>,
    gamma: Vec<f64>,
    restitution_term: Vec<f64>,
    eps: Vec<f64>,
    p_n: Vec<f64>,
    p_t: Vec<f64>,
    jump_sel: Vec<usize>,
    jump_s: DMatrix<f64>,
    jump_r: Vec<f64>,
}

impl BaumannLeineObserver {
    /// Builds the observer (allocating); fails on a configuration that cannot work.
    pub fn new(model: &Model, cfg: &ObserverConfig) -> Result<Self, ObserverError> {
        let n = model.dof();
        let m = model.num_constraints();
        let kchol = model.stiffness.clone().cholesky().ok_or_else(|| {
            ObserverError::Config(
                "the Baumann & Leine observer needs a symmetric positive definite stiffness K (assumed in (5.3); \
                 the position jumps (5.19) solve with K)"
                    .into(),
            )
        })?;
        if (&model.stiffness - model.stiffness.transpose()).amax() > 1e-12 * model.stiffness.amax() {
            return Err(ObserverError::Config("the Baumann & Leine observer needs a symmetric stiffness K (5.3)".into()));
        }
        let w = model.w_matrix();
        let kinv_w = kchol.solve(&w);
        let w_kinv_w = w.transpose() * &kinv_w;
        Ok(BaumannLeineObserver {
            dt: cfg.dt,
            dims: model_dims(model),
            scheme: MoreauStep::new(model, cfg.dt).map_err(ObserverError::Config)?,
            kinv_w,
            w_kinv_w,
            q: DVector::from_column_slice(&cfg.q0_hat),
            u: DVector::from_column_slice(&cfg.u0_hat),
            f_prev: vec![0.0; model.num_inputs()],
            started: false,
            q_m: DVector::zeros(n),
            u_free: DVector::zeros(n),
            q_next: DVector::zeros(n),
            u_next: DVector::zeros(n),
            f_mid: vec![0.0; model.num_inputs()],
            gaps: vec![0.0; m],
            gamma: vec![0.0; m],
            restitution_term: vec![0.0; m],
            eps: model.constraints.iter().map(|c| c.restitution).collect(),
            p_n: vec![0.0; m],
            p_t: vec![0.0; model.num_friction()],
            jump_sel: Vec::with_capacity(m),
            jump_s: DMatrix::zeros(m, m),
            jump_r: vec![0.0; m],
        })
    }

    /// Switched observer step (5.8), (5.9), (5.13): Moreau's midpoint step
    /// of the model with the contact law of constraint i active iff χ_i.
    fn switched_step(&mut self, chi: &[bool]) -> Result<(), ObserverError> {
        self.scheme.midpoint(&self.q, &self.u, &mut self.q_m);
        self.scheme.contact.normal_velocities(&self.u, &mut self.gamma);
        for i in 0..self.gamma.len() {
            self.restitution_term[i] = self.eps[i] * self.gamma[i];
        }
        self.scheme.free_velocity(&self.q_m, &self.u, &self.f_mid, &mut self.u_free);
        self.scheme
            .contact
            .solve(&self.u_free, chi, &self.restitution_term, &mut self.u_next, &mut self.p_n, &mut self.p_t)
            .map_err(ObserverError::Numerics)?;
        self.scheme.positions(&self.q, &self.u, &self.u_next, &mut self.q_next);
        self.q.copy_from(&self.q_next);
        self.u.copy_from(&self.u_next);
        Ok(())
    }

    /// Position jump (5.19): K (q̂⁺ − q̂⁻) = W_N Σ with Σ such that
    /// g_i(q̂⁺) = 0 for every i with χ_i = 1 (Σ_i = 0 otherwise).
    fn position_jump(&mut self, chi: &[bool]) -> Result<(), ObserverError> {
        self.jump_sel.clear();
        for (i, &c) in chi.iter().enumerate() {
            if c {
                self.jump_sel.push(i);
            }
        }
        let k = self.jump_sel.len();
        if k == 0 {
            return Ok(());
        }
        self.scheme.contact.gaps(&self.q, &mut self.gaps);
        for a in 0..k {
            let ia = self.jump_sel[a];
            self.jump_r[a] = -self.gaps[ia];
            for b in 0..k {
                self.jump_s[(a, b)] = self.w_kinv_w[(ia, self.jump_sel[b])];
            }
        }
        solve_spd_in_place(&mut self.jump_s, k, &mut self.jump_r).map_err(ObserverError::Numerics)?;
        for a in 0..k {
            self.q.axpy(self.jump_r[a], &self.kinv_w.column(self.jump_sel[a]), 1.0);
        }
        Ok(())
    }
}

impl Observer for BaumannLeineObserver {
    fn kind(&self) -> ObserverKind {
        ObserverKind::BaumannLeine
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn reset(&mut self, q0_hat: &[f64], u0_hat: &[f64]) {
        self.q.copy_from_slice(q0_hat);
        self.u.copy_from_slice(u0_hat);
        self.started = false;
        self.scheme.contact.reset_warm_start();
    }
    fn step(&mut self, s: &Sample) -> Result<(), ObserverError> {
        check_sample_dims(self.dims, s)?;
        if self.started {
            midpoint_force(&self.f_prev, s.f, &mut self.f_mid);
            self.switched_step(s.contact)?;
            self.position_jump(s.contact)?;
        }
        self.f_prev.copy_from_slice(s.f);
        self.started = true;
        check_finite_estimate(self.kind(), &[self.q.as_slice(), self.u.as_slice()])
    }
    fn q_hat(&self) -> &[f64] {
        self.q.as_slice()
    }
    fn u_hat(&self) -> &[f64] {
        self.u.as_slice()
    }
    fn estimate_offset(&self) -> i32 {
        0
    }
    fn save_state(&self, out: &mut Vec<u8>) {
        StateWriter::new(out, self.kind(), self.dims).f64s(self.q.as_slice()).f64s(self.u.as_slice()).f64s(&self.f_prev).flag(self.started).codes(self.scheme.contact.warm_start());
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), ObserverError> {
        let (mut q, mut u, mut f) = (self.q.clone(), self.u.clone(), self.f_prev.clone());
        let mut r = StateReader::new(bytes, self.kind(), self.dims)?;
        r.f64s(q.as_mut_slice())?.f64s(u.as_mut_slice())?.f64s(&mut f)?;
        let started = r.flag()?;
        let mut ws = self.scheme.contact.warm_start().to_vec();
        r.codes(&mut ws)?;
        r.finish()?;
        self.scheme.contact.set_warm_start(&ws).map_err(|e| ObserverError::Config(format!("cannot load observer state: {}", e)))?;
        self.q = q;
        self.u = u;
        self.f_prev = f;
        self.started = started;
        Ok(())
    }
}
