//! What a node run counts and reports: the drop reasons, the counters and
//! step-time histogram with their summary (text and JSON), and the rate
//! limit of the log lines.

use super::period::Decimate;
use crate::numfmt::num;
use hdrhistogram::Histogram;
use std::fmt::Write as _;
use std::time::Instant;

/// How many [`DropReason`]s there are.
pub const DROP_REASONS: usize = 8;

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
    /// The samples of an observer step that failed or left a non-finite
    /// estimate (the observer was reset).
    ObserverError,
    /// The live node's own queue was full (`--queue-capacity` messages
    /// waiting): the message was counted and dropped on arrival.
    QueueFull,
}

impl DropReason {
    /// Every reason, in the order of [`Stats::dropped`].
    pub const ALL: [DropReason; DROP_REASONS] = [
        DropReason::Fingerprint,
        DropReason::Truncated,
        DropReason::Malformed,
        DropReason::SizeMismatch,
        DropReason::NonFinite,
        DropReason::OutOfOrder,
        DropReason::ObserverError,
        DropReason::QueueFull,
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
            DropReason::QueueFull => "queue_full",
        }
    }
}

/// Counters of one node run.
#[derive(Clone, Debug)]
pub struct Stats {
    /// Messages received.
    pub received: u64,
    /// Estimates published.
    pub published: u64,
    /// Samples of observer steps that were taken.
    pub used: u64,
    /// Samples never stepped: those of a last interval the stream did not
    /// finish (at its end or a restart), and all of them when the stream
    /// was refused.
    pub unstepped: u64,
    /// Dropped messages by [`DropReason`] (index `reason as usize`).
    pub dropped: [u64; DROP_REASONS],
    /// utime gaps seen and samples missing in them (saturating).
    pub gaps: u64,
    /// Samples missing in the gaps (saturating).
    pub missed: u64,
    /// Stream restarts (utime jumped back by more than 1 s).
    pub restarts: u64,
    /// Observer resets (restarts and observer errors).
    pub resets: u64,
    /// Estimates whose publishing failed.
    pub publish_errors: u64,
    /// The stream's period measured from utime (µs; 0 until known).
    pub period_us: f64,
    /// Samples per observer step (0 until the period is known).
    pub decimation: u64,
    /// What one step sees of its samples.
    pub decimate: Decimate,
    /// Observer step wall time (ns).
    pub step_ns: Histogram<u64>,
}

impl Stats {
    pub(super) fn new(decimate: Decimate) -> Stats {
        Stats {
            received: 0,
            published: 0,
            used: 0,
            unstepped: 0,
            dropped: [0; DROP_REASONS],
            gaps: 0,
            missed: 0,
            restarts: 0,
            resets: 0,
            publish_errors: 0,
            period_us: 0.0,
            decimation: 0,
            decimate,
            // 1 ns .. 10 s, 3 significant digits; records never allocate.
            step_ns: Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("valid histogram bounds"),
        }
    }

    /// Messages dropped for `r`.
    pub fn dropped(&self, r: DropReason) -> u64 {
        self.dropped[r as usize]
    }

    /// Messages dropped for any reason (saturating).
    pub fn dropped_total(&self) -> u64 {
        self.dropped.iter().fold(0u64, |a, b| a.saturating_add(*b))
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
            "used": self.used,
            "unstepped": self.unstepped,
            "dropped": dropped,
            "dropped_total": self.dropped_total(),
            "gaps": self.gaps,
            "missed_samples": self.missed,
            "restarts": self.restarts,
            "resets": self.resets,
            "publish_errors": self.publish_errors,
            "period_us": if self.decimation > 0 { serde_json::json!(self.period_us) } else { serde_json::Value::Null },
            "decimation": self.decimation,
            "decimate": self.decimate.name(),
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

    /// Nothing lost: no message dropped, no sample missing in a utime
    /// gap, no stream restart, no failed publish (as a replay's
    /// `complete`; the live node exits with status 1 otherwise).
    pub fn complete(&self) -> bool {
        self.losses().is_empty()
    }

    /// What was lost, in one sentence (empty when nothing was).
    pub fn losses(&self) -> String {
        let mut v = Vec::new();
        if self.dropped_total() > 0 {
            let by: Vec<String> =
                DropReason::ALL.iter().filter(|r| self.dropped(**r) > 0).map(|r| format!("{} {}", r.name(), self.dropped(*r))).collect();
            v.push(format!("{} message(s) dropped ({})", self.dropped_total(), by.join(", ")));
        }
        if self.missed > 0 {
            v.push(format!("{} sample(s) missing in utime gaps", self.missed));
        }
        if self.restarts > 0 {
            v.push(format!("{} stream restart(s) (utime went back)", self.restarts));
        }
        if self.publish_errors > 0 {
            v.push(format!("{} estimate(s) could not be published", self.publish_errors));
        }
        v.join("; ")
    }

    /// Human-readable summary (several lines).
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "received {} (used {}, unstepped {}, dropped {}), published {}",
            self.received,
            self.used,
            self.unstepped,
            self.dropped_total(),
            self.published
        );
        let by: Vec<String> = DropReason::ALL
            .iter()
            .filter(|r| self.dropped(**r) > 0)
            .map(|r| format!("{} {}", r.name(), self.dropped(*r)))
            .collect();
        if !by.is_empty() {
            let _ = writeln!(s, "dropped by reason: {}", by.join(", "));
        }
        if self.decimation > 0 {
            let _ = writeln!(
                s,
                "measurement period {} µs (from utime), {} sample(s) per observer step ({})",
                num(self.period_us),
                self.decimation,
                self.decimate.name()
            );
        } else {
            let _ = writeln!(s, "measurement period unknown (fewer than 2 samples)");
        }
        let _ = writeln!(
            s,
            "utime gaps {} ({} samples missing), stream restarts {}, observer resets {}, publish errors {}",
            self.gaps, self.missed, self.restarts, self.resets, self.publish_errors
        );
        if !self.step_ns.is_empty() {
            let _ = writeln!(
                s,
                "observer steps {}, step time: p50 {} ns, p90 {} ns, p99 {} ns, p99.9 {} ns, max {} ns",
                self.step_ns.len(),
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
pub(super) struct RateLimit {
    last: Option<Instant>,
    suppressed: u64,
}

impl RateLimit {
    pub(super) const fn new() -> RateLimit {
        RateLimit { last: None, suppressed: 0 }
    }

    pub(super) fn log(&mut self, now: Instant, line: impl FnOnce() -> String) {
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
