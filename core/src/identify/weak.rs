//! The smoothing differentiator: a weak (modulating-function) form of the
//! equations of motion.
//!
//! With a smooth kernel φ that vanishes with its first derivatives at ±T,
//! ∫φ(τ) q̈(t+τ)dτ = ∫φ''(τ) q(t+τ)dτ and ∫φ(τ) q̇(t+τ)dτ = −∫φ'(τ) q(t+τ)dτ
//! exactly (integration by parts). So filtering M q̈ + D q̇ + K q = B f with φ
//! needs positions only, and the filtered velocity and acceleration are
//! the exact derivatives of the filtered position: no differentiator bias,
//! whatever the width T, which can therefore be wide enough to average the
//! position noise away (noise on the filtered acceleration falls as T^−5/2).

/// φ(τ) = (1 − (τ/T)²)⁴ on [−T, T] and its derivatives, as sample weights
/// (normalised so that the position weights sum to 1).
#[derive(Clone, Debug)]
pub struct Kernel {
    /// Half-width in samples (T = half·Δt).
    pub half: usize,
    /// Weights of φ: smoothed position.
    pub w0: Vec<f64>,
    /// Weights of −φ': smoothed velocity.
    pub w1: Vec<f64>,
    /// Weights of φ'': smoothed acceleration.
    pub w2: Vec<f64>,
}

impl Kernel {
    /// The kernel with half-width `half` samples of period `dt`.
    pub fn new(half: usize, dt: f64) -> Kernel {
        let t = half as f64 * dt;
        let len = 2 * half + 1;
        let (mut w0, mut w1, mut w2) = (vec![0.0; len], vec![0.0; len], vec![0.0; len]);
        for j in 0..len {
            let x = (j as f64 - half as f64) / half as f64;
            let s = 1.0 - x * x;
            w0[j] = s.powi(4);
            w1[j] = 8.0 * x * s.powi(3) / t;
            w2[j] = -8.0 * s * s * (1.0 - 7.0 * x * x) / (t * t);
        }
        let norm: f64 = w0.iter().sum();
        for w in [&mut w0, &mut w1, &mut w2] {
            w.iter_mut().for_each(|v| *v /= norm);
        }
        Kernel { half, w0, w1, w2 }
    }

    /// Σ_j w_j x[c − half + j]: the filtered value centred at sample c
    /// (half ≤ c < len − half).
    pub fn apply(&self, w: &[f64], x: &[f64], c: usize) -> f64 {
        w.iter().zip(&x[c - self.half..=c + self.half]).map(|(a, b)| a * b).sum()
    }
}

/// `clear[c]`: no `bad` sample within `half` of c (false near the ends).
pub fn window_clear(bad: &[bool], half: usize) -> Vec<bool> {
    let n = bad.len();
    let mut prefix = vec![0usize; n + 1];
    for k in 0..n {
        prefix[k + 1] = prefix[k] + bad[k] as usize;
    }
    (0..n).map(|c| c >= half && c + half < n && prefix[c + half + 1] == prefix[c - half]).collect()
}

/// Marks runs of `small` at least `min_run` long (a stuck block, as
/// opposed to a velocity passing through zero).
pub fn long_runs(small: &[bool], min_run: usize) -> Vec<bool> {
    let mut out = vec![false; small.len()];
    let mut k = 0;
    while k < small.len() {
        if small[k] {
            let start = k;
            while k < small.len() && small[k] {
                k += 1;
            }
            if k - start >= min_run {
                out[start..k].iter_mut().for_each(|b| *b = true);
            }
        } else {
            k += 1;
        }
    }
    out
}

/// Position noise level from second differences (robust: median based):
/// for white noise of deviation σ, Δ²q has deviation √6 σ.
pub fn noise_level(q: &[f64]) -> f64 {
    if q.len() < 3 {
        return 0.0;
    }
    let mut d: Vec<f64> = q.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]).abs()).collect();
    let mid = d.len() / 2;
    let med = *d.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1;
    med / 0.6745 / 6f64.sqrt()
}
