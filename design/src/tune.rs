//! Noise levels of the Kalman design chosen from data (docs/tuning.md).
//!
//! **Criterion.** For levels θ = (σ_y, σ_w) the basic observer (6.34)
//! with the Kalman gains of θ is run over a recorded stretch; its
//! estimate after sample k is the prediction x̂_{k+1|k}, so
//! ν_{k+1} = y_{k+1} − G x̂_{k+1|k} is the innovation, with covariance
//! S(θ) = G Σ(θ) Gᵀ + R(θ) if the model and θ were right. θ minimises the
//! negative log-likelihood of the innovations (prediction-error method)
//!
//! ```text
//! ℓ(θ) = Σ_k [ ln det S(θ) + ν_kᵀ S(θ)⁻¹ ν_k ]      (k after the burn-in)
//! ```
//!
//! over the samples not within [`IMPACT_WINDOW`] after a measured contact
//! (an impact the model's restitution gets wrong is not the random-walk
//! force σ_w stands for: with them, y = q2 picked σ_w = 2.2 N, 6× the
//! best e_u^rel of a sweep), and over the levels whose gains pass the mode-wise stability test
//! (`crate::stability`, with the dwell-time test against the run's own
//! contact fraction; levels that would diverge are not candidates).
//! σ_w is searched on a logarithmic grid, then refined by golden section
//! in log σ_w between the grid neighbours of the best point; σ_y, when
//! asked, by one pass over a grid around the given value followed by a
//! second σ_w refinement. The mean normalised innovation
//! NIS = mean(νᵀS⁻¹ν)/p is returned as a consistency figure (1 for a
//! consistent filter).
//!
//! **Partial measurement.** When the output measures fewer independent
//! positions than the model has DOFs (y = q1, y = q2, y = q1 + q2, …), the
//! likelihood is the wrong criterion: a large σ_w explains the measured
//! coordinate's innovations well by bending the unmeasured ones, and under
//! a persistent model error (masses +3 %, stiffness −3 %) it picks
//! 0.4–1.2 N where e_u^rel is 2–3× that of the least levels (docs/tuning.md,
//! "Partial measurement", with the sweep). On every such measurement swept
//! the least levels (10⁻⁴ … 10⁻² N) are within a few % of the best point,
//! on the nominal truth as under model error, so the tuner then returns the
//! least σ_w of its grid whose gains pass the stability test
//! ([`Rule::LeastStable`]; `least_level_if_partial`). With every position
//! measured the likelihood's choice stands ([`Rule::Likelihood`]).
//!
//! # Example
//!
//! A run whose model error is known: the §6.5 two-mass plant driven by
//! the measured force plus a white generalised force of σ_w = 0.05 N per
//! DOF and step (the noise model of `impactobs_core::kalman`), positions
//! measured with 1 µm noise. The likelihood must find σ_w again (within
//! 30 %), starting from 1 N, and the innovations must be consistent:
//!
//! ```
//! use impactobs_core::kalman::NoiseLevels;
//! use impactobs_core::paoli_schatzman::PaoliSchatzman;
//! use impactobs_core::Model;
//! use impactobs_design::tune::{tune_noise, RunData, TuneOptions};
//! use rand::SeedableRng;
//! use rand_distr::{Distribution, Normal};
//!
//! let model = Model::two_mass(None); // force on mass 1, y = q, a stop on mass 2
//! let (dt, sigma_w, sigma_y) = (1e-3, 0.05, 1e-6);
//! // The plant takes the generalised force on each DOF as an input.
//! let mut plant_model = model.clone();
//! plant_model.force_input = nalgebra::DMatrix::identity(2, 2);
//! let mut plant = PaoliSchatzman::new(&plant_model, dt)?;
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
//! let (w, v) = (Normal::new(0.0, sigma_w)?, Normal::new(0.0, sigma_y)?);
//! let mut run = RunData { dt, dims: (2, 1, 1), y: Vec::new(), f: Vec::new(), contact: Vec::new() };
//! for k in 0..5000 {
//!     let f = 20.0 * (2.0 * std::f64::consts::PI * 5.0 * k as f64 * dt).sin();
//!     run.y.extend(plant.q().iter().map(|q| q + v.sample(&mut rng)));
//!     run.f.push(f);
//!     run.contact.push(k > 0 && plant.contact(0));
//!     plant.step(&[f + w.sample(&mut rng), w.sample(&mut rng)])?;
//! }
//! assert!(run.contact.iter().filter(|&&c| c).count() > 50, "the run must hit the stop");
//!
//! let start = NoiseLevels { sigma_y, sigma_f: 1e-9, model_error: 1.0 };
//! let tuned = tune_noise(&model, &run, &start, &TuneOptions::default())?;
//! let found = tuned.noise.model_error;
//! assert!((found / sigma_w - 1.0).abs() < 0.3, "σ_w = {found}");
//! assert!((tuned.nis - 1.0).abs() < 0.1, "NIS = {}", tuned.nis);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::error::DesignError;
use impactobs_core::experiment::Recording;
use impactobs_core::kalman::{kalman_gains, KalmanDesign, NoiseLevels};
use impactobs_core::lcs::DiscreteLcs;
use crate::stability::RunGrowth;
use impactobs_core::observer::passivity::PassivityObserver;
use impactobs_core::observer::{Observer, ObserverConfig, ObserverKind, Sample, DEFAULT_CONTACT_THRESHOLD};
use impactobs_core::Model;
use nalgebra::{DMatrix, DVector};

/// A recorded run at the observer's step: y, f and the contact signal per sample.
#[derive(Clone, Debug)]
pub struct RunData {
    /// Sampling step (s).
    pub dt: f64,
    /// Outputs, forces and contact flags per sample (p, s, m).
    pub dims: (usize, usize, usize),
    /// y row by row (len · p).
    pub y: Vec<f64>,
    /// f row by row (len · s).
    pub f: Vec<f64>,
    /// Contact flags row by row (len · m).
    pub contact: Vec<bool>,
}

impl RunData {
    /// Samples `from..to` of a recording of the virtual experiment.
    pub fn from_recording(rec: &Recording, from: usize, to: usize) -> RunData {
        let to = to.min(rec.len());
        let (p, s, m) = (rec.y(0).len(), rec.f(0).len(), rec.contact(0).len());
        let mut d = RunData { dt: rec.dt, dims: (p, s, m), y: Vec::new(), f: Vec::new(), contact: Vec::new() };
        for k in from..to {
            d.y.extend_from_slice(rec.y(k));
            d.f.extend_from_slice(rec.f(k));
            d.contact.extend_from_slice(rec.contact(k));
        }
        d
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        if self.dims.0 == 0 { 0 } else { self.y.len() / self.dims.0 }
    }

    /// True without samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Sample k.
    pub fn sample(&self, k: usize) -> Sample<'_> {
        let (p, s, m) = self.dims;
        Sample { y: &self.y[k * p..(k + 1) * p], f: &self.f[k * s..(k + 1) * s], contact: &self.contact[k * m..(k + 1) * m] }
    }
}

/// Options of [`tune_noise`].
#[derive(Clone, Copy, Debug)]
pub struct TuneOptions {
    /// Smallest and largest σ_w tried (N).
    pub model_error_range: (f64, f64),
    /// Grid points of the first σ_w pass.
    pub grid: usize,
    /// Golden-section steps of the refinement.
    pub refine: usize,
    /// Also choose σ_y (otherwise the given σ_y is the sensor's, kept).
    pub tune_sigma_y: bool,
    /// Fraction of the samples left out at the start (the filter's transient).
    pub burn_in: f64,
    /// With an output that measures fewer independent positions than the
    /// model has DOFs, choose the least σ_w that passes the stability test
    /// instead of the likelihood's (module docs, "Partial measurement").
    pub least_level_if_partial: bool,
}

impl Default for TuneOptions {
    fn default() -> Self {
        TuneOptions { model_error_range: (1e-4, 10.0), grid: 11, refine: 6, tune_sigma_y: false, burn_in: 0.1, least_level_if_partial: true }
    }
}

/// Time after a measured contact whose innovations the likelihood leaves
/// out (s): the impact and the response to it.
pub const IMPACT_WINDOW: f64 = 5e-3;

/// One evaluated candidate.
#[derive(Clone, Copy, Debug)]
pub struct Candidate {
    /// The levels.
    pub noise: NoiseLevels,
    /// ℓ(θ) per sample (NaN when refused or diverged).
    pub nll: f64,
    /// Mean NIS per output.
    pub nis: f64,
    /// The gains passed the stability test (the mode test, or the test
    /// along this run where the mode test refused them).
    pub stable: bool,
    /// The test along the run, where the mode test refused the gains.
    pub run: Option<RunGrowth>,
}

/// Result of [`tune_noise`].
#[derive(Clone, Debug)]
pub struct Tuned {
    /// The chosen levels.
    pub noise: NoiseLevels,
    /// ℓ per sample at the choice.
    pub nll: f64,
    /// Mean NIS per output at the choice.
    pub nis: f64,
    /// Samples the likelihood used.
    pub samples: usize,
    /// The test along the run of the chosen level's gains, where the mode
    /// test refused them (`stability::run_growth`).
    pub run: Option<RunGrowth>,
    /// How the level was chosen.
    pub rule: Rule,
    /// Every candidate, in evaluation order.
    pub candidates: Vec<Candidate>,
}

/// ℓ per sample and NIS of the levels `noise` on `data` (module docs);
/// None if the gains fail the stability test or the estimate leaves the finite numbers.
fn evaluate(model: &Model, lcs: &DiscreteLcs, data: &RunData, noise: &NoiseLevels, burn: usize) -> Result<Candidate, DesignError> {
    let mut cand = Candidate { noise: *noise, nll: f64::NAN, nis: f64::NAN, stable: false, run: None };
    let (kd, mut obs) = kalman_observer(model, lcs, ObserverKind::Passivity, noise)?;
    let mode_test = crate::stability::mode_stability(lcs, ObserverKind::Passivity, &kd.gains)?.stable;
    let p = lcs.g.nrows();
    let r = DMatrix::identity(p, p) * noise.sigma_y.powi(2);
    let s = &lcs.g * &kd.sigma * lcs.g.transpose() + r;
    let Some(chol) = nalgebra::Cholesky::new(s) else { return Ok(cand) };
    let logdet = 2.0 * chol.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
    let mut modes = if mode_test { Vec::new() } else { Vec::with_capacity(data.len()) };
    let n = model.dof();
    let mut x = DVector::zeros(2 * n);
    let mut nu = DVector::zeros(p);
    let (mut sum, mut nis, mut count) = (0.0, 0.0, 0usize);
    // Samples within IMPACT_WINDOW of a measured contact are left out: a
    // restitution the model gets wrong is no random-walk force.
    let window = (IMPACT_WINDOW / data.dt).ceil() as usize;
    let mut last_contact: Option<usize> = None;
    for k in 0..data.len() {
        let smp = data.sample(k);
        if smp.contact.iter().any(|&c| c) {
            last_contact = Some(k);
        }
        let near_impact = last_contact.is_some_and(|j| k - j <= window);
        if k > burn && !near_impact {
            // x̂ after sample k−1 predicts x_k (estimate_offset +1).
            x.rows_mut(0, n).copy_from_slice(obs.q_hat());
            x.rows_mut(n, n).copy_from_slice(obs.u_hat());
            nu.copy_from_slice(smp.y);
            nu -= &lcs.g * &x;
            let q = chol.solve(&nu).dot(&nu);
            if !q.is_finite() {
                return Ok(cand);
            }
            sum += logdet + q;
            nis += q;
            count += 1;
        }
        if obs.step(&smp).is_err() {
            return Ok(cand);
        }
        if !mode_test {
            modes.push(obs.active_mode());
        }
    }
    if count == 0 {
        return Err(DesignError::Invalid("too few samples to tune the noise levels".into()));
    }
    cand.stable = mode_test;
    if !mode_test {
        // Refused by the mode test: the run's own mode sequence decides.
        // A mode without a map (dependent channels) refuses the level,
        // it does not end the tuning.
        let Ok(rg) = crate::stability::run_growth(lcs, ObserverKind::Passivity, &kd.gains, noise.model_error, &modes) else {
            return Ok(cand);
        };
        cand.stable = rg.holds();
        cand.run = Some(rg);
        if !cand.stable {
            return Ok(cand);
        }
    }
    cand.nll = sum / count as f64;
    cand.nis = nis / (count as f64 * p as f64);
    Ok(cand)
}

/// Chooses σ_w (and, if asked, σ_y) for the Kalman gains of `model` at
/// the data's step by maximum likelihood of the innovations (module
/// docs), starting from `start` (σ_f and, unless tuned, σ_y kept). The
/// gains are made on the LCS with the model's friction contacts, as
/// `design_for_model` makes Kalman gains. `compare` calls it on a stretch
/// of the virtual experiment disjoint from the one it evaluates.
pub fn tune_noise(model: &Model, data: &RunData, start: &NoiseLevels, opts: &TuneOptions) -> Result<Tuned, DesignError> {
    start.validate().map_err(DesignError::Invalid)?;
    let (p, s, m) = data.dims;
    if p != model.num_outputs() || s != model.num_inputs() || m != model.num_constraints() {
        return Err(DesignError::Invalid(format!(
            "the run has {} outputs, {} inputs and {} contact flags per sample; the model {}, {} and {}",
            p,
            s,
            m,
            model.num_outputs(),
            model.num_inputs(),
            model.num_constraints()
        )));
    }
    let (lo, hi) = opts.model_error_range;
    if !(lo > 0.0 && hi > lo && hi.is_finite() && opts.grid >= 2) {
        return Err(DesignError::Invalid(format!("bad model-error range ({}, {}) or grid {}", impactobs_core::num(lo), impactobs_core::num(hi), opts.grid)));
    }
    if !(data.dt > 0.0 && data.dt.is_finite()) {
        return Err(DesignError::Invalid(format!("the run's step must be positive, not {}", impactobs_core::num(data.dt))));
    }
    let lcs = DiscreteLcs::with_friction(model, data.dt);
    let burn = (opts.burn_in.clamp(0.0, 0.9) * data.len() as f64) as usize;
    let mut all: Vec<Candidate> = Vec::new();
    let mut eval = |noise: NoiseLevels, all: &mut Vec<Candidate>| -> Result<f64, DesignError> {
        let c = evaluate(model, &lcs, data, &noise, burn)?;
        all.push(c);
        Ok(if c.nll.is_finite() { c.nll } else { f64::INFINITY })
    };
    let mut best = *start;
    best.model_error = search_model_error(&mut eval, &mut all, best, lo, hi, opts)?;
    // The choice is the best candidate seen (below), whichever pass found it.
    if opts.tune_sigma_y {
        let mut best_y = (f64::INFINITY, best.sigma_y);
        for f in [0.25, 0.5, 0.71, 1.0, 1.41, 2.0, 4.0] {
            let v = eval(NoiseLevels { sigma_y: start.sigma_y * f, ..best }, &mut all)?;
            if v < best_y.0 {
                best_y = (v, start.sigma_y * f);
            }
        }
        best.sigma_y = best_y.1;
        search_model_error(&mut eval, &mut all, best, lo, hi, opts)?;
    }
    let usable = all.iter().filter(|c| c.nll.is_finite());
    let rule = if opts.least_level_if_partial && measures_fewer_positions_than_dofs(model) { Rule::LeastStable } else { Rule::Likelihood };
    let chosen = match rule {
        Rule::Likelihood => usable.min_by(|a, b| a.nll.total_cmp(&b.nll)),
        Rule::LeastStable => usable.min_by(|a, b| a.noise.model_error.total_cmp(&b.noise.model_error)),
    }
    .copied()
    .ok_or_else(|| DesignError::Invalid("no noise level gave Kalman gains that pass the stability test and stay finite on this run".into()))?;
    Ok(Tuned { noise: chosen.noise, nll: chosen.nll, nis: chosen.nis, samples: data.len() - burn.min(data.len()), run: chosen.run, rule, candidates: all })
}

/// How [`tune_noise`] chose among the levels that pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// Least ℓ(θ) (every position measured).
    Likelihood,
    /// Least σ_w (some position not measured: module docs, "Partial measurement").
    LeastStable,
}

impl Rule {
    /// A short name for reports.
    pub fn name(self) -> &'static str {
        match self {
            Rule::Likelihood => "likelihood of the innovations",
            Rule::LeastStable => "least stable level (partial measurement)",
        }
    }
}

/// The output's position block has rank below the DOF count: some
/// position combination is not measured.
pub fn measures_fewer_positions_than_dofs(model: &Model) -> bool {
    let n = model.dof();
    impactobs_core::analysis::numerical_rank(&model.output.columns(0, n).into_owned()).is_ok_and(|r| r < n)
}

/// Grid in log σ_w, then golden section between the best point's neighbours.
fn search_model_error(
    eval: &mut dyn FnMut(NoiseLevels, &mut Vec<Candidate>) -> Result<f64, DesignError>,
    all: &mut Vec<Candidate>,
    base: NoiseLevels,
    lo: f64,
    hi: f64,
    opts: &TuneOptions,
) -> Result<f64, DesignError> {
    let (a, b) = (lo.ln(), hi.ln());
    let xs: Vec<f64> = (0..opts.grid).map(|i| a + (b - a) * i as f64 / (opts.grid - 1) as f64).collect();
    let mut vals = Vec::with_capacity(xs.len());
    for &x in &xs {
        vals.push(eval(NoiseLevels { model_error: x.exp(), ..base }, all)?);
    }
    let i = (0..xs.len()).min_by(|&i, &j| vals[i].total_cmp(&vals[j])).unwrap_or(0);
    if !vals[i].is_finite() {
        return Ok(base.model_error);
    }
    let (mut l, mut r) = (xs[i.saturating_sub(1)], xs[(i + 1).min(xs.len() - 1)]);
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (r - phi * (r - l), l + phi * (r - l));
    let (mut fc, mut fd) = (eval(NoiseLevels { model_error: c.exp(), ..base }, all)?, eval(NoiseLevels { model_error: d.exp(), ..base }, all)?);
    for _ in 0..opts.refine {
        if fc < fd {
            r = d;
            d = c;
            fd = fc;
            c = r - phi * (r - l);
            fc = eval(NoiseLevels { model_error: c.exp(), ..base }, all)?;
        } else {
            l = c;
            c = d;
            fc = fd;
            d = l + phi * (r - l);
            fd = eval(NoiseLevels { model_error: d.exp(), ..base }, all)?;
        }
    }
    let best = [(vals[i], xs[i]), (fc, c), (fd, d)].into_iter().min_by(|x, y| x.0.total_cmp(&y.0)).map(|x| x.1).unwrap_or(xs[i]);
    Ok(best.exp())
}

/// The observer `kind` with the Kalman gains of `noise` on `lcs`, without
/// the divergence guard: a level whose estimate diverges on a run must
/// show it, not be restarted.
fn kalman_observer(model: &Model, lcs: &DiscreteLcs, kind: ObserverKind, noise: &NoiseLevels) -> Result<(KalmanDesign, PassivityObserver), DesignError> {
    let kd = kalman_gains(lcs, kind, noise, crate::lmi::DEFAULT_MU).map_err(DesignError::Invalid)?;
    let mut cfg = ObserverConfig::new(model, kind, lcs.dt);
    cfg.contact_threshold = DEFAULT_CONTACT_THRESHOLD.max(2.5 * noise.sigma_y);
    cfg.gains = kd.gains.clone();
    let obs = PassivityObserver::new(model, &cfg).map_err(|e| DesignError::Invalid(e.to_string()))?;
    Ok((kd, obs))
}

/// The test along `data` ([`crate::stability::run_growth`]) of the
/// Kalman gains of `noise` for `kind` on the friction LCS (as
/// `design_for_model` makes them): the observer runs over the data and its
/// estimate's mode sequence is what the error maps are multiplied along.
pub fn check_on_run(model: &Model, kind: ObserverKind, noise: &NoiseLevels, data: &RunData) -> Result<RunGrowth, DesignError> {
    let lcs = DiscreteLcs::with_friction(model, data.dt);
    let (kd, mut obs) = kalman_observer(model, &lcs, kind, noise)?;
    let mut modes = Vec::with_capacity(data.len());
    for k in 0..data.len() {
        if obs.step(&data.sample(k)).is_err() || !obs.q_hat().iter().all(|v| v.is_finite()) {
            return Ok(RunGrowth::diverged(kind, noise.model_error, &lcs, k));
        }
        modes.push(obs.active_mode());
    }
    crate::stability::run_growth(&lcs, kind, &kd.gains, noise.model_error, &modes)
}

/// Seeds of the tuning run are the evaluated run's mixed with this, so
/// its sensor noise is a separate draw.
pub const TUNING_SEED_MIX: u64 = 0x5eed_7u64 << 20;

/// Longest tuning run (s) [`tune_on_separate_run`] simulates.
pub const TUNING_RUN_MAX: f64 = 10.0;

/// The tuning used by `compare`: [`tune_noise`] on a run of the virtual
/// experiment `plant` (the truth `truth`, measured at `dt`) with its own
/// noise seed and at most [`TUNING_RUN_MAX`] s, so the stretch the levels
/// come from is disjoint from the one evaluated. σ_y and σ_f are the
/// plant's sensor figures, σ_w is chosen.
pub fn tune_on_separate_run(
    model: &Model,
    truth: &Model,
    plant: &impactobs_core::experiment::PlantConfig,
    dt: f64,
) -> Result<(Tuned, u64, RunData), DesignError> {
    let mut cfg = plant.clone();
    cfg.duration = plant.duration.min(TUNING_RUN_MAX);
    cfg.seed = plant.seed ^ TUNING_SEED_MIX;
    let cfg = if (cfg.dt - dt).abs() <= 1e-12 * dt { cfg } else { cfg.resampled(dt).map_err(DesignError::Invalid)? };
    let rec = impactobs_core::experiment::run_plant(truth, &cfg).map_err(DesignError::Invalid)?;
    let start = NoiseLevels { sigma_y: plant.sigma_y.max(1e-12), sigma_f: plant.sigma_f, model_error: impactobs_core::kalman::DEFAULT_MODEL_ERROR };
    let data = RunData::from_recording(&rec, 0, rec.len());
    let tuned = tune_noise(model, &data, &start, &TuneOptions::default())?;
    Ok((tuned, cfg.seed, data))
}

