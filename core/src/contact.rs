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
//! skew-symmetric, so Lemke processes it. Models with more than
//! `TABLE_MAX` constraints plus friction contacts use Lemke directly.

use crate::lcp::LcpSolver;
use nalgebra::{DMatrix, DVector};
use std::fmt;

/// A dimension known at compile time (`Fix<N>`, so small-model kernels
/// unroll and lose their bounds checks) or at run time (`Dyn`).
pub(crate) trait Dim: Copy {
    fn get(self) -> usize;
}
#[derive(Clone, Copy)]
pub(crate) struct Fix<const N: usize>;
impl<const N: usize> Dim for Fix<N> {
    #[inline(always)]
    fn get(self) -> usize {
        N
    }
}
#[derive(Clone, Copy)]
pub(crate) struct Dyn(pub usize);
impl Dim for Dyn {
    #[inline(always)]
    fn get(self) -> usize {
        self.0
    }
}

/// Calls `$body` with `$d` bound to the dimension `$n` as a `Dim`,
/// monomorphised for n <= 4.
macro_rules! with_dim {
    ($n:expr, $d:ident => $body:expr) => {
        match $n {
            1 => { let $d = $crate::contact::Fix::<1>; $body }
            2 => { let $d = $crate::contact::Fix::<2>; $body }
            3 => { let $d = $crate::contact::Fix::<3>; $body }
            4 => { let $d = $crate::contact::Fix::<4>; $body }
            n => { let $d = $crate::contact::Dyn(n); $body }
        }
    };
}
pub(crate) use with_dim;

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
    /// Delassus matrix JᵀM⁻¹J, nc×nc column-major, and 1 / its diagonal.
    g: Vec<f64>,
    g_inv_diag: Vec<f64>,
    /// Per subset mask: start in `inv` (usize::MAX when singular).
    table_start: Vec<usize>,
    /// Inverses of the principal sub-matrices, k×k row-major.
    inv: Vec<f64>,
    pub(crate) guess: Vec<u8>,
    v0: Vec<f64>,
    lam: Vec<f64>,
    rhs: Vec<f64>,
    resid: Vec<f64>,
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

    /// The same problem posed directly on the channels of an LCS:
    /// `z = v0 + G λ` with a general (not necessarily symmetric) channel
    /// matrix `g` (nc×nc, constraints first, then `nf` friction channels),
    /// normals 0 <= z ⟂ λ >= 0 and frictions −λ_i ∈ c_i Sign(z_i). Used by
    /// the discrete observers, whose channel matrix is D or D − L4 G B;
    /// solve it with [`solve_channels`](Self::solve_channels).
    pub(crate) fn from_channel_matrix(g: &DMatrix<f64>, nf: usize) -> ContactSolver {
        let nc = g.nrows();
        assert_eq!(g.ncols(), nc, "channel matrix must be square");
        assert!(nf <= nc);
        let m = nc - nf;
        let mut table_start = Vec::new();
        let mut inv = Vec::new();
        if nc <= TABLE_MAX {
            table_start = vec![usize::MAX; 1 << nc];
            for mask in 0usize..(1 << nc) {
                let idx: Vec<usize> = (0..nc).filter(|&c| mask & (1 << c) != 0).collect();
                let k = idx.len();
                if k == 0 {
                    table_start[mask] = inv.len();
                    continue;
                }
                let sub = DMatrix::from_fn(k, k, |a, b| g[(idx[a], idx[b])]);
                let sv = sub.clone().singular_values();
                if sv.min() <= 1e-10 * sv.max().max(f64::MIN_POSITIVE) {
                    continue;
                }
                if let Some(si) = sub.lu().try_inverse() {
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
        let (m, nc) = (self.m, self.nc);
        if nc == 0 {
            return Ok(());
        }
        self.v0.copy_from_slice(&v0[..nc]);
        if nc == 1 && m == 1 {
            let v = self.v0[0];
            let lam = if active[0] && v < 0.0 { -v * self.g_inv_diag[0] } else { 0.0 };
            self.guess[0] = if lam > 0.0 { CLOSED } else { OPEN };
            self.lam[0] = lam;
        } else if !self.active_set(active, c) {
            self.lemke(active, c)?;
        }
        lam_out[..nc].copy_from_slice(&self.lam[..nc]);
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
    fn gat(&self, a: usize, b: usize) -> f64 {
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
        if nc == 1 && m == 1 {
            // One frictionless constraint: P = max(0, −r_free / G).
            let v = self.v0[0];
            let lam = if active[0] && v < 0.0 { -v * self.g_inv_diag[0] } else { 0.0 };
            self.guess[0] = if lam > 0.0 { CLOSED } else { OPEN };
            self.lam[0] = lam;
        } else if !self.active_set(active, c) {
            self.lemke(active, c)?;
        }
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

    /// Primal–dual active set from the stored guess; true if a guess
    /// passed every check (its λ is then in `lam`).
    #[inline(always)]
    fn active_set(&mut self, active: &[bool], c: &[f64]) -> bool {
        if self.table_start.is_empty() {
            return false;
        }
        match self.nc {
            2 => self.active_set_in(Fix::<2>, active, c),
            3 => self.active_set_in(Fix::<3>, active, c),
            nc => self.active_set_in(Dyn(nc), active, c),
        }
    }

    #[inline(always)]
    fn active_set_in<C: Dim>(&mut self, dim: C, active: &[bool], c: &[f64]) -> bool {
        let nc = dim.get();
        let m = self.m;
        let g = &self.g[..nc * nc];
        let gid = &self.g_inv_diag[..nc];
        let v0 = &self.v0[..nc];
        let guess = &mut self.guess[..nc];
        let lam = &mut self.lam[..nc];
        let r = &mut self.resid[..nc];
        let rhs = &mut self.rhs[..nc];
        let eidx = &mut self.eidx[..nc];
        let c = &c[..nc - m];
        let active = &active[..m];
        for i in 0..nc - m {
            if c[i] == 0.0 {
                guess[m + i] = FREE;
            } else if guess[m + i] == FREE {
                guess[m + i] = STICK;
            }
        }
        for j in 0..m {
            if !active[j] {
                guess[j] = OPEN;
            }
        }
        let mut vmax = f64::MIN_POSITIVE;
        for &v in v0.iter() {
            if v.abs() > vmax {
                vmax = v.abs();
            }
        }
        let max_iter = 2 * nc + 4;
        for _ in 0..max_iter {
            // Equalities E: closed normals and sticking frictions; fixed λ elsewhere.
            let mut mask = 0usize;
            let mut k = 0usize;
            for cc in 0..nc {
                let gs = guess[cc];
                let in_e = if cc < m { gs == CLOSED } else { gs == STICK };
                lam[cc] = 0.0;
                if in_e {
                    mask |= 1 << cc;
                    eidx[k] = cc;
                    k += 1;
                } else if cc >= m {
                    if gs == SLIDE_POS {
                        lam[cc] = -c[cc - m];
                    } else if gs == SLIDE_NEG {
                        lam[cc] = c[cc - m];
                    }
                }
            }
            let mut start = self.table_start[mask];
            let mut probe = usize::MAX;
            if start == usize::MAX {
                // Dependent directions (e.g. a stop and a friction contact on
                // the same coordinate): a sticking friction cannot be an
                // equality together with the others. Solve without the last
                // one and let the resulting γ pick its sliding direction.
                let Some(a) = (0..k).rev().find(|&a| eidx[a] >= m) else { return false };
                probe = eidx[a];
                for b in a..k - 1 {
                    eidx[b] = eidx[b + 1];
                }
                k -= 1;
                mask &= !(1 << probe);
                start = self.table_start[mask];
                if start == usize::MAX {
                    return false;
                }
            }
            // r = v0 + G λ with the fixed part of λ.
            r.copy_from_slice(v0);
            for cc in 0..nc {
                let l = lam[cc];
                if l != 0.0 {
                    let col = &g[cc * nc..cc * nc + nc];
                    for a in 0..nc {
                        r[a] += col[a] * l;
                    }
                }
            }
            if k > 0 {
                // λ_E = −G_EE⁻¹ r_E, then r += G_{:,E} λ_E.
                for a in 0..k {
                    rhs[a] = -r[eidx[a]];
                }
                let inv = &self.inv[start..start + k * k];
                for a in 0..k {
                    let row = &inv[a * k..a * k + k];
                    let mut s = 0.0;
                    for b in 0..k {
                        s += row[b] * rhs[b];
                    }
                    lam[eidx[a]] = s;
                }
                for a in 0..k {
                    let e = eidx[a];
                    let l = lam[e];
                    let col = &g[e * nc..e * nc + nc];
                    for b in 0..nc {
                        r[b] += col[b] * l;
                    }
                }
            }
            let mut vs = vmax;
            for cc in 0..nc {
                let x = (g[cc * nc + cc] * lam[cc]).abs();
                if x > vs {
                    vs = x;
                }
            }
            let tol = TOL * vs;
            if probe != usize::MAX {
                if r[probe] > tol {
                    guess[probe] = SLIDE_POS;
                } else if r[probe] < -tol {
                    guess[probe] = SLIDE_NEG;
                } else {
                    return false;
                }
                continue;
            }
            let mut ok = true;
            for cc in 0..nc {
                let gs = guess[cc];
                if cc < m {
                    if !active[cc] {
                        continue;
                    }
                    if gs == CLOSED {
                        if lam[cc] < -tol * gid[cc] {
                            guess[cc] = OPEN;
                            ok = false;
                        } else if lam[cc] < 0.0 {
                            lam[cc] = 0.0; // round-off: keep P_N >= 0 exact
                        }
                    } else if r[cc] < -tol {
                        guess[cc] = CLOSED;
                        ok = false;
                    }
                } else {
                    let ci = c[cc - m];
                    match gs {
                        STICK => {
                            let l = lam[cc];
                            let slack = tol * gid[cc];
                            if l > ci + slack {
                                guess[cc] = SLIDE_NEG;
                                ok = false;
                            } else if l < -ci - slack {
                                guess[cc] = SLIDE_POS;
                                ok = false;
                            } else {
                                lam[cc] = l.clamp(-ci, ci); // round-off: |P_T| <= c exact
                            }
                        }
                        SLIDE_POS => {
                            if r[cc] < -tol {
                                guess[cc] = STICK;
                                ok = false;
                            }
                        }
                        SLIDE_NEG => {
                            if r[cc] > tol {
                                guess[cc] = STICK;
                                ok = false;
                            }
                        }
                        _ => {}
                    }
                }
            }
            if ok {
                return true;
            }
        }
        false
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    /// Checks z = v0 + Gλ against the channel relations; returns the
    /// largest violation relative to the problem's scale.
    fn channel_violation(g: &DMatrix<f64>, v0: &[f64], m: usize, c: &[f64], lam: &[f64]) -> f64 {
        let nc = v0.len();
        let z: Vec<f64> = (0..nc).map(|a| v0[a] + (0..nc).map(|b| g[(a, b)] * lam[b]).sum::<f64>()).collect();
        let scale = v0.iter().chain(&z).fold(1e-300f64, |s, x| s.max(x.abs()));
        let mut worst = 0.0f64;
        for a in 0..nc {
            if a < m {
                worst = worst.max((-lam[a]).max(0.0) / scale).max((-z[a]).max(0.0) / scale).max((lam[a] * z[a]).abs() / (scale * scale.max(lam[a].abs())));
            } else {
                let ci = c[a - m];
                worst = worst.max((lam[a].abs() - ci).max(0.0) / scale.max(ci));
                if lam[a].abs() < ci * (1.0 - 1e-9) {
                    worst = worst.max(z[a].abs() / scale);
                } else {
                    // −λ ∈ c Sign(z): λ and z not of the same sign.
                    worst = worst.max((lam[a] * z[a]).max(0.0) / (scale * ci.max(1e-300)));
                }
            }
        }
        worst
    }

    /// The channel form: on the plant's Delassus matrix it gives the same
    /// percussion effect as `solve`; on random nonsymmetric matrices with a
    /// positive definite symmetric part (the extended observer's D̄) the
    /// active-set answer and forced Lemke both satisfy the relations and
    /// agree (the solution is unique then).
    #[test]
    fn channel_form_solves_the_relations() {
        let mut rng = StdRng::seed_from_u64(19);
        let (mut nonsym_active, mut nonsym) = (0, 0);
        for _ in 0..300 {
            let n = rng.gen_range(1..=4);
            let m = rng.gen_range(0..=n.min(2));
            let nf = rng.gen_range(1..=2);
            let nc = m + nf;
            let a = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
            let mass = &a * a.transpose() + DMatrix::identity(n, n) * 0.3;
            let minv = mass.clone().cholesky().unwrap().inverse();
            let w_n = DMatrix::from_fn(n, m, |_, _| rng.gen_range(-1.0..1.0));
            let w_t = DMatrix::from_fn(n, nf, |_, _| rng.gen_range(-1.0..1.0));
            let u_free: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let b: Vec<f64> = (0..m).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let active = vec![true; m];
            let c: Vec<f64> = (0..nf).map(|_| rng.gen_range(0.0..1.0)).collect();
            // Plant form.
            let mut s = ContactSolver::new(&minv, &w_n, &w_t);
            let (mut u1, mut p1, mut t1) = (vec![0.0; n], vec![0.0; m], vec![0.0; nf]);
            s.solve(Dyn(n), &u_free, &b, &active, &c, &mut u1, &mut p1, &mut t1).unwrap();
            // Channel form on G = JᵀM⁻¹J with v0 = Jᵀu_free + (b, 0).
            let g = DMatrix::from_column_slice(nc, nc, &s.g);
            let v0: Vec<f64> = (0..nc).map(|cc| s.j[cc * n..cc * n + n].iter().zip(&u_free).map(|(x, y)| x * y).sum::<f64>() + if cc < m { b[cc] } else { 0.0 }).collect();
            let mut ch = ContactSolver::from_channel_matrix(&g, nf);
            let mut lam = vec![0.0; nc];
            ch.solve_channels(&v0, &active, &c, &mut lam).unwrap();
            let mut u2 = u_free.clone();
            for cc in 0..nc {
                for k in 0..n {
                    u2[k] += s.minv_j[cc * n + k] * lam[cc];
                }
            }
            for k in 0..n {
                assert!((u1[k] - u2[k]).abs() <= 1e-9, "channel form u {:?} vs plant {:?}", u2, u1);
            }
            // Nonsymmetric: G + K with K skew plus a little nonsymmetric noise, symmetric part PD.
            let sk = DMatrix::from_fn(nc, nc, |_, _| rng.gen_range(-0.5..0.5));
            let sk = &sk - sk.transpose();
            let gn = &g + DMatrix::identity(nc, nc) * 0.2 + sk;
            let mut ca = ContactSolver::from_channel_matrix(&gn, nf);
            let mut la = vec![0.0; nc];
            ca.solve_channels(&v0, &active, &c, &mut la).unwrap();
            let mut cl = ContactSolver::from_channel_matrix(&gn, nf);
            cl.table_start.clear();
            let mut ll = vec![0.0; nc];
            cl.solve_channels(&v0, &active, &c, &mut ll).unwrap();
            assert_eq!(cl.lemke_calls, 1);
            assert!(channel_violation(&gn, &v0, m, &c, &la) <= 1e-9, "active set: {:?}", la);
            assert!(channel_violation(&gn, &v0, m, &c, &ll) <= 1e-9, "Lemke: {:?}", ll);
            for k in 0..nc {
                assert!((la[k] - ll[k]).abs() <= 1e-8 * (1.0 + ll[k].abs()), "{:?} vs {:?}", la, ll);
            }
            nonsym += 1;
            nonsym_active += (ca.lemke_calls == 0) as usize;
        }
        assert!(nonsym_active * 10 >= nonsym * 7, "active set settled {} of {}", nonsym_active, nonsym);
    }

    /// The active-set path and Lemke on the Stewart–Trinkle LCP give the
    /// same u on random problems (u is unique; P may not be).
    #[test]
    fn active_set_agrees_with_lemke() {
        let mut rng = StdRng::seed_from_u64(7);
        let (mut via_active, mut cases) = (0, 0);
        for _ in 0..400 {
            let n = rng.gen_range(1..=4);
            let m = rng.gen_range(0..=n.min(2));
            let nf = rng.gen_range(0..=2);
            if m + nf == 0 || (m == 1 && nf == 0) {
                continue;
            }
            let a = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
            let mass = &a * a.transpose() + DMatrix::identity(n, n) * 0.3;
            let minv = mass.clone().cholesky().unwrap().inverse();
            let w_n = DMatrix::from_fn(n, m, |_, _| rng.gen_range(-1.0..1.0));
            // Friction directions may repeat a normal direction (as in the chapter-7 model).
            let w_t = DMatrix::from_fn(n, nf, |i, j| if j < m && rng.gen_bool(0.3) { w_n[(i, j)] } else { rng.gen_range(-1.0..1.0) });
            let mut s = ContactSolver::new(&minv, &w_n, &w_t);
            let u_free: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let b: Vec<f64> = (0..m).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let active: Vec<bool> = (0..m).map(|_| rng.gen_bool(0.8)).collect();
            let c: Vec<f64> = (0..nf).map(|_| if rng.gen_bool(0.1) { 0.0 } else { rng.gen_range(0.0..1.0) }).collect();
            let (mut u1, mut p1, mut t1) = (vec![0.0; n], vec![0.0; m], vec![0.0; nf]);
            s.solve(Dyn(n), &u_free, &b, &active, &c, &mut u1, &mut p1, &mut t1).unwrap();
            let used_lemke = s.lemke_calls > 0;
            // Force the Lemke path.
            let mut s2 = ContactSolver::new(&minv, &w_n, &w_t);
            s2.table_start.clear();
            let (mut u2, mut p2, mut t2) = (vec![0.0; n], vec![0.0; m], vec![0.0; nf]);
            s2.solve(Dyn(n), &u_free, &b, &active, &c, &mut u2, &mut p2, &mut t2).unwrap();
            assert_eq!(s2.lemke_calls, 1);
            for k in 0..n {
                assert!((u1[k] - u2[k]).abs() <= 1e-9, "u differs: {:?} vs {:?}", u1, u2);
            }
            cases += 1;
            if !used_lemke {
                via_active += 1;
            }
        }
        assert!(via_active * 10 >= cases * 9, "active set settled only {} of {} cases", via_active, cases);
    }
}
