//! [`LcpSolver::solve`]: checks, the exact fast paths (q >= 0, n = 1,
//! diagonal M), then Lemke with the enumeration fallback.

use super::types::{LcpError, LcpInfo, LcpMethod, LcpSolver, LemkeFailure, Residual, ENUMERATION_MAX_DIM};
use super::verify::Scale;
use nalgebra::{DMatrix, DVector, Dim, Matrix, RawStorage, RawStorageMut, U1};

impl LcpSolver {
    /// Allocates the tableau and work vectors for dimension `n`.
    pub fn new(n: usize) -> Self {
        let stride = 2 * n + 2;
        LcpSolver {
            n,
            stride,
            tab: vec![0.0; n * stride],
            basis: vec![0; n],
            cand: Vec::with_capacity(n),
            prow: vec![0.0; stride],
            nz: Vec::with_capacity(stride),
            xb: vec![0.0; n],
            resid: vec![0.0; n],
            sub: vec![0.0; if n <= ENUMERATION_MAX_DIM { n * n } else { 0 }],
            sub_rhs: vec![0.0; if n <= ENUMERATION_MAX_DIM { n } else { 0 }],
            max_pivots: 10_000 + 100 * n,
            last_pivots: 0,
            fast_paths: true,
            out_of_range_seen: false,
        }
    }

    /// Problem dimension n this solver was built for.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Maximum number of Lemke pivots before giving up (default
    /// 10 000 + 100 n; lexicographic Lemke cannot cycle, so this only
    /// bounds the work on hard problems such as Murty's 2^n examples).
    pub fn pivot_limit(&self) -> usize {
        self.max_pivots
    }

    /// Caps the number of Lemke pivots per solve.
    pub fn set_pivot_limit(&mut self, limit: usize) {
        self.max_pivots = limit.max(1);
    }

    /// Enables (default) or disables the scalar and diagonal fast paths,
    /// e.g. to cross-check them against Lemke. The q >= 0 exit stays.
    pub fn set_fast_paths(&mut self, on: bool) {
        self.fast_paths = on;
    }

    /// Solves w = M z + q, 0 <= z ⟂ w >= 0, writing z and w (length n).
    /// Allocates nothing on success. On error z and w are unspecified.
    ///
    /// Returned solutions satisfy z >= 0 exactly, w = M z + q (recomputed
    /// from the data, then tiny negative rounding clamped to 0) and
    /// complementarity to within a tolerance relative to the problem scale.
    pub fn solve<R, C, S, RQ, SQ, RZ, SZ, RW, SW>(
        &mut self,
        m: &Matrix<f64, R, C, S>,
        q: &Matrix<f64, RQ, U1, SQ>,
        z: &mut Matrix<f64, RZ, U1, SZ>,
        w: &mut Matrix<f64, RW, U1, SW>,
    ) -> Result<LcpInfo, LcpError>
    where
        R: Dim,
        C: Dim,
        S: RawStorage<f64, R, C>,
        RQ: Dim,
        SQ: RawStorage<f64, RQ, U1>,
        RZ: Dim,
        SZ: RawStorageMut<f64, RZ, U1>,
        RW: Dim,
        SW: RawStorageMut<f64, RW, U1>,
    {
        let n = self.n;
        check_dim("M", m.shape(), (n, n))?;
        check_dim("q", q.shape(), (n, 1))?;
        check_dim("z", z.shape(), (n, 1))?;
        check_dim("w", w.shape(), (n, 1))?;
        if n == 1 && self.fast_paths {
            return scalar(m[(0, 0)], q[0], &mut z[0], &mut w[0]);
        }
        let mut scale = Scale { m_max: 0.0, q_max: 0.0 };
        for j in 0..n {
            for i in 0..n {
                let mij = m[(i, j)];
                if !mij.is_finite() {
                    return Err(LcpError::NonFinite { what: "M", index: (i, j) });
                }
                scale.m_max = scale.m_max.max(mij.abs());
            }
        }
        let mut q_min = f64::INFINITY;
        for i in 0..n {
            let qi = q[i];
            if !qi.is_finite() {
                return Err(LcpError::NonFinite { what: "q", index: (i, 0) });
            }
            q_min = q_min.min(qi);
            scale.q_max = scale.q_max.max(qi.abs());
        }

        // Fast paths, all exact.
        if n == 0 || q_min >= 0.0 {
            for i in 0..n {
                z[i] = 0.0;
                w[i] = q[i];
            }
            return Ok(LcpInfo { pivots: 0, method: LcpMethod::Trivial });
        }
        if self.fast_paths && is_diagonal(m) {
            for i in 0..n {
                let (qi, mii) = (q[i], m[(i, i)]);
                if qi >= 0.0 {
                    z[i] = 0.0;
                    w[i] = qi;
                } else if mii > 0.0 {
                    let zi = -qi / mii;
                    if !zi.is_finite() {
                        return Err(out_of_range(i, qi, mii));
                    }
                    z[i] = zi;
                    w[i] = 0.0;
                } else {
                    return Err(LcpError::NoSolution {
                        reason: format!(
                            "row {} decouples with q = {:e} < 0 and M_ii = {:e} <= 0, so w_i < 0 for every z_i >= 0",
                            i, qi, mii
                        ),
                    });
                }
            }
            return Ok(LcpInfo { pivots: 0, method: LcpMethod::Diagonal });
        }

        let failure = match self.lemke(m, q, &scale) {
            Ok(p) => match self.extract_and_verify(m, q, z, w, &scale) {
                Ok(()) => return Ok(LcpInfo { pivots: p, method: LcpMethod::Lemke }),
                Err(r) => LemkeFailure::Inaccurate(r),
            },
            Err(f) => f,
        };
        let pivots = self.last_pivots;
        let enumerated = n <= ENUMERATION_MAX_DIM;
        self.out_of_range_seen = matches!(failure, LemkeFailure::Inaccurate(Residual { out_of_range: true, .. }));
        if enumerated && self.enumerate(m, q, z, w, &scale) {
            return Ok(LcpInfo { pivots, method: LcpMethod::Enumeration });
        }
        // Only now, on the way out with no solution, build the message.
        let mut reason = match failure {
            LemkeFailure::Ray => format!(
                "Lemke's method ended on a secondary ray after {} pivots (for copositive-plus M this proves there is no solution)",
                pivots
            ),
            LemkeFailure::PivotLimit => format!("Lemke's method reached its pivot limit ({})", self.max_pivots),
            LemkeFailure::Inaccurate(r) if r.out_of_range => format!(
                "Lemke's final basis gives z or w = M z + q beyond the range of doubles (largest {:e}); \
                 rescale the problem so that its solution is representable",
                f64::MAX
            ),
            LemkeFailure::Inaccurate(r) => format!(
                "Lemke's final basis fails verification (scaled: min w = {:e}, max |z_i w_i| = {:e}, tolerance {:e})",
                r.min_w, r.max_zw, r.tol
            ),
        };
        if enumerated {
            reason.push_str(&format!("; none of the 2^{} complementary bases gives a solution either", n));
        }
        if self.out_of_range_seen {
            reason.push_str(&format!(
                "; a complementary basis gives z or w beyond the range of doubles (largest {:e}), so a solution \
                 may exist but is not representable: rescale z",
                f64::MAX
            ));
        }
        Err(LcpError::NoSolution { reason })
    }
}

/// The one-constraint LCP in closed form (the common case of the
/// time-stepping schemes, so it does no more than it must).
#[inline]
fn scalar(m: f64, q: f64, z: &mut f64, w: &mut f64) -> Result<LcpInfo, LcpError> {
    if !m.is_finite() {
        return Err(LcpError::NonFinite { what: "M", index: (0, 0) });
    }
    if !q.is_finite() {
        return Err(LcpError::NonFinite { what: "q", index: (0, 0) });
    }
    if q >= 0.0 {
        (*z, *w) = (0.0, q);
        Ok(LcpInfo { pivots: 0, method: LcpMethod::Trivial })
    } else if m > 0.0 {
        let zi = -q / m;
        if !zi.is_finite() {
            return Err(out_of_range(0, q, m));
        }
        (*z, *w) = (zi, 0.0);
        Ok(LcpInfo { pivots: 0, method: LcpMethod::Scalar })
    } else {
        Err(LcpError::NoSolution {
            reason: format!("q = {:e} < 0 and M = {:e} <= 0, so w = M z + q < 0 for every z >= 0", q, m),
        })
    }
}

/// A decoupled row whose solution z_i = −q_i / M_ii exceeds f64's range.
#[cold]
fn out_of_range(i: usize, qi: f64, mii: f64) -> LcpError {
    LcpError::NoSolution {
        reason: format!(
            "row {} decouples with z_i = -q_i / M_ii = {:e} / {:e}, beyond the range of doubles (largest {:e}); \
             the solution exists but is not representable: rescale z (e.g. multiply M by a large factor)",
            i, -qi, mii, f64::MAX
        ),
    }
}

fn check_dim(what: &'static str, found: (usize, usize), expected: (usize, usize)) -> Result<(), LcpError> {
    if found == expected {
        Ok(())
    } else {
        Err(LcpError::Dimension { what, expected, found })
    }
}

fn is_diagonal<R: Dim, C: Dim, S: RawStorage<f64, R, C>>(m: &Matrix<f64, R, C, S>) -> bool {
    let n = m.nrows();
    (0..n).all(|j| (0..n).all(|i| i == j || m[(i, j)] == 0.0))
}

/// Allocating convenience: solves one LCP, returning (z, w).
pub fn solve_lcp(m: &DMatrix<f64>, q: &DVector<f64>) -> Result<(DVector<f64>, DVector<f64>), LcpError> {
    let n = q.len();
    let mut z = DVector::zeros(n);
    let mut w = DVector::zeros(n);
    LcpSolver::new(n).solve(m, q, &mut z, &mut w)?;
    Ok((z, w))
}
