//! Paoli–Schatzman time-stepping (3.63)–(3.67), in the linear form
//! (6.4)–(6.5) of chapter 6:
//!
//! ```text
//! q_{k+1} = q_k + Δt u_{k+1}
//! M (u_{k+1} − u_k) + (K q_k + D u_k − B f_k) Δt = W P_k + W_T P_T,k     (6.4)
//! ζ_k = g(q_{k+1}) + ε g(q_{k−1}),   0 <= ζ_k ⟂ P_k >= 0                (6.5)
//! ```
//!
//! with one restitution ε_j per constraint, affine gaps g = Wᵀq + offset
//! (so ζ carries the constant (1 + ε)·offset of [`crate::lcs`]), several
//! coupled constraints through the LCP (6.14b–c) with D = Δt WᵀM⁻¹W, and
//! non-opening Coulomb friction with known normal force, implicit in
//! u_{k+1}: P_T,i ∈ [−μN Δt, μN Δt], −P_T,i ∈ μNΔt Sign(w_T,iᵀu_{k+1}).
//! Inputs f are evaluated at t_k by the caller. Nothing allocates per step.

use crate::contact::{check_slice, with_dim, ContactSolver, Dim};
pub use crate::contact::StepError;
use crate::model::{num, Model};
use nalgebra::DMatrix;

/// Paoli–Schatzman stepper for one model and step Δt.
#[derive(Clone, Debug)]
pub struct PaoliSchatzman {
    dt: f64,
    inv_dt: f64,
    n: usize,
    m: usize,
    s: usize,
    nf: usize,
    /// −Δt M⁻¹K (n×n, column-major).
    a_q: Vec<f64>,
    /// I − Δt M⁻¹D.
    a_u: Vec<f64>,
    /// Δt M⁻¹ force_input (n×s).
    b_f: Vec<f64>,
    /// W (n×m), offsets, ε.
    w: Vec<f64>,
    offset: Vec<f64>,
    eps: Vec<f64>,
    /// Friction bounds μN Δt.
    fric_c: Vec<f64>,
    all_active: Vec<bool>,
    solver: ContactSolver,
    k: u64,
    q_prev: Vec<f64>,
    q: Vec<f64>,
    u: Vec<f64>,
    p: Vec<f64>,
    pt: Vec<f64>,
    gaps: Vec<f64>,
    u_free: Vec<f64>,
    b: Vec<f64>,
    g_prev: Vec<f64>,
}

/// Largest Δt²·‖M⁻¹K‖∞ a step can resolve: the velocity update carries
/// Δt·M⁻¹K·q, whose rounding error, ε·Δt²‖M⁻¹K‖·|q| in q_{k+1}, is then
/// as large as q itself, so a contact's percussion cancels it to no
/// significant digit (issue 22 item 6: stiffness 1e40 froze the state with
/// the gap open and P = 1e33 every step). 1/ε; the stability limit of the
/// free motion is 4, far below.
pub const STEP_STIFFNESS_MAX: f64 = 1.0 / f64::EPSILON;
/// Largest Δt·‖M⁻¹D‖∞ a step can resolve (the same rounding argument for
/// the damping term Δt·M⁻¹D·u against the step's displacement Δt·u).
pub const STEP_DAMPING_MAX: f64 = 1.0 / f64::EPSILON;

/// Checks Δt and the model for either stepper; returns (n, m, s, nf).
pub(crate) fn check_stepper_input(model: &Model, dt: f64) -> Result<(usize, usize, usize, usize), StepError> {
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(StepError::BadInput(format!("time step must be positive and finite, got {}", num(dt))));
    }
    model.validate().map_err(|e| StepError::BadInput(e.to_string()))?;
    check_resolvable(model, dt)?;
    Ok((model.dof(), model.num_constraints(), model.num_inputs(), model.num_friction()))
}

/// Refuses a Δt whose one-step update cannot be resolved in doubles
/// ([`STEP_STIFFNESS_MAX`], [`STEP_DAMPING_MAX`]).
fn check_resolvable(model: &Model, dt: f64) -> Result<(), StepError> {
    let sig = |x: f64| format!("{:.3e}", x);
    let Some(chol) = model.mass.clone().cholesky() else { return Ok(()) };
    let norm = |m: &DMatrix<f64>| (0..m.nrows()).map(|i| m.row(i).iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max);
    let (rk, rd) = (norm(&chol.solve(&model.stiffness)), norm(&chol.solve(&model.damping)));
    // A zero rate is no limit (dt² may be inf, and inf·0 NaN).
    let (sk, sd) = (if rk == 0.0 { 0.0 } else { dt * dt * rk }, if rd == 0.0 { 0.0 } else { dt * rd });
    if !(sk <= STEP_STIFFNESS_MAX) {
        return Err(StepError::BadInput(format!(
            "system.stiffness with dt = {} s: dt²·|M⁻¹K| = {} is beyond {} (1/ε), so a step's velocity update \
             (dt·M⁻¹K·q) leaves no significant digit of the state after a contact; take dt < {} s \
             (the stability limit of the free motion is dt < {} s) or rescale the stiffness",
            num(dt),
            sig(sk),
            sig(STEP_STIFFNESS_MAX),
            sig((STEP_STIFFNESS_MAX / rk).sqrt()),
            sig(2.0 / rk.sqrt())
        )));
    }
    if !(sd <= STEP_DAMPING_MAX) {
        return Err(StepError::BadInput(format!(
            "system.damping with dt = {} s: dt·|M⁻¹D| = {} is beyond {} (1/ε), so a step's velocity update \
             (dt·M⁻¹D·u) leaves no significant digit of the state; take dt < {} s or rescale the damping",
            num(dt),
            sig(sd),
            sig(STEP_DAMPING_MAX),
            sig(STEP_DAMPING_MAX / rd)
        )));
    }
    Ok(())
}

/// Constant matrices shared by both schemes: (−Δt M⁻¹K, I − Δt M⁻¹D, Δt M⁻¹B, M⁻¹).
pub(crate) fn step_matrices(model: &Model, dt: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>, DMatrix<f64>) {
    let n = model.dof();
    let minv = model.mass.clone().cholesky().expect("validated model has SPD mass").inverse();
    let minv = (&minv + minv.transpose()) * 0.5;
    let a_q = &minv * &model.stiffness * (-dt);
    let a_u = DMatrix::<f64>::identity(n, n) - &minv * &model.damping * dt;
    let b_f = &minv * &model.force_input * dt;
    (a_q.as_slice().to_vec(), a_u.as_slice().to_vec(), b_f.as_slice().to_vec(), minv)
}

/// out = a_u u + a_q q + b_f f: the free (contact-less) velocity update.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn free_velocity<D: Dim>(d: D, s: usize, a_u: &[f64], a_q: &[f64], b_f: &[f64], u: &[f64], q: &[f64], f: &[f64], out: &mut [f64]) {
    let n = d.get();
    let (a_u, a_q, b_f) = (&a_u[..n * n], &a_q[..n * n], &b_f[..n * s]);
    let (u, q, out) = (&u[..n], &q[..n], &mut out[..n]);
    for o in out.iter_mut() {
        *o = 0.0;
    }
    for j in 0..n {
        let (uj, qj) = (u[j], q[j]);
        let cu = &a_u[j * n..j * n + n];
        let cq = &a_q[j * n..j * n + n];
        for i in 0..n {
            out[i] += cu[i] * uj + cq[i] * qj;
        }
    }
    for (j, &fj) in f[..s].iter().enumerate() {
        if fj != 0.0 {
            let cb = &b_f[j * n..j * n + n];
            for i in 0..n {
                out[i] += cb[i] * fj;
            }
        }
    }
}

/// Gaps g = Wᵀq + offset.
#[inline(always)]
pub(crate) fn gaps<D: Dim>(d: D, w: &[f64], offset: &[f64], q: &[f64], out: &mut [f64]) {
    let n = d.get();
    let q = &q[..n];
    for (j, o) in out.iter_mut().enumerate() {
        let col = &w[j * n..j * n + n];
        let mut s = offset[j];
        for i in 0..n {
            s += col[i] * q[i];
        }
        *o = s;
    }
}

/// Accessors shared by both steppers (their fields have the same names).
macro_rules! stepper_accessors {
    () => {
        /// Step Δt (s).
        pub fn dt(&self) -> f64 {
            self.dt
        }
        /// Degrees of freedom n.
        pub fn dof(&self) -> usize {
            self.n
        }
        /// q_k.
        pub fn q(&self) -> &[f64] {
            &self.q
        }
        /// u_k.
        pub fn u(&self) -> &[f64] {
            &self.u
        }
        /// Normal percussions of the step that ended at t_k (m).
        pub fn percussion(&self) -> &[f64] {
            &self.p
        }
        /// Friction percussions P_T of that step (one per friction contact).
        pub fn friction_percussion(&self) -> &[f64] {
            &self.pt
        }
        /// Gaps g(q_k) = Wᵀq_k + offset (m).
        pub fn gaps(&self) -> &[f64] {
            &self.gaps
        }
        /// True if constraint j carried a percussion in the last step.
        pub fn contact(&self, j: usize) -> bool {
            self.p[j] > 0.0
        }
        /// Time index k (the state is at t = k·Δt).
        pub fn step_index(&self) -> u64 {
            self.k
        }
        /// Sets the time index k (e.g. after restoring a state).
        pub fn set_step_index(&mut self, k: u64) {
            self.k = k;
        }
        /// Time t = k·Δt of the state (s).
        pub fn time(&self) -> f64 {
            self.k as f64 * self.dt
        }
        /// Steps so far that needed Lemke instead of the active-set path.
        pub fn lemke_calls(&self) -> u64 {
            self.solver.lemke_calls
        }
    };
}
pub(crate) use stepper_accessors;

/// Stepper state layout: k, the position/velocity blocks `qu`, P, P_T, contact guess.
pub(crate) fn save_stepper_state(out: &mut [f64], k: u64, qu: &[&[f64]], p: &[f64], pt: &[f64], solver: &ContactSolver) -> Result<(), StepError> {
    let len = 1 + qu.iter().map(|b| b.len()).sum::<usize>() + p.len() + pt.len() + solver.guess.len();
    if out.len() != len {
        return Err(StepError::BadInput(format!("state buffer has {} entries, expected {}", out.len(), len)));
    }
    let mut it = out.iter_mut();
    *it.next().unwrap() = k as f64;
    for x in qu.iter().flat_map(|b| b.iter()).chain(p).chain(pt) {
        *it.next().unwrap() = *x;
    }
    for &g in &solver.guess {
        *it.next().unwrap() = g as f64;
    }
    Ok(())
}

/// Inverse of [`save_stepper_state`]; validates everything first, so on error nothing changes.
pub(crate) fn load_stepper_state(s: &[f64], qu: &mut [&mut [f64]], p: &mut [f64], pt: &mut [f64], solver: &mut ContactSolver) -> Result<u64, StepError> {
    let nq: usize = qu.iter().map(|b| b.len()).sum();
    let (m, nf) = (p.len(), pt.len());
    let len = 1 + nq + m + nf + solver.guess.len();
    if s.len() != len {
        return Err(StepError::BadInput(format!("state has {} entries, expected {}", s.len(), len)));
    }
    if let Some(i) = s.iter().position(|v| !v.is_finite()) {
        return Err(StepError::BadInput(format!("state entry {} is not finite", i + 1)));
    }
    let k = s[0];
    if k < 0.0 || k.fract() != 0.0 || k > 9.0e15 {
        return Err(StepError::BadInput("state step index is not a non-negative integer".into()));
    }
    let base = 1 + nq;
    let gs = &s[base + m + nf..];
    for (c, &g) in gs.iter().enumerate() {
        if g.fract() != 0.0 || !(0.0..=3.0).contains(&g) || !solver.valid_guess(c, g as u8) {
            return Err(StepError::BadInput(format!("state entry {} is not a valid contact state", base + m + nf + c + 1)));
        }
    }
    if s[base..base + m].iter().any(|&p| p < 0.0) {
        return Err(StepError::BadInput("state holds a negative normal percussion".into()));
    }
    let mut at = 1;
    for b in qu.iter_mut() {
        let l = b.len();
        b.copy_from_slice(&s[at..at + l]);
        at += l;
    }
    p.copy_from_slice(&s[base..base + m]);
    pt.copy_from_slice(&s[base + m..base + m + nf]);
    for (c, &g) in gs.iter().enumerate() {
        solver.guess[c] = g as u8;
    }
    Ok(k as u64)
}

impl PaoliSchatzman {
    /// Builds the stepper; the state starts at rest (q = u = 0).
    pub fn new(model: &Model, dt: f64) -> Result<PaoliSchatzman, StepError> {
        let (n, m, s, nf) = check_stepper_input(model, dt)?;
        let (a_q, a_u, b_f, minv) = step_matrices(model, dt);
        let wm = model.w_matrix();
        let mut ps = PaoliSchatzman {
            dt,
            inv_dt: 1.0 / dt,
            n,
            m,
            s,
            nf,
            a_q,
            a_u,
            b_f,
            w: wm.as_slice().to_vec(),
            offset: model.offsets().as_slice().to_vec(),
            eps: model.restitutions().as_slice().to_vec(),
            fric_c: model.friction.iter().map(|c| c.max_force() * dt).collect(),
            all_active: vec![true; m],
            solver: ContactSolver::new(&minv, &wm, &model.w_friction()),
            k: 0,
            q_prev: vec![0.0; n],
            q: vec![0.0; n],
            u: vec![0.0; n],
            p: vec![0.0; m],
            pt: vec![0.0; nf],
            gaps: vec![0.0; m],
            u_free: vec![0.0; n],
            b: vec![0.0; m],
            g_prev: vec![0.0; m],
        };
        ps.refresh_gaps();
        Ok(ps)
    }

    /// Initial state (q_0, u_0) at k = 0, with q_{−1} = q_0 − Δt u_0; clears percussions.
    pub fn set_state(&mut self, q0: &[f64], u0: &[f64]) -> Result<(), StepError> {
        check_slice("q0", q0, self.n)?;
        check_slice("u0", u0, self.n)?;
        self.q.copy_from_slice(q0);
        self.u.copy_from_slice(u0);
        for i in 0..self.n {
            self.q_prev[i] = q0[i] - self.dt * u0[i];
        }
        self.k = 0;
        self.p.fill(0.0);
        self.pt.fill(0.0);
        self.solver.reset_guess();
        self.refresh_gaps();
        Ok(())
    }

    fn refresh_gaps(&mut self) {
        let d = crate::contact::Dyn(self.n);
        gaps(d, &self.w, &self.offset, &self.q, &mut self.gaps);
        gaps(d, &self.w, &self.offset, &self.q_prev, &mut self.g_prev);
    }

    /// One step k → k+1 with inputs f = f_k (length s). On error nothing changes.
    pub fn step(&mut self, f: &[f64]) -> Result<(), StepError> {
        check_slice("f", f, self.s)?;
        with_dim!(self.n, d => self.step_in(d, f))
    }

    #[inline(always)]
    fn step_in<D: Dim>(&mut self, d: D, f: &[f64]) -> Result<(), StepError> {
        let n = d.get();
        free_velocity(d, self.s, &self.a_u, &self.a_q, &self.b_f, &self.u, &self.q, f, &mut self.u_free);
        // ζ/Δt = Wᵀu_{k+1} + (g(q_k) + ε g(q_{k−1}))/Δt   (6.5)
        let m = self.m;
        let (b, gk, gp, eps) = (&mut self.b[..m], &self.gaps[..m], &self.g_prev[..m], &self.eps[..m]);
        for j in 0..m {
            b[j] = (gk[j] + eps[j] * gp[j]) * self.inv_dt;
        }
        self.solver.solve(d, &self.u_free, &self.b, &self.all_active, &self.fric_c, &mut self.u, &mut self.p, &mut self.pt)?;
        let (q, qp, u) = (&mut self.q[..n], &mut self.q_prev[..n], &self.u[..n]);
        for i in 0..n {
            let qi = q[i];
            qp[i] = qi;
            q[i] = qi + self.dt * u[i];
        }
        std::mem::swap(&mut self.g_prev, &mut self.gaps);
        gaps(d, &self.w, &self.offset, &self.q, &mut self.gaps);
        self.k += 1;
        Ok(())
    }

    stepper_accessors!();
    /// q_{k−1}.
    pub fn q_prev(&self) -> &[f64] {
        &self.q_prev
    }

    /// Length of the full internal state: k, q_{k−1}, q_k, u_k, P, P_T and
    /// the contact guess per constraint and friction contact (it picks the
    /// solution path, hence the round-off).
    pub fn state_len(&self) -> usize {
        1 + 3 * self.n + 2 * (self.m + self.nf)
    }

    /// Writes the full internal state (for FMU get/set state).
    pub fn save_state(&self, out: &mut [f64]) -> Result<(), StepError> {
        save_stepper_state(out, self.k, &[&self.q_prev, &self.q, &self.u], &self.p, &self.pt, &self.solver)
    }

    /// Restores a state written by [`save_state`](Self::save_state) of a
    /// stepper with the same model and Δt. On error nothing changes.
    pub fn load_state(&mut self, s: &[f64]) -> Result<(), StepError> {
        self.k = load_stepper_state(s, &mut [&mut self.q_prev, &mut self.q, &mut self.u], &mut self.p, &mut self.pt, &mut self.solver)?;
        self.refresh_gaps();
        Ok(())
    }
}
