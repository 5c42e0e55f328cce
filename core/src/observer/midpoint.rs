//! The contact part of one Moreau-type midpoint step (3.60)–(3.62) with an
//! externally decided active set: the observers of chapter 5 switch their
//! contact laws with measured signals (5.9), (5.23), the open-loop
//! simulation and the experiment's truth with their own gaps.
//!
//! For a step whose smooth part gives the free velocity u_free, the new
//! velocity is u_{k+1} = u_free + A⁻¹ (W_N P_N + W_T P_T), with A the
//! step's effective mass matrix (M, or M(1 + Δt L/2) for the Tanwani
//! observers), and the percussions obey
//!
//! ```text
//! active i:   0 <= P_N^i ⟂ ξ_N^i = w_iᵀ u_{k+1} + r_i >= 0     (3.61), (5.9), (5.23)
//! inactive i: P_N^i = 0
//! friction j: ξ_T^j = w_T^jᵀ u_{k+1} ∈ N_[−s_j, s_j](−P_T^j),   (3.62), (5.13)
//!             s_j = μ_j N_j Δt   (non-opening contact, known normal force)
//! ```
//!
//! where r_i is the restitution term the caller supplies (ε_i w_iᵀ u_k in
//! the seed's law). The percussion problem itself is the crate's one exact
//! solver, [`crate::contact`] (active set with Lemke as fallback). Steps
//! with no active normal contact and decoupled friction contacts (W_Tᵀ A⁻¹ W_T
//! diagonal, as for the seed's oscillator) have the closed-form answer
//! P_T,j = clamp(−γ_free,j / G_jj, −s_j, s_j), which is used directly.

use crate::contact::{ContactSolver, FREE, OPEN, SLIDE_NEG, SLIDE_POS, STICK};
use super::api::ObserverError;
use crate::gains::ObserverKind;
use crate::linalg::{dot, mat_vec_acc};
use crate::model::Model;
use nalgebra::{DMatrix, DVector};

/// Preallocated contact laws for one model, step size and effective mass.
#[derive(Clone, Debug)]
pub struct ContactImpulses {
    n: usize,
    m: usize,
    nf: usize,
    /// W_N, n×m.
    w: DMatrix<f64>,
    /// Constraint offsets (g = w·q + offset).
    offset: Vec<f64>,
    /// Friction percussion bounds s_j = μ_j N_j Δt.
    bound: Vec<f64>,
    /// W_T and A⁻¹ W_T, n×nf column-major.
    wt: Vec<f64>,
    ainv_wt: Vec<f64>,
    /// Diagonal of W_Tᵀ A⁻¹ W_T, if that matrix is diagonal (else empty).
    friction_diag: Vec<f64>,
    solver: ContactSolver,
}

impl ContactImpulses {
    /// `a` is the effective mass matrix of the step (SPD, n×n), `dt` the step.
    pub fn new(model: &Model, a: &DMatrix<f64>, dt: f64) -> Result<ContactImpulses, String> {
        let ainv = a.clone().cholesky().ok_or("the effective mass matrix of the step is not positive definite")?.inverse();
        let w = model.w_matrix();
        let wt = model.w_friction();
        let ainv_wt = &ainv * &wt;
        let gtt = wt.transpose() * &ainv_wt;
        let scale = gtt.diagonal().amax().max(f64::MIN_POSITIVE);
        let nf = wt.ncols();
        let decoupled = (0..nf).all(|i| (0..nf).all(|j| i == j || gtt[(i, j)].abs() <= 1e-14 * scale));
        Ok(ContactImpulses {
            n: model.dof(),
            m: model.num_constraints(),
            nf,
            solver: ContactSolver::new(&ainv, &w, &wt),
            wt: wt.as_slice().to_vec(),
            ainv_wt: ainv_wt.as_slice().to_vec(),
            friction_diag: if decoupled { gtt.diagonal().as_slice().to_vec() } else { Vec::new() },
            w,
            offset: model.constraints.iter().map(|c| c.offset).collect(),
            bound: model.friction.iter().map(|c| c.max_force() * dt).collect(),
        })
    }

    /// Number of constraints m.
    pub fn num_constraints(&self) -> usize {
        self.m
    }

    /// Number of friction contacts.
    pub fn num_friction(&self) -> usize {
        self.nf
    }

    /// Gaps g = W_Nᵀ q + offset (length m).
    pub fn gaps(&self, q: &DVector<f64>, out: &mut [f64]) {
        let (n, w, q) = (self.n, self.w.as_slice(), q.as_slice());
        for i in 0..self.m {
            out[i] = dot(&w[i * n..(i + 1) * n], q) + self.offset[i];
        }
    }

    /// Normal contact velocities γ_N = W_Nᵀ u (length m).
    pub fn normal_velocities(&self, u: &DVector<f64>, out: &mut [f64]) {
        let (n, w, u) = (self.n, self.w.as_slice(), u.as_slice());
        for i in 0..self.m {
            out[i] = dot(&w[i * n..(i + 1) * n], u);
        }
    }

    /// Solves the contact laws for one step. `restitution[i]` is r_i of
    /// the module docs (read only for active i). Writes u_{k+1} and the
    /// percussions P_N (length m, zero where inactive) and P_T (length nf).
    pub fn solve(
        &mut self,
        u_free: &DVector<f64>,
        active: &[bool],
        restitution: &[f64],
        u_next: &mut DVector<f64>,
        p_n: &mut [f64],
        p_t: &mut [f64],
    ) -> Result<(), String> {
        debug_assert_eq!(u_free.len(), self.n);
        if !self.friction_diag.is_empty() && !active[..self.m].iter().any(|&a| a) {
            self.decoupled_friction(u_free, u_next, p_t);
            p_n[..self.m].fill(0.0);
            return Ok(());
        }
        let (solver, bound) = (&mut self.solver, &self.bound);
        crate::contact::with_dim!(self.n, d => solver.solve(d, u_free.as_slice(), restitution, active, bound, u_next.as_mut_slice(), p_n, p_t))
            .map_err(|e| e.to_string())?;
        for i in 0..self.m {
            if !active[i] {
                p_n[i] = 0.0;
            }
        }
        Ok(())
    }

    /// Closed form for decoupled friction contacts without normal contact:
    /// each P_T,j minimises ½ G_jj P² + γ_free,j P over [−s_j, s_j].
    fn decoupled_friction(&mut self, u_free: &DVector<f64>, u_next: &mut DVector<f64>, p_t: &mut [f64]) {
        let n = self.n;
        u_next.copy_from(u_free);
        for j in 0..self.nf {
            let col = &self.wt[j * n..(j + 1) * n];
            let gamma = dot(col, u_free.as_slice());
            let s = self.bound[j];
            let p = (-gamma / self.friction_diag[j]).clamp(-s, s);
            p_t[j] = p;
            if p != 0.0 {
                let acol = &self.ainv_wt[j * n..(j + 1) * n];
                for (x, a) in u_next.as_mut_slice().iter_mut().zip(acol) {
                    *x += a * p;
                }
            }
            self.solver.guess[self.m + j] = if s == 0.0 {
                FREE
            } else if p <= -s {
                SLIDE_POS
            } else if p >= s {
                SLIDE_NEG
            } else {
                STICK
            };
        }
        for i in 0..self.m {
            self.solver.guess[i] = OPEN;
        }
    }

    /// The solver's warm start (which contacts were closed / sticking),
    /// part of the observer state for bit-identical continuation.
    pub fn warm_start(&self) -> &[u8] {
        &self.solver.guess
    }

    /// Restores a warm start saved with [`ContactImpulses::warm_start`].
    pub fn set_warm_start(&mut self, codes: &[u8]) -> Result<(), String> {
        if codes.len() != self.solver.guess.len() {
            return Err(format!("warm start has {} entries, expected {}", codes.len(), self.solver.guess.len()));
        }
        for (c, &g) in codes.iter().enumerate() {
            if !self.solver.valid_guess(c, g) {
                return Err(format!("warm start entry {} is not a valid contact state", c + 1));
            }
        }
        self.solver.guess.copy_from_slice(codes);
        Ok(())
    }

    /// Forgets the warm start (after a reset).
    pub fn reset_warm_start(&mut self) {
        self.solver.reset_guess();
    }
}

/// End-of-step check of the observers: a non-finite estimate (finite but
/// huge inputs overflow) is an error of the step that produced it.
/// `parts`: the estimate and any internal state the next step reads.
pub(crate) fn check_finite_estimate(kind: ObserverKind, parts: &[&[f64]]) -> Result<(), ObserverError> {
    if parts.iter().all(|p| p.iter().all(|x| x.is_finite())) {
        Ok(())
    } else {
        Err(ObserverError::Numerics(format!("{} estimate became non-finite (inputs far too large?)", kind)))
    }
}

/// Moreau's midpoint step (3.59)–(3.60) of the nominal model (5.3),
/// split so that each observer decides the contact switching itself.
#[derive(Clone, Debug)]
pub struct MoreauStep {
    /// Step Δt (s).
    pub dt: f64,
    /// u_free = Φ_u u_k + Φ_q q_M + Φ_f f: Φ_u = I − Δt M⁻¹D,
    /// Φ_q = −Δt M⁻¹K, Φ_f = Δt M⁻¹B (3.60 without percussions).
    phi_u: DMatrix<f64>,
    phi_q: DMatrix<f64>,
    phi_f: DMatrix<f64>,
    /// Contact laws with the effective mass M.
    pub contact: ContactImpulses,
}

impl MoreauStep {
    /// Precomputes the step matrices of `model` at step `dt`.
    pub fn new(model: &Model, dt: f64) -> Result<MoreauStep, String> {
        let n = model.dof();
        let minv = model.mass.clone().cholesky().ok_or("mass matrix is not positive definite")?.inverse();
        Ok(MoreauStep {
            dt,
            phi_u: DMatrix::identity(n, n) - &minv * &model.damping * dt,
            phi_q: -(&minv * &model.stiffness * dt),
            phi_f: &minv * &model.force_input * dt,
            contact: ContactImpulses::new(model, &model.mass, dt)?,
        })
    }

    /// Midpoint position q_M = q_k + ½Δt u_k of (3.60).
    pub fn midpoint(&self, q: &DVector<f64>, u: &DVector<f64>, q_m: &mut DVector<f64>) {
        for ((m, a), b) in q_m.as_mut_slice().iter_mut().zip(q.as_slice()).zip(u.as_slice()) {
            *m = a + 0.5 * self.dt * b;
        }
    }

    /// (3.60) without contact percussions: u_free = u_k + Δt M⁻¹ (B f − D u_k − K q_M),
    /// with the generalized force B f of the step's (midpoint) input f.
    pub fn free_velocity(&mut self, q_m: &DVector<f64>, u: &DVector<f64>, f: &[f64], u_free: &mut DVector<f64>) {
        let out = u_free.as_mut_slice();
        out.fill(0.0);
        mat_vec_acc(out, &self.phi_u, u.as_slice(), 1.0);
        mat_vec_acc(out, &self.phi_q, q_m.as_slice(), 1.0);
        mat_vec_acc(out, &self.phi_f, f, 1.0);
    }

    /// Trapezoidal position update (3.59): q_{k+1} = q_k + ½Δt (u_k + u_{k+1}).
    pub fn positions(&self, q: &DVector<f64>, u: &DVector<f64>, u_next: &DVector<f64>, q_next: &mut DVector<f64>) {
        let h = 0.5 * self.dt;
        for (((o, a), b), c) in q_next.as_mut_slice().iter_mut().zip(q.as_slice()).zip(u.as_slice()).zip(u_next.as_slice()) {
            *o = a + h * (b + c);
        }
    }
}
