//! Tanwani et al.: observers with all positions measured (§5.2), with the
//! non-opening Coulomb friction of known normal force (Remark 5.4).
//!
//! - reduced (velocity) observer (5.22) with the contact laws (5.23),
//!   scalar gain L = L·I, condition (7.4);
//! - full-state observer (5.26)–(5.27), gains L, L1, L2, condition (7.5).
//!
//! Both are time-stepped as measure differential inclusions in the manner
//! of Moreau (3.59)–(3.62). Contact is decided from the measured positions
//! with a threshold, as in §7.5: the contact law of constraint i is active
//! in the step (t_{k−1}, t_k] when
//!
//! ```text
//! min( g_i(q_{k−1}), g_i(q_k), 2 g_i(q_{k−1}) − g_i(q_{k−2}) ) <= contact_threshold
//! ```
//!
//! The first two terms see a closed contact at either end of the step.
//! The third is the gap at t_k extrapolated from the previous step's
//! measured motion: it goes below zero when the mass reached the stop
//! inside the step and rebounded before t_k, which sampled positions
//! alone would miss (the problem §5.2 points out). So the threshold only
//! has to absorb sensor noise (a few σ of the gap), not the rebound
//! distance ε|γ⁻|Δt, and it stays small enough that an approaching mass is
//! rarely taken as in contact one step early.
//!
//! The correction term M L (u − û) dt of (5.24) = M L (dq − û dt) is
//! integrated with the measured increment q_k − q_{k−1} and the trapezoidal
//! rule for û, which is exactly the z-form (5.22) / (5.26) over the step
//! (z = û − L q changes by Δû − L Δq). The effective mass of the step is
//! therefore A = M (1 + ½ Δt L), and
//!
//! ```text
//! û_k = û_{k−1} + A⁻¹ Δt (B f_M − D û_{k−1} − K q_M + c_full)
//!       + L/(1 + ½ΔtL) (q_k − q_{k−1} − Δt û_{k−1}) + A⁻¹ W P
//! ```
//!
//! with q_M = ½(q_{k−1} + q_k) the measured midpoint (ĥ(t, q, û) of (5.22)
//! evaluated at measured positions) and c_full = L2 (q − q̂)_M for the full
//! observer (zero for the reduced one).

use super::midpoint::{check_finite_estimate, ContactImpulses};
use crate::linalg::mat_vec_acc;
use super::api::{check_sample_dims, midpoint_force, model_dims, Observer, ObserverConfig, ObserverError, Sample};
use super::state::{StateReader, StateWriter};
use crate::gains::ObserverKind;
use crate::model::Model;
use nalgebra::{DMatrix, DVector};

/// Checks that `m` is symmetric positive definite (relative tolerance).
fn is_spd(m: &DMatrix<f64>) -> bool {
    if m.nrows() != m.ncols() || m.nrows() == 0 {
        return false;
    }
    let scale = m.amax().max(f64::MIN_POSITIVE);
    if (m - m.transpose()).amax() > 1e-12 * scale {
        return false;
    }
    // Cholesky first: it refuses non-finite or indefinite data directly.
    m.clone().cholesky().is_some() && crate::linalg::bounded_symmetric_eigenvalues(m).is_ok_and(|e| e.min() > 1e-14 * scale)
}

/// Symmetric part is positive definite (xᵀ m x > 0 for all x ≠ 0).
fn is_positive_definite(m: &DMatrix<f64>) -> bool {
    is_spd(&((m + m.transpose()) * 0.5))
}

fn is_diagonal(m: &DMatrix<f64>) -> bool {
    (0..m.nrows()).all(|i| (0..m.ncols()).all(|j| i == j || m[(i, j)] == 0.0))
}

/// Gain condition (7.4): D + M L ≻ 0.
pub fn check_velocity_gain(model: &Model, l: f64) -> Result<(), String> {
    if !l.is_finite() {
        return Err(format!("gain L = {} is not finite", crate::model::num(l)));
    }
    if !is_positive_definite(&(&model.damping + &model.mass * l)) {
        let bound = (0..model.dof())
            .map(|i| -model.damping[(i, i)] / model.mass[(i, i)])
            .fold(f64::NEG_INFINITY, f64::max);
        return Err(format!(
            "gain L = {} violates condition (7.4): D + M L must be positive definite{}",
            l,
            if is_diagonal(&model.mass) && is_diagonal(&model.damping) {
                format!(" (here: L > {})", crate::model::num(bound))
            } else {
                String::new()
            }
        ));
    }
    Ok(())
}

/// Gain condition (7.5) with the structural requirements of (5.26):
/// L > 0, L1 = L1ᵀ ≻ 0, L2 = L2ᵀ ≻ 0, L1 L2 ≻ 0 and D + M L ≻ 0.
pub fn check_full_gains(model: &Model, l: f64, l1: &DMatrix<f64>, l2: &DMatrix<f64>) -> Result<(), String> {
    let n = model.dof();
    if !(l > 0.0 && l.is_finite()) {
        return Err(format!("the full Tanwani observer needs a gain L > 0 (5.26), got {}", crate::model::num(l)));
    }
    for (name, g) in [("L1", l1), ("L2", l2)] {
        if g.shape() != (n, n) {
            return Err(format!("gain {} must be {}×{}, is {}×{}", name, n, n, g.nrows(), g.ncols()));
        }
        if g.iter().any(|x| !x.is_finite()) || !is_spd(g) {
            return Err(format!("gain {} must be symmetric positive definite (5.26)", name));
        }
    }
    if !is_positive_definite(&(l1 * l2)) {
        return Err("gains violate condition (7.5): L1 L2 must be positive definite".into());
    }
    check_velocity_gain(model, l).map_err(|e| e.replace("(7.4)", "(7.5)"))
}

/// How far the full observer's velocity error can differ from the reduced
/// one's, by structure alone (linear part, between impacts).
///
/// Both use measured positions in ĥ, so with a force disturbance w in the
/// velocity equation (model error) the errors obey
///
/// ```text
/// reduced (7.3):  R(s) ũ = w                    R(s) = sM + D + M L
/// full (5.28):    (R(s) + E(s)) ũ = w           E(s) = L2 (sI + L1)⁻¹
/// ```
///
/// so ũ_full = (I − G) ũ_reduced with G = (R + E)⁻¹ E at every frequency,
/// and ‖ũ_full − ũ_reduced‖ ≤ sup_ω σ_max(G(jω)) ‖ũ_reduced‖ in the RMS
/// sense (Parseval). Returns that supremum over a log grid (1e-3 to 1e6
/// rad/s and ω = 0). For the seed's gains (L = 150, L1 = L2 = 150 I) on the
/// chapter-7 oscillator it is ≈ 0.9 %: the two observers cannot split by
/// the seed's 1.8 % vs 2.0 % (≈ 10 %) through their structure.
pub fn full_vs_reduced_velocity_gap(model: &Model, l: f64, l1: &DMatrix<f64>, l2: &DMatrix<f64>) -> Result<f64, String> {
    let mut sup = full_vs_reduced_gap_at(model, l, l1, l2, &[0.0])?[0];
    for g in full_vs_reduced_gap_at(model, l, l1, l2, &gap_frequencies())? {
        sup = sup.max(g);
    }
    Ok(sup)
}

/// The log grid of [`full_vs_reduced_velocity_gap`]: 1e-3 to 1e6 rad/s, 100 per decade.
pub fn gap_frequencies() -> Vec<f64> {
    (0..=900).map(|i| 10f64.powf(-3.0 + i as f64 / 100.0)).collect()
}

/// σ_max(G(jω)) of [`full_vs_reduced_velocity_gap`] at each ω (rad/s).
pub fn full_vs_reduced_gap_at(model: &Model, l: f64, l1: &DMatrix<f64>, l2: &DMatrix<f64>, omegas: &[f64]) -> Result<Vec<f64>, String> {
    use nalgebra::Complex;
    check_full_gains(model, l, l1, l2)?;
    let n = model.dof();
    let c = |m: &DMatrix<f64>| m.map(|x| Complex::new(x, 0.0));
    let (mass, r0, l1c, l2c) = (c(&model.mass), c(&(&model.damping + &model.mass * l)), c(l1), c(l2));
    let eye = DMatrix::<Complex<f64>>::identity(n, n);
    omegas
        .iter()
        .map(|&w| {
            let s = Complex::new(0.0, w);
            let r = &mass * s + &r0;
            let e = &l2c * (&eye * s + &l1c).try_inverse().ok_or("sI + L1 is singular")?;
            let g = (&r + &e).try_inverse().ok_or("R + E is singular")? * e;
            Ok(crate::linalg::bounded_complex_singular_values(&g).map_err(|e| format!("the gap at ω = {} rad/s: {}", crate::model::num(w), e))?.max())
        })
        .collect()
}

/// What both Tanwani observers share: measured positions, the threshold
/// contact detection (5.23) and the velocity step.
struct TanwaniCore {
    dt: f64,
    dims: [u32; 4],
    threshold: f64,
    /// L/(1 + ½ΔtL).
    c: f64,
    /// The smooth part of the velocity step as one affine map (module
    /// docs): u_free = Φ_u û + Φ_q q_M + Φ_f f_M + Φ_e c_full + c Δq with
    /// Φ_u = (1 − cΔt) I − Δt A⁻¹D, Φ_q = −Δt A⁻¹K, Φ_f = Δt A⁻¹B, Φ_e = Δt A⁻¹.
    phi_u: DMatrix<f64>,
    phi_q: DMatrix<f64>,
    phi_f: DMatrix<f64>,
    phi_e: DMatrix<f64>,
    /// q = S⁺ y with S the position block of G.
    s_pinv: DMatrix<f64>,
    contact: ContactImpulses,
    eps: Vec<f64>,
    f_prev: Vec<f64>,
    q_prev: DVector<f64>,
    /// q_{k−2} for the extrapolated gap (valid once `have_prev2`).
    q_prev2: DVector<f64>,
    have_prev2: bool,
    started: bool,
    // work space
    q_meas: DVector<f64>,
    q_mid: DVector<f64>,
    u_free: DVector<f64>,
    u_next: DVector<f64>,
    gaps: Vec<f64>,
    gaps_prev: Vec<f64>,
    gaps_prev2: Vec<f64>,
    gamma: Vec<f64>,
    active: Vec<bool>,
    restitution_term: Vec<f64>,
    p_n: Vec<f64>,
    p_t: Vec<f64>,
}

impl TanwaniCore {
    fn new(model: &Model, cfg: &ObserverConfig, l: f64) -> Result<TanwaniCore, ObserverError> {
        let n = model.dof();
        let m = model.num_constraints();
        if !model.output_is_position_only() {
            return Err(ObserverError::Config(
                "the Tanwani observers need measured positions: the output matrix G must read positions only".into(),
            ));
        }
        let s = model.output.columns(0, n).into_owned();
        let sv = crate::linalg::bounded_singular_values(&s).map_err(|e| ObserverError::Config(format!("the position block of measurement.output: {}", e)))?;
        if sv.len() < n || sv.min() <= 1e-10 * sv.max() {
            return Err(ObserverError::Config(format!(
                "the Tanwani observers need all {} positions measured: the position block of G has rank below {}",
                n, n
            )));
        }
        let s_pinv = crate::linalg::bounded_pseudo_inverse(&s, 0.0).map_err(|e| ObserverError::Config(format!("the position block of measurement.output: {}", e)))?;
        if !(cfg.contact_threshold.is_finite()) {
            return Err(ObserverError::Config("contact_threshold must be a finite number".into()));
        }
        let factor = 1.0 + 0.5 * cfg.dt * l;
        if !(factor > 0.0) {
            return Err(ObserverError::Config(format!(
                "gain L = {} is too negative for the step Δt = {} (needs 1 + ΔtL/2 > 0)",
                crate::model::num(l),
                crate::model::num(cfg.dt)
            )));
        }
        let a = &model.mass * factor;
        let ainv = model.mass.clone().cholesky().ok_or_else(|| ObserverError::Config("mass matrix is not SPD".into()))?.inverse()
            / factor;
        let c = l / factor;
        let dt = cfg.dt;
        Ok(TanwaniCore {
            dt,
            dims: model_dims(model),
            threshold: cfg.contact_threshold,
            c,
            phi_u: DMatrix::identity(n, n) * (1.0 - c * dt) - &ainv * &model.damping * dt,
            phi_q: -(&ainv * &model.stiffness * dt),
            phi_f: &ainv * &model.force_input * dt,
            phi_e: &ainv * dt,
            s_pinv,
            contact: ContactImpulses::new(model, &a, cfg.dt).map_err(ObserverError::Config)?,
            eps: model.constraints.iter().map(|c| c.restitution).collect(),
            f_prev: vec![0.0; model.num_inputs()],
            q_prev: DVector::zeros(n),
            q_prev2: DVector::zeros(n),
            have_prev2: false,
            started: false,
            q_meas: DVector::zeros(n),
            q_mid: DVector::zeros(n),
            u_free: DVector::zeros(n),
            u_next: DVector::zeros(n),
            gaps: vec![0.0; m],
            gaps_prev: vec![0.0; m],
            gaps_prev2: vec![0.0; m],
            gamma: vec![0.0; m],
            active: vec![false; m],
            restitution_term: vec![0.0; m],
            p_n: vec![0.0; m],
            p_t: vec![0.0; model.num_friction()],
        })
    }

    /// Validates the sample and sets q_meas = S⁺ y, q_mid = ½(q_{k−1} + q_k).
    fn read(&mut self, s: &Sample) -> Result<(), ObserverError> {
        check_sample_dims(self.dims, s)?;
        self.q_meas.fill(0.0);
        mat_vec_acc(self.q_meas.as_mut_slice(), &self.s_pinv, s.y, 1.0);
        for ((m, a), b) in self.q_mid.as_mut_slice().iter_mut().zip(self.q_prev.as_slice()).zip(self.q_meas.as_slice()) {
            *m = 0.5 * (a + b);
        }
        Ok(())
    }

    /// Contact switching of (5.23) from measured positions, with threshold.
    fn contact_from_positions(&mut self) {
        self.contact.gaps(&self.q_prev, &mut self.gaps_prev);
        self.contact.gaps(&self.q_meas, &mut self.gaps);
        if self.have_prev2 {
            self.contact.gaps(&self.q_prev2, &mut self.gaps_prev2);
        }
        for i in 0..self.gaps.len() {
            let mut g = self.gaps_prev[i].min(self.gaps[i]);
            if self.have_prev2 {
                g = g.min(2.0 * self.gaps_prev[i] - self.gaps_prev2[i]);
            }
            self.active[i] = g <= self.threshold;
        }
    }

    /// Velocity step of (5.22)/(5.26b) in the form (5.24)/(5.28b), module
    /// docs; `extra` is an additional generalized force (L2 (q − q̂)_M).
    /// Writes û_k into `u_next`.
    fn velocity_step(&mut self, u: &DVector<f64>, f: &[f64], extra: Option<&DVector<f64>>) -> Result<(), ObserverError> {
        self.contact_from_positions();
        self.contact.normal_velocities(u, &mut self.gamma);
        for i in 0..self.gamma.len() {
            self.restitution_term[i] = self.eps[i] * self.gamma[i];
        }
        let out = self.u_free.as_mut_slice();
        out.fill(0.0);
        mat_vec_acc(out, &self.phi_u, u.as_slice(), 1.0);
        mat_vec_acc(out, &self.phi_q, self.q_mid.as_slice(), 1.0);
        mat_vec_acc(out, &self.phi_f, f, 1.0);
        if let Some(e) = extra {
            mat_vec_acc(out, &self.phi_e, e.as_slice(), 1.0);
        }
        // c Δq: the measured-increment correction.
        for ((o, a), b) in out.iter_mut().zip(self.q_meas.as_slice()).zip(self.q_prev.as_slice()) {
            *o += self.c * (a - b);
        }
        self.contact
            .solve(&self.u_free, &self.active, &self.restitution_term, &mut self.u_next, &mut self.p_n, &mut self.p_t)
            .map_err(ObserverError::Numerics)
    }

    fn finish(&mut self, f: &[f64]) {
        self.have_prev2 = self.started;
        self.q_prev2.copy_from(&self.q_prev);
        self.q_prev.copy_from(&self.q_meas);
        self.f_prev.copy_from_slice(f);
        self.started = true;
    }

    /// Restart of either observer from (q̂0, û0) with an empty history.
    fn reset(&mut self, q: &mut DVector<f64>, u: &mut DVector<f64>, q0_hat: &[f64], u0_hat: &[f64]) {
        q.copy_from_slice(q0_hat);
        u.copy_from_slice(u0_hat);
        self.started = false;
        self.have_prev2 = false;
        self.contact.reset_warm_start();
    }

    /// Saves (q̂, û, z) of either observer and the core's history.
    fn save_state(&self, kind: ObserverKind, est: [&DVector<f64>; 3], out: &mut Vec<u8>) {
        StateWriter::new(out, kind, self.dims)
            .f64s(est[0].as_slice())
            .f64s(est[1].as_slice())
            .f64s(est[2].as_slice())
            .f64s(self.q_prev.as_slice())
            .f64s(self.q_prev2.as_slice())
            .f64s(&self.f_prev)
            .flag(self.started)
            .flag(self.have_prev2)
            .codes(self.contact.warm_start());
    }

    /// Inverse of [`save_state`](Self::save_state); on error nothing changes.
    fn load_state(&mut self, kind: ObserverKind, bytes: &[u8], est: [&mut DVector<f64>; 3]) -> Result<(), ObserverError> {
        let mut new = [est[0].clone(), est[1].clone(), est[2].clone()];
        let (mut qp, mut qp2, mut f) = (self.q_prev.clone(), self.q_prev2.clone(), self.f_prev.clone());
        let mut r = StateReader::new(bytes, kind, self.dims)?;
        let [q, u, z] = &mut new;
        r.f64s(q.as_mut_slice())?.f64s(u.as_mut_slice())?.f64s(z.as_mut_slice())?.f64s(qp.as_mut_slice())?.f64s(qp2.as_mut_slice())?.f64s(&mut f)?;
        let started = r.flag()?;
        let have_prev2 = r.flag()?;
        let mut ws = self.contact.warm_start().to_vec();
        r.codes(&mut ws)?;
        r.finish()?;
        self.contact.set_warm_start(&ws).map_err(|e| ObserverError::Config(format!("cannot load observer state: {}", e)))?;
        for (e, v) in est.into_iter().zip(new) {
            *e = v;
        }
        self.q_prev = qp;
        self.q_prev2 = qp2;
        self.have_prev2 = have_prev2;
        self.f_prev = f;
        self.started = started;
        Ok(())
    }
}

/// The `Observer` members both Tanwani observers share (estimate in
/// `q`/`u`, the observer state `$z` of (5.22) or (5.26) saved with them).
macro_rules! tanwani_observer_common {
    ($kind:ident, $z:ident) => {
        fn kind(&self) -> ObserverKind {
            ObserverKind::$kind
        }
        fn dt(&self) -> f64 {
            self.core.dt
        }
        fn reset(&mut self, q0_hat: &[f64], u0_hat: &[f64]) {
            self.core.reset(&mut self.q, &mut self.u, q0_hat, u0_hat);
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
            self.core.save_state(self.kind(), [&self.q, &self.u, &self.$z], out);
        }
        fn load_state(&mut self, bytes: &[u8]) -> Result<(), ObserverError> {
            let kind = self.kind();
            self.core.load_state(kind, bytes, [&mut self.q, &mut self.u, &mut self.$z])
        }
    };
}

/// Reduced-order velocity observer (5.22)–(5.23). Its position estimate
/// is the measured position.
pub struct TanwaniReducedObserver {
    core: TanwaniCore,
    l: f64,
    q: DVector<f64>,
    u: DVector<f64>,
    /// Observer state z = û − L q of (5.22).
    z: DVector<f64>,
    f_mid: Vec<f64>,
}

impl TanwaniReducedObserver {
    /// Builds the observer (allocating); fails on a configuration that cannot work.
    pub fn new(model: &Model, cfg: &ObserverConfig) -> Result<Self, ObserverError> {
        let l = cfg.gains.l;
        check_velocity_gain(model, l).map_err(ObserverError::Config)?;
        let n = model.dof();
        Ok(TanwaniReducedObserver {
            core: TanwaniCore::new(model, cfg, l)?,
            l,
            q: DVector::from_column_slice(&cfg.q0_hat),
            u: DVector::from_column_slice(&cfg.u0_hat),
            z: DVector::zeros(n),
            f_mid: vec![0.0; model.num_inputs()],
        })
    }

    /// The observer state z of (5.22) (after the first sample).
    pub fn z(&self) -> &[f64] {
        self.z.as_slice()
    }

    /// One step of (5.22)–(5.23): û_k from the velocity step, z_k = û_k − L q_k.
    fn velocity_observer_step(&mut self, s: &Sample) -> Result<(), ObserverError> {
        midpoint_force(&self.core.f_prev, s.f, &mut self.f_mid);
        self.core.velocity_step(&self.u, &self.f_mid, None)?;
        self.u.copy_from(&self.core.u_next);
        Ok(())
    }
}

impl Observer for TanwaniReducedObserver {
    tanwani_observer_common!(TanwaniReduced, z);
    fn step(&mut self, s: &Sample) -> Result<(), ObserverError> {
        self.core.read(s)?;
        if self.core.started {
            self.velocity_observer_step(s)?;
        }
        self.q.copy_from(&self.core.q_meas);
        self.z.copy_from(&self.u);
        self.z.axpy(-self.l, &self.q, 1.0);
        self.core.finish(s.f);
        check_finite_estimate(self.kind(), &[self.q.as_slice(), self.u.as_slice(), self.z.as_slice()])
    }
}

/// Full-state observer (5.26)–(5.27) with the contact laws (5.23).
pub struct TanwaniFullObserver {
    core: TanwaniCore,
    l: f64,
    l1: DMatrix<f64>,
    l2: DMatrix<f64>,
    /// z1 = q̂ of (5.27).
    q: DVector<f64>,
    u: DVector<f64>,
    /// z2 = û − L (q − q̂) of (5.27).
    z2: DVector<f64>,
    q_hat_mid: DVector<f64>,
    corr: DVector<f64>,
    err_mid: DVector<f64>,
    f_mid: Vec<f64>,
}

impl TanwaniFullObserver {
    /// Builds the observer (allocating); fails on a configuration that cannot work.
    pub fn new(model: &Model, cfg: &ObserverConfig) -> Result<Self, ObserverError> {
        let g = &cfg.gains;
        check_full_gains(model, g.l, &g.l1, &g.l2).map_err(ObserverError::Config)?;
        let n = model.dof();
        Ok(TanwaniFullObserver {
            core: TanwaniCore::new(model, cfg, g.l)?,
            l: g.l,
            l1: g.l1.clone(),
            l2: g.l2.clone(),
            q: DVector::from_column_slice(&cfg.q0_hat),
            u: DVector::from_column_slice(&cfg.u0_hat),
            z2: DVector::zeros(n),
            q_hat_mid: DVector::zeros(n),
            corr: DVector::zeros(n),
            err_mid: DVector::zeros(n),
            f_mid: vec![0.0; model.num_inputs()],
        })
    }

    /// The observer state z = (z1, z2) of (5.26): z1 = q̂, z2 = û − L(q − q̂).
    pub fn z2(&self) -> &[f64] {
        self.z2.as_slice()
    }

    /// One step of (5.26)–(5.27) in the form (5.28): the position estimate
    /// predicted to the midpoint, q̂_M = q̂ + ½Δt (û + L1 (q − q̂)), the
    /// velocity step with the correction L2 (q_M − q̂_M), then
    /// q̂_k = q̂_{k−1} + ½Δt (û_{k−1} + û_k) + Δt L1 (q_M − q̂_M).
    fn full_observer_step(&mut self, s: &Sample) -> Result<(), ObserverError> {
        let dt = self.core.dt;
        midpoint_force(&self.core.f_prev, s.f, &mut self.f_mid);
        // q̂_M = q̂ + ½Δt (û + L1 (q_{k−1} − q̂))
        for ((e, a), b) in self.err_mid.as_mut_slice().iter_mut().zip(self.core.q_prev.as_slice()).zip(self.q.as_slice()) {
            *e = a - b;
        }
        for ((m, a), b) in self.q_hat_mid.as_mut_slice().iter_mut().zip(self.q.as_slice()).zip(self.u.as_slice()) {
            *m = a + 0.5 * dt * b;
        }
        mat_vec_acc(self.q_hat_mid.as_mut_slice(), &self.l1, self.err_mid.as_slice(), 0.5 * dt);
        // (q − q̂)_M and L2 (q − q̂)_M
        for ((e, a), b) in self.err_mid.as_mut_slice().iter_mut().zip(self.core.q_mid.as_slice()).zip(self.q_hat_mid.as_slice()) {
            *e = a - b;
        }
        self.corr.fill(0.0);
        mat_vec_acc(self.corr.as_mut_slice(), &self.l2, self.err_mid.as_slice(), 1.0);
        self.core.velocity_step(&self.u, &self.f_mid, Some(&self.corr))?;
        for ((x, a), b) in self.q.as_mut_slice().iter_mut().zip(self.u.as_slice()).zip(self.core.u_next.as_slice()) {
            *x += 0.5 * dt * (a + b);
        }
        mat_vec_acc(self.q.as_mut_slice(), &self.l1, self.err_mid.as_slice(), dt);
        self.u.copy_from(&self.core.u_next);
        Ok(())
    }
}

impl Observer for TanwaniFullObserver {
    tanwani_observer_common!(TanwaniFull, z2);
    fn step(&mut self, s: &Sample) -> Result<(), ObserverError> {
        self.core.read(s)?;
        if self.core.started {
            self.full_observer_step(s)?;
        }
        // z2 = û − L (q − q̂)
        self.z2.copy_from(&self.u);
        self.z2.axpy(-self.l, &self.core.q_meas, 1.0);
        self.z2.axpy(self.l, &self.q, 1.0);
        self.core.finish(s.f);
        check_finite_estimate(self.kind(), &[self.q.as_slice(), self.u.as_slice(), self.z2.as_slice()])
    }
}
