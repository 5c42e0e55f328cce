//! Lemke's complementary pivoting method with the lexicographic
//! minimum-ratio rule (Cottle, Pang & Stone §4.4), and the extraction of z
//! from its final basis.

use super::types::{LcpSolver, LemkeFailure, Residual, PIVOT_TOL, TIE_TOL};
use super::verify::{verify, Scale};
use nalgebra::{Dim, Matrix, RawStorage, RawStorageMut, U1};

impl LcpSolver {
    /// Runs Lemke's method on the normalised problem (M/α, q/β); on
    /// success the tableau holds a complementary basis (z0 nonbasic).
    pub(super) fn lemke<R, C, S, RQ, SQ>(&mut self, m: &Matrix<f64, R, C, S>, q: &Matrix<f64, RQ, U1, SQ>, scale: &Scale) -> Result<usize, LemkeFailure>
    where
        R: Dim,
        C: Dim,
        S: RawStorage<f64, R, C>,
        RQ: Dim,
        SQ: RawStorage<f64, RQ, U1>,
    {
        let n = self.n;
        let st = self.stride;
        let (alpha, beta) = scale.alpha_beta();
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
    pub(super) fn extract_and_verify<R, C, S, RQ, SQ, RZ, SZ, RW, SW>(
        &mut self,
        m: &Matrix<f64, R, C, S>,
        q: &Matrix<f64, RQ, U1, SQ>,
        z: &mut Matrix<f64, RZ, U1, SZ>,
        w: &mut Matrix<f64, RW, U1, SW>,
        scale: &Scale,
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
        let (alpha, beta) = scale.alpha_beta();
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
        verify(m, q, z, w, scale, &mut self.xb)
    }
}
