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
//! Until the window is full (the first N−1 samples) the estimate is the
//! open-loop prediction of the LCS (6.14) from the initial estimate, driven
//! by the measured inputs. O† is the pseudo-inverse with singular values
//! below a tolerance relative to the largest one treated as zero; the
//! observer refuses models whose O is rank deficient or whose window LCP
//! matrix is not a P-matrix (the sufficient observability condition of §6.3).

use super::passivity::{Fingerprint, StateHeader, StateReader, StateWriter};
use super::*;
use crate::analysis;
use crate::lcp::LcpSolver;
use crate::lcs::DiscreteLcs;
use nalgebra::DVector;

pub struct DeadbeatObserver {
    dt: f64,
    dof: usize,
    dims: (usize, usize, usize),
    window: usize,
    lcs: DiscreteLcs,
    // Precomputed (6.27), with the LCP equilibrated by S = diag(s):
    // Z' = S Z, W = S W', so M' = S M_lcp S stays a P-matrix.
    /// S (M̄ − Ō O† M) S.
    lcp_m: DMatrix<f64>,
    /// S Ō O†.
    k_y: DMatrix<f64>,
    /// S (N̄ − Ō O† N).
    k_v: DMatrix<f64>,
    /// S (1⊗c0).
    k_c: DVector<f64>,
    /// A^{N−1} O†.
    x_y: DMatrix<f64>,
    /// (Q − A^{N−1} O† M) S.
    x_w: DMatrix<f64>,
    /// R − A^{N−1} O† N.
    x_v: DMatrix<f64>,
    /// Equilibration S (diagonal).
    lcp_scale: DVector<f64>,
    lcp_window: LcpSolver,
    lcp_step: LcpSolver,
    fingerprint: u64,
    // State: estimate and the window (oldest first).
    x: DVector<f64>,
    y_win: DVector<f64>,
    v_win: DVector<f64>,
    samples: u64,
    // Scratch.
    x_next: DVector<f64>,
    y_new: DVector<f64>,
    v_new: DVector<f64>,
    q_win: DVector<f64>,
    z_win: DVector<f64>,
    w_win: DVector<f64>,
    q_step: DVector<f64>,
    z_step: DVector<f64>,
    w_step: DVector<f64>,
}

impl DeadbeatObserver {
    pub fn new(model: &Model, cfg: &ObserverConfig) -> Result<Self, ObserverError> {
        if !(cfg.dt > 0.0 && cfg.dt.is_finite()) {
            return Err(ObserverError::Config(format!("dt must be positive and finite, got {}", cfg.dt)));
        }
        let (n, m, p, s) = (model.dof(), model.num_constraints(), model.num_outputs(), model.num_inputs());
        let ns = 2 * n;
        let big_n = ns;
        let lcs = DiscreteLcs::new(model, cfg.dt);
        // (6.16)–(6.28) with O† of relative tolerance, shared with the analysis.
        let win = analysis::DeadbeatWindow::new(&lcs);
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
        let nm = big_n * m;
        // Equilibrate to unit diagonal (a P-matrix has a positive one):
        // W = S W', Z' = S Z keeps the solution and the P property and gives
        // Lemke entries of order one (the raw ones are ~Δt^k).
        let sc = DVector::from_fn(nm, |i, _| 1.0 / win.lcp_matrix[(i, i)].sqrt());
        let sd = DMatrix::from_diagonal(&sc);
        let lcp_m = &sd * &win.lcp_matrix * &sd;
        let k_y = &sd * &win.lcp_y;
        let k_v = &sd * &win.lcp_v;
        let k_c = &sd * &win.lcp_c;
        let x_y = win.x_y.clone();
        let x_w = &win.x_w * &sd;
        let x_v = win.x_v.clone();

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
            lcp_m,
            k_y,
            k_v,
            k_c,
            x_y,
            x_w,
            x_v,
            lcp_scale: sc,
            lcp_window: LcpSolver::new(nm),
            lcp_step: LcpSolver::new(m),
            fingerprint: fp.finish(),
            x: DVector::zeros(ns),
            y_win: DVector::zeros(big_n * p),
            v_win: DVector::zeros(big_n * s),
            samples: 0,
            x_next: DVector::zeros(ns),
            y_new: DVector::zeros(big_n * p),
            v_new: DVector::zeros(big_n * s),
            q_win: DVector::zeros(nm),
            z_win: DVector::zeros(nm),
            w_win: DVector::zeros(nm),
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

    /// Full estimate x̂ = (q̂, û).
    pub fn x_hat(&self) -> &[f64] {
        self.x.as_slice()
    }

    /// Percussions W = (w_{k−N+1} … w_k) of the last window solution.
    pub fn window_percussions(&self) -> Vec<f64> {
        self.w_win.iter().zip(self.lcp_scale.iter()).map(|(w, s)| w * s).collect()
    }

    /// Open-loop LCS step (6.14) x̂_{k−1} -> x̂_k with v_{k−1}, the newest
    /// input of the (not yet shifted) window.
    fn open_loop(&mut self) -> Result<(), ObserverError> {
        let s = self.dims.1;
        let v_prev = self.v_win.rows((self.window - 1) * s, s);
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

    /// Window reconstruction (6.27) from y_new / v_new.
    fn reconstruct(&mut self) -> Result<(), ObserverError> {
        self.q_win.copy_from(&self.k_c);
        self.q_win.gemv(1.0, &self.k_y, &self.y_new, 1.0);
        self.q_win.gemv(1.0, &self.k_v, &self.v_new, 1.0);
        self.lcp_window
            .solve(&self.lcp_m, &self.q_win, &mut self.w_win, &mut self.z_win)
            .map_err(|e| ObserverError::Numerics(format!("deadbeat window LCP (6.24): {}", e)))?;
        self.x_next.gemv(1.0, &self.x_y, &self.y_new, 0.0);
        self.x_next.gemv(1.0, &self.x_w, &self.w_win, 1.0);
        self.x_next.gemv(1.0, &self.x_v, &self.v_new, 1.0);
        Ok(())
    }

    fn header(&self) -> StateHeader {
        let (p, s, m) = self.dims;
        StateHeader {
            kind: ObserverKind::Deadbeat,
            dims: [self.dof as u32, m as u32, p as u32, s as u32, self.window as u32],
            dt: self.dt,
            fingerprint: self.fingerprint,
        }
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
        let n = self.dof;
        if q0_hat.len() == n && u0_hat.len() == n {
            self.x.rows_mut(0, n).copy_from_slice(q0_hat);
            self.x.rows_mut(n, n).copy_from_slice(u0_hat);
        }
        self.y_win.fill(0.0);
        self.v_win.fill(0.0);
        self.w_win.fill(0.0);
        self.samples = 0;
    }

    fn step(&mut self, sample: &Sample) -> Result<(), ObserverError> {
        check_sample(self.dims, sample)?;
        let (p, s, _) = self.dims;
        let big_n = self.window;
        // Shifted window into scratch (committed only on success).
        self.y_new.rows_mut(0, (big_n - 1) * p).copy_from(&self.y_win.rows(p, (big_n - 1) * p));
        self.y_new.rows_mut((big_n - 1) * p, p).copy_from_slice(sample.y);
        self.v_new.rows_mut(0, (big_n - 1) * s).copy_from(&self.v_win.rows(s, (big_n - 1) * s));
        self.v_new.rows_mut((big_n - 1) * s, s).copy_from_slice(sample.f);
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
        std::mem::swap(&mut self.y_win, &mut self.y_new);
        std::mem::swap(&mut self.v_win, &mut self.v_new);
        self.samples += 1;
        Ok(())
    }

    fn q_hat(&self) -> &[f64] {
        &self.x.as_slice()[..self.dof]
    }

    fn u_hat(&self) -> &[f64] {
        &self.x.as_slice()[self.dof..]
    }

    fn estimate_offset(&self) -> i32 {
        0
    }

    fn save_state(&self, out: &mut Vec<u8>) {
        let mut w = StateWriter::begin(out, &self.header(), self.samples);
        w.f64s(self.x.as_slice());
        w.f64s(self.y_win.as_slice());
        w.f64s(self.v_win.as_slice());
        w.finish();
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), ObserverError> {
        let values = self.x.len() + self.y_win.len() + self.v_win.len();
        let mut r = StateReader::open(bytes, &self.header(), values)?;
        let samples = r.samples();
        r.f64s_into(self.x.as_mut_slice());
        r.f64s_into(self.y_win.as_mut_slice());
        r.f64s_into(self.v_win.as_mut_slice());
        self.samples = samples;
        Ok(())
    }
}
