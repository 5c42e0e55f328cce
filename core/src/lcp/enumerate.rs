//! Fallback for small failed problems: every complementary basis in turn.

use super::types::{LcpSolver, VERIFY_TOL};
use super::verify::{verify, Scale};
use crate::linalg::solve_dense_in_place;
use nalgebra::{Dim, Matrix, RawStorage, RawStorageMut, U1};

impl LcpSolver {
    /// Tries every complementary basis: z_α = −M_αα⁻¹ q_α for each
    /// nonempty α with M_αα nonsingular, z = 0 elsewhere; returns true
    /// (with z, w written) for the first one that passes verification.
    pub(super) fn enumerate<R, C, S, RQ, SQ, RZ, SZ, RW, SW>(
        &mut self,
        m: &Matrix<f64, R, C, S>,
        q: &Matrix<f64, RQ, U1, SQ>,
        z: &mut Matrix<f64, RZ, U1, SZ>,
        w: &mut Matrix<f64, RW, U1, SW>,
        scale: &Scale,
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
        let (alpha, _) = scale.alpha_beta();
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
            match verify(m, q, z, w, scale, &mut self.xb) {
                Ok(()) => return true,
                Err(r) => self.out_of_range_seen |= r.out_of_range,
            }
        }
        false
    }
}
