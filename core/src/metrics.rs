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
    assert!(n >= 1, "window length must be at least 1");
    let mut out = Vec::with_capacity(error_norms.len());
    let mut sum = 0.0;
    // Kahan-compensated running sum, so long runs do not drift.
    let mut comp = 0.0;
    let add = |sum: &mut f64, comp: &mut f64, x: f64| {
        let y = x - *comp;
        let t = *sum + y;
        *comp = (t - *sum) - y;
        *sum = t;
    };
    for (j, &e) in error_norms.iter().enumerate() {
        add(&mut sum, &mut comp, e);
        if j >= n {
            add(&mut sum, &mut comp, -error_norms[j - n]);
        }
        let count = (j + 1).min(n);
        out.push(sum / count as f64);
    }
    out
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
