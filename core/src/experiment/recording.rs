//! Simulating and measuring the true plant: the 1 kHz [`Recording`] the
//! observers see, with the impacts of the 20 kHz contact signal.

use super::config::{PlantConfig, chapter7_force};
use super::truth::TruthStepper;
use crate::model::Model;
use crate::observer::Sample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// One impact seen in the 20 kHz contact signal, with the restitution
/// estimated the way §7.2 does: post- over negative pre-impact normal
/// velocity, measured just before and just after the contact interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpactEstimate {
    /// Index of the constraint that closed.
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
    /// Sampling period (s), the observer step.
    pub dt: f64,
    n: usize,
    p: usize,
    s: usize,
    m: usize,
    pub(super) q: Vec<f64>,
    pub(super) u: Vec<f64>,
    y: Vec<f64>,
    f: Vec<f64>,
    contact: Vec<bool>,
    /// Impacts seen by the fine contact signal (restitution estimates).
    pub impacts: Vec<ImpactEstimate>,
}

impl Recording {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.q.len() / self.n
    }
    /// True if there are no samples.
    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }
    /// Time t_k of sample k (s).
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
    /// Sample k as the observers read it.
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
            truth.step(&f_mid).map_err(|e| format!("truth simulation at t = {:.6} s: {}", fine as f64 * h, e))?;
            let gamma = truth.pre_step_normal_velocities();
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
