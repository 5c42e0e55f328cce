//! The node's logic, independent of the transport: raw `measurement_t`
//! messages in, encoded `state_estimate_t` messages out. Used by the live
//! node (udpm, memq) and the offline replay alike.
//!
//! A message is dropped (counted by [`DropReason`], logged at most once a
//! second per reason, and listed with the caller's tag by
//! [`Node::drain_drops`]) when it does not decode, when its array sizes do
//! not match the model, when y or f hold non-finite numbers, or when its
//! utime does not fit the stream. utime differences are taken in 128-bit
//! integers, so no pair of utimes wraps. Every message is counted once:
//! `received = used + unstepped + dropped` ([`Stats`]).
//!
//! # Period and decimation
//!
//! The node holds the first [`PERIOD_SAMPLES`] samples and measures the
//! stream's period P from their utimes ([`measured_period`]: the median
//! of the positive intervals, refined as the mean of the regular ones, so
//! jitter, gaps and corrupt utimes do not disturb it). The grid starts at
//! the first held sample followed by two regular intervals; held samples
//! off that grid (before it, or between samples on it) are corrupt and
//! dropped (`out_of_order`).
//! Δt must be a whole multiple N·P (within 1 % of N, at most a quarter
//! period); otherwise the node refuses, naming both.
//!
//! Observer step k refers to t_k = t_0 + k·Δt, grid slot kN from the
//! stream's first sample t_0 (the grid restarts with the stream). Its
//! contact flags are the OR over its interval (t_{k−1}, t_k] (an impact
//! anywhere in the step is an impact of the step); y and f are those at
//! t_k: [`Decimate::Last`] the sample at t_k, [`Decimate::Mean`] the mean
//! of the window centred on t_k (`window` has the weights and the
//! least-squares line that keeps missing samples from moving the instant).
//! So the estimate is stamped with the utime of the sample at t_k (its grid
//! time when that sample is missing), and `mean` publishes half a step
//! later (when the window's last sample arrives), with no hidden delay.
//!
//! Each sample is placed on the grid by rounding its interval to the
//! previous one to whole periods; an interval of k ≥ 2 periods is a gap of
//! k − 1 missing samples (counted, and carried by the next estimate). A
//! step is taken when its window is complete or a later sample shows it
//! will not be; one with no sample at all is not taken. At the end of the
//! stream (and at a restart) a step is taken only when the stream reached
//! its instant t_k; the samples of a last, unfinished interval are counted
//! as `unstepped`, never stepped as a full step. A utime more than 1 s
//! earlier than the last one is a restarted stream: the observer is reset
//! and the grid restarted.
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
//! The decimation itself (windows, weights, the line, contact OR, when a
//! step is complete) is `impactobs_core::decimate`, shared with `impactobs
//! compare --daq-rate`, which models this node's sensor.
//!
//! Private children: `period` (period measurement, decimation factor),
//! `window` (copying a measurement), `summary` (drop reasons, counters,
//! the summary); this file holds the stepping loop.

mod period;
mod summary;
mod window;

pub use period::{decimation_factor, measured_period, Decimate, JITTER_FRACTION, PERIOD_SAMPLES};
pub use summary::{DropReason, Stats, DROP_REASONS};

use crate::codec::DecodeError;
use crate::lcm::{self, Lcm, LcmError, SubscriptionId};
use crate::types::{Measurement, StateEstimate};
use impactobs_core::model::Model;
use impactobs_core::observer::{Observer, ObserverConfig, Sample};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use impactobs_core::decimate::{Decimator, Window};
use summary::RateLimit;
use window::copy_measurement;

/// A utime jump back by more than this is a restarted stream (µs).
const RESTART_BACKSTEP_US: i128 = 1_000_000;

/// Drops one message can cause (its own, the held sample's, the held
/// samples' at the end of the period measurement, observer errors).
const DROPS_PER_MESSAGE: usize = 2 * PERIOD_SAMPLES + 16;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Discontinuity {
    Gap,
    Restart,
}

/// A dropped message: the caller's tag, the reason, how many samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Drop {
    /// The tag given to [`Node::on_message_tagged`] with the message.
    pub tag: u64,
    /// Why.
    pub reason: DropReason,
    /// Samples (more than 1 for an observer error of a decimated step).
    pub count: u64,
}

/// The node: decodes measurements, steps the observer, encodes estimates (module doc).
pub struct Node {
    observer: Box<dyn Observer>,
    cfg: ObserverConfig,
    dims: (usize, usize, usize),
    dt_us: f64,
    meas: Measurement,
    /// Samples (and tags) held until the period is known.
    learn: Vec<Measurement>,
    learn_tags: [u64; PERIOD_SAMPLES],
    learn_len: usize,
    period_us: f64,
    /// Samples per step; 0 while the period is not known.
    factor: u64,
    /// The steps being gathered (core's decimation).
    dec: Decimator,
    /// y then f of the step being taken.
    value: Vec<f64>,
    /// utime of the last accepted sample (order check).
    last_utime: Option<i64>,
    /// utime and grid slot of the last sample placed.
    placed: Option<i64>,
    slot: u128,
    /// Samples missing since the last estimate.
    pending_missed: u64,
    /// A sample after a gap or jump back, until the next one confirms it.
    held: Option<Discontinuity>,
    held_meas: Measurement,
    held_tag: u64,
    tag: u64,
    drops: Vec<Drop>,
    est: StateEstimate,
    out: Vec<u8>,
    seq: i64,
    stats: Stats,
    drop_log: [RateLimit; DROP_REASONS],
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
            meas: empty(),
            learn: (0..PERIOD_SAMPLES).map(|_| empty()).collect(),
            learn_tags: [0; PERIOD_SAMPLES],
            learn_len: 0,
            period_us: 0.0,
            factor: 0,
            dec: Decimator::new(decimate.into(), p, s, m),
            value: vec![0.0; p + s],
            last_utime: None,
            placed: None,
            slot: 0,
            pending_missed: 0,
            held: None,
            held_meas: empty(),
            held_tag: 0,
            tag: 0,
            drops: Vec::with_capacity(DROPS_PER_MESSAGE),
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

    /// The drops of the last call to `on_message*` or `finish`, with the
    /// tags of the messages dropped (a held message may be dropped later
    /// than it came).
    pub fn drain_drops(&mut self, mut f: impl FnMut(Drop)) {
        self.drops.drain(..).for_each(&mut f);
    }

    fn drop(&mut self, reason: DropReason, count: u64, tag: u64, detail: impl FnOnce() -> String) {
        let c = &mut self.stats.dropped[reason as usize];
        *c = c.saturating_add(count);
        let d = Drop { tag, reason, count };
        if self.drops.len() < DROPS_PER_MESSAGE {
            self.drops.push(d);
        } else if let Some(l) = self.drops.last_mut() {
            l.count = l.count.saturating_add(count);
        }
        if !self.quiet {
            self.drop_log[reason as usize].log(Instant::now(), || format!("dropped a message ({}): {}", reason.name(), detail()));
        }
    }

    /// `count` messages that never reached [`Node::on_message`]: the live
    /// node's queue was full when they arrived ([`crate::live`]). Counted
    /// as received and dropped ([`DropReason::QueueFull`]), so that
    /// `received = used + unstepped + dropped` holds for every message
    /// liblcm delivered.
    pub fn count_queue_full(&mut self, count: u64) {
        if count == 0 {
            return;
        }
        self.stats.received = self.stats.received.saturating_add(count);
        self.drops.clear();
        self.drop(DropReason::QueueFull, count, u64::MAX, || {
            format!("{} message(s) arrived while the node's queue was full (see --queue-capacity)", count)
        });
    }

    /// [`Node::on_message_tagged`] with the message's number as its tag.
    pub fn on_message(&mut self, data: &[u8], publish: &mut dyn FnMut(&[u8]) -> bool) {
        self.on_message_tagged(data, self.stats.received, publish)
    }

    /// Handle one raw message; every estimate it completes is passed to
    /// `publish` (which says whether publishing worked). `tag` names the
    /// message in [`Node::drain_drops`].
    pub fn on_message_tagged(&mut self, data: &[u8], tag: u64, publish: &mut dyn FnMut(&[u8]) -> bool) {
        self.stats.received += 1;
        self.drops.clear();
        self.tag = tag;
        if self.fatal.is_some() {
            // Not stepped: the run ends with the refusal.
            self.stats.unstepped += 1;
            return;
        }
        if let Err(e) = self.meas.decode_into(data) {
            let reason = match e {
                DecodeError::Fingerprint { .. } => DropReason::Fingerprint,
                DecodeError::Truncated { .. } => DropReason::Truncated,
                _ => DropReason::Malformed,
            };
            return self.drop(reason, 1, tag, || format!("{} ({} bytes)", e, data.len()));
        }
        let (p, s, m) = self.dims;
        let meas = &self.meas;
        if meas.y.len() != p || meas.f.len() != s || meas.contact.len() != m {
            let (a, b, c) = (meas.y.len(), meas.f.len(), meas.contact.len());
            return self.drop(DropReason::SizeMismatch, 1, tag, || {
                format!("{} outputs, {} inputs, {} contacts; the model has {}, {}, {}", a, b, c, p, s, m)
            });
        }
        if meas.y.iter().chain(&meas.f).any(|x| !x.is_finite()) {
            let t = meas.utime;
            return self.drop(DropReason::NonFinite, 1, tag, || format!("NaN or infinity in y or f at utime {}", t));
        }
        if self.factor == 0 {
            copy_measurement(&mut self.learn[self.learn_len], &self.meas);
            self.learn_tags[self.learn_len] = tag;
            self.learn_len += 1;
            if self.learn_len == PERIOD_SAMPLES {
                self.settle(publish);
            }
            return;
        }
        let m = std::mem::take(&mut self.meas);
        self.accept(&m, tag, publish);
        self.meas = m;
    }

    /// Order and discontinuity checks of a decoded sample, then placing it.
    fn accept(&mut self, m: &Measurement, tag: u64, publish: &mut dyn FnMut(&[u8]) -> bool) {
        let utime = m.utime;
        if self.held.is_some() {
            self.resolve_held(utime, publish);
        }
        if let Some(prev) = self.last_utime {
            let delta = utime as i128 - prev as i128;
            if delta < -RESTART_BACKSTEP_US {
                return self.hold(Discontinuity::Restart, m, tag);
            } else if delta <= 0 {
                return self.drop(DropReason::OutOfOrder, 1, tag, || format!("utime {} does not follow {}", utime, prev));
            } else if delta as f64 > self.period_us * (1.0 + JITTER_FRACTION) + 1.0 {
                return self.hold(Discontinuity::Gap, m, tag);
            }
        }
        self.last_utime = Some(utime);
        self.place(m, tag, publish);
    }

    /// Whether a sample after a gap or a jump back is held, waiting for
    /// the next one to confirm it.
    pub fn holding(&self) -> bool {
        self.held.is_some()
    }

    fn hold(&mut self, kind: Discontinuity, m: &Measurement, tag: u64) {
        copy_measurement(&mut self.held_meas, m);
        self.held = Some(kind);
        self.held_tag = tag;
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
            return self.drop(DropReason::OutOfOrder, 1, self.held_tag, || {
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
        self.place(&m, self.held_tag, publish);
        self.held_meas = m;
    }

    /// End of the stream: step what is still held (samples gathered for
    /// the period, a step whose instant the stream reached).
    pub fn finish(&mut self, publish: &mut dyn FnMut(&[u8]) -> bool) {
        self.drops.clear();
        if self.fatal.is_some() {
            return;
        }
        if self.factor == 0 {
            if self.learn_len > 0 {
                self.settle(publish);
            }
            if self.factor == 0 || self.fatal.is_some() {
                return;
            }
        }
        // A discontinuity no later sample contradicted stands.
        self.accept_held(publish);
        self.close_all(publish);
    }

    /// Fix the period and the decimation from the held samples, drop the
    /// leading ones that do not fit the grid, then accept the rest.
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
                self.stats.unstepped += n as u64;
                self.fatal = Some(e);
                return;
            }
        }
        self.period_us = period;
        self.dec.set_factor(self.factor);
        self.stats.period_us = period;
        self.stats.decimation = self.factor;
        let start = period::grid_start(&utimes[..n], period);
        let mut keep = [true; PERIOD_SAMPLES];
        let mut next = utimes[start];
        for j in (0..start).rev() {
            keep[j] = period::fits_before(utimes[j], next, period);
            if keep[j] {
                next = utimes[j];
            }
        }
        period::off_grid(&utimes[..n], start, period, &mut keep);
        for i in 0..n {
            let tag = self.learn_tags[i];
            if !keep[i] {
                let (t, t0) = (utimes[i], utimes[start]);
                self.drop(DropReason::OutOfOrder, 1, tag, || format!("utime {} does not fit the stream's grid (from {})", t, t0));
                continue;
            }
            let m = std::mem::take(&mut self.learn[i]);
            self.accept(&m, tag, publish);
            self.learn[i] = m;
        }
        self.learn_len = 0;
    }

    fn restart(&mut self, prev: i64, utime: i64, publish: &mut dyn FnMut(&[u8]) -> bool) {
        self.close_all(publish);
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

    /// End of the stream or a restart: take the open steps whose instant
    /// the stream reached; the samples of the others are `unstepped`.
    fn close_all(&mut self, publish: &mut dyn FnMut(&[u8]) -> bool) {
        let mut dec = std::mem::take(&mut self.dec);
        let reached = self.placed.map(|_| self.slot);
        let unstepped = dec.close_all(reached, &mut |w| self.close(w, publish));
        self.stats.unstepped += unstepped;
        self.dec = dec;
    }

    /// Put one accepted sample on the grid, into the windows it belongs
    /// to and the step it owns, and take the steps it completes.
    fn place(&mut self, m: &Measurement, _tag: u64, publish: &mut dyn FnMut(&[u8]) -> bool) {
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
            self.add_missed(gap);
            if !self.quiet {
                let prev = self.placed.unwrap_or(0);
                let t = m.utime;
                self.gap_log.log(Instant::now(), || format!("utime gap: {} samples missing between {} and {} µs", gap, prev, t));
            }
        }
        // The decimator is taken out while its steps are stepped (no allocation).
        let mut dec = std::mem::take(&mut self.dec);
        // Steps whose window ended before this slot (stamped from the last placed sample).
        dec.close_before(slot, &mut |w| self.close(w, publish));
        self.slot = slot;
        self.placed = Some(m.utime);
        dec.add(slot, m.utime, &m.y, &m.f, &m.contact, &mut |w| self.close(w, publish));
        self.dec = dec;
    }

    /// One observer step on a completed step's window, one estimate at its t_k.
    fn close(&mut self, st: &Window, publish: &mut dyn FnMut(&[u8]) -> bool) {
        let count = st.owned();
        st.value(&mut self.value);
        // The sample at t_k, or the grid time of its slot.
        let at = st.k().saturating_mul(self.factor as u128);
        let utime = st.stamp().unwrap_or_else(|| {
            let base = self.placed.unwrap_or(0) as f64;
            let t = base + (at as f64 - self.slot as f64) * self.period_us;
            t.round().clamp(i64::MIN as f64, i64::MAX as f64) as i64
        });
        let (p, _, _) = self.dims;
        let sample = Sample { y: &self.value[..p], f: &self.value[p..], contact: st.contact() };
        let t0 = Instant::now();
        let res = self.observer.step(&sample);
        let step_ns = t0.elapsed().as_nanos() as u64;
        let finite = self.observer.q_hat().iter().chain(self.observer.u_hat()).all(|x| x.is_finite());
        if res.is_ok() && finite {
            let _ = self.stats.step_ns.record(step_ns.max(1));
            self.stats.used = self.stats.used.saturating_add(count);
        } else {
            let tag = self.tag;
            self.drop(DropReason::ObserverError, count, tag, || {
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
