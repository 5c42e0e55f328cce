//! Simulating and measuring the true plant: the 1 kHz [`Recording`] the
//! observers see, with the impacts of the 20 kHz contact signal.

use super::config::PlantConfig;
use super::stream::{run_streams, stream_samples, ImpactEstimate, PlantSink, StreamSample};
use crate::model::Model;
use crate::observer::Sample;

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

/// Collects one stream into a [`Recording`].
struct Collect<'a> {
    rec: Recording,
    progress: &'a mut dyn FnMut(f64),
}

impl PlantSink for Collect<'_> {
    fn sample(&mut self, s: &StreamSample) -> Result<(), String> {
        let rec = &mut self.rec;
        rec.q.extend_from_slice(s.q);
        rec.u.extend_from_slice(s.u);
        rec.y.extend_from_slice(s.sample.y);
        rec.f.extend_from_slice(s.sample.f);
        rec.contact.extend_from_slice(s.sample.contact);
        Ok(())
    }
    fn impact(&mut self, impact: &ImpactEstimate) {
        self.rec.impacts.push(*impact);
    }
    fn progress(&mut self, fraction: f64) {
        (self.progress)(fraction)
    }
}

/// Simulates and measures the true plant at `cfg.dt` and keeps the whole
/// recording (use [`run_streams`] for long runs). `progress` gets the
/// fraction done.
pub fn run_plant_with_progress(
    model: &Model,
    cfg: &PlantConfig,
    progress: &mut dyn FnMut(f64),
) -> Result<Recording, String> {
    let (n, m, s, p) = (model.dof(), model.num_constraints(), model.num_inputs(), model.num_outputs());
    let samples = if cfg.dt > 0.0 && cfg.duration >= 0.0 && cfg.duration.is_finite() { stream_samples(cfg, cfg.dt) } else { 0 };
    let rec = Recording {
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
    let mut sink = Collect { rec, progress };
    run_streams(model, model, cfg, &[cfg.dt], &mut sink)?;
    Ok(sink.rec)
}

/// [`run_plant_with_progress`] without progress reports.
pub fn run_plant(model: &Model, cfg: &PlantConfig) -> Result<Recording, String> {
    run_plant_with_progress(model, cfg, &mut |_| {})
}
