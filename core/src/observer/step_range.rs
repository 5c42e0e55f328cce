//! The one range of observer steps Δt that every front end accepts (the
//! CLI's `design` and `fmu`, the LCM node): checked where the flag is
//! parsed, before any model is discretised or gain designed. `design`
//! narrows it further by the model's own time scales
//! (impactobs_design::model_dt_range); the LCM node by the 1 µs
//! resolution of utime.

use crate::model::num;

/// Shortest observer step (s): 0.1 µs, a 10 MHz sampling rate (the seed's
/// rig samples at 20 kHz, Δt = 5e-5 s).
pub const DT_MIN: f64 = 1e-7;
/// Longest observer step (s): no impact oscillator is observed at fewer
/// than one sample per 100 s.
pub const DT_MAX: f64 = 100.0;

/// Refuses a Δt given by `flag` (e.g. "--dt") outside [`DT_MIN`, `DT_MAX`]
/// with a short message naming the flag and the range (numbers in the
/// shared 6-digit format; no value is printed when it is not finite).
pub fn check_dt(flag: &str, dt: f64) -> Result<(), String> {
    let range = format!("{} s to {} s (DT_MIN, DT_MAX)", num(DT_MIN), num(DT_MAX));
    if !dt.is_finite() {
        return Err(format!("{} must be a positive number of seconds, {}", flag, range));
    }
    if dt <= 0.0 {
        return Err(format!("{} must be a positive number of seconds, got {}; the range is {}", flag, num(dt), range));
    }
    if !(DT_MIN..=DT_MAX).contains(&dt) {
        return Err(format!("{} {} s is outside the observer step range {}", flag, num(dt), range));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_range_and_its_messages() {
        for dt in [DT_MIN, 5e-5, 1e-3, DT_MAX] {
            assert_eq!(check_dt("--dt", dt), Ok(()));
        }
        for dt in [1e300, 1e9, 100.5, 9.9e-8, 1e-310, 5e-324, 0.0, -1.0, -1e300, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let e = check_dt("--dt", dt).unwrap_err();
            assert!(e.starts_with("--dt ") && e.contains("1e-7 s to 100 s (DT_MIN, DT_MAX)"), "{}: {}", dt, e);
            assert!(!e.contains("NaN") && !e.contains("inf"), "{}", e);
            assert!(e.split(|c: char| !c.is_ascii_digit()).all(|d| d.len() <= 6), "{}", e);
        }
        assert!(check_dt("--dt", 1e300).unwrap_err().contains("--dt 1e300 s is outside"));
    }
}
