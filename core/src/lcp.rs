//! Linear complementarity problems: find z with
//!
//! ```text
//! w = M z + q,   0 <= z ⟂ w >= 0.
//! ```
//!
//! These are the LCPs of the time-stepping schemes (the discrete LCS
//! (6.14b–c)) and of the moving-window observer (6.24). The general
//! solver is Lemke's complementary pivoting method (Lemke 1965; Cottle,
//! Pang & Stone, *The Linear Complementarity Problem*, §4.4) with the
//! lexicographic minimum-ratio rule, so degenerate problems cannot cycle.
//! Exact fast paths handle q >= 0, n = 1 and diagonal M without pivoting.
//!
//! [`LcpSolver`] preallocates everything for one dimension, so repeated
//! solves at a fixed size allocate nothing (except the message of an
//! error). Every answer is verified against the original data before it
//! is returned; a basis whose solution fails the check is reported as an
//! error, never returned as a solution.

// `!(x >= t)` on purpose: NaN must fail these checks.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{DMatrix, DVector, Dim, Matrix, RawStorage, RawStorageMut, U1};
use std::fmt;

/// Which path produced a solution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LcpMethod {
    /// q >= 0: z = 0, w = q.
    Trivial,
    /// n = 1, solved in closed form.
    Scalar,
    /// M diagonal: the problem decouples, z_i = max(0, −q_i / M_ii).
    Diagonal,
    /// Lemke's complementary pivoting.
    Lemke,
    /// Lemke failed (ray, pivot limit or inaccuracy) and n is small:
    /// a search over all 2^n complementary bases found the solution.
    Enumeration,
}

impl fmt::Display for LcpMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LcpMethod::Trivial => "trivial",
            LcpMethod::Scalar => "scalar",
            LcpMethod::Diagonal => "diagonal",
            LcpMethod::Lemke => "lemke",
            LcpMethod::Enumeration => "enumeration",
        })
    }
}

/// How a solution was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LcpInfo {
    /// Number of pivots (0 on the fast paths).
    pub pivots: usize,
    pub method: LcpMethod,
}

/// Why no solution was returned.
#[derive(Clone, Debug, PartialEq)]
pub enum LcpError {
    /// An argument does not have the solver's dimension.
    Dimension { what: &'static str, expected: (usize, usize), found: (usize, usize) },
    /// An entry of M (row, col) or q (index, 0) is NaN or infinite.
    NonFinite { what: &'static str, index: (usize, usize) },
    /// No solution was found: secondary ray, pivot limit, a provably
    /// infeasible decoupled problem, or a failed verification.
    NoSolution { reason: String },
}

impl fmt::Display for LcpError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LcpError::Dimension { what, expected, found } => write!(
                f,
                "LCP dimension mismatch: {} is {}x{}, expected {}x{}",
                what, found.0, found.1, expected.0, expected.1
            ),
            LcpError::NonFinite { what, index } => {
                write!(f, "LCP data not finite: {} entry ({}, {})", what, index.0, index.1)
            }
            LcpError::NoSolution { reason } => write!(f, "no LCP solution found: {}", reason),
        }
    }
}

impl std::error::Error for LcpError {}

/// Pivot entries at or below this (on the normalised tableau, and
/// relative to the column's largest entry) are treated as zero.
const PIVOT_TOL: f64 = 1e-12;
/// Ratios within this (relative) are ties, resolved lexicographically.
const TIE_TOL: f64 = 1e-11;
/// Verification tolerance, relative to the problem scale.
const VERIFY_TOL: f64 = 1e-9;
/// Largest n for which a failed Lemke run falls back to enumerating
/// the 2^n complementary bases (4096 small solves at most).
pub const ENUMERATION_MAX_DIM: usize = 12;

/// Largest LCP read from a file: M (n²) and Lemke's tableau (2n² + 2n)
/// take 24·n² bytes, 384 MB at n = 4000 (the Siconos test set has n <= 40).
pub const LCP_MAX_DIM: usize = 4000;
/// Largest LCP file read: a dense n = 4000 problem in full precision.
pub const LCP_FILE_MAX_BYTES: u64 = 512 << 20;

/// Reusable LCP solver for one dimension n.
///
/// Lemke's tableau is `n × (2n + 2)`: columns w (n), z (n), the artificial
/// z0 (covering vector e) and the right-hand side. The w block of the
/// tableau is the basis inverse, which the lexicographic rule and the
/// final refinement step use.
#[derive(Clone, Debug)]
pub struct LcpSolver {
    n: usize,
    stride: usize,
    tab: Vec<f64>,
    basis: Vec<usize>,
    cand: Vec<usize>,
    prow: Vec<f64>,
    /// Nonzero positions of the pivot row (other than the pivot column).
    nz: Vec<(usize, f64)>,
    xb: Vec<f64>,
    resid: Vec<f64>,
    /// Enumeration fallback: principal submatrix (row-major) and rhs.
    sub: Vec<f64>,
    sub_rhs: Vec<f64>,
    max_pivots: usize,
    last_pivots: usize,
    fast_paths: bool,
    /// A candidate solution of the last failed solve overflowed.
    out_of_range_seen: bool,
}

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

    pub fn dim(&self) -> usize {
        self.n
    }

    /// Maximum number of Lemke pivots before giving up (default
    /// 10 000 + 100 n; lexicographic Lemke cannot cycle, so this only
    /// bounds the work on hard problems such as Murty's 2^n examples).
    pub fn pivot_limit(&self) -> usize {
        self.max_pivots
    }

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
        for j in 0..n {
            for i in 0..n {
                if !m[(i, j)].is_finite() {
                    return Err(LcpError::NonFinite { what: "M", index: (i, j) });
                }
            }
        }
        let mut q_min = f64::INFINITY;
        for i in 0..n {
            let qi = q[i];
            if !qi.is_finite() {
                return Err(LcpError::NonFinite { what: "q", index: (i, 0) });
            }
            q_min = q_min.min(qi);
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

        let failure = match self.lemke(m, q) {
            Ok(p) => match self.extract_and_verify(m, q, z, w) {
                Ok(()) => return Ok(LcpInfo { pivots: p, method: LcpMethod::Lemke }),
                Err(r) => LemkeFailure::Inaccurate(r),
            },
            Err(f) => f,
        };
        let pivots = self.last_pivots;
        let enumerated = n <= ENUMERATION_MAX_DIM;
        self.out_of_range_seen = matches!(failure, LemkeFailure::Inaccurate(Residual { out_of_range: true, .. }));
        if enumerated && self.enumerate(m, q, z, w) {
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

    /// Tries every complementary basis: z_α = −M_αα⁻¹ q_α for each
    /// nonempty α with M_αα nonsingular, z = 0 elsewhere; returns true
    /// (with z, w written) for the first one that passes verification.
    fn enumerate<R, C, S, RQ, SQ, RZ, SZ, RW, SW>(
        &mut self,
        m: &Matrix<f64, R, C, S>,
        q: &Matrix<f64, RQ, U1, SQ>,
        z: &mut Matrix<f64, RZ, U1, SZ>,
        w: &mut Matrix<f64, RW, U1, SW>,
    ) -> bool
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
        let (alpha, _) = scales(m, q);
        for mask in 1u32..(1u32 << n) {
            // Gather M_αα (normalised by α) and −q_α, indices in `basis`.
            let mut k = 0;
            for i in 0..n {
                if mask & (1 << i) != 0 {
                    self.basis[k] = i;
                    k += 1;
                }
            }
            for a in 0..k {
                let i = self.basis[a];
                for b in 0..k {
                    self.sub[a * k + b] = m[(i, self.basis[b])] / alpha;
                }
                self.sub_rhs[a] = -q[i] / alpha;
            }
            if !solve_dense_in_place(&mut self.sub[..k * k], &mut self.sub_rhs[..k], k) {
                continue;
            }
            let x = &self.sub_rhs[..k];
            let x_max = x.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            if x.iter().any(|&v| !(v >= -VERIFY_TOL * x_max)) {
                continue;
            }
            for i in 0..n {
                z[i] = 0.0;
            }
            for a in 0..k {
                z[self.basis[a]] = self.sub_rhs[a].max(0.0);
            }
            match verify(m, q, z, w, &mut self.xb) {
                Ok(()) => return true,
                Err(r) => self.out_of_range_seen |= r.out_of_range,
            }
        }
        false
    }

    /// Runs Lemke's method on the normalised problem (M/α, q/β); on
    /// success the tableau holds a complementary basis (z0 nonbasic).
    fn lemke<R, C, S, RQ, SQ>(&mut self, m: &Matrix<f64, R, C, S>, q: &Matrix<f64, RQ, U1, SQ>) -> Result<usize, LemkeFailure>
    where
        R: Dim,
        C: Dim,
        S: RawStorage<f64, R, C>,
        RQ: Dim,
        SQ: RawStorage<f64, RQ, U1>,
    {
        let n = self.n;
        let st = self.stride;
        let (alpha, beta) = scales(m, q);
        let z0 = 2 * n;
        let rhs = 2 * n + 1;
        for i in 0..n {
            let row = &mut self.tab[i * st..(i + 1) * st];
            row[..n].fill(0.0);
            row[i] = 1.0;
            for j in 0..n {
                row[n + j] = -m[(i, j)] / alpha;
            }
            row[z0] = -1.0;
            row[rhs] = q[i] / beta;
            self.basis[i] = i;
        }

        // z0 enters; the lexicographically smallest (q_i, e_iᵀ) leaves.
        self.last_pivots = 0;
        let Some(r) = self.ratio_test(z0, -1.0) else {
            return Err(LemkeFailure::Ray);
        };
        let mut leaving = self.basis[r];
        self.pivot(r, z0);
        let mut pivots = 1;
        self.last_pivots = pivots;
        loop {
            // Complementary rule: the partner of the leaving variable enters.
            let entering = if leaving < n { leaving + n } else { leaving - n };
            if pivots >= self.max_pivots {
                return Err(LemkeFailure::PivotLimit);
            }
            let Some(r) = self.ratio_test(entering, 1.0) else {
                return Err(LemkeFailure::Ray);
            };
            leaving = self.basis[r];
            self.pivot(r, entering);
            pivots += 1;
            self.last_pivots = pivots;
            if leaving == z0 {
                return Ok(pivots);
            }
        }
    }

    /// Lexicographic minimum-ratio test for column `col` (entries scaled
    /// by `sign`): among rows with a positive entry a_i, the row whose
    /// (rhs_i, B⁻¹ row i) / a_i is lexicographically smallest. If z0 is
    /// among the rows tied on the first component it is chosen, which
    /// ends the method.
    fn ratio_test(&mut self, col: usize, sign: f64) -> Option<usize> {
        let n = self.n;
        let st = self.stride;
        let rhs = 2 * n + 1;
        let mut colmax = 0.0f64;
        for i in 0..n {
            colmax = colmax.max((sign * self.tab[i * st + col]).abs());
        }
        let thr = PIVOT_TOL * colmax.max(1e-3);
        let mut min_ratio = f64::INFINITY;
        for i in 0..n {
            let a = sign * self.tab[i * st + col];
            if a > thr {
                min_ratio = min_ratio.min(self.tab[i * st + rhs] / a);
            }
        }
        if !min_ratio.is_finite() {
            return None;
        }
        let tie = TIE_TOL * min_ratio.abs().max(1.0);
        self.cand.clear();
        for i in 0..n {
            let a = sign * self.tab[i * st + col];
            if a > thr && self.tab[i * st + rhs] / a <= min_ratio + tie {
                self.cand.push(i);
            }
        }
        if self.cand.len() > 1 {
            if let Some(&i) = self.cand.iter().find(|&&i| self.basis[i] == 2 * n) {
                return Some(i);
            }
        }
        for c in 0..n {
            if self.cand.len() <= 1 {
                break;
            }
            let tab = &self.tab;
            let ratio = |i: usize| tab[i * st + c] / (sign * tab[i * st + col]);
            let best = self.cand.iter().map(|&i| ratio(i)).fold(f64::INFINITY, f64::min);
            let tie = TIE_TOL * best.abs().max(1.0);
            self.cand.retain(|&i| ratio(i) <= best + tie);
        }
        self.cand.first().copied()
    }

    /// Gauss–Jordan pivot on (r, col); `col` becomes basic in row r.
    fn pivot(&mut self, r: usize, col: usize) {
        let st = self.stride;
        let p = self.tab[r * st + col];
        self.nz.clear();
        for (k, (dst, &src)) in self.prow.iter_mut().zip(&self.tab[r * st..(r + 1) * st]).enumerate() {
            *dst = src / p;
            if src != 0.0 && k != col {
                self.nz.push((k, *dst));
            }
        }
        self.prow[col] = 1.0;
        // Basic columns are unit vectors, so the pivot row has at most
        // n + 2 nonzeros of 2n + 2, and often far fewer.
        let sparse = 3 * self.nz.len() < st;
        for i in 0..self.n {
            let row = &mut self.tab[i * st..(i + 1) * st];
            if i == r {
                row.copy_from_slice(&self.prow);
                continue;
            }
            let f = row[col];
            if f != 0.0 {
                if sparse {
                    for &(k, v) in &self.nz {
                        row[k] -= f * v;
                    }
                } else {
                    for (x, &pr) in row.iter_mut().zip(&self.prow) {
                        *x -= f * pr;
                    }
                }
                row[col] = 0.0;
            }
        }
        self.basis[r] = col;
    }

    /// Reads z from the final basis, refines it once with the basis
    /// inverse against the original data, and verifies it.
    fn extract_and_verify<R, C, S, RQ, SQ, RZ, SZ, RW, SW>(
        &mut self,
        m: &Matrix<f64, R, C, S>,
        q: &Matrix<f64, RQ, U1, SQ>,
        z: &mut Matrix<f64, RZ, U1, SZ>,
        w: &mut Matrix<f64, RW, U1, SW>,
    ) -> Result<(), Residual>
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
        let st = self.stride;
        let rhs = 2 * n + 1;
        let (alpha, beta) = scales(m, q);
        // Basic values in original units: w_k = β·w'_k, z_k = (β/α)·z'_k.
        for i in 0..n {
            let unit = if self.basis[i] < n { beta } else { beta / alpha };
            self.xb[i] = self.tab[i * st + rhs] * unit;
            if !self.xb[i].is_finite() {
                return Err(Residual { min_w: f64::NAN, max_zw: f64::NAN, tol: f64::NAN, out_of_range: true });
            }
        }
        // Residual of B x_B = q with B's columns e_k (w_k) and −M e_k (z_k).
        for i in 0..n {
            self.resid[i] = q[i];
        }
        for (k, &v) in self.basis.iter().enumerate() {
            let x = self.xb[k];
            if v < n {
                self.resid[v] -= x;
            } else {
                for i in 0..n {
                    self.resid[i] += m[(i, v - n)] * x;
                }
            }
        }
        // x_B += B⁻¹ r; B⁻¹ = the w block of the normalised tableau, in
        // normalised units (row scale 1/β for rhs, so rescale per row).
        for k in 0..n {
            let unit = if self.basis[k] < n { 1.0 } else { 1.0 / alpha };
            let row = &self.tab[k * st..k * st + n];
            let corr: f64 = row.iter().zip(&self.resid).map(|(a, b)| a * b).sum();
            self.xb[k] += corr * unit;
        }
        for i in 0..n {
            z[i] = 0.0;
        }
        for (k, &v) in self.basis.iter().enumerate() {
            if v >= n && v < 2 * n {
                z[v - n] = self.xb[k].max(0.0);
            }
        }
        verify(m, q, z, w, &mut self.xb)
    }
}

/// How a Lemke run failed (no allocation until it is reported).
#[derive(Clone, Copy, Debug)]
enum LemkeFailure {
    Ray,
    PivotLimit,
    Inaccurate(Residual),
}

/// Why a candidate failed verification (in the scaled units of [`verify`]).
#[derive(Clone, Copy, Debug)]
struct Residual {
    min_w: f64,
    max_zw: f64,
    tol: f64,
    /// z or w is not a finite double.
    out_of_range: bool,
}

/// Sets w = M z + q from the data and checks w >= −tol and
/// |z_i w_i| <= tol·max z, tol = 1e-9·(max|q| + max|M|·Σz); on
/// success clamps the tiny negative w_i to 0.
///
/// Evaluated on the problem scaled by powers of two, a = 2^⌈log2 max|M|⌉
/// and b = 2^⌈log2 max|q|⌉: ŵ = (M/a) ẑ + q/b with ẑ = z·a/b, w = b·ŵ.
/// Power-of-two scaling is exact, so this is the direct M z + q bit for
/// bit, except that data near the ends of the double range (e.g. all
/// entries 1e308) can no longer overflow in the sums or the tolerance.
fn verify<R, C, S, RQ, SQ, RZ, SZ, RW, SW>(
    m: &Matrix<f64, R, C, S>,
    q: &Matrix<f64, RQ, U1, SQ>,
    z: &Matrix<f64, RZ, U1, SZ>,
    w: &mut Matrix<f64, RW, U1, SW>,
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
    let mut m_max = 0.0f64;
    let mut q_max = 0.0f64;
    let mut finite = true;
    for j in 0..n {
        for i in 0..n {
            m_max = m_max.max(m[(i, j)].abs());
        }
        q_max = q_max.max(q[j].abs());
        finite &= z[j].is_finite() && z[j] >= 0.0;
    }
    if !finite {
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

/// Solves the k×k system `a x = b` (a row-major) in place by Gaussian
/// elimination with partial pivoting; x overwrites b. Returns false if a
/// pivot is negligible (the normalised matrix is numerically singular).
fn solve_dense_in_place(a: &mut [f64], b: &mut [f64], k: usize) -> bool {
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

/// Normalisation (α, β): largest |M_ij| and |q_i|, so the tableau has
/// entries of order one (z scales by β/α, w by β).
fn scales<R, C, S, RQ, SQ>(m: &Matrix<f64, R, C, S>, q: &Matrix<f64, RQ, U1, SQ>) -> (f64, f64)
where
    R: Dim,
    C: Dim,
    S: RawStorage<f64, R, C>,
    RQ: Dim,
    SQ: RawStorage<f64, RQ, U1>,
{
    let n = m.nrows();
    let mut a = 0.0f64;
    let mut b = 0.0f64;
    for j in 0..n {
        for i in 0..n {
            a = a.max(m[(i, j)].abs());
        }
        b = b.max(q[j].abs());
    }
    (if a > 0.0 { a } else { 1.0 }, if b > 0.0 { b } else { 1.0 })
}

/// Allocating convenience: solves one LCP, returning (z, w).
pub fn solve_lcp(m: &DMatrix<f64>, q: &DVector<f64>) -> Result<(DVector<f64>, DVector<f64>), LcpError> {
    let n = q.len();
    let mut z = DVector::zeros(n);
    let mut w = DVector::zeros(n);
    LcpSolver::new(n).solve(m, q, &mut z, &mut w)?;
    Ok((z, w))
}

/// Parses an LCP in the Siconos test-set format (see
/// shared/reference/siconos/README.md): n; storage (0 dense, 1 sparse
/// block); the matrix; q (n numbers); any trailing text is a comment.
/// Dense storage: `rows`, `cols`, `rows cols`, then n·n numbers in
/// COLUMN-major order. Sparse-block storage: the block layout (number of
/// blocks, block rows/cols, cumulative block sizes, row pointers, column
/// indices), then each block as its index and its entries column-major.
///
/// Nothing is allocated before n is checked against the file: q alone needs
/// n numbers and dense storage n² more, so n is bounded by the number of
/// tokens actually present, and by [`LCP_MAX_DIM`].
pub fn parse_siconos_lcp(text: &str) -> Result<(DMatrix<f64>, DVector<f64>), String> {
    let total = text.split_whitespace().count();
    let mut tok = Tokens { it: text.split_whitespace(), count: 0 };
    let n = tok.usize("problem size n")?;
    if n == 0 {
        return Err("problem size n must be positive".into());
    }
    if n > LCP_MAX_DIM {
        return Err(format!("problem size n = {} exceeds the supported maximum of {}", n, LCP_MAX_DIM));
    }
    let storage = tok.usize("storage type")?;
    let rows = tok.usize("matrix rows")?;
    let cols = tok.usize("matrix columns")?;
    if rows != n || cols != n {
        return Err(format!("matrix is {}x{}, but the problem size is {}", rows, cols, n));
    }
    if storage > 1 {
        return Err(format!("storage type {} is not supported (0 dense, 1 sparse block)", storage));
    }
    // Header tokens: n, storage, rows, cols (+ rows, cols for dense).
    if total < 4 + n {
        return Err(format!(
            "unexpected end of file: the header says n = {}, but the file has only {} numbers in all (q alone needs {})",
            n, total, n
        ));
    }
    if storage == 0 && total < 6 + n * n + n {
        return Err(format!(
            "unexpected end of file: the header says n = {} in dense storage, which needs {} numbers after the header, but the file has only {}",
            n,
            n * n + n,
            total.saturating_sub(6)
        ));
    }
    let mut m = DMatrix::zeros(n, n);
    match storage {
        0 => {
            let (r2, c2) = (tok.usize("matrix rows (repeated)")?, tok.usize("matrix columns (repeated)")?);
            if r2 != n || c2 != n {
                return Err(format!("dense block header says {}x{}, expected {}x{}", r2, c2, n, n));
            }
            for j in 0..n {
                for i in 0..n {
                    m[(i, j)] = tok.f64("matrix entry")?;
                }
            }
        }
        1 => parse_sparse_block(&mut tok, &mut m)?,
        s => return Err(format!("storage type {} is not supported (0 dense, 1 sparse block)", s)),
    }
    let mut q = DVector::zeros(n);
    for i in 0..n {
        q[i] = tok.f64("vector q entry")?;
    }
    Ok((m, q))
}

fn parse_sparse_block(tok: &mut Tokens<'_>, m: &mut DMatrix<f64>) -> Result<(), String> {
    let n = m.nrows();
    let nblocks = tok.usize("number of blocks")?;
    if nblocks == 0 {
        return Ok(());
    }
    let br = tok.usize("number of block rows")?;
    let bc = tok.usize("number of block columns")?;
    if br == 0 || bc == 0 || br > n || bc > n {
        return Err(format!("block grid {}x{} does not fit a {}x{} matrix", br, bc, n, n));
    }
    let mut row_end = Vec::with_capacity(br);
    for _ in 0..br {
        row_end.push(tok.usize("cumulative block row size")?);
    }
    let mut col_end = Vec::with_capacity(bc);
    for _ in 0..bc {
        col_end.push(tok.usize("cumulative block column size")?);
    }
    for (name, ends) in [("row", &row_end), ("column", &col_end)] {
        if ends.windows(2).any(|p| p[1] <= p[0]) || ends[0] == 0 || *ends.last().unwrap() != n {
            return Err(format!("cumulative block {} sizes {:?} must increase strictly to {}", name, ends, n));
        }
    }
    let filled1 = tok.usize("row pointer count")?;
    let filled2 = tok.usize("column index count")?;
    if filled1 != br + 1 || filled2 != nblocks {
        return Err(format!(
            "row pointer count {} / column index count {} do not match {} block rows / {} blocks",
            filled1, filled2, br, nblocks
        ));
    }
    let mut row_ptr = Vec::with_capacity(filled1);
    for _ in 0..filled1 {
        row_ptr.push(tok.usize("block row pointer")?);
    }
    if row_ptr[0] != 0 || row_ptr.windows(2).any(|p| p[1] < p[0]) || row_ptr[br] != nblocks {
        return Err(format!("block row pointers {:?} must rise from 0 to {}", row_ptr, nblocks));
    }
    let mut col_idx = Vec::with_capacity(filled2);
    for _ in 0..filled2 {
        let c = tok.usize("block column index")?;
        if c >= bc {
            return Err(format!("block column index {} out of range (0..{})", c, bc));
        }
        col_idx.push(c);
    }
    for ib in 0..br {
        let r0 = if ib == 0 { 0 } else { row_end[ib - 1] };
        for (k, &jb) in col_idx.iter().enumerate().take(row_ptr[ib + 1]).skip(row_ptr[ib]) {
            let c0 = if jb == 0 { 0 } else { col_end[jb - 1] };
            let id = tok.usize("block number")?;
            if id != k {
                return Err(format!("block number {} found where block {} was expected", id, k));
            }
            for j in c0..col_end[jb] {
                for i in r0..row_end[ib] {
                    m[(i, j)] = tok.f64("block entry")?;
                }
            }
        }
    }
    Ok(())
}

struct Tokens<'a> {
    it: std::str::SplitWhitespace<'a>,
    count: usize,
}

impl<'a> Tokens<'a> {
    fn next(&mut self, what: &str) -> Result<&'a str, String> {
        self.count += 1;
        self.it
            .next()
            .ok_or_else(|| format!("unexpected end of file: expected {} (token {})", what, self.count))
    }
    fn usize(&mut self, what: &str) -> Result<usize, String> {
        let t = self.next(what)?;
        t.parse::<usize>()
            .map_err(|_| format!("expected {} (a non-negative integer) at token {}, found {:?}", what, self.count, t))
    }
    fn f64(&mut self, what: &str) -> Result<f64, String> {
        let t = self.next(what)?;
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(format!("expected {} (a finite number) at token {}, found {:?}", what, self.count, t)),
        }
    }
}
