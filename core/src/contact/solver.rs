//! [`ContactSolver`]: its data (Delassus or channel matrix, table of
//! inverses, guess), its constructors and the per-step entry points.

use super::dim::Dim;
use super::error::StepError;
use crate::lcp::LcpSolver;
use nalgebra::{DMatrix, DVector};

// Guess codes. Normals: OPEN / CLOSED. Friction: STICK, SLIDE_POS
// (γ > 0, P_T = −c), SLIDE_NEG (γ < 0, P_T = +c), FREE (c = 0).
pub(crate) const OPEN: u8 = 0;
pub(crate) const CLOSED: u8 = 1;
pub(crate) const STICK: u8 = 0;
pub(crate) const SLIDE_POS: u8 = 1;
pub(crate) const SLIDE_NEG: u8 = 2;
pub(crate) const FREE: u8 = 3;

/// Contact sets with at most this many contacts get a table of inverses.
pub(super) const TABLE_MAX: usize = 10;
/// Relative tolerance of the sign checks (round-off only).
pub(super) const TOL: f64 = 1e-11;

#[derive(Clone, Debug)]
pub(crate) struct ContactSolver {
    pub(super) n: usize,
    pub(super) m: usize,
    pub(super) nf: usize,
    pub(super) nc: usize,
    /// J = (W_N W_T), n×nc column-major.
    pub(super) j: Vec<f64>,
    /// M⁻¹J, n×nc column-major.
    pub(super) minv_j: Vec<f64>,
    /// Delassus matrix JᵀM⁻¹J, nc×nc column-major, and 1 / its diagonal.
    pub(super) g: Vec<f64>,
    pub(super) g_inv_diag: Vec<f64>,
    /// Per subset mask: start in `inv` (usize::MAX when singular).
    pub(super) table_start: Vec<usize>,
    /// Inverses of the principal sub-matrices, k×k row-major.
    pub(super) inv: Vec<f64>,
    pub(crate) guess: Vec<u8>,
    pub(super) v0: Vec<f64>,
    pub(super) lam: Vec<f64>,
    pub(super) rhs: Vec<f64>,
    pub(super) resid: Vec<f64>,
    pub(super) eidx: Vec<usize>,
    pub(super) lcp: LcpSolver,
    pub(super) lcp_m: DMatrix<f64>,
    pub(super) lcp_q: DVector<f64>,
    pub(super) lcp_z: DVector<f64>,
    pub(super) lcp_w: DVector<f64>,
    /// Steps that needed Lemke (diagnostics).
    pub(crate) lemke_calls: u64,
}


impl ContactSolver {
    /// `minv`: M⁻¹ (n×n); `w_n`: n×m; `w_t`: n×nf.
    pub(crate) fn new(minv: &DMatrix<f64>, w_n: &DMatrix<f64>, w_t: &DMatrix<f64>) -> ContactSolver {
        let n = minv.nrows();
        let (m, nf) = (w_n.ncols(), w_t.ncols());
        let nc = m + nf;
        let mut jm = DMatrix::zeros(n, nc);
        jm.columns_mut(0, m).copy_from(w_n);
        jm.columns_mut(m, nf).copy_from(w_t);
        let minv_j = minv * &jm;
        let g = jm.transpose() * &minv_j;
        let g = (&g + g.transpose()) * 0.5;
        let mut s = ContactSolver::with_channel_matrix(&g, nf, Symmetry::Spd);
        s.n = n;
        s.j = jm.as_slice().to_vec();
        s.minv_j = minv_j.as_slice().to_vec();
        s
    }

    /// The same problem posed directly on the channels of an LCS:
    /// `z = v0 + G λ` with a general (not necessarily symmetric) channel
    /// matrix `g` (nc×nc, constraints first, then `nf` friction channels),
    /// normals 0 <= z ⟂ λ >= 0 and frictions −λ_i ∈ c_i Sign(z_i). Used by
    /// the discrete observers, whose channel matrix is D or D − L4 G B;
    /// solve it with [`solve_channels`](Self::solve_channels).
    pub(crate) fn from_channel_matrix(g: &DMatrix<f64>, nf: usize) -> ContactSolver {
        assert_eq!(g.ncols(), g.nrows(), "channel matrix must be square");
        assert!(nf <= g.nrows());
        ContactSolver::with_channel_matrix(g, nf, Symmetry::General)
    }

    /// What both constructors share: the channel matrix, its table of
    /// inverses, the initial guess (all open, all sticking) and the
    /// Stewart–Trinkle LCP workspace; no velocity map (n = 0).
    fn with_channel_matrix(g: &DMatrix<f64>, nf: usize, sym: Symmetry) -> ContactSolver {
        let nc = g.nrows();
        let m = nc - nf;
        let (table_start, inv) = if nc <= TABLE_MAX { inverse_table(g, sym) } else { (Vec::new(), Vec::new()) };
        let l = m + 3 * nf;
        let mut guess = vec![OPEN; nc];
        for i in 0..nf {
            guess[m + i] = STICK;
        }
        ContactSolver {
            n: 0,
            m,
            nf,
            nc,
            j: Vec::new(),
            minv_j: Vec::new(),
            g: g.as_slice().to_vec(),
            g_inv_diag: (0..nc).map(|c| 1.0 / g[(c, c)]).collect(),
            table_start,
            inv,
            guess,
            v0: vec![0.0; nc],
            lam: vec![0.0; nc],
            rhs: vec![0.0; nc],
            resid: vec![0.0; nc],
            eidx: vec![0; nc],
            lcp: LcpSolver::new(l),
            lcp_m: DMatrix::zeros(l, l),
            lcp_q: DVector::zeros(l),
            lcp_z: DVector::zeros(l),
            lcp_w: DVector::zeros(l),
            lemke_calls: 0,
        }
    }

    /// Solves `z = v0 + G λ` with the relations of
    /// [`from_channel_matrix`](Self::from_channel_matrix) for λ (written to
    /// `lam_out`, nc): the previous answer's active set first, Lemke on the
    /// Stewart–Trinkle form if that does not settle. `active`: which normal
    /// channels take part (m); `c`: friction bounds (nf). Allocates nothing;
    /// on error `lam_out` is unchanged.
    pub(crate) fn solve_channels(&mut self, v0: &[f64], active: &[bool], c: &[f64], lam_out: &mut [f64]) -> Result<(), StepError> {
        let nc = self.nc;
        if nc == 0 {
            return Ok(());
        }
        self.v0.copy_from_slice(&v0[..nc]);
        self.solve_from_v0(active, c)?;
        lam_out[..nc].copy_from_slice(&self.lam[..nc]);
        Ok(())
    }

    /// The contact impulses λ for the free channel velocities in `v0`
    /// (into `lam`, guess updated): one frictionless constraint in closed
    /// form, λ = max(0, −v/G); otherwise the active set from the guess,
    /// then Lemke.
    #[inline]
    fn solve_from_v0(&mut self, active: &[bool], c: &[f64]) -> Result<(), StepError> {
        if self.nc == 1 && self.m == 1 {
            let v = self.v0[0];
            let lam = if active[0] && v < 0.0 { -v * self.g_inv_diag[0] } else { 0.0 };
            self.guess[0] = if lam > 0.0 { CLOSED } else { OPEN };
            self.lam[0] = lam;
        } else if !self.active_set(active, c) {
            self.lemke(active, c)?;
        }
        Ok(())
    }

    /// The contact guess (one code per channel; see the guess codes).
    pub(crate) fn guess(&self) -> &[u8] {
        &self.guess
    }

    /// Restores a guess read by [`guess`](Self::guess) (codes validated
    /// by the caller with [`valid_guess`](Self::valid_guess)).
    pub(crate) fn set_guess(&mut self, codes: &[f64]) {
        for (g, &c) in self.guess.iter_mut().zip(codes) {
            *g = c as u8;
        }
    }

    pub(crate) fn reset_guess(&mut self) {
        for c in 0..self.nc {
            self.guess[c] = if c < self.m { OPEN } else { STICK };
        }
    }

    /// Guess codes are valid for their contact type.
    pub(crate) fn valid_guess(&self, c: usize, code: u8) -> bool {
        if c < self.m {
            code <= CLOSED
        } else {
            code <= FREE
        }
    }

    #[inline]
    pub(super) fn gat(&self, a: usize, b: usize) -> f64 {
        self.g[a + b * self.nc]
    }

    /// Solves for u (n), P_N (m) and P_T (nf). `b`: normal offsets (m);
    /// `active`: which normal rows take part (others get P = 0); `c`:
    /// friction bounds (nf, >= 0). Allocates nothing.
    #[inline(always)]
    pub(crate) fn solve<D: Dim>(
        &mut self,
        dim: D,
        u_free: &[f64],
        b: &[f64],
        active: &[bool],
        c: &[f64],
        u: &mut [f64],
        p: &mut [f64],
        pt: &mut [f64],
    ) -> Result<(), StepError> {
        let n = dim.get();
        debug_assert_eq!(n, self.n);
        let (m, nc) = (self.m, self.nc);
        let u_free = &u_free[..n];
        let u = &mut u[..n];
        if nc == 0 {
            u.copy_from_slice(u_free);
            return Ok(());
        }
        let j = &self.j[..n * nc];
        for cc in 0..nc {
            let col = &j[cc * n..cc * n + n];
            let mut s = 0.0;
            for k in 0..n {
                s += col[k] * u_free[k];
            }
            self.v0[cc] = if cc < m { s + b[cc] } else { s };
        }
        self.solve_from_v0(active, c)?;
        // Only now write u, so that a failed solve leaves it untouched.
        u.copy_from_slice(u_free);
        let minv_j = &self.minv_j[..n * nc];
        for cc in 0..nc {
            let l = self.lam[cc];
            if l != 0.0 {
                let col = &minv_j[cc * n..cc * n + n];
                for k in 0..n {
                    u[k] += col[k] * l;
                }
            }
        }
        let (p, pt, lam) = (&mut p[..m], &mut pt[..nc - m], &self.lam[..nc]);
        for j in 0..m {
            p[j] = lam[j];
        }
        for i in 0..nc - m {
            pt[i] = lam[m + i];
        }
        Ok(())
    }
}

/// The plant's Delassus matrix is symmetric positive semidefinite; an
/// observer's channel matrix need not be symmetric.
#[derive(Clone, Copy, PartialEq)]
enum Symmetry {
    /// Nonsingular sub-matrices are SPD: eigenvalue test, Cholesky inverse.
    Spd,
    /// Singular-value test, LU inverse.
    General,
}

/// Inverses of every nonsingular principal sub-matrix of `g` (k×k
/// row-major, concatenated) and, per subset mask, where each starts
/// (usize::MAX for a numerically singular one).
fn inverse_table(g: &DMatrix<f64>, sym: Symmetry) -> (Vec<usize>, Vec<f64>) {
    let nc = g.nrows();
    let mut table_start = vec![usize::MAX; 1 << nc];
    let mut inv = Vec::new();
    for mask in 0usize..(1 << nc) {
        let idx: Vec<usize> = (0..nc).filter(|&c| mask & (1 << c) != 0).collect();
        let k = idx.len();
        if k == 0 {
            table_start[mask] = inv.len();
            continue;
        }
        let sub = DMatrix::from_fn(k, k, |a, b| g[(idx[a], idx[b])]);
        let si = match sym {
            Symmetry::Spd => {
                // A decomposition that fails (non-finite data) marks the
                // subset unusable, as a singular one: the general path solves it.
                let Ok(eig) = crate::linalg::bounded_symmetric_eigenvalues(&sub) else {
                    continue;
                };
                if eig.min() <= 1e-10 * eig.max().abs().max(f64::MIN_POSITIVE) {
                    continue;
                }
                sub.cholesky().map(|ch| ch.inverse())
            }
            Symmetry::General => {
                let Ok(sv) = crate::linalg::bounded_singular_values(&sub) else {
                    continue;
                };
                if sv.min() <= 1e-10 * sv.max().max(f64::MIN_POSITIVE) {
                    continue;
                }
                sub.lu().try_inverse()
            }
        };
        if let Some(si) = si {
            table_start[mask] = inv.len();
            for a in 0..k {
                for b in 0..k {
                    inv.push(si[(a, b)]);
                }
            }
        }
    }
    (table_start, inv)
}
