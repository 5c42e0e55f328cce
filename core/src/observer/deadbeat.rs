//! Moving-window deadbeat observer for the discrete LCS (6.14), §6.3, with
//! inputs (Remark 6.3).
//!
//! The window holds the N = 2n newest samples (n degrees of freedom, so N
//! is the number of states), indices k−N+1 … k. With x0 := x_{k−N+1},
//! the window equations (6.16)–(6.21) with inputs and the offset constant
//! c0 read
//!
//! ```text
//! Y = O x0 + M W + N V,   Z = Ō x0 + M̄ W + N̄ V + 1⊗c0,   0 <= Z ⟂ W >= 0,
//! x_k = A^{N−1} x0 + Q W + R V.
//! ```
//!
//! Eliminating x0 = O†(Y − M W − N V) (6.23) gives the window LCP
//! (6.24)/(6.27) for W and then x_k. Note: the seed prints A^k in the first
//! line of (6.27); eliminating x0 from x_k = A^{N−1}x0 + QW + RV shows it
//! must be A^{N−1} (as in (6.25)/(6.26)), which is what is used here.
//!
//! Timing: after sample k the estimate is x̂_k (`estimate_offset` = 0).
//! The velocity output `u_hat` is u(t_k) by (E1) of `instant`
//! (docs/estimate-instant.md), not the scheme's backward difference
//! (`x_hat` keeps that).
//! Until the window is full (the first N−1 samples) the estimate is the
//! open-loop prediction of the LCS (6.14) from the initial estimate, driven
//! by the measured inputs. O† is the pseudo-inverse with singular values
//! below a tolerance relative to the largest one treated as zero; the
//! observer refuses models whose O is rank deficient or whose window LCP
//! matrix is not a P-matrix (the sufficient observability condition of §6.3,
//! decided by `analysis::DeadbeatWindow`). Note that with more outputs than
//! needed (pN > 2n) x0 = O†(…) is a least-squares elimination, so (6.24)
//! is a relaxation of the MLCP (6.22); it is exact whenever its solution is
//! unique, which the P-matrix condition guarantees.
//!
//! Each step solves the window LCP; with a P-matrix its solution is unique,
//! so the previous step's active set is tried first (one small elimination,
//! accepted only if it satisfies the complementarity conditions) and
//! Lemke's method runs when the contact pattern in the window changes.
//!
//! Friction: the window is built on the seed's frictionless LCS (6.14)
//! ([`DiscreteLcs::new`]), also for models with Coulomb contacts, so its
//! reconstruction is exact for frictionless plants only. The window
//! formulation does carry over to friction channels (W then holds the
//! friction impulses, the window problem is a box variational inequality
//! with the same matrix, unique if that is a P-matrix), but the P-matrix
//! condition fails structurally: a friction contact whose tangential
//! velocity is measured has z_T,i = function of Y, so its rows of
//! M̄ − Ō O† M vanish, and on every other model we tried the friction
//! entries give negative principal minors (docs/discrete-friction.md §5,
//! test `deadbeat_window_with_friction_is_not_a_p_matrix`).

use super::discrete::{load_discrete_state, save_discrete_state, set_stacked_estimate, Fingerprint, StateId};
use super::instant::InstantVelocity;
use super::api::{check_sample, Observer, ObserverConfig, ObserverError, Sample};
use crate::gains::ObserverKind;
use crate::model::Model;
use nalgebra::DMatrix;
use crate::analysis;
use crate::lcp::LcpSolver;
use crate::lcs::DiscreteLcs;
use nalgebra::DVector;

/// The moving-window deadbeat observer (6.26)–(6.27).
pub struct DeadbeatObserver {
    dt: f64,
    dof: usize,
    dims: (usize, usize, usize),
    window: usize,
    lcs: DiscreteLcs,
    // Precomputed (6.27) on the stacked window u = (Y, V, W'), with the LCP
    // equilibrated by S = diag(s): W = S W', Z' = S Z, so that
    // M' = S (M̄ − Ō O† M) S stays a P-matrix with unit diagonal.
    /// M' (Nm×Nm).
    lcp_m: DMatrix<f64>,
    /// q' = k_yv·(Y, V) + k_c: k_yv = S [Ō O†, N̄ − Ō O† N], k_c = S (1⊗c0).
    k_yv: DMatrix<f64>,
    k_c: DVector<f64>,
    /// x_k = x_mat·(Y, V, W'): [A^{N−1} O†, R − A^{N−1} O† N, (Q − A^{N−1} O† M) S].
    x_mat: DMatrix<f64>,
    /// Equilibration S (diagonal).
    lcp_scale: DVector<f64>,
    lcp_window: WarmLcp,
    lcp_step: LcpSolver,
    fingerprint: u64,
    // State: estimate and the window (Y, V oldest first; W' of the last solve).
    x: DVector<f64>,
    win: DVector<f64>,
    samples: u64,
    /// û(t_k) by (E1), the `u_hat` output.
    instant: InstantVelocity,
    // Scratch.
    x_next: DVector<f64>,
    win_new: DVector<f64>,
    q_win: DVector<f64>,
    z_win: DVector<f64>,
    q_step: DVector<f64>,
    z_step: DVector<f64>,
    w_step: DVector<f64>,
}

impl DeadbeatObserver {
    /// Builds the observer (allocating); fails on a configuration that cannot work.
    pub fn new(model: &Model, cfg: &ObserverConfig) -> Result<Self, ObserverError> {
        if !(cfg.dt > 0.0 && cfg.dt.is_finite()) {
            return Err(ObserverError::Config(format!("dt must be positive and finite, got {}", cfg.dt)));
        }
        let (n, m, p, s) = (model.dof(), model.num_constraints(), model.num_outputs(), model.num_inputs());
        let ns = 2 * n;
        let big_n = ns;
        let lcs = DiscreteLcs::new(model, cfg.dt);
        // (6.16)–(6.28) with O† of relative tolerance, shared with the analysis.
        let win = analysis::DeadbeatWindow::new(&lcs).map_err(ObserverError::Config)?;
        debug_assert_eq!(win.len, big_n);
        if win.rank < ns {
            return Err(ObserverError::Config(format!(
                "the deadbeat observer needs an observable linear part: rank O = {} < {} states for this output",
                win.rank, ns
            )));
        }
        if win.p_matrix.result != analysis::PMatrixTest::Yes {
            return Err(ObserverError::Config(format!(
                "the deadbeat observer's window LCP matrix M̄ − Ō O† M (6.24) is {} a P-matrix for this output, \
                 so the state is not known to be reconstructible (§6.3); measure more or other positions",
                if win.p_matrix.result == analysis::PMatrixTest::No { "not" } else { "not provably" }
            )));
        }
        let (ny, nv, nm) = (big_n * p, big_n * s, big_n * m);
        // Equilibrate to unit diagonal (a P-matrix has a positive one): keeps
        // the solution and the P property, and gives entries of order one
        // (the raw ones scale with powers of Δt).
        let sc = DVector::from_fn(nm, |i, _| 1.0 / win.lcp_matrix[(i, i)].sqrt());
        let sd = DMatrix::from_diagonal(&sc);
        let lcp_m = &sd * &win.lcp_matrix * &sd;
        let mut k_yv = DMatrix::zeros(nm, ny + nv);
        k_yv.columns_mut(0, ny).copy_from(&(&sd * &win.lcp_y));
        k_yv.columns_mut(ny, nv).copy_from(&(&sd * &win.lcp_v));
        let k_c = &sd * &win.lcp_c;
        let mut x_mat = DMatrix::zeros(ns, ny + nv + nm);
        x_mat.columns_mut(0, ny).copy_from(&win.x_y);
        x_mat.columns_mut(ny, nv).copy_from(&win.x_v);
        x_mat.columns_mut(ny + nv, nm).copy_from(&(&win.x_w * &sd));

        let mut fp = Fingerprint::new();
        fp.add_u64(ObserverKind::Deadbeat as u64);
        fp.add_f64(cfg.dt);
        for mat in [&lcs.a, &lcs.b, &lcs.c, &lcs.d, &lcs.e, &lcs.f, &lcs.g] {
            fp.add_matrix(mat);
        }
        fp.add_slice(lcs.c0.as_slice());

        let mut obs = DeadbeatObserver {
            dt: cfg.dt,
            dof: n,
            dims: (p, s, m),
            window: big_n,
            lcp_window: WarmLcp::new(nm),
            lcp_m,
            k_yv,
            k_c,
            x_mat,
            lcp_scale: sc,
            lcp_step: LcpSolver::new(m),
            fingerprint: fp.finish(),
            x: DVector::zeros(ns),
            win: DVector::zeros(ny + nv + nm),
            samples: 0,
            instant: InstantVelocity::new(model, cfg.dt),
            x_next: DVector::zeros(ns),
            win_new: DVector::zeros(ny + nv + nm),
            q_win: DVector::zeros(nm),
            z_win: DVector::zeros(nm),
            q_step: DVector::zeros(m),
            z_step: DVector::zeros(m),
            w_step: DVector::zeros(m),
            lcs,
        };
        obs.reset(&cfg.q0_hat, &cfg.u0_hat);
        Ok(obs)
    }

    /// Window length N (samples).
    pub fn window_len(&self) -> usize {
        self.window
    }

    /// True once N samples have been received (the estimate is then the
    /// window reconstruction (6.27), not the open-loop prediction).
    pub fn window_full(&self) -> bool {
        self.samples >= self.window as u64
    }

    /// Full scheme state x̂ = (q̂, û), û the backward difference of (6.4).
    pub fn x_hat(&self) -> &[f64] {
        self.x.as_slice()
    }

    /// Percussions W = (w_{k−N+1} … w_k) of the last window solution.
    pub fn window_percussions(&self) -> Vec<f64> {
        let off = self.win.len() - self.lcp_scale.len();
        self.win.rows(off, self.lcp_scale.len()).iter().zip(self.lcp_scale.iter()).map(|(w, s)| w * s).collect()
    }

    /// Window LCP solves: (taken from the previous active set, by Lemke).
    pub fn lcp_counts(&self) -> (u64, u64) {
        (self.lcp_window.warm_hits, self.lcp_window.full_solves)
    }

    /// Open-loop LCS step (6.14) x̂_{k−1} -> x̂_k with v_{k−1}, the newest
    /// input of the (not yet shifted) window.
    fn open_loop(&mut self) -> Result<(), ObserverError> {
        let (p, s, _) = self.dims;
        let v_prev = self.win.rows(self.window * p + (self.window - 1) * s, s);
        let lcs = &self.lcs;
        self.q_step.copy_from(&lcs.c0);
        self.q_step.gemv(1.0, &lcs.c, &self.x, 1.0);
        self.q_step.gemv(1.0, &lcs.f, &v_prev, 1.0);
        self.lcp_step
            .solve(&lcs.d, &self.q_step, &mut self.w_step, &mut self.z_step)
            .map_err(|e| ObserverError::Numerics(format!("deadbeat open-loop LCP: {}", e)))?;
        self.x_next.gemv(1.0, &lcs.a, &self.x, 0.0);
        self.x_next.gemv(1.0, &lcs.b, &self.w_step, 1.0);
        self.x_next.gemv(1.0, &lcs.e, &v_prev, 1.0);
        Ok(())
    }

    /// Window reconstruction (6.27) from the shifted window in `win_new`.
    fn reconstruct(&mut self) -> Result<(), ObserverError> {
        let nyv = self.k_yv.ncols();
        let nm = self.k_c.len();
        self.q_win.copy_from(&self.k_c);
        self.q_win.gemv(1.0, &self.k_yv, &self.win_new.rows(0, nyv), 1.0);
        self.lcp_window
            .solve(&self.lcp_m, &self.q_win, &mut self.win_new.rows_mut(nyv, nm), &mut self.z_win)
            .map_err(|e| ObserverError::Numerics(format!("deadbeat window LCP (6.24): {}", e)))?;
        self.x_next.gemv(1.0, &self.x_mat, &self.win_new, 0.0);
        Ok(())
    }

    fn state_id(&self) -> StateId {
        let (p, s, m) = self.dims;
        StateId {
            kind: ObserverKind::Deadbeat,
            dims: [self.dof as u32, m as u32, s as u32, p as u32],
            dt: self.dt,
            fingerprint: self.fingerprint,
        }
    }
}

/// LCP solver for a P-matrix (unique solution) that first tries the
/// previous solution's active set J: solve M_JJ z_J = −q_J, and accept if
/// z_J >= 0 and w = M z + q >= 0 off J (to the LCP solver's relative
/// tolerance); by uniqueness that is the solution. Otherwise Lemke.
/// Windows without impacts, or in sustained contact, keep their active
/// set, so most steps need one small elimination instead of pivoting.
struct WarmLcp {
    lemke: LcpSolver,
    active: Vec<bool>,
    idx: Vec<usize>,
    a: Vec<f64>,
    b: Vec<f64>,
    warm_hits: u64,
    full_solves: u64,
}

/// Relative acceptance tolerance of a warm-started solution.
const WARM_TOL: f64 = 1e-9;

impl WarmLcp {
    fn new(n: usize) -> Self {
        WarmLcp {
            lemke: LcpSolver::new(n),
            active: vec![false; n],
            idx: Vec::with_capacity(n),
            a: vec![0.0; n * n],
            b: vec![0.0; n],
            warm_hits: 0,
            full_solves: 0,
        }
    }

    fn reset(&mut self) {
        self.active.fill(false);
    }

    fn solve<SZ>(
        &mut self,
        m: &DMatrix<f64>,
        q: &DVector<f64>,
        z: &mut nalgebra::Matrix<f64, nalgebra::Dyn, nalgebra::U1, SZ>,
        w: &mut DVector<f64>,
    ) -> Result<(), crate::lcp::LcpError>
    where
        SZ: nalgebra::RawStorageMut<f64, nalgebra::Dyn, nalgebra::U1>,
    {
        if self.try_active_set(m, q, z, w) {
            self.warm_hits += 1;
            return Ok(());
        }
        self.lemke.solve(m, q, z, w)?;
        self.full_solves += 1;
        for i in 0..q.len() {
            self.active[i] = z[i] > 0.0;
        }
        Ok(())
    }

    fn try_active_set<SZ>(
        &mut self,
        m: &DMatrix<f64>,
        q: &DVector<f64>,
        z: &mut nalgebra::Matrix<f64, nalgebra::Dyn, nalgebra::U1, SZ>,
        w: &mut DVector<f64>,
    ) -> bool
    where
        SZ: nalgebra::RawStorageMut<f64, nalgebra::Dyn, nalgebra::U1>,
    {
        let n = q.len();
        if q.iter().any(|x| !x.is_finite()) {
            return false;
        }
        self.idx.clear();
        self.idx.extend((0..n).filter(|&i| self.active[i]));
        let k = self.idx.len();
        // Gaussian elimination with partial pivoting on M_JJ z_J = −q_J.
        for (r, &i) in self.idx.iter().enumerate() {
            for (c, &j) in self.idx.iter().enumerate() {
                self.a[r * k + c] = m[(i, j)];
            }
            self.b[r] = -q[i];
        }
        for c in 0..k {
            let mut piv = c;
            for r in c + 1..k {
                if self.a[r * k + c].abs() > self.a[piv * k + c].abs() {
                    piv = r;
                }
            }
            if !(self.a[piv * k + c].abs() > 1e-14) {
                return false;
            }
            if piv != c {
                for j in 0..k {
                    self.a.swap(c * k + j, piv * k + j);
                }
                self.b.swap(c, piv);
            }
            let d = self.a[c * k + c];
            for r in c + 1..k {
                let f = self.a[r * k + c] / d;
                if f != 0.0 {
                    for j in c..k {
                        self.a[r * k + j] -= f * self.a[c * k + j];
                    }
                    self.b[r] -= f * self.b[c];
                }
            }
        }
        for c in (0..k).rev() {
            let mut v = self.b[c];
            for j in c + 1..k {
                v -= self.a[c * k + j] * self.b[j];
            }
            self.b[c] = v / self.a[c * k + c];
            if !(self.b[c] >= 0.0) {
                return false;
            }
        }
        z.fill(0.0);
        for (r, &i) in self.idx.iter().enumerate() {
            z[i] = self.b[r];
        }
        let mut scale = f64::MIN_POSITIVE;
        for i in 0..n {
            let mut v = q[i];
            let mut mag = q[i].abs();
            for &j in &self.idx {
                v += m[(i, j)] * z[j];
                mag = mag.max((m[(i, j)] * z[j]).abs());
            }
            w[i] = v;
            scale = scale.max(mag);
        }
        let tol = WARM_TOL * scale;
        for i in 0..n {
            if self.active[i] {
                if w[i].abs() > tol {
                    return false;
                }
                w[i] = 0.0;
            } else if w[i] < -tol {
                return false;
            } else if w[i] < 0.0 {
                w[i] = 0.0;
            }
        }
        true
    }
}

impl Observer for DeadbeatObserver {
    fn kind(&self) -> ObserverKind {
        ObserverKind::Deadbeat
    }

    fn dt(&self) -> f64 {
        self.dt
    }

    /// Restarts from (q̂0, û0) with an empty window; lengths other than n
    /// leave the estimate unchanged.
    fn reset(&mut self, q0_hat: &[f64], u0_hat: &[f64]) {
        set_stacked_estimate(&mut self.x, self.dof, q0_hat, u0_hat);
        self.instant.set(&self.x.as_slice()[self.dof..]);
        self.win.fill(0.0);
        self.lcp_window.reset();
        self.samples = 0;
    }

    fn step(&mut self, sample: &Sample) -> Result<(), ObserverError> {
        check_sample(self.dims, sample)?;
        let (p, s, _) = self.dims;
        let big_n = self.window;
        let (ny, nv) = (big_n * p, big_n * s);
        // Shifted window into scratch (committed only on success).
        self.win_new.rows_mut(0, ny - p).copy_from(&self.win.rows(p, ny - p));
        self.win_new.rows_mut(ny - p, p).copy_from_slice(sample.y);
        self.win_new.rows_mut(ny, nv - s).copy_from(&self.win.rows(ny + s, nv - s));
        self.win_new.rows_mut(ny + nv - s, s).copy_from_slice(sample.f);
        if self.samples + 1 >= big_n as u64 {
            self.reconstruct()?;
        } else if self.samples == 0 {
            self.x_next.copy_from(&self.x);
        } else {
            self.open_loop()?;
        }
        if self.x_next.iter().any(|v| !v.is_finite()) {
            return Err(ObserverError::Numerics("deadbeat estimate became non-finite".into()));
        }
        std::mem::swap(&mut self.x, &mut self.x_next);
        std::mem::swap(&mut self.win, &mut self.win_new);
        if self.samples > 0 {
            let (q, u) = self.x.as_slice().split_at(self.dof);
            self.instant.apply(q, u, sample.f);
        }
        self.samples += 1;
        Ok(())
    }

    fn q_hat(&self) -> &[f64] {
        &self.x.as_slice()[..self.dof]
    }

    fn u_hat(&self) -> &[f64] {
        self.instant.get()
    }

    fn scheme_u_hat(&self) -> &[f64] {
        &self.x.as_slice()[self.dof..]
    }

    fn estimate_offset(&self) -> i32 {
        0
    }

    fn save_state(&self, out: &mut Vec<u8>) {
        // Active set of the warm-started window LCP: saved too, so a
        // restored run repeats the original bit for bit.
        let flags: Vec<f64> = self.lcp_window.active.iter().map(|&a| if a { 1.0 } else { 0.0 }).collect();
        save_discrete_state(out, &self.state_id(), self.samples, &[self.x.as_slice(), self.win.as_slice(), self.instant.get(), &flags]);
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), ObserverError> {
        let id = self.state_id();
        let mut flags = vec![0.0; self.lcp_window.active.len()];
        let nxw = self.x.len() + self.win.len() + self.dof;
        let mut dst = [self.x.as_mut_slice(), self.win.as_mut_slice(), self.instant.get_mut(), flags.as_mut_slice()];
        self.samples = load_discrete_state(bytes, &id, &mut dst, |v| {
            if v[nxw..].iter().all(|&f| f == 0.0 || f == 1.0) {
                Ok(())
            } else {
                Err("bad active-set flags".into())
            }
        })?;
        for (a, &f) in self.lcp_window.active.iter_mut().zip(&flags) {
            *a = f == 1.0;
        }
        Ok(())
    }
}
