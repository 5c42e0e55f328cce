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
//!
//! Optionally ([`PlantConfig::spring_mode`], `compare --spring-mode`) the
//! truth carries one more unmodelled effect §7.5 names for the real setup:
//! a spring-internal vibration near 100 Hz excited by the impacts
//! ([`SpringMode`]). The observers never see it. It raises both Tanwani
//! velocity errors about fivefold but leaves them equal to < 0.1 %: it
//! does not explain the seed's 1.8 % vs 2.0 % split.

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

/// An unmodelled spring-internal (surge) mode of the truth, §7.5: "the
/// impacts are exciting unmodeled spring-internal vibrations, which lead to
/// a superimposed velocity oscillation at a frequency of about 100 Hz",
/// seen in u2. Lumped as a modal mass m_s on a spring k_s and damper c_s
/// attached to DOF `dof` (absolute coordinate x_s). The identified mass of
/// that DOF already contains m_s (the modal analysis of §7.3 sees block and
/// spring move together below the mode), so the truth's block mass is the
/// model's minus m_s: the low-frequency dynamics stay the nominal ones.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpringMode {
    /// Index of the DOF the spring mass hangs on.
    pub dof: usize,
    /// Modal mass m_s (kg).
    pub mass: f64,
    /// Coupling stiffness k_s (N/m).
    pub stiffness: f64,
    /// Coupling damping c_s (N s/m).
    pub damping: f64,
}

impl SpringMode {
    /// The mode for the chapter-7 oscillator, on mass 2. Numbers from
    /// physics, not fitted to any result: a fixed–fixed coil spring's first
    /// surge frequency is ½√(k/m_spring); with k2 = 1004 N/m a spring of
    /// 25 g gives 100 Hz, so m_s = 20 g (≈ 3 % of m2 = 0.696 kg, a plausible
    /// modal share of the springs on block 2). k_s sets the coupled
    /// frequency (1/2π)√(k_s (1/m_s + 1/m_block)) to 100 Hz; damping ratio
    /// ζ = 1 % (steel coil springs are lightly damped):
    /// c_s = 2 ζ ω m_s m_block / (m_s + m_block).
    pub fn chapter7(model: &Model) -> SpringMode {
        let dof = 1.min(model.dof() - 1);
        let m_s = 0.020;
        let m_b = model.mass[(dof, dof)] - m_s;
        let w = 2.0 * std::f64::consts::PI * 100.0;
        let zeta = 0.01;
        SpringMode { dof, mass: m_s, stiffness: w * w / (1.0 / m_s + 1.0 / m_b), damping: 2.0 * zeta * w * m_s * m_b / (m_s + m_b) }
    }

    fn validate(&self, model: &Model) -> Result<(), String> {
        let n = model.dof();
        if self.dof >= n {
            return Err(format!("spring mode on DOF {} but the model has {}", self.dof + 1, n));
        }
        if !(self.mass > 0.0 && self.stiffness > 0.0 && self.damping >= 0.0) {
            return Err("spring mode needs mass > 0, stiffness > 0, damping >= 0".into());
        }
        if !(model.mass[(self.dof, self.dof)] > self.mass) {
            return Err("spring-mode mass must be smaller than the mass of its DOF".into());
        }
        Ok(())
    }
}

/// State of the [`SpringMode`] in the truth and h M_block⁻¹ e_dof.
struct SpringState {
    mode: SpringMode,
    x: f64,
    v: f64,
    h_minv_col: DVector<f64>,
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
    /// Unmodelled spring-internal mode of the truth (None: off).
    pub spring_mode: Option<SpringMode>,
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
            spring_mode: None,
        }
    }

    /// The same truth (same truth step dt/substeps, excitation, initial
    /// state) sampled every `dt` instead: for observers that run at a finer
    /// Δt than the chapter-5 ones. `dt` must be a whole number of truth
    /// steps. The sensor noise of the new stream has the same σ but its own
    /// draws (seed mixed with the stride), so the original stream — and
    /// every number computed from it — is unchanged.
    pub fn resampled(&self, dt: f64) -> Result<PlantConfig, String> {
        let h = self.dt / self.substeps as f64;
        let steps = (dt / h).round();
        if !(dt.is_finite() && dt > 0.0 && steps >= 1.0 && (steps * h - dt).abs() <= 1e-9 * dt) {
            return Err(format!("a sampling period of {} s is not a whole number of truth steps ({} s)", dt, h));
        }
        Ok(PlantConfig {
            dt,
            substeps: steps as usize,
            seed: self.seed ^ (0x9e37_79b9_7f4a_7c15u64.wrapping_mul(steps as u64)),
            ..self.clone()
        })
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
    spring: Option<SpringState>,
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
            spring: None,
        })
    }

    /// The same truth with the unmodelled [`SpringMode`]: the block mass of
    /// its DOF is reduced by m_s, the spring mass starts relaxed, moving with
    /// the block.
    pub fn with_spring_mode(model: &Model, h: f64, law: RestitutionLaw, q0: &[f64], u0: &[f64], mode: SpringMode) -> Result<TruthStepper, String> {
        mode.validate(model)?;
        let mut block = model.clone();
        block.mass[(mode.dof, mode.dof)] -= mode.mass;
        let mut t = TruthStepper::new(&block, h, law, q0, u0)?;
        let minv = block.mass.clone().cholesky().ok_or("mass matrix is not positive definite")?.inverse();
        t.spring = Some(SpringState { mode, x: q0[mode.dof], v: u0[mode.dof], h_minv_col: minv.column(mode.dof) * h });
        Ok(t)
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
        // Spring mode: same midpoint rule, coupling force F on the block and
        // −F on the spring mass (momentum conserving).
        let mut f_spring = 0.0;
        if let Some(s) = &self.spring {
            let j = s.mode.dof;
            let x_m = s.x + 0.5 * self.scheme.dt * s.v;
            f_spring = s.mode.stiffness * (x_m - self.q_m[j]) + s.mode.damping * (s.v - self.u[j]);
            self.u_free.axpy(f_spring, &s.h_minv_col, 1.0);
        }
        self.scheme.contact.solve(&self.u_free, &self.active, &self.r, &mut self.u_next, &mut self.p_n, &mut self.p_t)?;
        self.scheme.positions(&self.q, &self.u, &self.u_next, &mut self.q_next);
        if let Some(s) = &mut self.spring {
            let h = self.scheme.dt;
            let v_next = s.v - h * f_spring / s.mode.mass;
            s.x += 0.5 * h * (s.v + v_next);
            s.v = v_next;
        }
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
    let mut truth = match cfg.spring_mode {
        None => TruthStepper::new(model, h, cfg.restitution, &cfg.q0, &cfg.u0)?,
        Some(mode) => TruthStepper::with_spring_mode(model, h, cfg.restitution, &cfg.q0, &cfg.u0, mode)?,
    };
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

    /// (7.6), (7.7) over every `stride`-th sample (k = 0, stride, 2·stride, …)
    /// that has an estimate: a run on a recording `stride` times finer than
    /// another, evaluated on the coarser one's time grid.
    pub fn summary_every(&self, rec: &Recording, stride: usize) -> ErrorSummary {
        let to = rec.len().min(self.len());
        let idx: Vec<usize> = (0..to).step_by(stride.max(1)).filter(|&k| self.valid[k]).collect();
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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// The truth with the spring mode, started on the highest mode of the
    /// undamped 3-DOF system (block 1, block 2 without m_s, spring mass),
    /// oscillates at that mode's eigenfrequency (linear vibration theory,
    /// computed here independently), which is the §7.5 ≈ 100 Hz.
    #[test]
    fn spring_mode_oscillates_at_the_eigenfrequency_of_the_three_mass_system() {
        let mut model = Model::thesis_oscillator();
        model.friction.clear();
        model.constraints[0].offset = 1.0; // stop far away: free vibration
        let mode = SpringMode::chapter7(&model);
        let j = mode.dof;
        // 3-DOF reference: coordinates (q1, q2, x_s).
        let mut m = DMatrix::zeros(3, 3);
        let mut k = DMatrix::zeros(3, 3);
        for a in 0..2 {
            m[(a, a)] = model.mass[(a, a)];
            for b in 0..2 {
                k[(a, b)] = model.stiffness[(a, b)];
            }
        }
        m[(j, j)] -= mode.mass;
        m[(2, 2)] = mode.mass;
        k[(j, j)] += mode.stiffness;
        k[(2, 2)] += mode.stiffness;
        k[(j, 2)] -= mode.stiffness;
        k[(2, j)] -= mode.stiffness;
        let s = DMatrix::from_diagonal(&m.diagonal().map(|x| 1.0 / x.sqrt()));
        let eig = (&s * &k * &s).symmetric_eigen();
        let top = (0..3).max_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b])).unwrap();
        let f_ref = eig.eigenvalues[top].sqrt() / (2.0 * std::f64::consts::PI);
        assert!((f_ref - 100.0).abs() < 5.0, "reference frequency {} Hz", f_ref);
        let shape = &s * eig.eigenvectors.column(top) * (1e-4 / (&s * eig.eigenvectors.column(top)).amax());

        let h = CHAPTER7_DT / CHAPTER7_SUBSTEPS as f64;
        let q0 = [shape[0], shape[1]];
        let mut t = TruthStepper::with_spring_mode(&model, h, RestitutionLaw::Nominal, &q0, &[0.0, 0.0], mode).unwrap();
        t.spring.as_mut().unwrap().x = shape[2];
        let rel = |t: &TruthStepper| t.spring.as_ref().unwrap().x - t.q()[j];
        let (mut prev, mut crossings) = (rel(&t), Vec::new());
        for step in 1..=4000 {
            t.step(&[0.0]).unwrap();
            let r = rel(&t);
            if prev < 0.0 && r >= 0.0 {
                crossings.push(step as f64 * h - h * r / (r - prev));
            }
            prev = r;
        }
        assert!(crossings.len() >= 10, "{} upward crossings", crossings.len());
        let f = (crossings.len() - 1) as f64 / (crossings.last().unwrap() - crossings[0]);
        assert!((f - f_ref).abs() < 0.01 * f_ref, "simulated {} Hz vs eigenfrequency {} Hz", f, f_ref);
        assert!(t.active().iter().all(|a| !a), "no contact expected");
    }

    /// A resampled recording sees the same truth at the shared instants,
    /// with its own noise draws; the original stream is not affected.
    #[test]
    fn resampled_recording_has_the_same_truth_on_the_common_grid() {
        let model = Model::thesis_oscillator();
        let coarse = PlantConfig::chapter7(0.5, 3);
        let fine = coarse.resampled(2e-4).unwrap();
        assert_eq!(fine.substeps, 4);
        assert!(coarse.resampled(1.2e-4).is_err(), "not a whole number of 50 µs truth steps");
        let (a, b) = (run_plant(&model, &coarse).unwrap(), run_plant(&model, &fine).unwrap());
        assert_eq!(b.len(), 5 * (a.len() - 1) + 1);
        let mut worst = 0.0f64;
        for k in 0..a.len() {
            for (x, y) in a.q(k).iter().zip(b.q(5 * k)).chain(a.u(k).iter().zip(b.u(5 * k))) {
                worst = worst.max((x - y).abs());
            }
        }
        assert!(worst < 1e-12, "truths differ by {:e}", worst);
        assert_ne!(a.y(1), b.y(5), "the fine stream has its own noise draws");
        assert!(!a.impacts.is_empty() && a.impacts.len() == b.impacts.len());
        // Evaluated every 5th fine sample, a run that copies the truth has no error.
        let run = ObserverRun {
            kind: ObserverKind::Simulation,
            n: 2,
            q_hat: b.q.clone(),
            u_hat: b.u.clone(),
            valid: vec![true; b.len()],
        };
        assert_eq!(run.summary_every(&b, 5).e_u, 0.0);
    }

    /// Without the model's springs and dampers, block and spring mass only
    /// exchange momentum: m_block u_j + m_s v_s stays at its initial value.
    #[test]
    fn spring_mode_conserves_momentum_between_block_and_spring_mass() {
        let mut model = Model::thesis_oscillator();
        model.friction.clear();
        model.constraints[0].offset = 1.0;
        model.stiffness.fill(0.0);
        model.damping.fill(0.0);
        let mode = SpringMode::chapter7(&model);
        let j = mode.dof;
        let m_b = model.mass[(j, j)] - mode.mass;
        let h = CHAPTER7_DT / CHAPTER7_SUBSTEPS as f64;
        let mut t = TruthStepper::with_spring_mode(&model, h, RestitutionLaw::Nominal, &[0.0, 0.0], &[0.0, 0.1], mode).unwrap();
        t.spring.as_mut().unwrap().v = 0.0;
        let p0 = m_b * 0.1;
        let (mut max_rel, mut swing) = (0.0f64, 0.0f64);
        for _ in 0..2000 {
            t.step(&[0.0]).unwrap();
            let p = m_b * t.u()[j] + mode.mass * t.spring.as_ref().unwrap().v;
            max_rel = max_rel.max(((p - p0) / p0).abs());
            swing = swing.max((t.u()[j] - 0.1).abs());
        }
        assert!(max_rel < 1e-10, "momentum drift {:e}", max_rel);
        // The exchange really happens: the block velocity swings by up to
        // 2 m_s/(m_s + m_b) · 0.1 m/s ≈ 5.6 mm/s.
        assert!(swing > 4e-3, "block velocity swing {}", swing);
    }
}
