//! Small dense kernels for the hot paths (a few entries per matrix, where
//! plain loops beat nalgebra's dynamic-size bookkeeping and nothing may
//! allocate). A leaf module.

// `!(x > t)` on purpose: NaN must fail these checks.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{DMatrix, DVector, Dyn, SymmetricEigen, SVD};

/// Iterations an SVD or a symmetric eigen-decomposition may take per
/// value before it is abandoned (LAPACK's dsteqr allows 30; typical runs
/// take 2–3). nalgebra's `svd()` and `symmetric_eigenvalues()` have no
/// limit, and loop forever on non-finite data.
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

/// SVD of a non-empty finite matrix with bounded iteration
/// ([`ITERATIONS_PER_VALUE`]); an error for non-finite data or no
/// convergence, never a hang.
pub fn bounded_svd(m: &DMatrix<f64>, compute_u: bool, compute_v: bool) -> Result<SVD<f64, Dyn, Dyn>, String> {
    check_finite(m, "SVD")?;
    SVD::try_new(m.clone(), compute_u, compute_v, f64::EPSILON, max_iterations(m.nrows().min(m.ncols())))
        .ok_or_else(|| format!("the SVD of a {}×{} matrix did not converge in {} iterations", m.nrows(), m.ncols(), max_iterations(m.nrows().min(m.ncols()))))
}

/// Eigenvalues of the symmetric matrix `m` (lower triangle read), bounded
/// as [`bounded_svd`].
pub fn bounded_symmetric_eigenvalues(m: &DMatrix<f64>) -> Result<DVector<f64>, String> {
    check_finite(m, "eigenvalues")?;
    SymmetricEigen::try_new(m.clone(), f64::EPSILON, max_iterations(m.nrows()))
        .map(|e| e.eigenvalues)
        .ok_or_else(|| format!("the eigenvalues of a {}×{} symmetric matrix did not converge", m.nrows(), m.ncols()))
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

