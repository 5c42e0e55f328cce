//! Numbers in messages: a few significant digits, never hundreds of
//! decimals (`format!("{}", 1e300)` writes 301 digits).

/// `x` with at most 6 significant digits: plain between 1e-3 and 1e6,
/// otherwise in `{:e}` form (e.g. `5e-5`, `1e300`, `49.5`, `NaN`).
pub fn num(x: f64) -> String {
    if !x.is_finite() {
        return format!("{}", x);
    }
    // Round to 6 significant digits first, then print the shortest form.
    let r: f64 = format!("{:.5e}", x).parse().unwrap_or(x);
    let a = r.abs();
    if r == 0.0 || (1e-3..1e6).contains(&a) {
        format!("{}", r)
    } else {
        format!("{:e}", r)
    }
}

#[cfg(test)]
mod tests {
    use super::num;

    #[test]
    fn few_digits() {
        assert_eq!(num(1e300), "1e300");
        assert_eq!(num(5e-5), "5e-5");
        assert_eq!(num(49.523809523809526), "49.5238");
        assert_eq!(num(1e-3), "0.001");
        assert_eq!(num(20.0), "20");
        assert_eq!(num(-5e-324), "-5e-324");
        assert_eq!(num(f64::NAN), "NaN");
        assert!(num(f64::MAX).len() < 16);
    }
}
