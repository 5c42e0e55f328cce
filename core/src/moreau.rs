//! Moreau's midpoint time-stepping (3.59)–(3.62) for the linear model:
//!
//! ```text
//! q_M = q_k + Δt/2 u_k,  t_M = t_k + Δt/2
//! M (u_{k+1} − u_k) = (B f(t_M) − K q_M − D u_k) Δt + W P_N + W_T P_T    (3.60)
//! g_j(q_M) <= 0:  0 <= γ_j,k+1 + ε_j γ_j,k ⟂ P_N,j >= 0;  else P_N,j = 0  (3.61)
//! q_{k+1} = q_k + Δt/2 (u_k + u_{k+1})                                   (3.59)
//! ```
//!
//! Friction contacts are non-opening with known normal force (3.62 with
//! ε_T = 0), implicit in u_{k+1} as in the Paoli–Schatzman stepper. The
//! caller evaluates the inputs f at the midpoint t_M. Nothing allocates
//! per step.

use crate::contact::{check_slice, with_dim, ContactSolver, Dim, Dyn};
pub use crate::contact::StepError;
use crate::model::Model;
use crate::paoli_schatzman::{check_stepper_input, free_velocity, gaps, load_stepper_state, save_stepper_state, stepper_accessors, step_matrices};

/// Moreau midpoint stepper for one model and step Δt.
#[derive(Clone, Debug)]
pub struct Moreau {
    dt: f64,
    n: usize,
    m: usize,
    s: usize,
    nf: usize,
    a_q: Vec<f64>,
    a_u: Vec<f64>,
    b_f: Vec<f64>,
    w: Vec<f64>,
    offset: Vec<f64>,
    eps: Vec<f64>,
    fric_c: Vec<f64>,
    solver: ContactSolver,
    k: u64,
    q: Vec<f64>,
    u: Vec<f64>,
    p: Vec<f64>,
    pt: Vec<f64>,
    gaps: Vec<f64>,
    active: Vec<bool>,
    q_mid: Vec<f64>,
    g_mid: Vec<f64>,
    u_old: Vec<f64>,
    u_free: Vec<f64>,
    b: Vec<f64>,
}

impl Moreau {
    /// Builds the stepper; the state starts at rest (q = u = 0).
    pub fn new(model: &Model, dt: f64) -> Result<Moreau, StepError> {
        let (n, m, s, nf) = check_stepper_input(model, dt)?;
        let (a_q, a_u, b_f, minv) = step_matrices(model, dt);
        let wm = model.w_matrix();
        let mut mo = Moreau {
            dt,
            n,
            m,
            s,
            nf,
            a_q,
            a_u,
            b_f,
            w: wm.as_slice().to_vec(),
            offset: model.offsets().as_slice().to_vec(),
            eps: model.restitutions().as_slice().to_vec(),
            fric_c: model.friction.iter().map(|c| c.max_force() * dt).collect(),
            solver: ContactSolver::new(&minv, &wm, &model.w_friction()),
            k: 0,
            q: vec![0.0; n],
            u: vec![0.0; n],
            p: vec![0.0; m],
            pt: vec![0.0; nf],
            gaps: vec![0.0; m],
            active: vec![false; m],
            q_mid: vec![0.0; n],
            g_mid: vec![0.0; m],
            u_old: vec![0.0; n],
            u_free: vec![0.0; n],
            b: vec![0.0; m],
        };
        gaps(Dyn(n), &mo.w, &mo.offset, &mo.q, &mut mo.gaps);
        Ok(mo)
    }

    /// Initial state (q_0, u_0) at k = 0; clears percussions.
    pub fn set_state(&mut self, q0: &[f64], u0: &[f64]) -> Result<(), StepError> {
        check_slice("q0", q0, self.n)?;
        check_slice("u0", u0, self.n)?;
        self.q.copy_from_slice(q0);
        self.u.copy_from_slice(u0);
        self.k = 0;
        self.p.fill(0.0);
        self.pt.fill(0.0);
        self.solver.reset_guess();
        gaps(Dyn(self.n), &self.w, &self.offset, &self.q, &mut self.gaps);
        Ok(())
    }

    /// One step k → k+1 with inputs f = f(t_k + Δt/2) (length s). On error nothing changes.
    pub fn step(&mut self, f: &[f64]) -> Result<(), StepError> {
        check_slice("f", f, self.s)?;
        with_dim!(self.n, d => self.step_in(d, f))
    }

    #[inline(always)]
    fn step_in<D: Dim>(&mut self, d: D, f: &[f64]) -> Result<(), StepError> {
        let (n, h) = (d.get(), self.dt);
        {
            let (qm, q, u) = (&mut self.q_mid[..n], &self.q[..n], &self.u[..n]);
            for i in 0..n {
                qm[i] = q[i] + 0.5 * h * u[i];
            }
        }
        free_velocity(d, self.s, &self.a_u, &self.a_q, &self.b_f, &self.u, &self.q_mid, f, &mut self.u_free);
        // Index set of (3.61): g(q_M) <= 0; ξ = γ_{k+1} + ε γ_k.
        gaps(d, &self.w, &self.offset, &self.q_mid, &mut self.g_mid);
        let u = &self.u[..n];
        for j in 0..self.m {
            self.active[j] = self.g_mid[j] <= 0.0;
            let col = &self.w[j * n..j * n + n];
            let mut gamma = 0.0;
            for i in 0..n {
                gamma += col[i] * u[i];
            }
            self.b[j] = self.eps[j] * gamma;
        }
        self.u_old[..n].copy_from_slice(&self.u[..n]);
        self.solver.solve(d, &self.u_free, &self.b, &self.active, &self.fric_c, &mut self.u, &mut self.p, &mut self.pt)?;
        {
            let (q, u0, u1) = (&mut self.q[..n], &self.u_old[..n], &self.u[..n]);
            for i in 0..n {
                q[i] += 0.5 * h * (u0[i] + u1[i]);
            }
        }
        gaps(d, &self.w, &self.offset, &self.q, &mut self.gaps);
        self.k += 1;
        Ok(())
    }

    stepper_accessors!();

    /// Length of the full internal state: k, q, u, P, P_T and the contact guess.
    pub fn state_len(&self) -> usize {
        1 + 2 * self.n + 2 * (self.m + self.nf)
    }

    /// Writes the full internal state (length [`state_len`](Self::state_len)) into `out`.
    pub fn save_state(&self, out: &mut [f64]) -> Result<(), StepError> {
        save_stepper_state(out, self.k, &[&self.q, &self.u], &self.p, &self.pt, &self.solver)
    }

    /// Restores a state written by [`save_state`](Self::save_state); on error nothing changes.
    pub fn load_state(&mut self, s: &[f64]) -> Result<(), StepError> {
        self.k = load_stepper_state(s, &mut [&mut self.q, &mut self.u], &mut self.p, &mut self.pt, &mut self.solver)?;
        gaps(Dyn(self.n), &self.w, &self.offset, &self.q, &mut self.gaps);
        Ok(())
    }
}
