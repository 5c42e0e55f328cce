//! The virtual chapter-7 experiment (§7.5): a "true" impact oscillator
//! simulated finer than the observers, measured at the seed's 20 kHz with
//! noisy sensors, and the observers of chapter 5 (and 6) run on every 20th
//! sample with the NOMINAL model.
//!
//! What differs between truth and observer model (the model error):
//! - restitution: the truth's coefficient depends on the pre-impact
//!   velocity with the shape of Fig. 7.5 ([`restitution_chapter7`]), the
//!   observers use the constant ε = 0.056 of §7.2;
//! - time step: truth Δt/20 (20 kHz), observers Δt = 1 ms;
//! - sensors: Gaussian noise on every output (σ_y) and on the measured
//!   force (σ_f), seeded (ChaCha8), added to the 1 kHz samples the
//!   observers see; the contact signal is exact (an electrical contact);
//! - the truth's friction is the model's (7.2), non-opening with the
//!   normal forces m_i g.
//!
//! The excitation is (7.9) with ω(t) = 17π + sin(0.2πt) read as the
//! instantaneous angular frequency, F = a(t) sin φ(t) with φ = ∫ω dt
//! ([`chapter7_force`]): so the frequency stays in 17π ± 1 rad/s, centred
//! at 8.5 Hz as §7.5 describes. (Taken literally, sin(ω(t)·t) has the
//! instantaneous frequency ω + t ω̇, whose swing grows with t to ±63 rad/s
//! at 100 s — a sweep, not the seed's narrow modulation.) The amplitude
//! a(t) = A (1 + 0.3 sin(2πt/40 s)) spans the seed's ±30 %; A = 25 N puts
//! every primary impact of the default oscillator (one per cycle) at
//! |γ⁻| in [0.2, 0.5] m/s, the range of §7.2 (the `compare` report and a
//! test check this); the mm/s re-contacts after each impact come on top.
//!
//! The truth is Moreau's midpoint scheme (3.59)–(3.62) with its own gaps;
//! the one change is the restitution law, ξ = γ_{k+1} + ε(|γ_k|) min(γ_k, 0):
//! velocity dependent, and applied to approach velocities only.

use crate::excitation::Chapter7Excitation;
use crate::metrics::ErrorSummary;
use crate::model::Model;
use crate::observer::midpoint::MoreauStep;
use crate::observer::{build, Observer, ObserverConfig, ObserverError, ObserverKind, Sample};
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Measured initial state of §7.5: q(0) = (1.88, −4.19) mm.
pub const CHAPTER7_Q0: [f64; 2] = [1.88e-3, -4.19e-3];
/// u(0) = (0.26, 0.87) m/s.
pub const CHAPTER7_U0: [f64; 2] = [0.26, 0.87];
/// Observer step of §7.5 (s).
pub const CHAPTER7_DT: f64 = 1e-3;
/// Truth steps per observer step: 20 kHz sampling as in §7.5.
pub const CHAPTER7_SUBSTEPS: usize = 20;
/// Mean excitation amplitude A (N), see the module docs.
pub const CHAPTER7_FORCE_AMPLITUDE: f64 = 25.0;

/// The force (7.9) of `ex`; kept as the experiment's name for
/// [`Chapter7Excitation::force`], where the phase is defined once.
pub fn chapter7_force(ex: &Chapter7Excitation, t: f64) -> f64 {
    ex.force(t)
}

/// Position noise σ (m). Laser-vibrometer positions are much finer than
/// the mm amplitudes; 2 µm is a conservative figure.
pub const CHAPTER7_SIGMA_Q: f64 = 2e-6;
/// Force-sensor noise σ (N), 0.2 % of the excitation amplitude.
pub const CHAPTER7_SIGMA_F: f64 = 5e-2;

/// Coefficient of restitution as a function of the pre-impact approach
/// speed v = |γ⁻| (m/s), with the shape of Fig. 7.5: a mild linear slope
/// above 0.2 m/s whose mean over [0.2, 0.5] m/s is ≈ 0.056 (the constant
/// §7.2 identifies there) and a strong rise at small speeds.
///
/// ε(v) = 0.056 − 0.04 (v − 0.35) + 0.35 exp(−v / 0.05), clamped to [0, 0.95].
pub fn restitution_chapter7(v: f64) -> f64 {
    let v = v.abs();
    (0.056 - 0.04 * (v - 0.35) + 0.35 * (-v / 0.05).exp()).clamp(0.0, 0.95)
}

/// Which restitution the truth uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RestitutionLaw {
    /// The model's constant coefficients, seed's law ξ = γ_{k+1} + ε γ_k:
    /// the truth is then exactly Moreau's scheme of the nominal model.
    Nominal,
    /// [`restitution_chapter7`] on approach velocities.
    Chapter7,
}

/// How the true plant is simulated and measured.
#[derive(Clone, Debug)]
pub struct PlantConfig {
    /// Simulated time (s).
    pub duration: f64,
    /// Observer step = sampling period of the observer stream (s).
    pub dt: f64,
    /// Truth steps per observer step (truth step dt / substeps).
    pub substeps: usize,
    pub q0: Vec<f64>,
    pub u0: Vec<f64>,
    /// Force on input 1 (the shaker); other inputs are zero.
    pub excitation: Chapter7Excitation,
    pub restitution: RestitutionLaw,
    /// Output noise σ (unit of y).
    pub sigma_y: f64,
    /// Force noise σ (N).
    pub sigma_f: f64,
    pub seed: u64,
    /// Contact intervals longer than this (s) are left out of the
    /// restitution estimate (sustained contact, not an impact).
    pub max_impact_duration: f64,
}

impl PlantConfig {
    /// The virtual §7.5 experiment for the chapter-7 oscillator.
    pub fn chapter7(duration: f64, seed: u64) -> PlantConfig {
        PlantConfig {
            duration,
            dt: CHAPTER7_DT,
            substeps: CHAPTER7_SUBSTEPS,
            q0: CHAPTER7_Q0.to_vec(),
            u0: CHAPTER7_U0.to_vec(),
            excitation: Chapter7Excitation { amplitude: CHAPTER7_FORCE_AMPLITUDE, ..Chapter7Excitation::default() },
            restitution: RestitutionLaw::Chapter7,
            sigma_y: CHAPTER7_SIGMA_Q,
            sigma_f: CHAPTER7_SIGMA_F,
            seed,
            max_impact_duration: 2e-3,
        }
    }

    /// The same plant without model error or noise: nominal restitution,
    /// exact sensors (truth still 20× finer than `dt`).
    pub fn noise_free(duration: f64, dt: f64) -> PlantConfig {
        PlantConfig {
            dt,
            restitution: RestitutionLaw::Nominal,
            sigma_y: 0.0,
            sigma_f: 0.0,
            ..PlantConfig::chapter7(duration, 0)
        }
    }
}

/// Moreau's midpoint scheme with its own gaps and a chosen restitution
/// law: the experiment's truth.
pub struct TruthStepper {
    scheme: MoreauStep,
    law: RestitutionLaw,
    eps: Vec<f64>,
    q: DVector<f64>,
    u: DVector<f64>,
    q_m: DVector<f64>,
    u_free: DVector<f64>,
    q_next: DVector<f64>,
    u_next: DVector<f64>,
    gaps: Vec<f64>,
    gamma: Vec<f64>,
    active: Vec<bool>,
    r: Vec<f64>,
    p_n: Vec<f64>,
    p_t: Vec<f64>,
}

impl TruthStepper {
    pub fn new(model: &Model, h: f64, law: RestitutionLaw, q0: &[f64], u0: &[f64]) -> Result<TruthStepper, String> {
        let n = model.dof();
        let m = model.num_constraints();
        if q0.len() != n || u0.len() != n {
            return Err(format!("initial state needs {} positions and {} velocities", n, n));
        }
        Ok(TruthStepper {
            scheme: MoreauStep::new(model, h)?,
            law,
            eps: model.constraints.iter().map(|c| c.restitution).collect(),
            q: DVector::from_column_slice(q0),
            u: DVector::from_column_slice(u0),
            q_m: DVector::zeros(n),
            u_free: DVector::zeros(n),
            q_next: DVector::zeros(n),
            u_next: DVector::zeros(n),
            gaps: vec![0.0; m],
            gamma: vec![0.0; m],
            active: vec![false; m],
            r: vec![0.0; m],
            p_n: vec![0.0; m],
            p_t: vec![0.0; model.num_friction()],
        })
    }

    /// One step with the force f at the step's midpoint; contact set
    /// g_i(q_M) <= 0 as in (3.61).
    pub fn step(&mut self, f: &[f64]) -> Result<(), String> {
        self.scheme.midpoint(&self.q, &self.u, &mut self.q_m);
        self.scheme.contact.gaps(&self.q_m, &mut self.gaps);
        self.scheme.contact.normal_velocities(&self.u, &mut self.gamma);
        for i in 0..self.gaps.len() {
            self.active[i] = self.gaps[i] <= 0.0;
            let g = self.gamma[i];
            self.r[i] = match self.law {
                RestitutionLaw::Nominal => self.eps[i] * g,
                RestitutionLaw::Chapter7 => restitution_chapter7(g) * g.min(0.0),
            };
        }
        self.scheme.free_velocity(&self.q_m, &self.u, f, &mut self.u_free);
        self.scheme.contact.solve(&self.u_free, &self.active, &self.r, &mut self.u_next, &mut self.p_n, &mut self.p_t)?;
        self.scheme.positions(&self.q, &self.u, &self.u_next, &mut self.q_next);
        self.q.copy_from(&self.q_next);
        self.u.copy_from(&self.u_next);
        Ok(())
    }

    pub fn q(&self) -> &[f64] {
        self.q.as_slice()
    }
    pub fn u(&self) -> &[f64] {
        self.u.as_slice()
    }
    /// Constraints whose contact law was active in the last step (the
    /// contact "closed" during that step).
    pub fn active(&self) -> &[bool] {
        &self.active
    }
    /// Normal contact velocities of the current state.
    pub fn normal_velocities(&self, out: &mut [f64]) {
        self.scheme.contact.normal_velocities(&self.u, out);
    }
}

/// One impact seen in the 20 kHz contact signal, with the restitution
/// estimated the way §7.2 does: post- over negative pre-impact normal
/// velocity, measured just before and just after the contact interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpactEstimate {
    pub constraint: usize,
    /// Start of the contact interval (s).
    pub t: f64,
    /// Pre-impact normal velocity γ⁻ (< 0).
    pub gamma_pre: f64,
    /// Normal velocity after the contact interval.
    pub gamma_post: f64,
    /// −γ⁺/γ⁻.
    pub restitution: f64,
    /// Duration of the contact interval (s).
    pub duration: f64,
}

/// The measured experiment at the observer rate: sample k at t_k = k dt.
#[derive(Clone, Debug)]
pub struct Recording {
    pub dt: f64,
    n: usize,
    p: usize,
    s: usize,
    m: usize,
    q: Vec<f64>,
    u: Vec<f64>,
    y: Vec<f64>,
    f: Vec<f64>,
    contact: Vec<bool>,
    /// Impacts seen by the fine contact signal (restitution estimates).
    pub impacts: Vec<ImpactEstimate>,
}

impl Recording {
    pub fn len(&self) -> usize {
        self.q.len() / self.n
    }
    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }
    pub fn t(&self, k: usize) -> f64 {
        k as f64 * self.dt
    }
    /// True positions at t_k.
    pub fn q(&self, k: usize) -> &[f64] {
        &self.q[k * self.n..(k + 1) * self.n]
    }
    /// True velocities at t_k.
    pub fn u(&self, k: usize) -> &[f64] {
        &self.u[k * self.n..(k + 1) * self.n]
    }
    /// Measured outputs at t_k (with noise).
    pub fn y(&self, k: usize) -> &[f64] {
        &self.y[k * self.p..(k + 1) * self.p]
    }
    /// Measured force inputs at t_k (with noise).
    pub fn f(&self, k: usize) -> &[f64] {
        &self.f[k * self.s..(k + 1) * self.s]
    }
    /// Contact flags of sample k: contact occurred during (t_{k−1}, t_k].
    pub fn contact(&self, k: usize) -> &[bool] {
        &self.contact[k * self.m..(k + 1) * self.m]
    }
    pub fn sample(&self, k: usize) -> Sample<'_> {
        Sample { y: self.y(k), f: self.f(k), contact: self.contact(k) }
    }
}

/// Simulates and measures the true plant. `progress` gets the fraction done.
pub fn run_plant_with_progress(
    model: &Model,
    cfg: &PlantConfig,
    progress: &mut dyn FnMut(f64),
) -> Result<Recording, String> {
    let (n, m, s, p) = (model.dof(), model.num_constraints(), model.num_inputs(), model.num_outputs());
    if !(cfg.dt > 0.0 && cfg.dt.is_finite()) || cfg.substeps == 0 {
        return Err("the observer step must be positive and the truth needs at least one step per sample".into());
    }
    if !(cfg.duration >= 0.0 && cfg.duration.is_finite()) {
        return Err(format!("duration must be a non-negative number of seconds, got {}", cfg.duration));
    }
    if !(cfg.sigma_y >= 0.0 && cfg.sigma_f >= 0.0) {
        return Err("noise levels must be >= 0".into());
    }
    let h = cfg.dt / cfg.substeps as f64;
    let mut truth = TruthStepper::new(model, h, cfg.restitution, &cfg.q0, &cfg.u0)?;
    let samples = (cfg.duration / cfg.dt).round() as usize + 1;
    let mut rec = Recording {
        dt: cfg.dt,
        n,
        p,
        s,
        m,
        q: Vec::with_capacity(samples * n),
        u: Vec::with_capacity(samples * n),
        y: Vec::with_capacity(samples * p),
        f: Vec::with_capacity(samples * s),
        contact: Vec::with_capacity(samples * m),
        impacts: Vec::new(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let noise_y = Normal::new(0.0, cfg.sigma_y).map_err(|e| e.to_string())?;
    let noise_f = Normal::new(0.0, cfg.sigma_f).map_err(|e| e.to_string())?;
    let g = &model.output;
    let force = |t: f64, out: &mut [f64]| {
        out.fill(0.0);
        out[0] = chapter7_force(&cfg.excitation, t);
    };
    let mut f_mid = vec![0.0; s];
    let mut f_now = vec![0.0; s];
    let mut x = vec![0.0; 2 * n];
    let mut flags = vec![false; m];
    // Contact-interval tracking for the restitution estimate.
    let mut in_contact = vec![false; m];
    let mut start_step = vec![0usize; m];
    let mut gamma_pre = vec![0.0; m];
    let mut gamma = vec![0.0; m];
    let max_steps = (cfg.max_impact_duration / h).round() as usize;
    let report_every = (samples / 200).max(1);

    let mut record = |rec: &mut Recording, truth: &TruthStepper, k: usize, flags: &[bool], rng: &mut ChaCha8Rng, f_now: &mut [f64]| {
        rec.q.extend_from_slice(truth.q());
        rec.u.extend_from_slice(truth.u());
        x[..n].copy_from_slice(truth.q());
        x[n..].copy_from_slice(truth.u());
        for i in 0..p {
            let yi: f64 = (0..2 * n).map(|j| g[(i, j)] * x[j]).sum();
            rec.y.push(yi + if cfg.sigma_y > 0.0 { noise_y.sample(rng) } else { 0.0 });
        }
        force(k as f64 * cfg.dt, f_now);
        for fj in f_now.iter() {
            rec.f.push(fj + if cfg.sigma_f > 0.0 { noise_f.sample(rng) } else { 0.0 });
        }
        rec.contact.extend_from_slice(flags);
    };

    record(&mut rec, &truth, 0, &flags, &mut rng, &mut f_now);
    let mut fine = 0usize;
    for k in 1..samples {
        flags.fill(false);
        for _ in 0..cfg.substeps {
            let t_mid = (fine as f64 + 0.5) * h;
            force(t_mid, &mut f_mid);
            truth.normal_velocities(&mut gamma);
            truth.step(&f_mid).map_err(|e| format!("truth simulation at t = {:.6} s: {}", fine as f64 * h, e))?;
            for i in 0..m {
                let a = truth.active()[i];
                flags[i] |= a;
                if a && !in_contact[i] {
                    in_contact[i] = true;
                    start_step[i] = fine;
                    gamma_pre[i] = gamma[i];
                } else if !a && in_contact[i] {
                    // The interval ended with the previous step: the state
                    // before this step is the post-impact state.
                    in_contact[i] = false;
                    let steps = fine - start_step[i];
                    if gamma_pre[i] < -1e-3 && steps <= max_steps {
                        rec.impacts.push(ImpactEstimate {
                            constraint: i,
                            t: start_step[i] as f64 * h,
                            gamma_pre: gamma_pre[i],
                            gamma_post: gamma[i],
                            restitution: -gamma[i] / gamma_pre[i],
                            duration: steps as f64 * h,
                        });
                    }
                }
            }
            fine += 1;
        }
        record(&mut rec, &truth, k, &flags, &mut rng, &mut f_now);
        if k % report_every == 0 {
            progress(k as f64 / samples as f64);
        }
    }
    progress(1.0);
    Ok(rec)
}

/// [`run_plant_with_progress`] without progress reports.
pub fn run_plant(model: &Model, cfg: &PlantConfig) -> Result<Recording, String> {
    run_plant_with_progress(model, cfg, &mut |_| {})
}

/// Estimates of one observer aligned with the recording: entry k is the
/// estimate of x(t_k) (shifted by the observer's `estimate_offset`).
#[derive(Clone, Debug)]
pub struct ObserverRun {
    pub kind: ObserverKind,
    n: usize,
    q_hat: Vec<f64>,
    u_hat: Vec<f64>,
    valid: Vec<bool>,
}

impl ObserverRun {
    pub fn len(&self) -> usize {
        self.valid.len()
    }
    pub fn is_empty(&self) -> bool {
        self.valid.is_empty()
    }
    /// Estimate of q(t_k), if the observer produced one for t_k.
    pub fn q_hat(&self, k: usize) -> Option<&[f64]> {
        self.valid[k].then(|| &self.q_hat[k * self.n..(k + 1) * self.n])
    }
    pub fn u_hat(&self, k: usize) -> Option<&[f64]> {
        self.valid[k].then(|| &self.u_hat[k * self.n..(k + 1) * self.n])
    }

    /// (7.6), (7.7) over the samples in [from, to) that have an estimate.
    pub fn summary(&self, rec: &Recording, from: usize, to: usize) -> ErrorSummary {
        let to = to.min(rec.len()).min(self.len());
        let idx: Vec<usize> = (from..to).filter(|&k| self.valid[k]).collect();
        let q: Vec<&[f64]> = idx.iter().map(|&k| rec.q(k)).collect();
        let u: Vec<&[f64]> = idx.iter().map(|&k| rec.u(k)).collect();
        let qh: Vec<&[f64]> = idx.iter().map(|&k| self.q_hat(k).unwrap()).collect();
        let uh: Vec<&[f64]> = idx.iter().map(|&k| self.u_hat(k).unwrap()).collect();
        ErrorSummary::new(&q, &qh, &u, &uh)
    }

    /// Error norms ‖q̃_k‖, ‖ũ_k‖ (NaN where there is no estimate).
    pub fn error_norms(&self, rec: &Recording) -> (Vec<f64>, Vec<f64>) {
        let mut eq = Vec::with_capacity(self.len());
        let mut eu = Vec::with_capacity(self.len());
        for k in 0..self.len().min(rec.len()) {
            match (self.q_hat(k), self.u_hat(k)) {
                (Some(qh), Some(uh)) => {
                    eq.push(crate::metrics::error_norm(rec.q(k), qh));
                    eu.push(crate::metrics::error_norm(rec.u(k), uh));
                }
                _ => {
                    eq.push(f64::NAN);
                    eu.push(f64::NAN);
                }
            }
        }
        (eq, eu)
    }
}

/// Runs one observer over the whole recording.
pub fn run_observer(model: &Model, cfg: &ObserverConfig, rec: &Recording) -> Result<ObserverRun, ObserverError> {
    let mut obs = build(model, cfg)?;
    run_built_observer(obs.as_mut(), model.dof(), rec)
}

/// Runs an already built observer (e.g. with designed gains) over the recording.
pub fn run_built_observer(obs: &mut dyn Observer, n: usize, rec: &Recording) -> Result<ObserverRun, ObserverError> {
    let len = rec.len();
    let mut run = ObserverRun {
        kind: obs.kind(),
        n,
        q_hat: vec![0.0; len * n],
        u_hat: vec![0.0; len * n],
        valid: vec![false; len],
    };
    let off = obs.estimate_offset() as i64;
    if off > 0 && len > 0 {
        // A predictor's estimate before the first sample is its initial one, for t_0.
        run.q_hat[..n].copy_from_slice(obs.q_hat());
        run.u_hat[..n].copy_from_slice(obs.u_hat());
        run.valid[0] = true;
    }
    for k in 0..len {
        obs.step(&rec.sample(k)).map_err(|e| match e {
            ObserverError::Numerics(s) => ObserverError::Numerics(format!("{} at t = {:.4} s: {}", obs.kind(), rec.t(k), s)),
            other => other,
        })?;
        let j = k as i64 + off;
        if j >= 0 && (j as usize) < len {
            let j = j as usize;
            run.q_hat[j * n..(j + 1) * n].copy_from_slice(obs.q_hat());
            run.u_hat[j * n..(j + 1) * n].copy_from_slice(obs.u_hat());
            run.valid[j] = true;
        }
    }
    Ok(run)
}
