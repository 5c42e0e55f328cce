//! The node's logic, independent of the transport: raw `measurement_t`
//! messages in, encoded `state_estimate_t` messages out. Used by the live
//! node (udpm, memq) and the offline replay alike.
//!
//! A message is dropped (counted by [`DropReason`], logged at most once a
//! second per reason) when it does not decode, when its array sizes do
//! not match the model, when y or f hold non-finite numbers, or when its
//! utime does not increase. utime differences are taken in 128-bit
//! integers, so no pair of utimes wraps.
//!
//! # Period and decimation
//!
//! The node measures the stream's sampling period P from the utime of the
//! first [`PERIOD_SAMPLES`] samples (it holds them until then): the lower
//! median of their intervals, refined as the mean of the intervals within
//! 1 µs + 1 % of it (so a few gaps or a fractional period stamped in whole
//! µs do not disturb it). Δt must be a whole multiple N·P (within 1 % of N,
//! at most a quarter period); otherwise the node refuses, naming both. It
//! then steps the observer once per N samples: on the mean of y and f over
//! those samples ([`Decimate::Mean`]) or the last one ([`Decimate::Last`]),
//! always with the OR of their contact flags (an impact anywhere in the
//! step is an impact of the step). The estimate carries the utime of the
//! step, i.e. of the window's last sample.
//!
//! Each sample is placed on the stream's grid by rounding its interval to
//! the previous one to whole periods; an interval of k ≥ 2 periods is a gap
//! of k − 1 missing samples (counted, and carried by the next estimate). A
//! window that lost its last samples is stepped on the samples it has when
//! the first sample of a later window arrives (or at the end of the
//! stream); one that lost all of them is not stepped. A utime more than 1 s
//! earlier than the last one is a restarted stream: the pending window is
//! stepped, the observer reset and the grid restarted.
//!
//! Once the period is known, a sample after a gap or a jump back is held
//! until the next sample decides: if that one lies between the last
//! accepted sample and the held one (gap) or after the last accepted
//! sample (jump back), the held utime was corrupt and the held sample is
//! dropped as `out_of_order`; otherwise the gap or restart stands. So one
//! corrupt utime costs one sample, not the samples up to it, and the
//! estimate after a real gap comes one sample later.
//!
//! # Observer errors
//!
//! A step that fails, or that leaves a non-finite estimate (e.g. from a
//! finite but huge measurement), is an observer error: its samples are
//! counted as `observer_error`, the observer is reset to its initial
//! estimate and that estimate is published with the step's utime and the
//! `resets` counter increased, so subscribers see the reset. `resets` also
//! counts the restarts of the core's divergence guard
//! (`Observer::resets`, chapter-6 observers).
//!
//! Per message (after the first) nothing is allocated: measurements are
//! decoded into reused vectors and estimates encoded into a reused buffer.
//!
//! Private children: `period` (period measurement, decimation factor),
//! `window` (the samples of one step), `summary` (drop reasons, counters,
//! the summary); this file holds the stepping loop.

mod period;
mod summary;
mod window;

pub use period::{decimation_factor, measured_period, Decimate, PERIOD_SAMPLES};
pub use summary::{DropReason, Stats};

use crate::codec::DecodeError;
use crate::lcm::{self, Lcm, LcmError, SubscriptionId};
use crate::types::{Measurement, StateEstimate};
use impactobs_core::model::Model;
use impactobs_core::observer::{Observer, ObserverConfig, Sample};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use summary::RateLimit;
use window::{copy_measurement, Window};

/// A utime jump back by more than this is a restarted stream (µs).
const RESTART_BACKSTEP_US: i128 = 1_000_000;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Discontinuity {
    Gap,
    Restart,
}

/// The node: decodes measurements, steps the observer, encodes estimates (module doc).
pub struct Node {
    observer: Box<dyn Observer>,
    cfg: ObserverConfig,
    dims: (usize, usize, usize),
    dt_us: f64,
    decimate: Decimate,
    meas: Measurement,
    /// Samples held until the period is known.
    learn: Vec<Measurement>,
    learn_len: usize,
    period_us: f64,
    /// Samples per step; 0 while the period is not known.
    factor: u64,
    win: Window,
    /// utime of the last accepted sample (order check).
    last_utime: Option<i64>,
    /// utime and grid slot of the last sample placed into a window.
    placed: Option<i64>,
    slot: u128,
    /// Samples missing since the last estimate.
    pending_missed: u64,
    /// A sample after a gap or jump back, until the next one confirms it.
    held: Option<Discontinuity>,
    held_meas: Measurement,
    held_dropped: bool,
    held_new: bool,
    est: StateEstimate,
    out: Vec<u8>,
    seq: i64,
    stats: Stats,
    drop_log: [RateLimit; 7],
    gap_log: RateLimit,
    quiet: bool,
    fatal: Option<String>,
}

impl Node {
    /// A node for `model` with the observer of `cfg` (passivity-type gains designed if missing).
    pub fn new(model: &Model, cfg: &ObserverConfig, decimate: Decimate) -> Result<Node, String> {
        // The one place the node builds its observer (designing missing
        // passivity-type gains first).
        let observer = impactobs_design::build_observer(model, cfg).map_err(|e| e.to_string())?;
        let n = model.dof();
        let est = StateEstimate {
            num_dof: n as i32,
            q: vec![0.0; n],
            u: vec![0.0; n],
            observer: cfg.kind as i8,
            ..Default::default()
        };
        let (p, s, m) = (model.num_outputs(), model.num_inputs(), model.num_constraints());
        let empty = || Measurement { y: Vec::with_capacity(p), f: Vec::with_capacity(s), contact: Vec::with_capacity(m), ..Default::default() };
        let out = Vec::with_capacity(est.encoded_size());
        Ok(Node {
            observer,
            cfg: cfg.clone(),
            dims: (p, s, m),
            dt_us: cfg.dt * 1e6,
            decimate,
            meas: empty(),
            learn: (0..PERIOD_SAMPLES).map(|_| empty()).collect(),
            learn_len: 0,
            period_us: 0.0,
            factor: 0,
            win: Window { y: vec![0.0; p], f: vec![0.0; s], contact: vec![false; m], count: 0, index: 0, last_slot: 0, last_utime: 0 },
            last_utime: None,
            placed: None,
            slot: 0,
            pending_missed: 0,
            held: None,
            held_meas: empty(),
            held_dropped: false,
            held_new: false,
            est,
            out,
            seq: 0,
            stats: Stats::new(decimate),
            drop_log: std::array::from_fn(|_| RateLimit::new()),
            gap_log: RateLimit::new(),
            quiet: false,
            fatal: None,
        })
    }

    /// No log lines (the counters still count).
    pub fn set_quiet(&mut self, quiet: bool) {
        self.quiet = quiet;
    }

    /// The counters so far.
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// The observer's current estimate (q̂, û).
    pub fn estimate(&self) -> (&[f64], &[f64]) {
        (self.observer.q_hat(), self.observer.u_hat())
    }

    /// Set when the node cannot go on (the stream's period does not fit
    /// Δt); later messages are ignored.
    pub fn fatal(&self) -> Option<&str> {
        self.fatal.as_deref()
    }

    fn drop(&mut self, reason: DropReason, count: u64, detail: impl FnOnce() -> String) {
        let c = &mut self.stats.dropped[reason as usize];
        *c = c.saturating_add(count);
        if !self.quiet {
            self.drop_log[reason as usize].log(Instant::now(), || format!("dropped a message ({}): {}", reason.name(), detail()));
        }
    }

    /// Handle one raw message; every estimate it completes is passed to
    /// `publish` (which says whether publishing worked).
    pub fn on_message(&mut self, data: &[u8], publish: &mut dyn FnMut(&[u8]) -> bool) {
        self.stats.received += 1;
        self.held_dropped = false;
        self.held_new = false;
        if self.fatal.is_some() {
            return;
        }
        if let Err(e) = self.meas.decode_into(data) {
            let reason = match e {
                DecodeError::Fingerprint { .. } => DropReason::Fingerprint,
                DecodeError::Truncated { .. } => DropReason::Truncated,
                _ => DropReason::Malformed,
            };
            return self.drop(reason, 1, || format!("{} ({} bytes)", e, data.len()));
        }
        let (p, s, m) = self.dims;
        let meas = &self.meas;
        if meas.y.len() != p || meas.f.len() != s || meas.contact.len() != m {
            let (a, b, c) = (meas.y.len(), meas.f.len(), meas.contact.len());
            return self.drop(DropReason::SizeMismatch, 1, || {
                format!("{} outputs, {} inputs, {} contacts; the model has {}, {}, {}", a, b, c, p, s, m)
            });
        }
        if meas.y.iter().chain(&meas.f).any(|x| !x.is_finite()) {
            let t = meas.utime;
            return self.drop(DropReason::NonFinite, 1, || format!("NaN or infinity in y or f at utime {}", t));
        }
        let utime = meas.utime;
        if self.held.is_some() {
            self.resolve_held(utime, publish);
        }
        if let Some(prev) = self.last_utime {
            let delta = utime as i128 - prev as i128;
            if delta < -RESTART_BACKSTEP_US {
                if self.factor > 0 {
                    return self.hold(Discontinuity::Restart);
                }
                self.restart(prev, utime, publish);
                if self.fatal.is_some() {
                    return;
                }
            } else if delta <= 0 {
                return self.drop(DropReason::OutOfOrder, 1, || format!("utime {} does not follow {}", utime, prev));
            } else if self.factor > 0 && delta as f64 > 1.5 * self.period_us {
                return self.hold(Discontinuity::Gap);
            }
        }
        self.last_utime = Some(utime);
        if self.factor == 0 {
            copy_measurement(&mut self.learn[self.learn_len], &self.meas);
            self.learn_len += 1;
            if self.learn_len == PERIOD_SAMPLES {
                self.settle(publish);
            }
            return;
        }
        let m = std::mem::take(&mut self.meas);
        self.place(&m, publish);
        self.meas = m;
    }

    /// Whether a sample after a gap or a jump back is held, waiting for
    /// the next one to confirm it.
    pub fn holding(&self) -> bool {
        self.held.is_some()
    }

    /// Whether the last message dropped the held sample (its utime was
    /// contradicted by the next sample) rather than, or besides, itself.
    pub fn dropped_held(&self) -> bool {
        self.held_dropped
    }

    /// Whether the last message is the one now held.
    pub fn held_last(&self) -> bool {
        self.held_new
    }

    fn hold(&mut self, kind: Discontinuity) {
        copy_measurement(&mut self.held_meas, &self.meas);
        self.held = Some(kind);
        self.held_new = true;
    }

    /// The sample after a discontinuity decides it: one between the last
    /// accepted sample and a gap's far end, or one after the last accepted
    /// sample for a jump back, shows the held utime was corrupt (it is
    /// dropped as out of order); anything else confirms it.
    fn resolve_held(&mut self, next: i64, publish: &mut dyn FnMut(&[u8]) -> bool) {
        let (Some(kind), Some(prev)) = (self.held, self.last_utime) else { return };
        let h = self.held_meas.utime;
        let corrupt = match kind {
            Discontinuity::Gap => prev < next && next < h,
            Discontinuity::Restart => next > prev,
        };
        if corrupt {
            self.held = None;
            self.held_dropped = true;
            return self.drop(DropReason::OutOfOrder, 1, || {
                format!("utime {} lies off the stream ({} before it, {} after it)", h, prev, next)
            });
        }
        self.accept_held(publish);
    }

    fn accept_held(&mut self, publish: &mut dyn FnMut(&[u8]) -> bool) {
        let Some(kind) = self.held.take() else { return };
        let m = std::mem::take(&mut self.held_meas);
        if kind == Discontinuity::Restart {
            self.restart(self.last_utime.unwrap_or(m.utime), m.utime, publish);
        }
        self.last_utime = Some(m.utime);
        self.place(&m, publish);
        self.held_meas = m;
    }

    /// End of the stream: step what is still held (samples gathered for
    /// the period, a window that lost its last samples).
    pub fn finish(&mut self, publish: &mut dyn FnMut(&[u8]) -> bool) {
        if self.fatal.is_some() {
            return;
        }
        if self.factor == 0 {
            if self.learn_len > 0 {
                self.settle(publish);
            }
            return;
        }
        // A discontinuity no later sample contradicted stands.
        self.accept_held(publish);
        if self.win.count > 0 {
            self.close_late(publish);
        }
    }

    /// Fix the period and the decimation from the held samples, then
    /// place them.
    fn settle(&mut self, publish: &mut dyn FnMut(&[u8]) -> bool) {
        let n = self.learn_len;
        let mut utimes = [0i64; PERIOD_SAMPLES];
        for (t, m) in utimes.iter_mut().zip(&self.learn[..n]) {
            *t = m.utime;
        }
        // A single sample: nothing to measure, step it once at Δt.
        let period = measured_period(&utimes[..n]).unwrap_or(self.dt_us);
        match decimation_factor(period, self.cfg.dt) {
            Ok(f) => self.factor = f,
            Err(e) => {
                self.fatal = Some(e);
                return;
            }
        }
        self.period_us = period;
        self.stats.period_us = period;
        self.stats.decimation = self.factor;
        for i in 0..n {
            let m = std::mem::take(&mut self.learn[i]);
            self.place(&m, publish);
            self.learn[i] = m;
        }
        self.learn_len = 0;
    }

    fn restart(&mut self, prev: i64, utime: i64, publish: &mut dyn FnMut(&[u8]) -> bool) {
        if self.factor == 0 {
            self.settle(publish);
            if self.fatal.is_some() {
                return;
            }
        } else if self.win.count > 0 {
            self.close_late(publish);
        }
        self.stats.restarts += 1;
        if !self.quiet {
            eprintln!("impactobs-lcm: utime went back from {} to {}: stream restarted, observer reset", prev, utime);
        }
        self.observer.reset(&self.cfg.q0_hat, &self.cfg.u0_hat);
        self.stats.resets += 1;
        self.placed = None;
        self.slot = 0;
        self.pending_missed = 0;
    }

    fn add_missed(&mut self, k: u128) {
        let k = k.min(u64::MAX as u128) as u64;
        self.stats.missed = self.stats.missed.saturating_add(k);
        self.pending_missed = self.pending_missed.saturating_add(k);
    }

    /// Step the current window although its last slots did not arrive;
    /// its utime is the grid time of its last slot.
    fn close_late(&mut self, publish: &mut dyn FnMut(&[u8]) -> bool) {
        let n = self.factor as u128;
        let end_slot = self.win.index.saturating_mul(n).saturating_add(n - 1);
        let tail = end_slot.saturating_sub(self.win.last_slot);
        let t = self.win.last_utime as f64 + tail as f64 * self.period_us;
        let t = t.round().clamp(i64::MIN as f64, i64::MAX as f64) as i64;
        self.close(t, publish);
    }

    /// Put one accepted sample on the grid and into its window.
    fn place(&mut self, m: &Measurement, publish: &mut dyn FnMut(&[u8]) -> bool) {
        let n = self.factor as u128;
        let (slot, gap) = match self.placed {
            None => (0, 0),
            Some(prev) => {
                let delta = (m.utime as i128 - prev as i128) as f64;
                let k = ((delta / self.period_us).round() as u128).max(1);
                (self.slot.saturating_add(k), k - 1)
            }
        };
        if gap > 0 {
            self.stats.gaps += 1;
            if !self.quiet {
                let prev = self.placed.unwrap_or(0);
                let t = m.utime;
                self.gap_log.log(Instant::now(), || format!("utime gap: {} samples missing between {} and {} µs", gap, prev, t));
            }
        }
        let index = slot / n;
        if self.win.count > 0 && index != self.win.index {
            // The missing samples at the end of this window belong to it.
            let end_slot = self.win.index.saturating_mul(n).saturating_add(n - 1);
            let tail = end_slot.saturating_sub(self.win.last_slot).min(gap);
            self.add_missed(tail);
            self.close_late(publish);
            self.add_missed(gap - tail);
        } else {
            self.add_missed(gap);
        }
        self.win.index = index;
        // Sum of x/N rather than x: no overflow for huge finite samples.
        let nf = self.factor as f64;
        match self.decimate {
            Decimate::Mean => {
                for (a, x) in self.win.y.iter_mut().zip(&m.y) {
                    *a += x / nf;
                }
                for (a, x) in self.win.f.iter_mut().zip(&m.f) {
                    *a += x / nf;
                }
            }
            Decimate::Last => {
                self.win.y.copy_from_slice(&m.y);
                self.win.f.copy_from_slice(&m.f);
            }
        }
        for (a, c) in self.win.contact.iter_mut().zip(&m.contact) {
            *a |= *c;
        }
        self.win.count += 1;
        self.win.last_slot = slot;
        self.win.last_utime = m.utime;
        self.slot = slot;
        self.placed = Some(m.utime);
        if slot % n == n - 1 {
            self.close(m.utime, publish);
        }
    }

    /// One observer step on the window, one estimate at `utime`.
    fn close(&mut self, utime: i64, publish: &mut dyn FnMut(&[u8]) -> bool) {
        let count = self.win.count;
        if self.decimate == Decimate::Mean && count < self.factor {
            // A window that lost samples: the mean of those it has.
            let scale = self.factor as f64 / count as f64;
            self.win.y.iter_mut().chain(self.win.f.iter_mut()).for_each(|v| *v *= scale);
        }
        let sample = Sample { y: &self.win.y, f: &self.win.f, contact: &self.win.contact };
        let t0 = Instant::now();
        let res = self.observer.step(&sample);
        let step_ns = t0.elapsed().as_nanos() as u64;
        self.win.clear();
        let finite = self.observer.q_hat().iter().chain(self.observer.u_hat()).all(|x| x.is_finite());
        if res.is_ok() && finite {
            let _ = self.stats.step_ns.record(step_ns.max(1));
        } else {
            self.drop(DropReason::ObserverError, count, || {
                let why = match res {
                    Err(e) => e.to_string(),
                    Ok(()) => "the estimate became non-finite (NaN or infinity)".to_string(),
                };
                format!("observer step at utime {} failed: {}; observer reset to its initial estimate", utime, why)
            });
            self.observer.reset(&self.cfg.q0_hat, &self.cfg.u0_hat);
            self.stats.resets += 1;
        }
        let est = &mut self.est;
        est.utime = utime;
        est.q.copy_from_slice(self.observer.q_hat());
        est.u.copy_from_slice(self.observer.u_hat());
        est.estimate_offset = self.observer.estimate_offset() as i8;
        est.seq = self.seq;
        est.missed = self.pending_missed.min(i32::MAX as u64) as i32;
        est.dropped = self.stats.dropped_total().min(i64::MAX as u64) as i64;
        est.step_time_ns = step_ns.min(i64::MAX as u64) as i64;
        // The node's own resets plus the core's divergence-guard restarts.
        est.resets = (self.stats.resets + self.observer.resets()).min(i32::MAX as u64) as i32;
        self.seq += 1;
        self.pending_missed = 0;
        // Sizes are fixed at construction, so encoding cannot fail.
        if est.encode_into(&mut self.out).is_ok() {
            let ok = publish(&self.out);
            if ok {
                self.stats.published += 1;
            } else {
                self.stats.publish_errors += 1;
            }
        }
    }
}

/// Subscribe `node` to `in_channel` on `lcm`: each measurement is handled
/// and its estimates published on `out_channel` of the same instance.
pub fn attach(lcm: &mut Lcm, node: &Arc<Mutex<Node>>, in_channel: &str, out_channel: &str) -> Result<SubscriptionId, LcmError> {
    let out_ch = lcm::channel(out_channel)?;
    lcm::channel(in_channel)?;
    let node = Arc::clone(node);
    lcm.subscribe(&lcm::exact_channel_regex(in_channel), move |msg, publisher| {
        let mut n = node.lock().unwrap_or_else(|p| p.into_inner());
        n.on_message(msg.data, &mut |buf| publisher.publish(&out_ch, buf).is_ok());
    })
}

/// [`Node::finish`] publishing on `lcm` (the end of a live stream).
pub fn finish_on(lcm: &Lcm, node: &Arc<Mutex<Node>>, out_channel: &str) -> Result<(), LcmError> {
    let out_ch = lcm::channel(out_channel)?;
    let mut n = node.lock().unwrap_or_else(|p| p.into_inner());
    n.finish(&mut |buf| lcm.publish(&out_ch, buf).is_ok());
    Ok(())
}
