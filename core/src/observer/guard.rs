//! Run-time divergence guard of the chapter-6 observers (docs/estimate-instant.md §4).
//!
//! An observer that tracks the plant predicts the measurement to within
//! the sensor noise and the model error; its innovation r_k = y_k − ŷ_k is
//! at most of the size of the measured signal itself, even in the
//! transient from a poor initial estimate (ŷ = 0 gives ‖r‖ = ‖y‖). A
//! diverging estimate grows geometrically, so its innovation leaves that
//! range within a few steps. The test:
//!
//! ```text
//! ‖y_k − ŷ_k‖ > RATIO · s_k  on STRIKES consecutive samples,
//! s_k = max(‖G x̂_0‖, ‖G_q‖ ℓ, max_{j≤k} ‖y_j‖),
//! ```
//!
//! with ℓ the largest stop gap |offset|/‖w‖ of the model (a floor for a
//! rig that starts at rest, whose first samples are sensor noise only);
//! or a non-finite estimate, or a numerical failure of the step. Then the
//! observer restarts: q̂ = G_q⁺ y_k and û = G_q⁺(y_k − y_{k−1})/Δt when
//! y = G_q q with G_q of rank n, otherwise the configured initial estimate;
//! [`Observer::resets`] counts the restarts. ŷ_k is G applied to the
//! estimate of t_k: before the step for the predictor (6.34) (its estimate
//! then refers to t_k), after it for the others.

use super::api::{Observer, ObserverError, Sample};
use super::state::{StateReader, StateWriter};
use crate::gains::ObserverKind;
use crate::model::Model;
use nalgebra::DMatrix;

/// Innovation bound in units of the signal scale s_k.
pub const GUARD_RATIO: f64 = 10.0;
/// Consecutive samples over the bound before a restart.
pub const GUARD_STRIKES: u32 = 3;

/// An observer with the divergence guard around it.
pub(crate) struct Guarded {
    inner: Box<dyn Observer>,
    dims: [u32; 4],
    n: usize,
    dt: f64,
    g: DMatrix<f64>,
    /// G_q⁺ (n×p) if the output is y = G_q q with rank G_q = n.
    reinit: Option<DMatrix<f64>>,
    q0: Vec<f64>,
    u0: Vec<f64>,
    scale0: f64,
    // State.
    scale: f64,
    strikes: u32,
    resets: u64,
    y_prev: Vec<f64>,
    have_prev: bool,
    // Scratch.
    x: Vec<f64>,
    y_hat: Vec<f64>,
    q_new: Vec<f64>,
    u_new: Vec<f64>,
}

impl Guarded {
    /// Wraps `inner`, built for `model` with initial estimate (q0, u0).
    pub fn new(inner: Box<dyn Observer>, model: &Model, q0: &[f64], u0: &[f64]) -> Self {
        let (n, p) = (model.dof(), model.num_outputs());
        let g = model.output.clone();
        let reinit = model.output_is_position_only().then(|| g.columns(0, n).into_owned()).and_then(|gq| {
            // Bounded (core::linalg): a model too ill-scaled for it gets no restart map.
            let svd = crate::linalg::bounded_svd(&gq, true, true).ok()?;
            let smax = svd.singular_values.max();
            let rank = svd.singular_values.iter().filter(|&&s| s > 1e-10 * smax).count();
            (rank == n).then(|| svd.pseudo_inverse(1e-10 * smax).ok()).flatten()
        });
        let mut x = vec![0.0; 2 * n];
        x[..n].copy_from_slice(q0);
        x[n..].copy_from_slice(u0);
        let mut y_hat = vec![0.0; p];
        crate::linalg::mat_vec_acc(&mut y_hat, &g, &x, 1.0);
        // Floor: the largest stop gap as the output sees it. A rig at rest
        // measures sensor noise only, and an observer that amplifies it
        // (the extended observer's certified gains) is no diverging one.
        let gap = model.constraints.iter().map(|c| c.offset.abs() / c.w.norm()).filter(|v| v.is_finite()).fold(0.0, f64::max);
        let scale0 = crate::metrics::norm(&y_hat).max(gap * g.columns(0, n).norm());
        Guarded {
            dims: super::api::model_dims(model),
            dt: inner.dt(),
            inner,
            n,
            g,
            reinit,
            q0: q0.to_vec(),
            u0: u0.to_vec(),
            scale0,
            scale: scale0,
            strikes: 0,
            resets: 0,
            y_prev: vec![0.0; p],
            have_prev: false,
            x,
            y_hat,
            q_new: vec![0.0; n],
            u_new: vec![0.0; n],
        }
    }

    /// ‖y − G x̂‖ with x̂ the inner observer's current output.
    fn innovation(&mut self, y: &[f64]) -> f64 {
        let n = self.n;
        self.x[..n].copy_from_slice(self.inner.q_hat());
        self.x[n..].copy_from_slice(self.inner.u_hat());
        self.y_hat.fill(0.0);
        crate::linalg::mat_vec_acc(&mut self.y_hat, &self.g, &self.x, 1.0);
        crate::metrics::error_norm(y, &self.y_hat)
    }

    fn restart(&mut self, y: &[f64]) {
        match &self.reinit {
            Some(pinv) => {
                self.q_new.fill(0.0);
                crate::linalg::mat_vec_acc(&mut self.q_new, pinv, y, 1.0);
                if self.have_prev {
                    self.u_new.fill(0.0);
                    crate::linalg::mat_vec_acc(&mut self.u_new, pinv, y, 1.0 / self.dt);
                    crate::linalg::mat_vec_acc(&mut self.u_new, pinv, &self.y_prev, -1.0 / self.dt);
                } else {
                    self.u_new.copy_from_slice(&self.u0);
                }
            }
            None => {
                self.q_new.copy_from_slice(&self.q0);
                self.u_new.copy_from_slice(&self.u0);
            }
        }
        // A measurement that overflows the restart state (y = 1e308) gives
        // no usable restart: the configured initial estimate instead.
        if !self.q_new.iter().chain(&self.u_new).all(|v| v.is_finite()) {
            self.q_new.copy_from_slice(&self.q0);
            self.u_new.copy_from_slice(&self.u0);
        }
        self.inner.reset(&self.q_new, &self.u_new);
        self.resets += 1;
        self.strikes = 0;
    }
}

impl Observer for Guarded {
    fn kind(&self) -> ObserverKind {
        self.inner.kind()
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    /// Restarts the observer and the guard; the reset count is kept (it
    /// counts the guard's restarts over the observer's life).
    fn reset(&mut self, q0_hat: &[f64], u0_hat: &[f64]) {
        self.inner.reset(q0_hat, u0_hat);
        self.scale = self.scale0;
        self.strikes = 0;
        self.have_prev = false;
    }
    fn step(&mut self, sample: &Sample) -> Result<(), ObserverError> {
        let before = self.inner.estimate_offset() > 0;
        let mut r = if before { self.innovation(sample.y) } else { 0.0 };
        match self.inner.step(sample) {
            Ok(()) => {}
            Err(e @ ObserverError::BadSample(_)) => return Err(e),
            Err(_) => {
                // Only a far-off estimate makes the step fail (an LCP
                // without solution, a non-finite result): restart.
                self.restart(sample.y);
                self.finish(sample.y);
                return Ok(());
            }
        }
        if !before {
            r = self.innovation(sample.y);
        }
        self.scale = self.scale.max(crate::metrics::norm(sample.y));
        let finite = self.inner.q_hat().iter().chain(self.inner.u_hat()).all(|v| v.is_finite());
        if !(r <= GUARD_RATIO * self.scale) {
            self.strikes += 1;
        } else {
            self.strikes = 0;
        }
        if !finite || self.strikes >= GUARD_STRIKES {
            self.restart(sample.y);
        }
        self.finish(sample.y);
        Ok(())
    }
    fn q_hat(&self) -> &[f64] {
        self.inner.q_hat()
    }
    fn u_hat(&self) -> &[f64] {
        self.inner.u_hat()
    }
    fn scheme_u_hat(&self) -> &[f64] {
        self.inner.scheme_u_hat()
    }
    fn estimate_offset(&self) -> i32 {
        self.inner.estimate_offset()
    }
    fn resets(&self) -> u64 {
        self.resets
    }
    fn certified(&self) -> Option<bool> {
        self.inner.certified()
    }
    /// The inner observer's bytes, then the guard's block (a header and
    /// scale, strikes, resets, have_prev, y_{k−1}) of fixed length.
    fn save_state(&self, out: &mut Vec<u8>) {
        self.inner.save_state(out);
        let flag = if self.have_prev { 1.0 } else { 0.0 };
        StateWriter::new(out, self.kind(), self.dims)
            .f64s(&[self.scale, self.strikes as f64, self.resets as f64, flag])
            .f64s(&self.y_prev);
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), ObserverError> {
        let tail = self.tail_len();
        if bytes.len() < tail {
            return Err(ObserverError::Config("cannot load observer state: too short".into()));
        }
        let (head, own) = bytes.split_at(bytes.len() - tail);
        let mut r = StateReader::new(own, self.kind(), self.dims)?;
        let mut v = [0.0; 4];
        let mut y_prev = self.y_prev.clone();
        r.f64s(&mut v)?.f64s(&mut y_prev)?;
        r.finish()?;
        let count = |x: f64| x >= 0.0 && x.fract() == 0.0 && x < 9.0e15;
        if !(v[0] >= 0.0 && v[0].is_finite() && count(v[1]) && count(v[2]) && (v[3] == 0.0 || v[3] == 1.0)) {
            return Err(ObserverError::Config("cannot load observer state: bad divergence-guard values".into()));
        }
        self.inner.load_state(head)?;
        self.scale = v[0];
        self.strikes = v[1] as u32;
        self.resets = v[2] as u64;
        self.have_prev = v[3] == 1.0;
        self.y_prev = y_prev;
        Ok(())
    }
}

impl Guarded {
    fn finish(&mut self, y: &[f64]) {
        self.y_prev.copy_from_slice(y);
        self.have_prev = true;
    }

    /// Length of the guard's block in saved states.
    fn tail_len(&self) -> usize {
        let mut probe = Vec::new();
        StateWriter::new(&mut probe, self.kind(), self.dims).f64s(&[0.0; 4]).f64s(&self.y_prev);
        probe.len()
    }
}
