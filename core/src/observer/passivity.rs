//! Passivity-based observers for the discrete LCS (6.14), §6.4.
//!
//! * [`ObserverKind::Passivity`]: the Luenberger-type observer (6.34) with
//!   gains L1, L2 certified by (6.40) / the LMI (6.41).
//! * [`ObserverKind::ExtendedPassivity`]: the extended observer (6.42)–(6.45)
//!   that also corrects with the next and the previous output.
//!
//! # Timing (what the estimate refers to)
//!
//! Sample k carries y_k = G x_k and f_k (= v_k), both taken at t_k.
//!
//! * Passivity (6.34): processing sample k yields x̂_{k+1}, a one-step
//!   predictor: after `step(sample k)` the estimate refers to t_{k+1}
//!   ([`Observer::estimate_offset`] = +1).
//! * Extended (6.42): the update x̂_k -> x̂_{k+1} needs y_{k−1}, y_k and
//!   y_{k+1} (the last through ŷ⁽⁻⁾_{k+1}), so x̂_{k+1} can only be formed
//!   once sample k+1 has arrived. After `step(sample j)` the estimate is
//!   x̂_j, the state at the time of the newest sample (`estimate_offset` =
//!   0): a one-step latency compared with the predictor (6.34), whose
//!   estimate after sample j is already x̂_{j+1}. Start-up: samples 0 and 1
//!   only fill the buffer and the configured initial estimate is taken as
//!   x̂_1; the first update (at sample 2) forms x̂_2. This way every update
//!   has all three outputs and the error dynamics (6.44) hold from the
//!   first step on (an update without y_{k−1} would not satisfy them).
//!
//! The velocity output is the estimate at the instant above, not the
//! scheme's backward difference: [`Observer::u_hat`] is (E1) of
//! `instant` (docs/estimate-instant.md) applied to x̂, while [`PassivityObserver::x_hat`]
//! and the error dynamics keep the scheme's state.
//!
//! Both are evaluated in the rearranged form (6.45) of Remark 6.7 (for
//! (6.34) its analogue with L3..L6 = 0): one product for ẑ, the m×m LCP
//! with matrix D̄ = D − L4 G B (the ŵ inside ŷ⁽⁻⁾_{k+1} moves −L4 G B into
//! the LCP matrix, as in (6.44)), one product for x̂_{k+1}.
//!
//! The constant c0 that affine constraint offsets add to ζ (see
//! [`crate::lcs`]) enters ẑ like it enters ζ, so it cancels in the error
//! dynamics (6.35)/(6.44).
//!
//! # Friction (docs/discrete-friction.md)
//!
//! Gains designed on [`DiscreteLcs::with_friction`] (L2, L4, L6 with one
//! row per constraint *and* friction contact) make the observer predict
//! with the model's Coulomb contacts: ŵ = (P̂_N, P̂_T), and the per-step
//! problem is the plant's contact/friction problem on the channels
//! (normals 0 <= ẑ ⟂ ŵ >= 0, frictions −ŵ_T ∈ c Sign(ẑ_T)), solved by the
//! plant's solver (`contact::ContactSolver`: active set, then Lemke on the
//! Stewart–Trinkle form) with channel matrix D̄. Gains with one row per
//! constraint select the frictionless LCS (6.14), as in the seed. Without
//! gains, the design is tried on the friction LCS first and, if it gives
//! no certified gains, on the frictionless one ([`PassivityObserver::uses_friction`]
//! says which).

use super::api::{check_sample, Observer, ObserverConfig, ObserverError, Sample};
use super::instant::InstantVelocity;
use super::discrete::{load_discrete_state, save_discrete_state, set_stacked_estimate, Fingerprint, StateId};
use crate::gains::ObserverKind;
use crate::model::Model;
use nalgebra::DMatrix;
use crate::analysis;
use crate::contact::ContactSolver;
use crate::lcp::LcpSolver;
use crate::lcs::DiscreteLcs;
use nalgebra::DVector;

/// Observer (6.34) or (6.42)–(6.45) on the Paoli–Schatzman LCS (6.14).
pub struct PassivityObserver {
    kind: ObserverKind,
    dt: f64,
    dof: usize,
    /// (p, s, m) for sample checks (m: constraints, as in the samples).
    dims: (usize, usize, usize),
    /// Friction channels of the LCS the observer predicts with (0: (6.14)).
    nf: usize,
    /// Friction bounds c_i = μ_i N_i Δt and "every normal channel takes part".
    fric_c: Vec<f64>,
    all_active: Vec<bool>,
    /// The plant's contact/friction solver on D̄ (friction LCS only).
    channels: Option<ContactSolver>,
    c0: DVector<f64>,
    /// Rows of ẑ in the form (6.45): ẑ = z_mat·u + c0 + D̄ ŵ with the stacked
    /// u = (x̂_k, v_k, y_k[, y_{k+1}, y_{k−1}]); z_mat = [C̄ F̄ L2 (L4 L6)],
    /// C̄ = C − L̄2 Ḡ, F̄ = F − L4 G E (basic: C − L2 G, F, L2).
    z_mat: DMatrix<f64>,
    /// x̂_{k+1} = x_mat·(u, ŵ_k) with x_mat = [Ā Ē L1 (L3 L5) B̄],
    /// Ā = A − L̄1 Ḡ, Ē = E − L3 G E, B̄ = B − L3 G B (basic: A − L1 G, E, L1, B).
    x_mat: DMatrix<f64>,
    /// LCP matrix of ŵ: D̄ = D − L4 G B (6.44, Remark 6.7); D for the basic observer.
    d_bar: DMatrix<f64>,
    p_cert: DMatrix<f64>,
    mu: f64,
    lcp: LcpSolver,
    fingerprint: u64,
    // State.
    x: DVector<f64>,
    w_hat: DVector<f64>,
    /// Extended: y_k, y_{k−1} (newest and previous sample) and f_k.
    y_cur: DVector<f64>,
    y_prev: DVector<f64>,
    f_cur: DVector<f64>,
    samples: u64,
    /// û at the estimate's instant (E1), the `u_hat` output.
    instant: InstantVelocity,
    // Scratch: u = (x̂_k, v_k, y_k[, y_{k+1}, y_{k−1}], ŵ_k).
    u: DVector<f64>,
    x_next: DVector<f64>,
    qv: DVector<f64>,
    z_lcp: DVector<f64>,
    w_lcp: DVector<f64>,
}

fn shape(m: &DMatrix<f64>) -> (usize, usize) {
    (m.nrows(), m.ncols())
}

fn check_gain(name: &str, m: &DMatrix<f64>, want: (usize, usize)) -> Result<(), ObserverError> {
    if shape(m) != want {
        return Err(ObserverError::Config(format!(
            "gain {} must be {}×{}, is {}×{}",
            name,
            want.0,
            want.1,
            m.nrows(),
            m.ncols()
        )));
    }
    if m.iter().any(|x| !x.is_finite()) {
        return Err(ObserverError::Config(format!("gain {} contains a non-finite number", name)));
    }
    Ok(())
}

fn missing_gains(cfg: &ObserverConfig) -> ObserverError {
    ObserverError::Config(format!(
        "the {} observer needs gains with their certificate P and mu: \
         run `impactobs design --model FILE --observer {} --dt {}` and pass the gains it returns \
         (in Rust, impactobs_design::build_observer designs them)",
        cfg.kind, cfg.kind, cfg.dt
    ))
}

impl PassivityObserver {
    /// Builds the observer; refuses missing gains, gains of the wrong size
    /// and gains whose certificate (6.40) (or its extended analogue for
    /// (6.44)) does not hold; gains without P run uncertified
    /// ([`Observer::certified`] = Some(false)).
    pub fn new(model: &Model, cfg: &ObserverConfig) -> Result<Self, ObserverError> {
        let extended = match cfg.kind {
            ObserverKind::Passivity => false,
            ObserverKind::ExtendedPassivity => true,
            k => return Err(ObserverError::Config(format!("PassivityObserver cannot run kind {}", k))),
        };
        if !(cfg.dt > 0.0 && cfg.dt.is_finite()) {
            return Err(ObserverError::Config(format!("dt must be positive and finite, got {}", cfg.dt)));
        }
        let (n, m, p, s) = (model.dof(), model.num_constraints(), model.num_outputs(), model.num_inputs());
        if extended && !model.output_is_position_only() {
            return Err(ObserverError::Config(
                "the extended passivity observer needs an output of positions only (G = [G_q 0]); \
                 past outputs are back-propagated with q_{k-1} = q_k - dt u_k (§6.4)"
                    .into(),
            ));
        }
        if cfg.gains_missing() {
            return Err(missing_gains(cfg));
        }
        let nf_model = model.num_friction();
        // The gains' rows say which LCS they were designed for.
        let lcs = DiscreteLcs::for_gains(model, cfg.dt, &cfg.gains);
        let gains = &cfg.gains;
        let ns = 2 * n;
        let nc = lcs.channels();
        let nf = lcs.friction();
        let rows = |name: &str| {
            if nf_model > 0 {
                format!("{} ({} constraints, or {} with the {} friction contacts)", name, m, m + nf_model, nf_model)
            } else {
                name.to_string()
            }
        };
        check_gain("L1", &gains.l1, (ns, p))?;
        check_gain(&rows("L2"), &gains.l2, (nc, p))?;
        // An empty P runs the gains uncertified (e.g. Kalman gains).
        let certified = !gains.p.is_empty();
        if certified {
            check_gain("P", &gains.p, (ns, ns))?;
        }
        if extended {
            check_gain("L3", &gains.l3, (ns, p))?;
            check_gain(&rows("L4"), &gains.l4, (nc, p))?;
            check_gain("L5", &gains.l5, (ns, p))?;
            check_gain(&rows("L6"), &gains.l6, (nc, p))?;
        }
        // (6.40) / its analogue for (6.44), checked by eigenvalues, and
        // D (or D̄ = D − L4 G B) a P-matrix (Remark 6.7); with friction
        // channels its constraint block coercive instead (analysis::certify).
        if certified {
            let cert = analysis::certify(&lcs, cfg.kind, gains);
            if !cert.holds {
                return Err(ObserverError::Config(format!(
                    "the {} gains are not certified for this model at dt = {}: {}; \
                     run `impactobs design --model FILE --observer {} --dt {}` and use the gains, P and mu it returns \
                     (or pass them without P to run them uncertified)",
                    cfg.kind,
                    cfg.dt,
                    cert.reason.unwrap_or_default(),
                    cfg.kind,
                    cfg.dt
                )));
            }
        } else {
            // Uncertified gains still need a step with a unique next estimate.
            let err = analysis::error_dynamics(&lcs, cfg.kind, gains).map_err(ObserverError::Config)?;
            analysis::step_uniquely_solvable(&err, lcs.normal)
                .map_err(|e| ObserverError::Config(format!("the {} observer: {}", cfg.kind, e)))?;
        }
        // Closed-loop matrices Ā, B̄, C̄, D̄ of (6.35)/(6.44), which are also
        // the coefficients of x̂ and ŵ in (6.45).
        let err = analysis::error_dynamics(&lcs, cfg.kind, gains).map_err(ObserverError::Config)?;
        let ny = if extended { 3 * p } else { p };
        let nu = ns + s + ny;
        let mut z_mat = DMatrix::zeros(nc, nu);
        let mut x_mat = DMatrix::zeros(ns, nu + nc);
        z_mat.columns_mut(0, ns).copy_from(&err.c_cl);
        x_mat.columns_mut(0, ns).copy_from(&err.a_cl);
        if extended {
            let ge = &lcs.g * &lcs.e;
            z_mat.columns_mut(ns, s).copy_from(&(&lcs.f - &gains.l4 * &ge));
            x_mat.columns_mut(ns, s).copy_from(&(&lcs.e - &gains.l3 * &ge));
            for (j, (lz, lx)) in [(&gains.l2, &gains.l1), (&gains.l4, &gains.l3), (&gains.l6, &gains.l5)].into_iter().enumerate() {
                z_mat.columns_mut(ns + s + j * p, p).copy_from(lz);
                x_mat.columns_mut(ns + s + j * p, p).copy_from(lx);
            }
        } else {
            z_mat.columns_mut(ns, s).copy_from(&lcs.f);
            x_mat.columns_mut(ns, s).copy_from(&lcs.e);
            z_mat.columns_mut(ns + s, p).copy_from(&gains.l2);
            x_mat.columns_mut(ns + s, p).copy_from(&gains.l1);
        }
        x_mat.columns_mut(nu, nc).copy_from(&err.b_cl);
        let d_bar = err.d_cl;
        let channels = (nf > 0).then(|| ContactSolver::from_channel_matrix(&d_bar, nf));

        let mut fp = Fingerprint::new();
        fp.add_u64(cfg.kind as u64);
        fp.add_f64(cfg.dt);
        for mat in [&lcs.a, &lcs.b, &lcs.c, &lcs.d, &lcs.e, &lcs.f, &lcs.g, &z_mat, &x_mat, &d_bar] {
            fp.add_matrix(mat);
        }
        fp.add_slice(lcs.c0.as_slice());
        if nf > 0 {
            fp.add_slice(lcs.friction_bound.as_slice());
        }

        let mut obs = PassivityObserver {
            kind: cfg.kind,
            dt: cfg.dt,
            dof: n,
            dims: (p, s, m),
            nf,
            fric_c: lcs.friction_bound.as_slice().to_vec(),
            all_active: vec![true; lcs.normal],
            channels,
            c0: lcs.c0.clone(),
            z_mat,
            x_mat,
            d_bar,
            p_cert: gains.p.clone(),
            mu: gains.mu,
            lcp: LcpSolver::new(if nf > 0 { 0 } else { nc }),
            fingerprint: fp.finish(),
            x: DVector::zeros(ns),
            w_hat: DVector::zeros(nc),
            y_cur: DVector::zeros(p),
            y_prev: DVector::zeros(p),
            f_cur: DVector::zeros(s),
            samples: 0,
            instant: InstantVelocity::new(model, cfg.dt),
            u: DVector::zeros(nu + nc),
            x_next: DVector::zeros(ns),
            qv: DVector::zeros(nc),
            z_lcp: DVector::zeros(nc),
            w_lcp: DVector::zeros(nc),
        };
        obs.reset(&cfg.q0_hat, &cfg.u0_hat);
        Ok(obs)
    }

    fn extended(&self) -> bool {
        self.kind == ObserverKind::ExtendedPassivity
    }

    /// Full scheme state x̂ = (q̂, û) (2n), û the backward difference of
    /// (6.4) (`u_hat` is the velocity at the estimate's instant).
    pub fn x_hat(&self) -> &[f64] {
        self.x.as_slice()
    }

    /// Percussion estimate ŵ of the last update: the m normal
    /// percussions, then (friction LCS) the friction percussions.
    pub fn w_hat(&self) -> &[f64] {
        self.w_hat.as_slice()
    }

    /// The contact mode of the last update (`analysis::active_mode`): which
    /// stops the estimate is in contact with and which friction contacts stick.
    pub fn active_mode(&self) -> u32 {
        crate::analysis::active_mode(self.w_hat.as_slice(), self.all_active.len(), &self.fric_c)
    }

    /// True if the observer predicts with the model's friction contacts
    /// ([`DiscreteLcs::with_friction`]), false for the frictionless (6.14).
    pub fn uses_friction(&self) -> bool {
        self.nf > 0
    }

    /// Certificate P of (6.40) the gains were checked with.
    pub fn certificate(&self) -> (&DMatrix<f64>, f64) {
        (&self.p_cert, self.mu)
    }

    /// Lyapunov function V(x̃) = x̃ᵀ P x̃ of §6.4 for the error x − x̂, with
    /// `x_true` the state at the time the estimate refers to.
    pub fn lyapunov(&self, x_true: &[f64]) -> f64 {
        let ns = self.x.len();
        if x_true.len() != ns || self.p_cert.nrows() != ns {
            return f64::NAN;
        }
        let mut v = 0.0;
        for i in 0..ns {
            let ei = x_true[i] - self.x[i];
            for j in 0..ns {
                v += ei * self.p_cert[(i, j)] * (x_true[j] - self.x[j]);
            }
        }
        v
    }

    /// One update x̂_k -> x̂_{k+1} from the stacked u (see `z_mat`):
    /// (6.34) or (6.42), both evaluated in the rearranged form (6.45).
    fn update(&mut self) -> Result<(), ObserverError> {
        let nu = self.z_mat.ncols();
        self.qv.copy_from(&self.c0);
        self.qv.gemv(1.0, &self.z_mat, &self.u.rows(0, nu), 1.0);
        if let Some(cs) = self.channels.as_mut() {
            // ẑ = qv + D̄ ŵ with the contact and friction relations.
            cs.solve_channels(self.qv.as_slice(), &self.all_active, &self.fric_c, self.w_lcp.as_mut_slice())
                .map_err(|e| ObserverError::Numerics(format!("{} observer contact/friction step: {}", self.kind, e)))?;
        } else {
            // 0 <= ẑ = D̄ ŵ + qv ⟂ ŵ >= 0; LcpSolver's unknown is our ŵ, its slack our ẑ.
            self.lcp
                .solve(&self.d_bar, &self.qv, &mut self.w_lcp, &mut self.z_lcp)
                .map_err(|e| ObserverError::Numerics(format!("{} observer LCP: {}", self.kind, e)))?;
        }
        let m = self.w_lcp.len();
        self.u.rows_mut(nu, m).copy_from(&self.w_lcp);
        self.x_next.gemv(1.0, &self.x_mat, &self.u, 0.0);
        Ok(())
    }

    fn state_id(&self) -> StateId {
        let (p, s, m) = self.dims;
        StateId { kind: self.kind, dims: [self.dof as u32, m as u32, s as u32, p as u32], dt: self.dt, fingerprint: self.fingerprint }
    }
}

impl Observer for PassivityObserver {
    fn kind(&self) -> ObserverKind {
        self.kind
    }

    fn dt(&self) -> f64 {
        self.dt
    }

    /// Restarts from (q̂0, û0); lengths other than n leave the estimate
    /// unchanged (build() has validated the configured one).
    fn reset(&mut self, q0_hat: &[f64], u0_hat: &[f64]) {
        set_stacked_estimate(&mut self.x, self.dof, q0_hat, u0_hat);
        self.instant.set(&self.x.as_slice()[self.dof..]);
        self.w_hat.fill(0.0);
        self.y_cur.fill(0.0);
        self.y_prev.fill(0.0);
        self.f_cur.fill(0.0);
        self.samples = 0;
        if let Some(cs) = self.channels.as_mut() {
            cs.reset_guess();
        }
    }

    fn step(&mut self, sample: &Sample) -> Result<(), ObserverError> {
        check_sample(self.dims, sample)?;
        let (ns, s, p) = (self.x.len(), self.dims.1, self.dims.0);
        if self.extended() {
            if self.samples < 2 {
                std::mem::swap(&mut self.y_prev, &mut self.y_cur);
                self.y_cur.copy_from_slice(sample.y);
                self.f_cur.copy_from_slice(sample.f);
                self.samples += 1;
                return Ok(());
            }
            // u = (x̂_k, v_k, y_k, y_{k+1}, y_{k−1}) with k = newest − 1.
            self.u.rows_mut(0, ns).copy_from(&self.x);
            self.u.rows_mut(ns, s).copy_from(&self.f_cur);
            self.u.rows_mut(ns + s, p).copy_from(&self.y_cur);
            self.u.rows_mut(ns + s + p, p).copy_from_slice(sample.y);
            self.u.rows_mut(ns + s + 2 * p, p).copy_from(&self.y_prev);
        } else {
            // u = (x̂_k, v_k, y_k) with k = newest.
            self.u.rows_mut(0, ns).copy_from(&self.x);
            self.u.rows_mut(ns, s).copy_from_slice(sample.f);
            self.u.rows_mut(ns + s, p).copy_from_slice(sample.y);
        }
        self.update()?;
        if self.x_next.iter().any(|v| !v.is_finite()) {
            return Err(ObserverError::Numerics(format!("{} observer estimate became non-finite", self.kind)));
        }
        std::mem::swap(&mut self.x, &mut self.x_next);
        self.w_hat.copy_from(&self.w_lcp);
        let (q, u) = self.x.as_slice().split_at(self.dof);
        self.instant.apply(q, u, sample.f);
        if self.extended() {
            std::mem::swap(&mut self.y_prev, &mut self.y_cur);
            self.y_cur.copy_from_slice(sample.y);
            self.f_cur.copy_from_slice(sample.f);
        }
        self.samples += 1;
        Ok(())
    }

    fn q_hat(&self) -> &[f64] {
        &self.x.as_slice()[..self.dof]
    }

    fn u_hat(&self) -> &[f64] {
        self.instant.get()
    }

    fn scheme_u_hat(&self) -> &[f64] {
        &self.x.as_slice()[self.dof..]
    }

    /// +1 for (6.34) (one-step predictor), 0 for (6.42) (estimate at the
    /// newest sample, available one step later than the predictor).
    fn estimate_offset(&self) -> i32 {
        if self.extended() {
            0
        } else {
            1
        }
    }

    /// With friction the contact solver's guess is saved too (it picks the
    /// solution path, hence the round-off), so a restored run repeats the
    /// original bit for bit.
    fn save_state(&self, out: &mut Vec<u8>) {
        let guess: Vec<f64> = self.channels.as_ref().map(|cs| cs.guess().iter().map(|&g| g as f64).collect()).unwrap_or_default();
        let parts = [self.x.as_slice(), self.w_hat.as_slice(), self.y_cur.as_slice(), self.y_prev.as_slice(), self.f_cur.as_slice(), self.instant.get(), &guess];
        save_discrete_state(out, &self.state_id(), self.samples, &parts);
    }

    fn certified(&self) -> Option<bool> {
        Some(!self.p_cert.is_empty())
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), ObserverError> {
        let id = self.state_id();
        let ng = self.channels.as_ref().map(|cs| cs.guess().len()).unwrap_or(0);
        let mut guess = vec![0.0; ng];
        let before = self.x.len() + self.w_hat.len() + self.y_cur.len() + self.y_prev.len() + self.f_cur.len() + self.dof;
        let cs = self.channels.as_ref();
        let mut dst = [
            self.x.as_mut_slice(),
            self.w_hat.as_mut_slice(),
            self.y_cur.as_mut_slice(),
            self.y_prev.as_mut_slice(),
            self.f_cur.as_mut_slice(),
            self.instant.get_mut(),
            guess.as_mut_slice(),
        ];
        self.samples = load_discrete_state(bytes, &id, &mut dst, |v| {
            let ok = v[before..].iter().enumerate().all(|(c, &g)| {
                g.fract() == 0.0 && (0.0..=3.0).contains(&g) && cs.map(|cs| cs.valid_guess(c, g as u8)).unwrap_or(false)
            });
            if ok {
                Ok(())
            } else {
                Err("bad contact-solver state".into())
            }
        })?;
        if let Some(cs) = self.channels.as_mut() {
            cs.set_guess(&guess);
        }
        Ok(())
    }
}
