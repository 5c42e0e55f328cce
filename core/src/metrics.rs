//! Performance measures of §7.4: mean estimation error norms (7.6), the
//! same relative to the largest true norm (7.7) and over a moving window
//! (7.8).
//!
//! The seed writes the means as (1/N) Σ_{k=0}^{N}; we read them as the
//! mean over the samples actually summed (the text calls them "mean
//! estimation error norms"), which differs from the literal formula only
//! by the factor (N+1)/N.
//!
//! Trajectories are given as one slice per sample (each of length n).

/// Euclidean norm of the difference of two equally long vectors.
#[inline]
pub fn error_norm(truth: &[f64], estimate: &[f64]) -> f64 {
    debug_assert_eq!(truth.len(), estimate.len());
    truth.iter().zip(estimate).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt()
}

/// Euclidean norm ‖x‖ = √(xᵀx).
#[inline]
pub fn norm(x: &[f64]) -> f64 {
    x.iter().map(|a| a * a).sum::<f64>().sqrt()
}

/// Mean estimation error norm (7.6): mean over k of ‖x_k − x̂_k‖.
/// Returns 0 for empty input. Panics if the two trajectories differ in
/// length (a programming error, not bad data).
pub fn mean_error_norm<T: AsRef<[f64]>, E: AsRef<[f64]>>(truth: &[T], estimate: &[E]) -> f64 {
    assert_eq!(truth.len(), estimate.len(), "truth and estimate need the same number of samples");
    if truth.is_empty() {
        return 0.0;
    }
    let sum: f64 = truth.iter().zip(estimate).map(|(t, e)| error_norm(t.as_ref(), e.as_ref())).sum();
    sum / truth.len() as f64
}

/// Largest norm max_k ‖x_k‖ of a trajectory (the denominator of (7.7)).
pub fn max_norm<T: AsRef<[f64]>>(truth: &[T]) -> f64 {
    truth.iter().map(|t| norm(t.as_ref())).fold(0.0, f64::max)
}

/// Relative mean error norm (7.7): (7.6) divided by max_k ‖x_k‖ of the
/// true (measured) trajectory. NaN if the truth is identically zero.
pub fn relative_mean_error_norm<T: AsRef<[f64]>, E: AsRef<[f64]>>(truth: &[T], estimate: &[E]) -> f64 {
    let m = max_norm(truth);
    if m > 0.0 {
        mean_error_norm(truth, estimate) / m
    } else {
        f64::NAN
    }
}

/// Moving-window mean error norm (7.8) of a sequence of error norms
/// e_k = ‖x̃_k‖: entry j is the mean of e over the trailing window
/// [j − n + 1, j]; the first n − 1 entries (incomplete windows) average
/// over the samples available so far. `n` must be at least 1.
pub fn moving_window_mean(error_norms: &[f64], n: usize) -> Vec<f64> {
    let mut w = MovingWindowMean::new(n);
    error_norms.iter().map(|&e| w.push(e)).collect()
}

/// (7.8) one sample at a time: [`moving_window_mean`] without the whole
/// sequence in memory (the window's n values only).
#[derive(Clone, Debug)]
pub struct MovingWindowMean {
    ring: Vec<f64>,
    pos: usize,
    count: usize,
    sum: f64,
    // Kahan compensation, so long runs do not drift.
    comp: f64,
}

impl MovingWindowMean {
    /// A window of `n` >= 1 samples (panics on 0: a programming error).
    pub fn new(n: usize) -> MovingWindowMean {
        assert!(n >= 1, "window length must be at least 1");
        MovingWindowMean { ring: vec![0.0; n], pos: 0, count: 0, sum: 0.0, comp: 0.0 }
    }

    fn add(&mut self, x: f64) {
        let y = x - self.comp;
        let t = self.sum + y;
        self.comp = (t - self.sum) - y;
        self.sum = t;
    }

    /// Adds e_j and returns the mean over the trailing window ending at j.
    pub fn push(&mut self, e: f64) -> f64 {
        let n = self.ring.len();
        self.add(e);
        if self.count >= n {
            let old = self.ring[self.pos];
            self.add(-old);
        }
        self.ring[self.pos] = e;
        self.pos = (self.pos + 1) % n;
        self.count += 1;
        self.sum / self.count.min(n) as f64
    }
}

/// Error norms ‖x_k − x̂_k‖ for each sample (input of (7.8)).
pub fn error_norms<T: AsRef<[f64]>, E: AsRef<[f64]>>(truth: &[T], estimate: &[E]) -> Vec<f64> {
    assert_eq!(truth.len(), estimate.len(), "truth and estimate need the same number of samples");
    truth.iter().zip(estimate).map(|(t, e)| error_norm(t.as_ref(), e.as_ref())).collect()
}

/// The four numbers of one Table 7.2 column.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorSummary {
    /// e_q (7.6), in the unit of q.
    pub e_q: f64,
    /// e_u (7.6), in the unit of u.
    pub e_u: f64,
    /// e_q^rel (7.7), a fraction.
    pub e_q_rel: f64,
    /// e_u^rel (7.7), a fraction.
    pub e_u_rel: f64,
}

impl ErrorSummary {
    /// (7.6) and (7.7) for positions and velocities.
    pub fn new<T, E, V, F>(q: &[T], q_hat: &[E], u: &[V], u_hat: &[F]) -> ErrorSummary
    where
        T: AsRef<[f64]>,
        E: AsRef<[f64]>,
        V: AsRef<[f64]>,
        F: AsRef<[f64]>,
    {
        ErrorSummary {
            e_q: mean_error_norm(q, q_hat),
            e_u: mean_error_norm(u, u_hat),
            e_q_rel: relative_mean_error_norm(q, q_hat),
            e_u_rel: relative_mean_error_norm(u, u_hat),
        }
    }
}

/// Start of the after-transient window (s): the observers start from a
/// zero estimate and the initial kick of §7.5 sets (7.7)'s denominator, so
/// `compare` also reports (7.6)–(7.7) over t >= this, with that window's
/// own maximum.
pub const TRANSIENT_END: f64 = 1.0;

/// (7.6)–(7.7) accumulated one sample at a time (no trajectory kept): the
/// same sums, in the same order, as [`ErrorSummary::new`] over the samples
/// added.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunningError {
    sum_q: f64,
    sum_u: f64,
    max_q: f64,
    max_u: f64,
    count: u64,
}

impl RunningError {
    /// Adds one sample: truth (q, u) and estimate (q̂, û).
    #[inline]
    pub fn add(&mut self, q: &[f64], q_hat: &[f64], u: &[f64], u_hat: &[f64]) {
        self.sum_q += error_norm(q, q_hat);
        self.sum_u += error_norm(u, u_hat);
        self.max_q = self.max_q.max(norm(q));
        self.max_u = self.max_u.max(norm(u));
        self.count += 1;
    }

    /// Number of samples added.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// (7.6) and (7.7) over the samples added (means 0 and relative values
    /// NaN when there are none, as [`ErrorSummary::new`]).
    pub fn summary(&self) -> ErrorSummary {
        let mean = |s: f64| if self.count == 0 { 0.0 } else { s / self.count as f64 };
        let rel = |s: f64, m: f64| if m > 0.0 { mean(s) / m } else { f64::NAN };
        ErrorSummary {
            e_q: mean(self.sum_q),
            e_u: mean(self.sum_u),
            e_q_rel: rel(self.sum_q, self.max_q),
            e_u_rel: rel(self.sum_u, self.max_u),
        }
    }
}
