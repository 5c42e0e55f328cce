//! The stream's sampling period, measured from utime, and the decimation
//! factor N = Δt / period (one observer step per N samples); the rules are
//! in the parent module's "Period and decimation".

/// What one observer step sees of its N samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Decimate {
    /// Mean of y and f over the samples.
    #[default]
    Mean,
    /// y and f of the last sample.
    Last,
}

impl Decimate {
    /// Name as on the command line (`--decimate`).
    pub fn name(self) -> &'static str {
        match self {
            Decimate::Mean => "mean",
            Decimate::Last => "last",
        }
    }
}

/// Samples whose utime intervals give the stream's period.
pub const PERIOD_SAMPLES: usize = 9;

/// At most this many samples per observer step.
const MAX_DECIMATION: f64 = 1e9;

/// The stream's period (µs) from increasing utimes (module doc).
pub fn measured_period(utimes: &[i64]) -> Option<f64> {
    let mut d = [0i128; PERIOD_SAMPLES];
    let k = utimes.len().saturating_sub(1).min(PERIOD_SAMPLES);
    if k == 0 {
        return None;
    }
    for i in 0..k {
        d[i] = utimes[i + 1] as i128 - utimes[i] as i128;
    }
    let d = &mut d[..k];
    d.sort_unstable();
    let med = d[(k - 1) / 2] as f64;
    let tol = 1.0 + 0.01 * med;
    let (sum, n) = d.iter().map(|&x| x as f64).filter(|x| (x - med).abs() <= tol).fold((0.0, 0.0), |(s, n), x| (s + x, n + 1.0));
    Some(sum / n)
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
        format!("--dt must be at least the period ({:e} s)", period_us / 1e6)
    } else if n > MAX_DECIMATION {
        format!("--dt may be at most {:e} periods", MAX_DECIMATION)
    } else {
        let lo = ratio.floor().max(1.0);
        format!("--dt must be a whole multiple of it, e.g. {:e} or {:e} s", lo * period_us / 1e6, (lo + 1.0) * period_us / 1e6)
    };
    Err(format!(
        "the measurement period (from utime) is {} µs = {:e} s, and --dt {:e} s is {:.4} periods: {}",
        period_us,
        period_us / 1e6,
        dt,
        ratio,
        hint
    ))
}
