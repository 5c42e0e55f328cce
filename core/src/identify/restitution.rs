//! Restitution per impact, as in Fig. 7.5: ε_i = −γ⁺/γ⁻ of impact i, and
//! a constant ε over a range of pre-impact speeds (§7.2 took the mean over
//! |γ⁻| ∈ [0.2, 0.5] m/s).
//!
//! Impacts are found as runs of samples with the gap below the tolerance
//! (runs less than 0.5 ms apart merged; runs over 100 ms are resting
//! contacts, a cycle of the forcing or more). Each is fitted by
//! simulation through it ([`super::impact`]): the identified smooth model
//! carries the flights on both sides, ε is the one unknown besides the
//! window's initial state. The start value of ε comes from free flights
//! (cubics in time on each side, their slopes where each crosses g = 0).

use super::data::Recording;
use crate::model::Model;
use nalgebra::{SMatrix, SVector};

/// Settings of the impact fits.
#[derive(Clone, Debug, PartialEq)]
pub struct RestitutionOptions {
    /// A gap below this (m) counts as contact.
    pub gap_tol: f64,
    /// Free-flight window of the start value (s).
    pub window: f64,
    /// Measured stretch before a contact fitted by simulation (s).
    pub pre: f64,
    /// ... and after it (s).
    pub post: f64,
    /// Shortest stretch on either side (s).
    pub min_flight: f64,
    /// Pre-impact speed range |γ⁻| (m/s) of the constant ε; None: all.
    pub range: Option<(f64, f64)>,
    /// Longest run of contact samples (s): beyond it, a resting contact
    /// rather than an impact.
    pub max_contact: f64,
    /// Slowest approach |γ⁻| (m/s) fitted: below it (the return of a low
    /// rebound, a grazing touch) the rebound is a few noise levels high
    /// and its ε more noise and model error than restitution.
    pub min_speed: f64,
}

impl Default for RestitutionOptions {
    fn default() -> Self {
        RestitutionOptions { gap_tol: 1e-5, window: 3e-3, pre: 5e-3, post: 8e-3, min_flight: 1e-3, range: None, max_contact: 0.1, min_speed: 0.05 }
    }
}

/// One impact.
#[derive(Clone, Debug, PartialEq)]
pub struct Impact {
    /// Constraint index (0-based).
    pub constraint: usize,
    /// Run index (0-based, in the order given).
    pub run: usize,
    /// Impact time (s): midway between the flights' crossings.
    pub time: f64,
    /// Pre-impact normal velocity γ⁻ (< 0, m/s).
    pub pre: f64,
    /// Post-impact normal velocity γ⁺ (m/s).
    pub post: f64,
    /// −γ⁺/γ⁻.
    pub restitution: f64,
    /// Its standard error (from the two flight fits).
    pub std_error: f64,
}

/// Degree of the flight polynomials: a cubic, since the acceleration
/// changes over a few milliseconds (jerk of the spring forces); a
/// quadratic biases the slope at the crossing by about j·T²/10.
const DEGREE: usize = 3;

/// Fewest resolved impacts for a constant ε: a rebound lower than a few
/// noise levels is not resolved, and the few noise-made "impacts" left
/// then must not pass for a measurement.
pub const MIN_IMPACTS: usize = 10;

/// Impacts whose ε has a larger standard error are not resolved.
const MAX_STD_ERROR: f64 = 0.1;

/// Contact runs less than this apart (s) are one contact: noise
/// flickering around the tolerance, or bounces too low to fit one by one
/// (the simulation goes through them with the same ε).
const MERGE_TIME: f64 = 5e-4;

/// Least squares of g = Σ c_d x^d over `pts` (τ, g), x = τ/scale; at the
/// zero crossing nearest τ = 0: (crossing τ, velocity, its variance).
fn flight(pts: &[(f64, f64)], scale: f64) -> Option<(f64, f64, f64)> {
    const P: usize = DEGREE + 1;
    let mut h = SMatrix::<f64, P, P>::zeros();
    let mut b = SVector::<f64, P>::zeros();
    let basis = |x: f64| SVector::<f64, P>::from_fn(|d, _| x.powi(d as i32));
    for &(t, g) in pts {
        let x = basis(t / scale);
        h += x * x.transpose();
        b += x * g;
    }
    let hinv = h.try_inverse()?;
    let c = hinv * b;
    let poly = |x: f64| (0..P).rev().fold(0.0, |acc, d| acc * x + c[d]);
    let slope = |x: f64| (1..P).rev().fold(0.0, |acc, d| acc * x + d as f64 * c[d]);
    let sse: f64 = pts.iter().map(|&(t, g)| (g - poly(t / scale)).powi(2)).sum();
    let cov = hinv * (sse / pts.len().saturating_sub(P).max(1) as f64);
    // Newton from x = 0 (the samples next to the contact are near the crossing).
    let mut x = 0.0;
    for _ in 0..50 {
        let step = poly(x) / slope(x);
        x -= step;
        if !x.is_finite() || x.abs() > 1.0 {
            return None;
        }
        if step.abs() < 1e-14 {
            break;
        }
    }
    let v = slope(x);
    // Delta method: v = p'(x*) with p(x*) = 0, so dv/dc_d = d x^(d−1) − p''(x*) x^d / v.
    let curv = (2..P).rev().fold(0.0, |acc, d| acc * x + (d * (d - 1)) as f64 * c[d]);
    let grad = SVector::<f64, P>::from_fn(|d, _| if d == 0 { 0.0 } else { d as f64 * x.powi(d as i32 - 1) } - curv * x.powi(d as i32) / v);
    let var = (grad.transpose() * cov * grad)[0];
    Some((x * scale, v / scale, var / (scale * scale)))
}

/// Every resolved impact on every constraint of `model` (the smooth
/// parameters already identified) in `runs`: each contact's neighbourhood
/// fitted by simulation ([`super::impact::fit`]), started from the
/// free-flight estimate of [`flight`] where that one resolves.
pub fn impacts(model: &Model, runs: &[Recording], opt: &RestitutionOptions) -> Vec<Impact> {
    let mut out = Vec::new();
    for (ri, run) in runs.iter().enumerate() {
        let len = run.len();
        let nw = ((opt.window / run.dt).round() as usize).max(6);
        let (npre, npost) = (((opt.pre / run.dt).round() as usize).max(8), ((opt.post / run.dt).round() as usize).max(8));
        let nmin = ((opt.min_flight / run.dt).round() as usize).max(6);
        let max_run = ((opt.max_contact / run.dt).round() as usize).max(1);
        let merge = ((MERGE_TIME / run.dt).round() as usize).max(4);
        for (j, c) in model.constraints.iter().enumerate() {
            let g: Vec<f64> = (0..len).map(|k| c.offset + (0..model.dof()).map(|i| c.w[i] * run.q[i][k]).sum::<f64>()).collect();
            // Contact runs [a, b] of samples below the tolerance.
            let mut contact: Vec<(usize, usize)> = Vec::new();
            let mut k = 0;
            while k < len {
                if g[k] < opt.gap_tol {
                    let a = k;
                    while k < len && g[k] < opt.gap_tol {
                        k += 1;
                    }
                    // Noise flickering around the tolerance splits one
                    // contact into several: merge runs a few samples apart.
                    match contact.last_mut() {
                        Some(last) if a <= last.1 + merge => last.1 = k - 1,
                        _ => contact.push((a, k - 1)),
                    }
                } else {
                    k += 1;
                }
            }
            for (ci, &(a, b)) in contact.iter().enumerate() {
                if b + 1 - a > max_run || a == 0 {
                    continue;
                }
                let prev_end = if ci == 0 { None } else { Some(contact[ci - 1].1) };
                let next_start = contact.get(ci + 1).map_or(len, |x| x.0);
                let pre_lo = prev_end.map_or(0, |e| e + 1 + merge).max(a.saturating_sub(npre));
                // The window runs through the whole contact run: a low
                // rebound (and the bounces after it) may stay below the gap
                // tolerance for tens of ms, and the simulation follows it.
                let post_hi = next_start.saturating_sub(merge).min(b + 1 + npost).min(len);
                if a < pre_lo + nmin || post_hi < a + 2 * nmin {
                    continue;
                }
                // Start value of ε: the free flights' velocity ratio (a
                // short window each side) when it resolves, else the template's.
                let time = |k: usize| run.t0 + k as f64 * run.dt;
                let scale = nw as f64 * run.dt;
                let (ta, tb) = (time(a - 1), time(b + 1));
                let pre: Vec<(f64, f64)> = (a.saturating_sub(nw).max(pre_lo)..a).map(|k| (time(k) - ta, g[k])).collect();
                let post: Vec<(f64, f64)> = (b + 1..(b + 1 + nw).min(post_hi)).map(|k| (time(k) - tb, g[k])).collect();
                let eps0 = match (flight(&pre, scale), flight(&post, scale)) {
                    (Some((_, vm, _)), Some((_, vp, _))) if vm < 0.0 && vp > 0.0 && -vp / vm < 1.0 => -vp / vm,
                    _ => c.restitution,
                };
                if let Some(fit) = super::impact::fit(model, run, j, pre_lo, post_hi, eps0) {
                    if -fit.pre >= opt.min_speed && fit.std_error <= MAX_STD_ERROR {
                        out.push(Impact {
                            constraint: j,
                            run: ri,
                            time: fit.time,
                            pre: fit.pre,
                            post: -fit.restitution * fit.pre,
                            restitution: fit.restitution,
                            std_error: fit.std_error,
                        });
                    }
                }
            }
        }
    }
    out
}

/// A constant ε for constraint j over the impacts with |γ⁻| in `range`:
/// the mean of the ε_i weighted by their inverse variances (a grazing
/// impact's ratio of two small, noisy velocities counts for little), with
/// its standard error from the scatter (sandwich form, so a velocity-
/// dependent ε widens it). (estimate, se, count).
pub fn constant(impacts: &[Impact], j: usize, range: Option<(f64, f64)>) -> Option<(f64, f64, usize)> {
    let sel: Vec<&Impact> =
        impacts.iter().filter(|i| i.constraint == j && range.map_or(true, |(lo, hi)| (lo..=hi).contains(&-i.pre))).collect();
    if sel.len() < MIN_IMPACTS {
        return None;
    }
    let w: Vec<f64> = sel.iter().map(|i| 1.0 / i.std_error.max(1e-12).powi(2)).collect();
    let wsum: f64 = w.iter().sum();
    let est = sel.iter().zip(&w).map(|(i, w)| w * i.restitution).sum::<f64>() / wsum;
    let se = if sel.len() > 1 {
        sel.iter().zip(&w).map(|(i, w)| (w * (i.restitution - est)).powi(2)).sum::<f64>().sqrt() / wsum
    } else {
        sel[0].std_error
    };
    Some((est, se, sel.len()))
}
