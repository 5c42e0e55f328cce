//! The samples of one observer step, and copying a measurement without
//! allocating.
//!
//! Step k refers to the instant t_k of grid slot kN. Its contact flags are
//! the OR over its interval, slots (kN − N, kN] (the samples it owns);
//! its y and f come from its window, slots kN − h ..= kN + h (h = N/2 for
//! `mean`, 0 for `last`): the weighted least-squares line through the
//! window's samples, evaluated at t_k (weights 1, ½ at |τ| = N/2 so that a
//! full window is the trapezoidal mean over [t_k − Δt/2, t_k + Δt/2],
//! centred on t_k). With every sample present that is their mean; with
//! samples missing (the stream's first step, gaps) the line still refers
//! to t_k, so no missing sample shifts the instant a step refers to.

use crate::types::Measurement;

/// One observer step being gathered.
pub(super) struct Step {
    /// Step number on the stream's grid (slot kN).
    pub(super) k: u128,
    /// Whether this accumulator holds a step.
    pub(super) open: bool,
    /// Σw, Σwτ, Σwτ² (τ = (slot − kN)/N, w = weight/N) and the per-channel
    /// Σw·x, Σw·τ·x of y then f.
    sw: f64,
    st: f64,
    stt: f64,
    sx: Vec<f64>,
    stx: Vec<f64>,
    tau_min: f64,
    tau_max: f64,
    /// y then f of the latest sample it owns (used when the window is empty).
    last: Vec<f64>,
    pub(super) contact: Vec<bool>,
    /// Samples it owns (its interval's).
    pub(super) owned: u64,
    /// utime of the sample at t_k, if it came.
    pub(super) stamp: Option<i64>,
}

impl Step {
    pub(super) fn new(channels: usize, m: usize) -> Step {
        Step {
            k: 0,
            open: false,
            sw: 0.0,
            st: 0.0,
            stt: 0.0,
            sx: vec![0.0; channels],
            stx: vec![0.0; channels],
            tau_min: f64::INFINITY,
            tau_max: f64::NEG_INFINITY,
            last: vec![0.0; channels],
            contact: vec![false; m],
            owned: 0,
            stamp: None,
        }
    }

    pub(super) fn start(&mut self, k: u128) {
        self.k = k;
        self.open = true;
        self.sw = 0.0;
        self.st = 0.0;
        self.stt = 0.0;
        self.sx.iter_mut().chain(self.stx.iter_mut()).for_each(|v| *v = 0.0);
        self.tau_min = f64::INFINITY;
        self.tau_max = f64::NEG_INFINITY;
        self.contact.iter_mut().for_each(|c| *c = false);
        self.owned = 0;
        self.stamp = None;
    }

    /// Add a sample of the window at offset `tau` (in steps, |τ| ≤ ½)
    /// with weight `w` (already divided by N).
    pub(super) fn add_window(&mut self, tau: f64, w: f64, m: &Measurement) {
        self.sw += w;
        self.st += w * tau;
        self.stt += w * tau * tau;
        for ((a, b), x) in self.sx.iter_mut().zip(self.stx.iter_mut()).zip(m.y.iter().chain(&m.f)) {
            // w ≤ 1 and |τ| ≤ ½: no sum exceeds the largest sample.
            *a += w * x;
            *b += w * tau * x;
        }
        self.tau_min = self.tau_min.min(tau);
        self.tau_max = self.tau_max.max(tau);
    }

    /// Count a sample of the step's interval (its contact flags, and the
    /// fallback value).
    pub(super) fn own(&mut self, m: &Measurement) {
        for (a, c) in self.contact.iter_mut().zip(&m.contact) {
            *a |= *c;
        }
        for (a, x) in self.last.iter_mut().zip(m.y.iter().chain(&m.f)) {
            *a = *x;
        }
        self.owned += 1;
    }

    /// Whether it has anything to step on.
    pub(super) fn has_data(&self) -> bool {
        self.sw > 0.0 || self.owned > 0
    }

    /// y then f at t_k into `out`: the line's value at τ = 0 (the mean
    /// when only one τ was seen); the latest owned sample when the window
    /// got no sample at all.
    pub(super) fn value(&self, out: &mut [f64]) {
        if self.sw == 0.0 {
            out.copy_from_slice(&self.last);
            return;
        }
        let den = self.sw * self.stt - self.st * self.st;
        let line = self.tau_max > self.tau_min && den > 0.0;
        for ((o, a), b) in out.iter_mut().zip(&self.sx).zip(&self.stx) {
            *o = if line { (self.stt * a - self.st * b) / den } else { a / self.sw };
        }
    }
}

/// Copy a measurement into one with enough capacity (no allocation).
pub(super) fn copy_measurement(dst: &mut Measurement, src: &Measurement) {
    dst.utime = src.utime;
    dst.num_outputs = src.num_outputs;
    dst.num_inputs = src.num_inputs;
    dst.num_contacts = src.num_contacts;
    dst.y.clear();
    dst.y.extend_from_slice(&src.y);
    dst.f.clear();
    dst.f.extend_from_slice(&src.f);
    dst.contact.clear();
    dst.contact.extend_from_slice(&src.contact);
}
