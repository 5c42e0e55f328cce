//! One impact's restitution by output error: the measured positions
//! around a contact (a few ms before, the contact samples, a few ms
//! after) against the identified smooth model simulated through the
//! impact by Paoli–Schatzman, with the window's initial state (q₀, u₀)
//! and ε as unknowns (Levenberg–Marquardt, [`super::lsq`]).
//!
//! The model carries the flights on both sides (spring, damping, friction
//! forces, which keep acting while the gap is closed), so no velocity has
//! to be read off at the edges of the contact interval, where those
//! forces have already changed it: that reading is what biases the
//! free-flight ratio. Every sample of the window counts, the ones below
//! the gap tolerance too, so a low rebound that stays within a few noise
//! levels of the stop for milliseconds is still resolved.

use super::data::Recording;
use super::lsq::{solve, Blocks};
use super::refine::quadratic;
use crate::model::Model;
use crate::paoli_schatzman::PaoliSchatzman;
use std::ops::Range;

/// The fitted impact.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct ImpactFit {
    /// ε.
    pub restitution: f64,
    /// Its standard error.
    pub std_error: f64,
    /// Normal velocity before the impact step (< 0 for an approach).
    pub pre: f64,
    /// Time of the impact step (s).
    pub time: f64,
}

struct Window<'a> {
    model: &'a Model,
    run: &'a Recording,
    j: usize,
    k0: usize,
    k1: usize,
}

impl Window<'_> {
    fn stepper(&self, eps: f64) -> Option<PaoliSchatzman> {
        let mut m = self.model.clone();
        m.constraints[self.j].restitution = eps.clamp(0.0, 1.0);
        PaoliSchatzman::new(&m, self.run.dt).ok()
    }

    /// Simulates the window from x = (q₀, u₀, ε); calls `each(k, ps)` at
    /// every sample before stepping on. False when a step fails.
    fn simulate(&self, x: &[f64], mut each: impl FnMut(usize, &PaoliSchatzman)) -> bool {
        let n = self.model.dof();
        let Some(mut ps) = self.stepper(x[2 * n]) else {
            return false;
        };
        if ps.set_state(&x[..n], &x[n..2 * n]).is_err() {
            return false;
        }
        let f = self.run.f.as_ref().expect("force set before fitting");
        let mut fk = vec![0.0; f.len()];
        for k in self.k0..self.k1 {
            each(k, &ps);
            if k + 1 < self.k1 {
                for (r, v) in fk.iter_mut().enumerate() {
                    *v = f[r][k];
                }
                if ps.step(&fk).is_err() {
                    return false;
                }
            }
        }
        true
    }
}

impl Blocks for Window<'_> {
    fn globals(&self) -> usize {
        0
    }
    fn blocks(&self) -> usize {
        1
    }
    fn rows(&self, _: usize) -> usize {
        self.model.dof() * (self.k1 - self.k0)
    }
    fn local(&self, _: usize) -> Range<usize> {
        0..2 * self.model.dof() + 1
    }
    fn residual(&self, _: usize, x: &[f64], out: &mut [f64]) -> bool {
        let n = self.model.dof();
        let mut row = 0;
        let ok = self.simulate(x, |k, ps| {
            for i in 0..n {
                out[row] = ps.q()[i] - self.run.q[i][k];
                row += 1;
            }
        });
        ok && out.iter().all(|v| v.is_finite())
    }
}

/// Fits ε of constraint j on samples [k0, k1) of `run` (a contact inside),
/// starting from `eps0`. None when the fit fails or does not see an impact.
pub(super) fn fit(model: &Model, run: &Recording, j: usize, k0: usize, k1: usize, eps0: f64) -> Option<ImpactFit> {
    let n = model.dof();
    let w = Window { model, run, j, k0, k1 };
    // Start state: a quadratic through the first 1 ms (the approach).
    let m = (k1 - k0).min(((1e-3 / run.dt) as usize).max(6));
    let mut x0 = vec![0.0; 2 * n + 1];
    for i in 0..n {
        let pts: Vec<(f64, f64)> = (0..m).map(|k| (k as f64 * run.dt, run.q[i][k0 + k])).collect();
        let (c0, c1) = quadratic(&pts);
        x0[i] = c0;
        x0[n + i] = c1;
    }
    x0[2 * n] = eps0.clamp(0.0, 1.0);
    let mut typical = vec![1e-4; n];
    typical.extend(vec![1e-2; n]);
    typical.push(0.1);
    let sol = solve(&w, &x0, &typical, 40)?;
    sol.converged.as_ref().ok()?;
    let eps = sol.x[2 * n];
    let se = sol.cov.as_ref().map(|c| c[(2 * n, 2 * n)].max(0.0).sqrt())?;
    if !(eps > 0.0 && eps < 1.0) {
        return None;
    }
    // The impact step: the first with a percussion on constraint j.
    let c = &model.constraints[j];
    let mut hit: Option<(usize, f64)> = None;
    w.simulate(&sol.x, |k, ps| {
        if hit.is_none() && k > k0 && ps.percussion()[j] > 0.0 {
            hit = Some((k, f64::NAN));
        }
    });
    let (kh, _) = hit?;
    // Normal velocity over the step before the impact step: the state at
    // sample kh − 1 carries u_{kh−1} = (q_{kh−1} − q_{kh−2})/Δt.
    let mut pre = f64::NAN;
    w.simulate(&sol.x, |k, ps| {
        if k + 1 == kh {
            pre = (0..n).map(|i| c.w[i] * ps.u()[i]).sum();
        }
    });
    Some(ImpactFit { restitution: eps, std_error: se, pre, time: run.t0 + (kh - 1) as f64 * run.dt })
}
