//! Numerical rank, pseudo-inverse and the P-matrix test (all relative
//! tolerances: the §6.5 window matrices are badly conditioned).

use crate::linalg::{bounded_svd, bounded_symmetric_eigenvalues};
use nalgebra::DMatrix;

/// Largest matrix order for which the P-matrix test enumerates all
/// 2^k − 1 principal minors (4095 small LU factorisations).
pub const P_MATRIX_EXACT_MAX: usize = 12;

/// A principal minor counts as zero when |det| ≤ this times Hadamard's
/// bound (product of the submatrix's row norms), which makes the sign
/// decision invariant to row scaling; §6.5's minors are ≥ 1e-4 of it.
pub const MINOR_RTOL: f64 = 1e-10;

/// Rank/pseudo-inverse threshold: σ ≤ max(rows, cols)·ε·σ_max counts as 0.
pub fn rank_tolerance(rows: usize, cols: usize, sigma_max: f64) -> f64 {
    rows.max(cols) as f64 * f64::EPSILON * sigma_max
}

/// Singular values (descending) of `m`; empty for an empty matrix. Bounded
/// iteration (the crate-private `linalg::bounded_svd`): an error for non-finite
/// data or no convergence, never a hang (issue 22 item 11).
pub fn singular_values(m: &DMatrix<f64>) -> Result<Vec<f64>, String> {
    if m.is_empty() {
        return Ok(Vec::new());
    }
    let mut s: Vec<f64> = bounded_svd(m, false, false)?.singular_values.iter().copied().collect();
    s.sort_by(|a, b| b.total_cmp(a));
    Ok(s)
}

/// Numerical rank with the relative tolerance of [`rank_tolerance`].
pub fn numerical_rank(m: &DMatrix<f64>) -> Result<usize, String> {
    let s = singular_values(m)?;
    let Some(&smax) = s.first() else { return Ok(0) };
    let tol = rank_tolerance(m.nrows(), m.ncols(), smax);
    Ok(s.iter().filter(|&&x| x > tol).count())
}

/// Moore–Penrose pseudo-inverse via SVD, singular values below
/// [`rank_tolerance`] treated as zero (the left inverse O† of (6.23) when
/// O has full column rank). Errors as [`singular_values`].
pub fn pseudo_inverse(m: &DMatrix<f64>) -> Result<DMatrix<f64>, String> {
    Ok(svd_summary(m)?.2)
}

/// Singular values (descending), numerical rank and pseudo-inverse of `m`
/// from one SVD.
pub fn svd_summary(m: &DMatrix<f64>) -> Result<(Vec<f64>, usize, DMatrix<f64>), String> {
    if m.is_empty() {
        return Ok((Vec::new(), 0, DMatrix::zeros(m.ncols(), m.nrows())));
    }
    let svd = bounded_svd(m, true, true)?;
    let mut s: Vec<f64> = svd.singular_values.iter().copied().collect();
    s.sort_by(|a, b| b.total_cmp(a));
    let tol = rank_tolerance(m.nrows(), m.ncols(), s[0]);
    let rank = s.iter().filter(|&&x| x > tol).count();
    let pinv = svd.pseudo_inverse(tol.max(f64::MIN_POSITIVE)).map_err(|e| e.to_string())?;
    Ok((s, rank, pinv))
}

/// Outcome of the P-matrix test (all principal minors strictly positive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PMatrixTest {
    /// Every principal minor is positive (exact test), or the symmetric
    /// part is positive definite (sufficient test for large sizes).
    Yes,
    /// Some principal minor is negative (a non-positive diagonal entry
    /// counts as one).
    No,
    /// Large matrix whose symmetric part is not positive definite, or a
    /// minor that is zero to working precision: the sign cannot be decided.
    Undetermined,
}

/// P-matrix test with the smallest relative principal minor seen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PMatrixReport {
    /// Outcome of the test.
    pub result: PMatrixTest,
    /// min over principal minors of det / Hadamard bound (in [−1, 1]);
    /// NaN when the sufficient test was used.
    pub min_relative_minor: f64,
    /// True if all 2^k − 1 minors were examined.
    pub exact: bool,
}

/// Is `m` a P-matrix? For k ≤ [`P_MATRIX_EXACT_MAX`] all principal minors
/// are computed by LU with partial pivoting and compared with Hadamard's
/// bound ([`MINOR_RTOL`]). Larger matrices get the necessary test
/// (positive diagonal) and the sufficient one (symmetric part positive
/// definite, checked relative to its norm); if neither decides, the answer
/// is `Undetermined`.
pub fn p_matrix_test(m: &DMatrix<f64>) -> PMatrixReport {
    let k = m.nrows();
    assert_eq!(k, m.ncols(), "P-matrix test needs a square matrix");
    if k == 0 {
        return PMatrixReport { result: PMatrixTest::Yes, min_relative_minor: 1.0, exact: true };
    }
    if m.iter().any(|x| !x.is_finite()) {
        return PMatrixReport { result: PMatrixTest::Undetermined, min_relative_minor: f64::NAN, exact: false };
    }
    if k > P_MATRIX_EXACT_MAX {
        if (0..k).any(|i| m[(i, i)] <= 0.0) {
            return PMatrixReport { result: PMatrixTest::No, min_relative_minor: f64::NAN, exact: false };
        }
        let sym = (m + m.transpose()) * 0.5;
        let Ok(eig) = bounded_symmetric_eigenvalues(&sym) else {
            return PMatrixReport { result: PMatrixTest::Undetermined, min_relative_minor: f64::NAN, exact: false };
        };
        let norm = eig.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        let result = if eig.min() > MINOR_RTOL * norm { PMatrixTest::Yes } else { PMatrixTest::Undetermined };
        return PMatrixReport { result, min_relative_minor: f64::NAN, exact: false };
    }
    let mut min_rel = f64::INFINITY;
    let mut any_zero = false;
    let mut idx = Vec::with_capacity(k);
    for mask in 1u32..(1u32 << k) {
        idx.clear();
        idx.extend((0..k).filter(|i| mask & (1 << i) != 0));
        let r = idx.len();
        let sub = DMatrix::from_fn(r, r, |i, j| m[(idx[i], idx[j])]);
        let hadamard: f64 = (0..r).map(|i| sub.row(i).norm()).product();
        let rel = if hadamard > 0.0 { sub.determinant() / hadamard } else { 0.0 };
        min_rel = min_rel.min(rel);
        if rel < -MINOR_RTOL {
            return PMatrixReport { result: PMatrixTest::No, min_relative_minor: min_rel, exact: true };
        }
        if rel <= MINOR_RTOL {
            any_zero = true;
        }
    }
    let result = if any_zero { PMatrixTest::Undetermined } else { PMatrixTest::Yes };
    PMatrixReport { result, min_relative_minor: min_rel, exact: true }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn p_matrix_small_cases() {
        // Non-symmetric P-matrix whose symmetric part is indefinite.
        let a = DMatrix::from_row_slice(2, 2, &[1.0, -3.0, 0.0, 1.0]);
        assert_eq!(p_matrix_test(&a).result, PMatrixTest::Yes);
        // Positive diagonal, negative 2×2 minor.
        let b = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert_eq!(p_matrix_test(&b).result, PMatrixTest::No);
        // Scale does not matter: 1e-30 times a P-matrix is one.
        assert_eq!(p_matrix_test(&(a * 1e-30)).result, PMatrixTest::Yes);
        let sing = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert_eq!(p_matrix_test(&sing).result, PMatrixTest::Undetermined);
    }

    #[test]
    fn large_p_matrix_uses_sufficient_test() {
        let k = P_MATRIX_EXACT_MAX + 2;
        let spd = DMatrix::from_fn(k, k, |i, j| if i == j { 2.0 } else if i.abs_diff(j) == 1 { -1.0 } else { 0.0 });
        let r = p_matrix_test(&spd);
        assert_eq!(r.result, PMatrixTest::Yes);
        assert!(!r.exact);
        let mut neg = spd.clone();
        neg[(3, 3)] = -1.0;
        assert_eq!(p_matrix_test(&neg).result, PMatrixTest::No);
    }

    #[test]
    fn pseudo_inverse_is_left_inverse() {
        let o = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1e-8, 1.0, 1.0]);
        let pinv = pseudo_inverse(&o).unwrap();
        let id = &pinv * &o;
        assert!((id - DMatrix::<f64>::identity(2, 2)).amax() < 1e-6);
        assert_eq!(numerical_rank(&o), Ok(2));
        let rank1 = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 4.0]);
        assert_eq!(numerical_rank(&rank1), Ok(1));
    }

    /// Issue 22 item 11: nalgebra's unbounded SVD never returned on these
    /// (an overflowed deadbeat window); now each is a prompt error.
    #[test]
    fn non_finite_or_huge_data_end_promptly() {
        let t0 = std::time::Instant::now();
        for bad in [f64::INFINITY, f64::NAN, f64::NEG_INFINITY] {
            let m = DMatrix::from_row_slice(3, 2, &[1.0, bad, 0.0, 1.0, 2.0, 3.0]);
            let e = singular_values(&m).unwrap_err();
            assert!(e.contains("non-finite"), "{e}");
            assert!(pseudo_inverse(&m).is_err() && numerical_rank(&m).is_err());
        }
        // Finite but at the top of the range: nalgebra scales by the
        // largest entry, so the values come out right.
        let big = DMatrix::from_row_slice(2, 2, &[1e300, 0.0, 0.0, -2e299]);
        let s = singular_values(&big).unwrap();
        assert!((s[0] / 1e300 - 1.0).abs() < 1e-15 && (s[1] / 2e299 - 1.0).abs() < 1e-15, "{s:?}");
        assert!(t0.elapsed() < std::time::Duration::from_secs(5));
    }
}
