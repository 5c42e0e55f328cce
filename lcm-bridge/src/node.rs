//! The node's logic, independent of the transport: one raw
//! `measurement_t` in, at most one encoded `state_estimate_t` out. Used by
//! the live node (udpm, memq) and the offline replay (file provider).
//!
//! A message is dropped (counted by [`DropReason`], logged at most once a
//! second per reason) when it does not decode, when its array sizes do
//! not match the model, when y or f hold non-finite numbers, when its
//! utime does not increase, or when the observer rejects it. Gaps in utime
//! larger than 1.5 Δt are reported as missing samples; the observer then
//! steps once on the sample that arrived (it has no data for the gap), and
//! the estimate says how many samples were missing. A utime more than 1 s
//! earlier than the last one is taken as a restarted stream: the observer
//! is reset to its initial estimate.
//!
//! Per message (after the first) nothing is allocated: the measurement is
//! decoded into reused vectors and the estimate encoded into a reused buffer.

use crate::codec::DecodeError;
use crate::lcm::{self, Lcm, LcmError, SubscriptionId};
use crate::types::{Measurement, StateEstimate};
use hdrhistogram::Histogram;
use impactobs_core::model::Model;
use impactobs_core::observer::{Observer, ObserverConfig, Sample};
use std::fmt::Write as _;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Why a message was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DropReason {
    /// Not a measurement_t (first 8 bytes).
    Fingerprint,
    /// Shorter than its own fields say.
    Truncated,
    /// Negative array length or bytes after the end.
    Malformed,
    /// Array sizes differ from the model's (outputs, inputs, constraints).
    SizeMismatch,
    /// NaN or infinity in y or f.
    NonFinite,
    /// utime not later than the previous measurement's.
    OutOfOrder,
    /// The observer's step failed (e.g. an LCP without solution).
    ObserverError,
}

impl DropReason {
    pub const ALL: [DropReason; 7] = [
        DropReason::Fingerprint,
        DropReason::Truncated,
        DropReason::Malformed,
        DropReason::SizeMismatch,
        DropReason::NonFinite,
        DropReason::OutOfOrder,
        DropReason::ObserverError,
    ];

    /// Name used in logs and in the JSON summary.
    pub fn name(self) -> &'static str {
        match self {
            DropReason::Fingerprint => "fingerprint",
            DropReason::Truncated => "truncated",
            DropReason::Malformed => "malformed",
            DropReason::SizeMismatch => "size_mismatch",
            DropReason::NonFinite => "non_finite",
            DropReason::OutOfOrder => "out_of_order",
            DropReason::ObserverError => "observer_error",
        }
    }
}

/// Counters of one node run.
#[derive(Clone, Debug)]
pub struct Stats {
    pub received: u64,
    pub published: u64,
    pub dropped: [u64; 7],
    /// utime gaps seen and samples missing in them.
    pub gaps: u64,
    pub missed: u64,
    /// Stream restarts (utime jumped back by more than 1 s).
    pub restarts: u64,
    pub publish_errors: u64,
    /// Observer step wall time (ns).
    pub step_ns: Histogram<u64>,
}

impl Stats {
    fn new() -> Stats {
        Stats {
            received: 0,
            published: 0,
            dropped: [0; 7],
            gaps: 0,
            missed: 0,
            restarts: 0,
            publish_errors: 0,
            // 1 ns .. 10 s, 3 significant digits; records never allocate.
            step_ns: Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("valid histogram bounds"),
        }
    }

    pub fn dropped(&self, r: DropReason) -> u64 {
        self.dropped[r as usize]
    }

    pub fn dropped_total(&self) -> u64 {
        self.dropped.iter().sum()
    }

    /// Step-time percentile in ns (0 when nothing was stepped).
    pub fn step_percentile(&self, q: f64) -> u64 {
        if self.step_ns.is_empty() {
            0
        } else {
            self.step_ns.value_at_quantile(q)
        }
    }

    /// The summary as one JSON object.
    pub fn to_json(&self) -> serde_json::Value {
        let dropped: serde_json::Map<String, serde_json::Value> =
            DropReason::ALL.iter().map(|r| (r.name().to_string(), self.dropped(*r).into())).collect();
        serde_json::json!({
            "received": self.received,
            "published": self.published,
            "dropped": dropped,
            "dropped_total": self.dropped_total(),
            "gaps": self.gaps,
            "missed_samples": self.missed,
            "restarts": self.restarts,
            "publish_errors": self.publish_errors,
            "step_time_ns": {
                "count": self.step_ns.len(),
                "p50": self.step_percentile(0.5),
                "p90": self.step_percentile(0.9),
                "p99": self.step_percentile(0.99),
                "p999": self.step_percentile(0.999),
                "max": if self.step_ns.is_empty() { 0 } else { self.step_ns.max() },
            },
        })
    }

    /// Human-readable summary (several lines).
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "received {}, published {}, dropped {}", self.received, self.published, self.dropped_total());
        let by: Vec<String> = DropReason::ALL
            .iter()
            .filter(|r| self.dropped(**r) > 0)
            .map(|r| format!("{} {}", r.name(), self.dropped(*r)))
            .collect();
        if !by.is_empty() {
            let _ = writeln!(s, "dropped by reason: {}", by.join(", "));
        }
        let _ = writeln!(
            s,
            "utime gaps {} ({} samples missing), stream restarts {}, publish errors {}",
            self.gaps, self.missed, self.restarts, self.publish_errors
        );
        if !self.step_ns.is_empty() {
            let _ = writeln!(
                s,
                "observer step time: p50 {} ns, p90 {} ns, p99 {} ns, p99.9 {} ns, max {} ns",
                self.step_percentile(0.5),
                self.step_percentile(0.9),
                self.step_percentile(0.99),
                self.step_percentile(0.999),
                self.step_ns.max()
            );
        }
        s
    }
}

/// At most one line per second per kind; counts what it held back.
struct RateLimit {
    last: Option<Instant>,
    suppressed: u64,
}

impl RateLimit {
    const fn new() -> RateLimit {
        RateLimit { last: None, suppressed: 0 }
    }

    fn log(&mut self, now: Instant, line: impl FnOnce() -> String) {
        if self.last.is_some_and(|t| now.duration_since(t).as_secs_f64() < 1.0) {
            self.suppressed += 1;
            return;
        }
        let more = if self.suppressed > 0 { format!(" ({} more since the last report)", self.suppressed) } else { String::new() };
        eprintln!("impactobs-lcm: {}{}", line(), more);
        self.last = Some(now);
        self.suppressed = 0;
    }
}

/// A utime jump back by more than this is a restarted stream (µs).
const RESTART_BACKSTEP_US: i64 = 1_000_000;

pub struct Node {
    observer: Box<dyn Observer>,
    cfg: ObserverConfig,
    dims: (usize, usize, usize),
    dt_us: f64,
    meas: Measurement,
    est: StateEstimate,
    out: Vec<u8>,
    last_utime: Option<i64>,
    seq: i64,
    stats: Stats,
    drop_log: [RateLimit; 7],
    gap_log: RateLimit,
    quiet: bool,
}

impl Node {
    pub fn new(model: &Model, cfg: &ObserverConfig) -> Result<Node, String> {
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
        let meas = Measurement { y: Vec::with_capacity(p), f: Vec::with_capacity(s), contact: Vec::with_capacity(m), ..Default::default() };
        let out = Vec::with_capacity(est.encoded_size());
        Ok(Node {
            observer,
            cfg: cfg.clone(),
            dims: (p, s, m),
            dt_us: cfg.dt * 1e6,
            meas,
            est,
            out,
            last_utime: None,
            seq: 0,
            stats: Stats::new(),
            drop_log: std::array::from_fn(|_| RateLimit::new()),
            gap_log: RateLimit::new(),
            quiet: false,
        })
    }

    /// No log lines (the counters still count).
    pub fn set_quiet(&mut self, quiet: bool) {
        self.quiet = quiet;
    }

    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// The observer's current estimate (q̂, û).
    pub fn estimate(&self) -> (&[f64], &[f64]) {
        (self.observer.q_hat(), self.observer.u_hat())
    }

    fn drop(&mut self, reason: DropReason, detail: impl FnOnce() -> String) -> Option<&[u8]> {
        self.stats.dropped[reason as usize] += 1;
        if !self.quiet {
            self.drop_log[reason as usize].log(Instant::now(), || format!("dropped a message ({}): {}", reason.name(), detail()));
        }
        None
    }

    /// Handle one raw message. Returns the encoded estimate to publish.
    pub fn on_message(&mut self, data: &[u8]) -> Option<&[u8]> {
        self.stats.received += 1;
        if let Err(e) = self.meas.decode_into(data) {
            let reason = match e {
                DecodeError::Fingerprint { .. } => DropReason::Fingerprint,
                DecodeError::Truncated { .. } => DropReason::Truncated,
                _ => DropReason::Malformed,
            };
            return self.drop(reason, || format!("{} ({} bytes)", e, data.len()));
        }
        let (p, s, m) = self.dims;
        let meas = &self.meas;
        if meas.y.len() != p || meas.f.len() != s || meas.contact.len() != m {
            let (a, b, c) = (meas.y.len(), meas.f.len(), meas.contact.len());
            return self.drop(DropReason::SizeMismatch, || {
                format!("{} outputs, {} inputs, {} contacts; the model has {}, {}, {}", a, b, c, p, s, m)
            });
        }
        if meas.y.iter().chain(&meas.f).any(|x| !x.is_finite()) {
            let t = meas.utime;
            return self.drop(DropReason::NonFinite, || format!("NaN or infinity in y or f at utime {}", t));
        }
        let utime = meas.utime;
        let mut missed = 0i64;
        if let Some(prev) = self.last_utime {
            let delta = utime - prev;
            if delta < -RESTART_BACKSTEP_US {
                self.stats.restarts += 1;
                if !self.quiet {
                    eprintln!("impactobs-lcm: utime went back from {} to {}: stream restarted, observer reset", prev, utime);
                }
                self.observer.reset(&self.cfg.q0_hat, &self.cfg.u0_hat);
            } else if delta <= 0 {
                return self.drop(DropReason::OutOfOrder, || format!("utime {} does not follow {}", utime, prev));
            } else if delta as f64 > 1.5 * self.dt_us {
                missed = ((delta as f64 / self.dt_us).round() as i64 - 1).max(1);
                self.stats.gaps += 1;
                self.stats.missed += missed as u64;
                if !self.quiet {
                    self.gap_log.log(Instant::now(), || {
                        format!("utime gap: {} samples missing between {} and {} µs", missed, prev, utime)
                    });
                }
            }
        }
        let sample = Sample { y: &self.meas.y, f: &self.meas.f, contact: &self.meas.contact };
        let t0 = Instant::now();
        let res = self.observer.step(&sample);
        let step_ns = t0.elapsed().as_nanos() as u64;
        if let Err(e) = res {
            return self.drop(DropReason::ObserverError, || e.to_string());
        }
        let _ = self.stats.step_ns.record(step_ns.max(1));
        self.last_utime = Some(utime);
        let est = &mut self.est;
        est.utime = utime;
        est.q.copy_from_slice(self.observer.q_hat());
        est.u.copy_from_slice(self.observer.u_hat());
        est.estimate_offset = self.observer.estimate_offset() as i8;
        est.seq = self.seq;
        est.missed = missed.min(i32::MAX as i64) as i32;
        est.dropped = self.stats.dropped_total() as i64;
        est.step_time_ns = step_ns as i64;
        self.seq += 1;
        // Sizes are fixed at construction, so encoding cannot fail.
        est.encode_into(&mut self.out).ok()?;
        Some(&self.out)
    }

    /// Count a successful or failed publish of the last estimate.
    pub fn published(&mut self, ok: bool) {
        if ok {
            self.stats.published += 1;
        } else {
            self.stats.publish_errors += 1;
        }
    }
}

/// Subscribe `node` to `in_channel` on `lcm`: each measurement is stepped
/// and its estimate published on `out_channel` — on `output` if given
/// (replay into a log), else on the instance that received it.
pub fn attach(
    lcm: &mut Lcm,
    node: &Arc<Mutex<Node>>,
    in_channel: &str,
    out_channel: &str,
    output: Option<Lcm>,
) -> Result<SubscriptionId, LcmError> {
    let out_ch = lcm::channel(out_channel)?;
    lcm::channel(in_channel)?;
    let node = Arc::clone(node);
    lcm.subscribe(&lcm::exact_channel_regex(in_channel), move |msg, publisher| {
        let mut n = node.lock().unwrap_or_else(|p| p.into_inner());
        let ok = n.on_message(msg.data).map(|buf| match &output {
            Some(out) => out.publish(&out_ch, buf).is_ok(),
            None => publisher.publish(&out_ch, buf).is_ok(),
        });
        if let Some(ok) = ok {
            n.published(ok);
        }
    })
}
