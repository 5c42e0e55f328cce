//! The check every returned solution passes (w = M z + q, z >= 0, w >= 0,
//! z ⟂ w to a scale-relative tolerance), and the problem normalisation.

use super::types::{Residual, VERIFY_TOL};
use nalgebra::{Dim, Matrix, RawStorage, RawStorageMut, U1};

/// Sets w = M z + q from the data and checks w >= −tol and
/// |z_i w_i| <= tol·max z, tol = 1e-9·(max|q| + max|M|·Σz); on
/// success clamps the tiny negative w_i to 0.
///
/// Evaluated on the problem scaled by powers of two, a = 2^⌈log2 max|M|⌉
/// and b = 2^⌈log2 max|q|⌉: ŵ = (M/a) ẑ + q/b with ẑ = z·a/b, w = b·ŵ.
/// Power-of-two scaling is exact, so this is the direct M z + q bit for
/// bit, except that data near the ends of the double range (e.g. all
/// entries 1e308) can no longer overflow in the sums or the tolerance.
pub(super) fn verify<R, C, S, RQ, SQ, RZ, SZ, RW, SW>(
    m: &Matrix<f64, R, C, S>,
    q: &Matrix<f64, RQ, U1, SQ>,
    z: &Matrix<f64, RZ, U1, SZ>,
    w: &mut Matrix<f64, RW, U1, SW>,
    scale: &Scale,
    zh: &mut [f64],
) -> Result<(), Residual>
where
    R: Dim,
    C: Dim,
    S: RawStorage<f64, R, C>,
    RQ: Dim,
    SQ: RawStorage<f64, RQ, U1>,
    RZ: Dim,
    SZ: RawStorage<f64, RZ, U1>,
    RW: Dim,
    SW: RawStorageMut<f64, RW, U1>,
{
    let n = m.nrows();
    let Scale { m_max, q_max } = *scale;
    if !(0..n).all(|j| z[j].is_finite() && z[j] >= 0.0) {
        return Err(Residual { min_w: f64::NAN, max_zw: f64::NAN, tol: f64::NAN, out_of_range: true });
    }
    let ea = pow2_exponent(m_max);
    let eb = pow2_exponent(q_max);
    // 2^-ea and 2^-eb are doubles (possibly subnormal, still exact).
    let (fa, fb, b) = (times_pow2(1.0, -ea), times_pow2(1.0, -eb), times_pow2(1.0, eb));
    let zh = &mut zh[..n];
    let mut zh_max = 0.0f64;
    let mut zh_sum = 0.0f64;
    for (j, v) in zh.iter_mut().enumerate() {
        *v = times_pow2(z[j], ea - eb);
        zh_max = zh_max.max(*v);
        zh_sum += *v;
    }
    let tol = VERIFY_TOL * (q_max * fb + m_max * fa * zh_sum);
    let mut min_w = f64::INFINITY;
    let mut max_zw = 0.0f64;
    let mut out_of_range = !zh_sum.is_finite();
    for i in 0..n {
        let mut acc = q[i] * fb;
        for (j, &v) in zh.iter().enumerate() {
            acc += (m[(i, j)] * fa) * v;
        }
        min_w = min_w.min(acc);
        max_zw = max_zw.max((zh[i] * acc).abs());
        w[i] = acc * b;
        out_of_range |= !w[i].is_finite() || !acc.is_finite();
    }
    if out_of_range || !(tol.is_finite() && min_w >= -tol && max_zw <= tol * zh_max.max(f64::MIN_POSITIVE)) {
        return Err(Residual { min_w, max_zw, tol, out_of_range });
    }
    for i in 0..n {
        if w[i] < 0.0 {
            w[i] = 0.0;
        }
    }
    Ok(())
}

/// e with 2^e >= x > 2^(e−1) for finite x > 0 (0 for x = 0), clamped to
/// the normal exponent range.
fn pow2_exponent(x: f64) -> i32 {
    if !(x > 0.0) || !x.is_finite() {
        return 0;
    }
    let e = x.log2().ceil() as i32;
    // log2 may round across a power of two; settle it exactly.
    let e = if times_pow2(1.0, e) < x { e + 1 } else if times_pow2(1.0, e - 1) >= x { e - 1 } else { e };
    e.clamp(-1022, 1023)
}

/// x·2^e, exact unless the result leaves the double range (steps of at
/// most 2^±1000 so that no intermediate over- or underflows first).
fn times_pow2(mut x: f64, mut e: i32) -> f64 {
    while e > 1000 {
        x *= 2f64.powi(1000);
        e -= 1000;
    }
    while e < -1000 {
        x *= 2f64.powi(-1000);
        e += 1000;
    }
    x * 2f64.powi(e)
}

/// Largest |M_ij| and |q_i| of one problem, found once per solve (with
/// the finiteness check) and used by Lemke, the enumeration and [`verify`].
#[derive(Clone, Copy, Debug)]
pub(super) struct Scale {
    pub m_max: f64,
    pub q_max: f64,
}

impl Scale {
    /// Normalisation (α, β) of the tableau, so that its entries are of
    /// order one (z scales by β/α, w by β); 1 for an all-zero M or q.
    pub fn alpha_beta(&self) -> (f64, f64) {
        (if self.m_max > 0.0 { self.m_max } else { 1.0 }, if self.q_max > 0.0 { self.q_max } else { 1.0 })
    }
}
