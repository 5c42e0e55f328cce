//! The implicit percussion problem that ends every step of both
//! time-stepping schemes. For u = u_{k+1}:
//!
//! ```text
//! M (u − u_free) = W_N P_N + W_T P_T
//! normal j (active):  r_j = w_jᵀu + b_j,   0 <= r_j ⟂ P_j >= 0
//! friction i:         γ_i = w_T,iᵀu,       −P_T,i ∈ c_i Sign(γ_i),  c_i = μ_i N_i Δt
//! ```
//!
//! Paoli–Schatzman: r = ζ/Δt of (6.5) with (3.63); Moreau: r = ξ of
//! (3.61); friction (3.62) with a known normal force, implicit in u_{k+1}.
//! These are the optimality conditions of the strictly convex problem
//! `min ½|u − u_free|²_M + Σ c_i |w_T,iᵀu|  s.t. r >= 0`, so u is unique.
//!
//! Solved exactly, not regularised: guess which contacts are closed and
//! which frictions stick (last step's answer), solve that guess's linear
//! equations with precomputed inverses of the Delassus sub-matrices,
//! verify every sign condition, correct the guess (primal–dual active
//! set). If that does not settle, Lemke solves the equivalent LCP in which
//! each friction box becomes P_T = β⁺ − β⁻ with a slack σ:
//! `0 <= β⁺ ⟂ γ + σ >= 0, 0 <= β⁻ ⟂ σ − γ >= 0, 0 <= σ ⟂ c − β⁺ − β⁻ >= 0`
//! (Stewart–Trinkle form). Its matrix is positive semidefinite plus
//! skew-symmetric, so Lemke processes it.

use crate::lcp::LcpSolver;
use nalgebra::{DMatrix, DVector};
use std::fmt;

/// Why a step was refused or failed. The stepper's state is unchanged.
#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    /// Wrong length or non-finite numbers in an argument.
    BadInput(String),
    /// The percussion problem could not be solved.
    Contact(String),
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::BadInput(s) => write!(f, "bad input: {}", s),
            StepError::Contact(s) => write!(f, "contact problem: {}", s),
        }
    }
}

impl std::error::Error for StepError {}

pub(crate) fn check_slice(what: &str, x: &[f64], len: usize) -> Result<(), StepError> {
    if x.len() != len {
        return Err(StepError::BadInput(format!("{} has {} entries, expected {}", what, x.len(), len)));
    }
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Err(StepError::BadInput(format!("{}[{}] is not a finite number", what, i + 1)));
    }
    Ok(())
}

// Guess codes. Normals: OPEN / CLOSED. Friction: STICK, SLIDE_POS
// (γ > 0, P_T = −c), SLIDE_NEG (γ < 0, P_T = +c), FREE (c = 0).
pub(crate) const OPEN: u8 = 0;
pub(crate) const CLOSED: u8 = 1;
pub(crate) const STICK: u8 = 0;
pub(crate) const SLIDE_POS: u8 = 1;
pub(crate) const SLIDE_NEG: u8 = 2;
pub(crate) const FREE: u8 = 3;

/// Contact sets with at most this many contacts get a table of inverses.
const TABLE_MAX: usize = 10;
/// Relative tolerance of the sign checks (round-off only).
const TOL: f64 = 1e-11;

#[derive(Clone, Debug)]
pub(crate) struct ContactSolver {
    n: usize,
    m: usize,
    nf: usize,
    nc: usize,
    /// J = (W_N W_T), n×nc column-major.
    j: Vec<f64>,
    /// M⁻¹J, n×nc column-major.
    minv_j: Vec<f64>,
    /// Delassus matrix JᵀM⁻¹J, nc×nc column-major.
    g: Vec<f64>,
    /// Per subset mask: start in `inv` (usize::MAX when singular).
    table_start: Vec<usize>,
    /// Inverses of the principal sub-matrices, k×k row-major.
    inv: Vec<f64>,
    pub(crate) guess: Vec<u8>,
    v0: Vec<f64>,
    lam: Vec<f64>,
    rhs: Vec<f64>,
    eidx: Vec<usize>,
    lcp: LcpSolver,
    lcp_m: DMatrix<f64>,
    lcp_q: DVector<f64>,
    lcp_z: DVector<f64>,
    lcp_w: DVector<f64>,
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

        let mut table_start = Vec::new();
        let mut inv = Vec::new();
        if nc <= TABLE_MAX {
            table_start = vec![usize::MAX; 1 << nc];
            for mask in 0usize..(1 << nc) {
                let idx: Vec<usize> = (0..nc).filter(|&c| mask & (1 << c) != 0).collect();
                let k = idx.len();
                let sub = DMatrix::from_fn(k, k, |a, b| g[(idx[a], idx[b])]);
                if k == 0 {
                    table_start[mask] = inv.len();
                    continue;
                }
                let eig = sub.clone().symmetric_eigenvalues();
                if eig.min() <= 1e-10 * eig.max().abs().max(f64::MIN_POSITIVE) {
                    continue;
                }
                if let Some(ch) = sub.cholesky() {
                    let si = ch.inverse();
                    table_start[mask] = inv.len();
                    for a in 0..k {
                        for b in 0..k {
                            inv.push(si[(a, b)]);
                        }
                    }
                }
            }
        }
        let l = m + 3 * nf;
        let mut guess = vec![OPEN; nc];
        for i in 0..nf {
            guess[m + i] = STICK;
        }
        ContactSolver {
            n,
            m,
            nf,
            nc,
            j: jm.as_slice().to_vec(),
            minv_j: minv_j.as_slice().to_vec(),
            g: g.as_slice().to_vec(),
            table_start,
            inv,
            guess,
            v0: vec![0.0; nc],
            lam: vec![0.0; nc],
            rhs: vec![0.0; nc],
            eidx: vec![0; nc],
            lcp: LcpSolver::new(l),
            lcp_m: DMatrix::zeros(l, l),
            lcp_q: DVector::zeros(l),
            lcp_z: DVector::zeros(l),
            lcp_w: DVector::zeros(l),
            lemke_calls: 0,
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
    fn gat(&self, a: usize, b: usize) -> f64 {
        self.g[a + b * self.nc]
    }

    /// Solves for u (n), P_N (m) and P_T (nf). `b`: normal offsets (m);
    /// `active`: which normal rows take part (others get P = 0); `c`:
    /// friction bounds (nf, >= 0). Allocates nothing.
    pub(crate) fn solve(
        &mut self,
        u_free: &[f64],
        b: &[f64],
        active: &[bool],
        c: &[f64],
        u: &mut [f64],
        p: &mut [f64],
        pt: &mut [f64],
    ) -> Result<(), StepError> {
        let (n, m, nc) = (self.n, self.m, self.nc);
        for k in 0..n {
            u[k] = u_free[k];
        }
        if nc == 0 {
            return Ok(());
        }
        for cc in 0..nc {
            let col = &self.j[cc * n..(cc + 1) * n];
            let mut s = 0.0;
            for k in 0..n {
                s += col[k] * u_free[k];
            }
            self.v0[cc] = if cc < m { s + b[cc] } else { s };
        }
        if nc == 1 && m == 1 {
            // One frictionless constraint: P = max(0, −r_free / G).
            let v = self.v0[0];
            let lam = if active[0] && v < 0.0 { -v / self.g[0] } else { 0.0 };
            self.guess[0] = if lam > 0.0 { CLOSED } else { OPEN };
            self.lam[0] = lam;
        } else if !self.active_set(active, c) {
            self.lemke(active, c)?;
        }
        for cc in 0..nc {
            let l = self.lam[cc];
            if l != 0.0 {
                let col = &self.minv_j[cc * n..(cc + 1) * n];
                for k in 0..n {
                    u[k] += col[k] * l;
                }
            }
        }
        p.copy_from_slice(&self.lam[..m]);
        pt.copy_from_slice(&self.lam[m..]);
        Ok(())
    }

    /// Primal–dual active set from the stored guess; true if a guess
    /// passed every check (its λ is then in `lam`).
    fn active_set(&mut self, active: &[bool], c: &[f64]) -> bool {
        let (m, nc) = (self.m, self.nc);
        if self.table_start.is_empty() {
            return false;
        }
        for i in 0..self.nf {
            if c[i] == 0.0 {
                self.guess[m + i] = FREE;
            } else if self.guess[m + i] == FREE {
                self.guess[m + i] = STICK;
            }
        }
        for j in 0..m {
            if !active[j] {
                self.guess[j] = OPEN;
            }
        }
        let max_iter = 2 * nc + 4;
        for _ in 0..max_iter {
            // Equalities E: closed normals and sticking frictions.
            let mut mask = 0usize;
            let mut k = 0usize;
            for cc in 0..nc {
                let gs = self.guess[cc];
                let in_e = if cc < m { gs == CLOSED } else { gs == STICK };
                if in_e {
                    mask |= 1 << cc;
                    self.eidx[k] = cc;
                    k += 1;
                    self.lam[cc] = 0.0;
                } else {
                    self.lam[cc] = if cc < m {
                        0.0
                    } else {
                        match gs {
                            SLIDE_POS => -c[cc - m],
                            SLIDE_NEG => c[cc - m],
                            _ => 0.0,
                        }
                    };
                }
            }
            let start = self.table_start[mask];
            if start == usize::MAX {
                return false;
            }
            for a in 0..k {
                let ea = self.eidx[a];
                let mut s = self.v0[ea];
                for cc in 0..nc {
                    let l = self.lam[cc];
                    if l != 0.0 {
                        s += self.gat(ea, cc) * l;
                    }
                }
                self.rhs[a] = -s;
            }
            for a in 0..k {
                let row = &self.inv[start + a * k..start + (a + 1) * k];
                let mut s = 0.0;
                for bb in 0..k {
                    s += row[bb] * self.rhs[bb];
                }
                self.lam[self.eidx[a]] = s;
            }
            // Scale for the round-off tolerances.
            let mut vs = f64::MIN_POSITIVE;
            for cc in 0..nc {
                vs = vs.max(self.v0[cc].abs()).max((self.gat(cc, cc) * self.lam[cc]).abs());
            }
            let tol = TOL * vs;
            let mut ok = true;
            for cc in 0..nc {
                let gs = self.guess[cc];
                if cc < m {
                    if !active[cc] {
                        continue;
                    }
                    if gs == CLOSED {
                        if self.lam[cc] < -tol / self.gat(cc, cc) {
                            self.guess[cc] = OPEN;
                            ok = false;
                        }
                    } else if self.resid(cc) < -tol {
                        self.guess[cc] = CLOSED;
                        ok = false;
                    }
                } else {
                    let ci = c[cc - m];
                    match gs {
                        STICK => {
                            let l = self.lam[cc];
                            let slack = tol / self.gat(cc, cc);
                            if l > ci + slack {
                                self.guess[cc] = SLIDE_NEG;
                                ok = false;
                            } else if l < -ci - slack {
                                self.guess[cc] = SLIDE_POS;
                                ok = false;
                            }
                        }
                        SLIDE_POS => {
                            if self.resid(cc) < -tol {
                                self.guess[cc] = STICK;
                                ok = false;
                            }
                        }
                        SLIDE_NEG => {
                            if self.resid(cc) > tol {
                                self.guess[cc] = STICK;
                                ok = false;
                            }
                        }
                        _ => {}
                    }
                }
            }
            if ok {
                // Clamp round-off so that P_N >= 0 and |P_T| <= c hold exactly.
                for cc in 0..nc {
                    if cc < m {
                        if self.lam[cc] < 0.0 {
                            self.lam[cc] = 0.0;
                        }
                    } else {
                        let ci = c[cc - m];
                        self.lam[cc] = self.lam[cc].clamp(-ci, ci);
                    }
                }
                return true;
            }
        }
        false
    }

    #[inline]
    fn resid(&self, a: usize) -> f64 {
        let mut s = self.v0[a];
        for cc in 0..self.nc {
            let l = self.lam[cc];
            if l != 0.0 {
                s += self.gat(a, cc) * l;
            }
        }
        s
    }

    /// Lemke on the Stewart–Trinkle LCP; sets `lam` and the guess.
    fn lemke(&mut self, active: &[bool], c: &[f64]) -> Result<(), StepError> {
        self.lemke_calls += 1;
        let (m, nf) = (self.m, self.nf);
        let l = m + 3 * nf;
        let (b1, b2, sg) = (m, m + nf, m + 2 * nf);
        self.lcp_m.fill(0.0);
        for a in 0..m {
            if !active[a] {
                self.lcp_m[(a, a)] = 1.0;
                self.lcp_q[a] = 1.0;
                continue;
            }
            self.lcp_q[a] = self.v0[a];
            for bb in 0..m {
                if active[bb] {
                    self.lcp_m[(a, bb)] = self.gat(a, bb);
                }
            }
            for i in 0..nf {
                let v = self.gat(a, m + i);
                self.lcp_m[(a, b1 + i)] = v;
                self.lcp_m[(a, b2 + i)] = -v;
            }
        }
        for i in 0..nf {
            let ti = m + i;
            for bb in 0..m {
                if active[bb] {
                    let v = self.gat(ti, bb);
                    self.lcp_m[(b1 + i, bb)] = v;
                    self.lcp_m[(b2 + i, bb)] = -v;
                }
            }
            for i2 in 0..nf {
                let v = self.gat(ti, m + i2);
                self.lcp_m[(b1 + i, b1 + i2)] = v;
                self.lcp_m[(b1 + i, b2 + i2)] = -v;
                self.lcp_m[(b2 + i, b1 + i2)] = -v;
                self.lcp_m[(b2 + i, b2 + i2)] = v;
            }
            self.lcp_m[(b1 + i, sg + i)] = 1.0;
            self.lcp_m[(b2 + i, sg + i)] = 1.0;
            self.lcp_m[(sg + i, b1 + i)] = -1.0;
            self.lcp_m[(sg + i, b2 + i)] = -1.0;
            self.lcp_q[b1 + i] = self.v0[ti];
            self.lcp_q[b2 + i] = -self.v0[ti];
            self.lcp_q[sg + i] = c[i];
        }
        debug_assert_eq!(self.lcp_m.nrows(), l);
        self.lcp
            .solve(&self.lcp_m, &self.lcp_q, &mut self.lcp_z, &mut self.lcp_w)
            .map_err(|e| StepError::Contact(e.to_string()))?;
        for a in 0..m {
            let p = if active[a] { self.lcp_z[a].max(0.0) } else { 0.0 };
            self.lam[a] = p;
            self.guess[a] = if p > 0.0 { CLOSED } else { OPEN };
        }
        for i in 0..nf {
            let ci = c[i];
            let pt = (self.lcp_z[b1 + i] - self.lcp_z[b2 + i]).clamp(-ci, ci);
            self.lam[m + i] = pt;
            self.guess[m + i] = if ci == 0.0 {
                FREE
            } else if pt >= ci * (1.0 - 1e-9) {
                SLIDE_NEG
            } else if pt <= -ci * (1.0 - 1e-9) {
                SLIDE_POS
            } else {
                STICK
            };
        }
        Ok(())
    }
}
