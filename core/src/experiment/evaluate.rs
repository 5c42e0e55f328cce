//! One observer run along a sample stream with its errors accumulated on the
//! way: (7.6)–(7.7) over the whole run and after the transient, aligned by
//! the observer's estimate offset, with no trajectory kept (memory and time
//! per step do not depend on the duration; a step allocates nothing).

use crate::metrics::RunningError;
use crate::metrics::ErrorSummary;
use crate::observer::{Observer, Sample};

/// One estimate with the truth at the instant it refers to.
pub struct Evaluated<'a> {
    /// Sample index j of the estimate's instant t_j = j·dt.
    pub j: usize,
    /// t_j (s).
    pub t: f64,
    /// True q(t_j), u(t_j).
    pub q: &'a [f64],
    /// True u(t_j).
    pub u: &'a [f64],
    /// The estimate of q(t_j).
    pub q_hat: &'a [f64],
    /// The estimate of u(t_j).
    pub u_hat: &'a [f64],
    /// Whether t_j is on the evaluation grid (it then counts in the metrics).
    pub on_grid: bool,
}

/// The two windows of the metrics.
struct Accumulators {
    dt: f64,
    grid: usize,
    transient_end: f64,
    whole: RunningError,
    after: RunningError,
}

impl Accumulators {
    fn add(&mut self, e: &Evaluated) {
        if !e.on_grid {
            return;
        }
        self.whole.add(e.q, e.q_hat, e.u, e.u_hat);
        if e.j as f64 * self.dt >= self.transient_end - 0.5 * self.dt {
            self.after.add(e.q, e.q_hat, e.u, e.u_hat);
        }
    }
}

/// An observer stepped one sample at a time, its estimates compared with
/// the truth at the instants they refer to (`estimate_offset` steps from
/// the newest sample, either sign).
pub struct StreamingRun {
    obs: Box<dyn Observer>,
    n: usize,
    off: i64,
    /// Truth states (q, u) of the last `slots` samples, by k mod slots.
    truth: Vec<f64>,
    /// Estimates made ahead of their truth (positive offsets), by j mod slots.
    ahead: Vec<f64>,
    ahead_valid: Vec<bool>,
    slots: usize,
    acc: Accumulators,
    failure: Option<String>,
}

impl StreamingRun {
    /// Runs `obs` (n DOF) on a stream of period `obs.dt()`; the metrics count
    /// the instants t_j with j a multiple of `grid` (e.g. the 1 ms grid of a
    /// 0.1 ms stream: 10), the after-transient ones those with t_j >=
    /// `transient_end`.
    pub fn new(obs: Box<dyn Observer>, n: usize, grid: usize, transient_end: f64) -> StreamingRun {
        let off = obs.estimate_offset() as i64;
        let slots = off.unsigned_abs() as usize + 2;
        let dt = obs.dt();
        let mut run = StreamingRun {
            n,
            off,
            truth: vec![0.0; slots * 2 * n],
            ahead: vec![0.0; slots * 2 * n],
            ahead_valid: vec![false; slots],
            slots,
            acc: Accumulators { dt, grid: grid.max(1), transient_end, whole: RunningError::default(), after: RunningError::default() },
            failure: None,
            obs,
        };
        if off > 0 {
            // A predictor's estimate before the first sample is its initial one, for t_0.
            run.ahead[..n].copy_from_slice(run.obs.q_hat());
            run.ahead[n..2 * n].copy_from_slice(run.obs.u_hat());
            run.ahead_valid[0] = true;
        }
        run
    }

    /// Feeds sample k (taken at t) with the true state (q, u) at t; `hook`
    /// sees every estimate that meets its truth. After a failure (an error
    /// of the observer or a non-finite estimate) the observer is no longer
    /// stepped and [`StreamingRun::failure`] says why.
    pub fn step(&mut self, k: usize, t: f64, q: &[f64], u: &[f64], sample: &Sample, hook: &mut dyn FnMut(&Evaluated)) {
        if self.failure.is_some() {
            return;
        }
        let (n, slot) = (self.n, k % self.slots);
        self.truth[slot * 2 * n..slot * 2 * n + n].copy_from_slice(q);
        self.truth[slot * 2 * n + n..(slot + 1) * 2 * n].copy_from_slice(u);
        if self.off > 0 && self.ahead_valid[slot] {
            self.ahead_valid[slot] = false;
            let (tq, tu) = self.truth[slot * 2 * n..(slot + 1) * 2 * n].split_at(n);
            let (eq, eu) = self.ahead[slot * 2 * n..(slot + 1) * 2 * n].split_at(n);
            let e = Evaluated { j: k, t, q: tq, u: tu, q_hat: eq, u_hat: eu, on_grid: k % self.acc.grid == 0 };
            self.acc.add(&e);
            hook(&e);
        }
        if let Err(e) = self.obs.step(sample) {
            self.failure = Some(format!("{} at t = {} s", e, crate::model::num(t)));
            return;
        }
        if !self.obs.q_hat().iter().chain(self.obs.u_hat()).all(|x| x.is_finite()) {
            self.failure = Some(format!("estimate non-finite at t = {} s", crate::model::num(t)));
            return;
        }
        let j = k as i64 + self.off;
        if j < 0 {
            return;
        }
        let (j, js) = (j as usize, j as usize % self.slots);
        if self.off > 0 {
            self.ahead[js * 2 * n..js * 2 * n + n].copy_from_slice(self.obs.q_hat());
            self.ahead[js * 2 * n + n..(js + 1) * 2 * n].copy_from_slice(self.obs.u_hat());
            self.ahead_valid[js] = true;
        } else {
            let (tq, tu) = self.truth[js * 2 * n..(js + 1) * 2 * n].split_at(n);
            let t_j = t - (k - j) as f64 * self.acc.dt;
            let e = Evaluated { j, t: t_j, q: tq, u: tu, q_hat: self.obs.q_hat(), u_hat: self.obs.u_hat(), on_grid: j % self.acc.grid == 0 };
            self.acc.add(&e);
            hook(&e);
        }
    }

    /// (7.6)–(7.7) over every grid instant that has an estimate.
    pub fn summary(&self) -> ErrorSummary {
        self.acc.whole.summary()
    }
    /// The same over t >= `transient_end`, relative to that window's maximum.
    pub fn summary_after_transient(&self) -> ErrorSummary {
        self.acc.after.summary()
    }
    /// Instants counted in [`StreamingRun::summary`] and after the transient.
    pub fn counts(&self) -> (u64, u64) {
        (self.acc.whole.count(), self.acc.after.count())
    }
    /// Why the run stopped early, if it did.
    pub fn failure(&self) -> Option<&str> {
        self.failure.as_deref()
    }
    /// The observer.
    pub fn observer(&self) -> &dyn Observer {
        self.obs.as_ref()
    }
}
