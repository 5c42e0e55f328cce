//! Numbers in messages: the workspace's one formatter,
//! [`impactobs_core::num`] (a few significant digits, never hundreds of
//! decimals: `format!("{}", 1e300)` writes 301 digits).

pub use impactobs_core::num;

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
