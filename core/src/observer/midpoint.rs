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
//! solver, [`crate::contact`] (active set with Lemke as fallback).

use crate::contact::ContactSolver;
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
    solver: ContactSolver,
}

impl ContactImpulses {
    /// `a` is the effective mass matrix of the step (SPD, n×n), `dt` the step.
    pub fn new(model: &Model, a: &DMatrix<f64>, dt: f64) -> Result<ContactImpulses, String> {
        let ainv = a.clone().cholesky().ok_or("the effective mass matrix of the step is not positive definite")?.inverse();
        let w = model.w_matrix();
        Ok(ContactImpulses {
            n: model.dof(),
            m: model.num_constraints(),
            nf: model.num_friction(),
            solver: ContactSolver::new(&ainv, &w, &model.w_friction()),
            w,
            offset: model.constraints.iter().map(|c| c.offset).collect(),
            bound: model.friction.iter().map(|c| c.max_force() * dt).collect(),
        })
    }

    pub fn num_constraints(&self) -> usize {
        self.m
    }

    pub fn num_friction(&self) -> usize {
        self.nf
    }

    /// Gaps g = W_Nᵀ q + offset (length m).
    pub fn gaps(&self, q: &DVector<f64>, out: &mut [f64]) {
        for i in 0..self.m {
            out[i] = self.w.column(i).dot(q) + self.offset[i];
        }
    }

    /// Normal contact velocities γ_N = W_Nᵀ u (length m).
    pub fn normal_velocities(&self, u: &DVector<f64>, out: &mut [f64]) {
        for i in 0..self.m {
            out[i] = self.w.column(i).dot(u);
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
        self.solver
            .solve(u_free.as_slice(), restitution, active, &self.bound, u_next.as_mut_slice(), p_n, p_t)
            .map_err(|e| e.to_string())?;
        for i in 0..self.m {
            if !active[i] {
                p_n[i] = 0.0;
            }
        }
        Ok(())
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

/// Solves the small SPD system S x = r in place (Cholesky on a
/// preallocated k×k block, no allocation). `s` is overwritten.
pub(crate) fn solve_spd_in_place(s: &mut DMatrix<f64>, k: usize, r: &mut [f64]) -> Result<(), String> {
    for j in 0..k {
        let mut d = s[(j, j)];
        for l in 0..j {
            d -= s[(j, l)] * s[(j, l)];
        }
        if !(d > 0.0) {
            return Err("matrix of the position projection is not positive definite".into());
        }
        let d = d.sqrt();
        s[(j, j)] = d;
        for i in j + 1..k {
            let mut v = s[(i, j)];
            for l in 0..j {
                v -= s[(i, l)] * s[(j, l)];
            }
            s[(i, j)] = v / d;
        }
    }
    for i in 0..k {
        let mut v = r[i];
        for l in 0..i {
            v -= s[(i, l)] * r[l];
        }
        r[i] = v / s[(i, i)];
    }
    for i in (0..k).rev() {
        let mut v = r[i];
        for l in i + 1..k {
            v -= s[(l, i)] * r[l];
        }
        r[i] = v / s[(i, i)];
    }
    Ok(())
}

/// Moreau's midpoint step (3.59)–(3.60) of the nominal model (5.3),
/// split so that each observer decides the contact switching itself.
#[derive(Clone, Debug)]
pub struct MoreauStep {
    pub dt: f64,
    minv: DMatrix<f64>,
    damping: DMatrix<f64>,
    stiffness: DMatrix<f64>,
    force_input: DMatrix<f64>,
    /// Contact laws with the effective mass M.
    pub contact: ContactImpulses,
    fgen: DVector<f64>,
    tmp: DVector<f64>,
}

impl MoreauStep {
    pub fn new(model: &Model, dt: f64) -> Result<MoreauStep, String> {
        let n = model.dof();
        let minv = model.mass.clone().cholesky().ok_or("mass matrix is not positive definite")?.inverse();
        Ok(MoreauStep {
            dt,
            minv,
            damping: model.damping.clone(),
            stiffness: model.stiffness.clone(),
            force_input: model.force_input.clone(),
            contact: ContactImpulses::new(model, &model.mass, dt)?,
            fgen: DVector::zeros(n),
            tmp: DVector::zeros(n),
        })
    }

    /// Midpoint position q_M = q_k + ½Δt u_k of (3.60).
    pub fn midpoint(&self, q: &DVector<f64>, u: &DVector<f64>, q_m: &mut DVector<f64>) {
        q_m.copy_from(q);
        q_m.axpy(0.5 * self.dt, u, 1.0);
    }

    /// (3.60) without contact percussions: u_free = u_k + Δt M⁻¹ (B f − D u_k − K q_M),
    /// with the generalized force B f of the step's (midpoint) input f.
    pub fn free_velocity(&mut self, q_m: &DVector<f64>, u: &DVector<f64>, f: &[f64], u_free: &mut DVector<f64>) {
        for i in 0..self.fgen.len() {
            let mut v = 0.0;
            for (j, fj) in f.iter().enumerate() {
                v += self.force_input[(i, j)] * fj;
            }
            self.fgen[i] = v;
        }
        self.fgen.gemv(-1.0, &self.damping, u, 1.0);
        self.fgen.gemv(-1.0, &self.stiffness, q_m, 1.0);
        self.tmp.gemv(self.dt, &self.minv, &self.fgen, 0.0);
        u_free.copy_from(u);
        *u_free += &self.tmp;
    }

    /// Trapezoidal position update (3.59): q_{k+1} = q_k + ½Δt (u_k + u_{k+1}).
    pub fn positions(&self, q: &DVector<f64>, u: &DVector<f64>, u_next: &DVector<f64>, q_next: &mut DVector<f64>) {
        q_next.copy_from(q);
        q_next.axpy(0.5 * self.dt, u, 1.0);
        q_next.axpy(0.5 * self.dt, u_next, 1.0);
    }
}
