//! Small dense kernels for the hot paths (a few entries per matrix, where
//! plain loops beat nalgebra's dynamic-size bookkeeping and nothing may
//! allocate). A leaf module.

// `!(x > t)` on purpose: NaN must fail these checks.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Complex, DMatrix, DVector, Dyn, Schur, SymmetricEigen, SVD};

/// Iterations an SVD, a symmetric eigen-decomposition or a Schur form may
/// take per value before it is abandoned (LAPACK's dsteqr and dhseqr allow
/// 30; typical runs take 2–3). nalgebra's `svd()`, `singular_values()`,
/// `pseudo_inverse()`, `symmetric_eigen[values]()` and
/// `[complex_]eigenvalues()` have no limit, and loop forever on
/// non-finite or badly scaled data: every call site uses these instead.
pub const ITERATIONS_PER_VALUE: usize = 30;

fn max_iterations(values: usize) -> usize {
    ITERATIONS_PER_VALUE * values.max(1) + 100
}

fn check_finite(m: &DMatrix<f64>, what: &str) -> Result<(), String> {
    match m.iter().find(|x| !x.is_finite()) {
        Some(x) => Err(format!("{} of a matrix with a non-finite entry ({}): the data overflow the range of doubles", what, x)),
        None => Ok(()),
    }
}

/// The computed values must be finite too: data near the end of the
/// double range can overflow when the values are scaled back.
fn finite_result<'a>(mut values: impl Iterator<Item = &'a f64>, what: &str) -> Result<(), String> {
    match values.find(|x| !x.is_finite()) {
        Some(_) => Err(format!("{} overflow the range of doubles: the data are too large", what)),
        None => Ok(()),
    }
}

/// SVD of a non-empty finite matrix with bounded iteration
/// ([`ITERATIONS_PER_VALUE`]); an error for non-finite data, values that
/// overflow, or no convergence, never a hang.
pub fn bounded_svd(m: &DMatrix<f64>, compute_u: bool, compute_v: bool) -> Result<SVD<f64, Dyn, Dyn>, String> {
    check_finite(m, "SVD")?;
    let it = max_iterations(m.nrows().min(m.ncols()));
    let svd = SVD::try_new(m.clone(), compute_u, compute_v, f64::EPSILON, it)
        .ok_or_else(|| format!("the SVD of a {}×{} matrix did not converge in {} iterations", m.nrows(), m.ncols(), it))?;
    finite_result(svd.singular_values.iter(), "the singular values")?;
    Ok(svd)
}

/// Eigenvalues of the symmetric matrix `m` (lower triangle read), bounded
/// as [`bounded_svd`].
pub fn bounded_symmetric_eigenvalues(m: &DMatrix<f64>) -> Result<DVector<f64>, String> {
    bounded_symmetric_eigen(m).map(|e| e.eigenvalues)
}

/// Singular values (descending) of a finite matrix, bounded as [`bounded_svd`].
pub fn bounded_singular_values(m: &DMatrix<f64>) -> Result<DVector<f64>, String> {
    bounded_svd(m, false, false).map(|s| s.singular_values)
}

/// Singular values of a finite complex matrix (e.g. a transfer matrix
/// G(jω)), bounded as [`bounded_svd`].
pub fn bounded_complex_singular_values(m: &DMatrix<Complex<f64>>) -> Result<DVector<f64>, String> {
    if m.iter().any(|z| !(z.re.is_finite() && z.im.is_finite())) {
        return Err("SVD of a matrix with a non-finite entry: the data overflow the range of doubles".into());
    }
    let it = max_iterations(m.nrows().min(m.ncols()));
    let sv = SVD::try_new(m.clone(), false, false, f64::EPSILON, it)
        .map(|s| s.singular_values)
        .ok_or_else(|| format!("the SVD of a {}×{} complex matrix did not converge in {} iterations", m.nrows(), m.ncols(), it))?;
    finite_result(sv.iter(), "the singular values")?;
    Ok(sv)
}

/// Moore–Penrose pseudo-inverse (singular values at most `eps` taken as
/// zero), bounded as [`bounded_svd`].
pub fn bounded_pseudo_inverse(m: &DMatrix<f64>, eps: f64) -> Result<DMatrix<f64>, String> {
    bounded_svd(m, true, true)?.pseudo_inverse(eps.max(0.0)).map_err(|e| format!("pseudo-inverse: {}", e))
}

/// Eigenvalues and eigenvectors of the symmetric matrix `m`, bounded as
/// [`bounded_svd`].
pub fn bounded_symmetric_eigen(m: &DMatrix<f64>) -> Result<SymmetricEigen<f64, Dyn>, String> {
    check_finite(m, "eigenvalues")?;
    let it = max_iterations(m.nrows());
    let e = SymmetricEigen::try_new(m.clone(), f64::EPSILON, it)
        .ok_or_else(|| format!("the eigenvalues of a {}×{} symmetric matrix did not converge in {} iterations", m.nrows(), m.ncols(), it))?;
    finite_result(e.eigenvalues.iter(), "the eigenvalues")?;
    Ok(e)
}

/// Eigenvalues of the square matrix `m` (real Schur form by the implicit
/// double-shift QR method, at most [`ITERATIONS_PER_VALUE`] sweeps per
/// value); an error for non-finite data or no convergence.
pub fn bounded_complex_eigenvalues(m: &DMatrix<f64>) -> Result<DVector<Complex<f64>>, String> {
    check_finite(m, "eigenvalues")?;
    if m.nrows() != m.ncols() {
        return Err(format!("eigenvalues of a non-square {}×{} matrix", m.nrows(), m.ncols()));
    }
    if m.nrows() == 0 {
        return Ok(DVector::zeros(0));
    }
    let it = max_iterations(m.nrows());
    let ev = Schur::try_new(m.clone(), f64::EPSILON, it)
        .map(|s| s.complex_eigenvalues())
        .ok_or_else(|| format!("the eigenvalues of a {}×{} matrix did not converge in {} QR iterations", m.nrows(), m.ncols(), it))?;
    if ev.iter().any(|z| !(z.re.is_finite() && z.im.is_finite())) {
        return Err("the eigenvalues overflow the range of doubles: the data are too large".into());
    }
    Ok(ev)
}

/// Spectral radius max |λ| of the square matrix `m`, bounded as
/// [`bounded_complex_eigenvalues`].
pub fn bounded_spectral_radius(m: &DMatrix<f64>) -> Result<f64, String> {
    Ok(bounded_complex_eigenvalues(m)?.iter().map(|z| z.norm()).fold(0.0, f64::max))
}

/// Dot product of two equally long slices.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// out += alpha · A x for a column-major n×k matrix `a` (plain loops: the
/// matrices here are a few entries, where nalgebra's dynamic gemv costs
/// more in bookkeeping than in arithmetic).
#[inline]
pub fn mat_vec_acc(out: &mut [f64], a: &DMatrix<f64>, x: &[f64], alpha: f64) {
    let rows = a.nrows();
    debug_assert_eq!(out.len(), rows);
    debug_assert_eq!(x.len(), a.ncols());
    for (j, col) in a.as_slice().chunks_exact(rows.max(1)).enumerate() {
        let xj = alpha * x[j];
        if xj != 0.0 {
            for (o, c) in out.iter_mut().zip(col) {
                *o += c * xj;
            }
        }
    }
}

/// Solves the small SPD system S x = r in place (Cholesky on a
/// preallocated k×k block, no allocation). `s` is overwritten.
pub fn solve_spd_in_place(s: &mut DMatrix<f64>, k: usize, r: &mut [f64]) -> Result<(), String> {
    for j in 0..k {
        let mut d = s[(j, j)];
        for l in 0..j {
            d -= s[(j, l)] * s[(j, l)];
        }
        if !(d > 0.0) {
            return Err("matrix of the position projection is not positive definite".into());
        }
        let d = d.sqrt();
        s[(j, j)] = d;
        for i in j + 1..k {
            let mut v = s[(i, j)];
            for l in 0..j {
                v -= s[(i, l)] * s[(j, l)];
            }
            s[(i, j)] = v / d;
        }
    }
    for i in 0..k {
        let mut v = r[i];
        for l in 0..i {
            v -= s[(i, l)] * r[l];
        }
        r[i] = v / s[(i, i)];
    }
    for i in (0..k).rev() {
        let mut v = r[i];
        for l in i + 1..k {
            v -= s[(l, i)] * r[l];
        }
        r[i] = v / s[(i, i)];
    }
    Ok(())
}

/// Solves the k×k system `a x = b` (a row-major) in place by Gaussian
/// elimination with partial pivoting; x overwrites b. Returns false if a
/// pivot is negligible (the normalised matrix is numerically singular).
pub fn solve_dense_in_place(a: &mut [f64], b: &mut [f64], k: usize) -> bool {
    let scale = a.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    if scale == 0.0 {
        return false;
    }
    for c in 0..k {
        let (mut p, mut best) = (c, a[c * k + c].abs());
        for r in c + 1..k {
            if a[r * k + c].abs() > best {
                p = r;
                best = a[r * k + c].abs();
            }
        }
        if !(best > 1e-12 * scale) {
            return false;
        }
        if p != c {
            for j in 0..k {
                a.swap(c * k + j, p * k + j);
            }
            b.swap(c, p);
        }
        let piv = a[c * k + c];
        for r in c + 1..k {
            let f = a[r * k + c] / piv;
            if f != 0.0 {
                for j in c..k {
                    a[r * k + j] -= f * a[c * k + j];
                }
                b[r] -= f * b[c];
            }
        }
    }
    for c in (0..k).rev() {
        let mut acc = b[c];
        for j in c + 1..k {
            acc -= a[c * k + j] * b[j];
        }
        b[c] = acc / a[c * k + c];
    }
    true
}

