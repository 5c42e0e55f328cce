//! Running observers over a recording, aligned by their estimate offset.

use super::recording::Recording;
use crate::metrics::ErrorSummary;
use crate::model::Model;
use crate::observer::{build, Observer, ObserverConfig, ObserverError, ObserverKind};

/// Estimates of one observer aligned with the recording: entry k is the
/// estimate of x(t_k) (shifted by the observer's `estimate_offset`).
#[derive(Clone, Debug)]
pub struct ObserverRun {
    /// Which observer ran.
    pub kind: ObserverKind,
    pub(super) n: usize,
    pub(super) q_hat: Vec<f64>,
    pub(super) u_hat: Vec<f64>,
    pub(super) valid: Vec<bool>,
}

impl ObserverRun {
    /// Number of samples covered (that of the recording).
    pub fn len(&self) -> usize {
        self.valid.len()
    }
    /// True if the run covers no sample.
    pub fn is_empty(&self) -> bool {
        self.valid.is_empty()
    }
    /// Estimate of q(t_k), if the observer produced one for t_k.
    pub fn q_hat(&self, k: usize) -> Option<&[f64]> {
        self.valid[k].then(|| &self.q_hat[k * self.n..(k + 1) * self.n])
    }
    /// Estimate of u(t_k), if the observer produced one for t_k.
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
            ObserverError::Numerics(s) => ObserverError::Numerics(format!("{} at t = {} s: {}", obs.kind(), crate::model::num(rec.t(k)), s)),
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
