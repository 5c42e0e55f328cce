//! The stream's sampling period, measured from utime, and the decimation
//! factor N = Δt / period (one observer step per N samples); the rules are
//! in the parent module's "Period and decimation".

use crate::numfmt::num;

/// What one observer step sees of its N samples (the command-line face of
/// `impactobs_core::decimate::Decimate`, which has the math).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Decimate {
    /// y and f at the step's instant t_k: the least-squares line through
    /// the samples of the window centred on t_k, evaluated at t_k (with
    /// every sample present: their trapezoidal mean).
    #[default]
    Mean,
    /// y and f of the sample at t_k (the last of the step's interval).
    Last,
}

impl Decimate {
    /// Name as on the command line (`--decimate`).
    pub fn name(self) -> &'static str {
        impactobs_core::decimate::Decimate::from(self).name()
    }
}

/// The command line's name for the core's decimation (which does the math).
impl From<Decimate> for impactobs_core::decimate::Decimate {
    fn from(d: Decimate) -> Self {
        match d {
            Decimate::Mean => impactobs_core::decimate::Decimate::Mean,
            Decimate::Last => impactobs_core::decimate::Decimate::Last,
        }
    }
}

/// Samples whose utime intervals give the stream's period (held until then).
pub const PERIOD_SAMPLES: usize = 64;

/// An interval within this fraction of the median is a regular one (the
/// rest are gaps or corrupt utimes): utime jitter up to ±35 % / 2 of the
/// period is tolerated (±8 µs at 20 kHz, ±170 µs at 1 kHz).
pub const JITTER_FRACTION: f64 = 0.35;

/// At most this many samples per observer step.
const MAX_DECIMATION: f64 = 1e9;

fn differences(utimes: &[i64], d: &mut [i128; PERIOD_SAMPLES]) -> usize {
    let k = utimes.len().saturating_sub(1).min(PERIOD_SAMPLES);
    for i in 0..k {
        d[i] = utimes[i + 1] as i128 - utimes[i] as i128;
    }
    k
}

/// The stream's period (µs) from the utimes of samples in arrival order,
/// some of which may be corrupt (module doc of the parent): the median of
/// the positive intervals, refined as the mean of the intervals within
/// [`JITTER_FRACTION`] of it (consecutive ones telescope, so this is the
/// slope over long runs and jitter averages out).
pub fn measured_period(utimes: &[i64]) -> Option<f64> {
    let mut d = [0i128; PERIOD_SAMPLES];
    let k = differences(utimes, &mut d);
    let mut pos = [0i128; PERIOD_SAMPLES];
    let mut np = 0;
    for &x in d[..k].iter().filter(|&&x| x > 0) {
        pos[np] = x;
        np += 1;
    }
    if np == 0 {
        return None;
    }
    let pos = &mut pos[..np];
    pos.sort_unstable();
    let med = pos[(np - 1) / 2] as f64;
    let tol = JITTER_FRACTION * med + 1.0;
    let (sum, n) =
        d[..k].iter().map(|&x| x as f64).filter(|x| (x - med).abs() <= tol).fold((0.0, 0.0), |(s, n), x| (s + x, n + 1.0));
    Some(if n > 0.0 { sum / n } else { med })
}

/// Whether the interval `d` (µs) is one regular period `p` (with jitter).
pub fn regular(d: i128, p: f64) -> bool {
    (d as f64 - p).abs() <= JITTER_FRACTION * p + 1.0
}

/// Index of the first held sample whose two following intervals are
/// regular (the stream's grid starts there), or 0 when none is.
pub fn grid_start(utimes: &[i64], p: f64) -> usize {
    let mut d = [0i128; PERIOD_SAMPLES];
    let k = differences(utimes, &mut d);
    (0..k.saturating_sub(1)).find(|&i| regular(d[i], p) && regular(d[i + 1], p)).unwrap_or(0)
}

/// Whether a held sample `t` before the grid start fits the grid ahead of
/// it, whose next kept sample is at `next`: earlier, by a whole number
/// (at most [`PERIOD_SAMPLES`]) of periods `p`. Anything else is a corrupt
/// utime.
pub fn fits_before(t: i64, next: i64, p: f64) -> bool {
    let d = next as i128 - t as i128;
    if d <= 0 {
        return false;
    }
    let k = (d as f64 / p).round();
    (1.0..=PERIOD_SAMPLES as f64).contains(&k) && (d as f64 - k * p).abs() <= JITTER_FRACTION * p + 1.0
}

/// Longest run of held samples judged corrupt by [`off_grid`]; a longer
/// one is left to the node's discontinuity checks (a real restart).
const CORRUPT_RUN: usize = 3;

/// Marks in `keep` the held samples after `start` that are off the grid
/// of `utimes[start]` (period `p`): not on a whole period, or out of the
/// longest run of increasing grid slots (the consistent majority). Only
/// runs of at most [`CORRUPT_RUN`] samples followed by one back on the
/// grid are marked; with a longer run nothing is.
pub fn off_grid(utimes: &[i64], start: usize, p: f64, keep: &mut [bool; PERIOD_SAMPLES]) {
    let n = utimes.len();
    let mut slot = [i128::MIN; PERIOD_SAMPLES];
    for i in start..n {
        let d = (utimes[i] as i128 - utimes[start] as i128) as f64;
        let k = (d / p).round();
        if k >= 0.0 && (d - k * p).abs() <= JITTER_FRACTION * p + 1.0 {
            slot[i] = k as i128;
        }
    }
    // Longest strictly increasing slot sequence through `start`.
    let (mut len, mut from) = ([0usize; PERIOD_SAMPLES], [usize::MAX; PERIOD_SAMPLES]);
    len[start] = 1;
    for i in start + 1..n {
        if slot[i] == i128::MIN {
            continue;
        }
        for j in start..i {
            if len[j] > 0 && slot[j] < slot[i] && len[j] + 1 > len[i] {
                len[i] = len[j] + 1;
                from[i] = j;
            }
        }
    }
    let Some(mut i) = (start..n).max_by_key(|&i| (len[i], i)) else { return };
    let mut on = [false; PERIOD_SAMPLES];
    loop {
        on[i] = true;
        if from[i] == usize::MAX {
            break;
        }
        i = from[i];
    }
    let mut run = 0;
    for o in &on[start..n] {
        run = if *o { 0 } else { run + 1 };
        if run > CORRUPT_RUN {
            return;
        }
    }
    // A run at the end has no sample back on the grid after it: that
    // decision is the node's (it may be a real restart).
    let end = (start..n).rev().find(|&i| on[i]).map_or(n, |i| i + 1);
    for i in start..end {
        keep[i] = on[i];
    }
}

/// Samples per observer step for period `period_us` (µs) and step `dt`
/// (s), or the refusal naming both.
pub fn decimation_factor(period_us: f64, dt: f64) -> Result<u64, String> {
    let ratio = dt * 1e6 / period_us;
    let n = ratio.round();
    if (1.0..=MAX_DECIMATION).contains(&n) && (ratio - n).abs() <= (0.01 * n).min(0.25) {
        return Ok(n as u64);
    }
    let hint = if n < 1.0 {
        format!("--dt must be at least the period ({} s)", num(period_us / 1e6))
    } else if n > MAX_DECIMATION {
        format!("--dt may be at most {} periods", num(MAX_DECIMATION))
    } else {
        let lo = ratio.floor().max(1.0);
        format!("--dt must be a whole multiple of it, e.g. {} or {} s", num(lo * period_us / 1e6), num((lo + 1.0) * period_us / 1e6))
    };
    let periods = if ratio.abs() < 1e6 { format!("{:.4}", ratio) } else { num(ratio) };
    Err(format!(
        "the measurement period (from utime) is {} µs = {} s, and --dt {} s is {} periods: {}",
        num(period_us),
        num(period_us / 1e6),
        num(dt),
        periods,
        hint
    ))
}
