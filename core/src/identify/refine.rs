//! Stage 2: output-error refinement of the smooth parameters (K, D,
//! force_input, μ) from the equation-error start, by simulating the model
//! with core's Paoli–Schatzman stepper and minimising the position
//! residual (Levenberg–Marquardt, [`super::lsq`]).
//!
//! The runs are cut into segments that stay clear of every contact (raw
//! gap above the tolerance, with a margin), each with its own initial
//! state (q₀, u₀) as unknowns next to the shared parameters: a short
//! segment keeps the simulation on the measured trajectory (no drift from
//! a long open-loop run), and leaving the impacts out keeps the residual
//! smooth in the parameters (an impact moving by one step would jump it).
//! Friction, stick and slip included, is simulated as the model has it.

use super::data::Recording;
use super::lsq::{solve, Blocks};
use super::spec::Param;
use crate::model::Model;
use crate::paoli_schatzman::PaoliSchatzman;
use std::ops::Range;

/// Settings of the output-error refinement.
#[derive(Clone, Debug, PartialEq)]
pub struct RefineOptions {
    /// Run it (else the equation-error estimates are final).
    pub enabled: bool,
    /// Longest segment (s).
    pub segment: f64,
    /// Shortest segment (s).
    pub min_segment: f64,
    /// Clearance from any contact sample (s).
    pub margin: f64,
    /// Most segments (spread evenly over the runs).
    pub max_segments: usize,
    /// Most residual rows (samples are averaged in bins to stay below).
    pub max_rows: usize,
    /// A gap below this (m) counts as contact.
    pub gap_tol: f64,
}

impl Default for RefineOptions {
    fn default() -> Self {
        RefineOptions { enabled: true, segment: 0.1, min_segment: 0.02, margin: 1e-3, max_segments: 32, max_rows: 24_000, gap_tol: 1e-5 }
    }
}

/// What the refinement did.
#[derive(Clone, Debug, PartialEq)]
pub struct Refinement {
    /// Segments fitted.
    pub segments: usize,
    /// Their total length (s).
    pub seconds: f64,
    /// Residual rows (positions compared).
    pub rows: usize,
    /// Samples per residual row (bin means).
    pub stride: usize,
    /// RMS position residual (m) of the equation-error estimates (each
    /// segment's initial state fitted alone).
    pub start_rms: f64,
    /// RMS position residual (m) after the refinement.
    pub residual_rms: f64,
    /// Residual evaluations.
    pub evaluations: usize,
    /// Whether LM converged (else why it stopped).
    pub converged: Result<(), String>,
    /// Refined values of the parameters, in the order given.
    pub values: Vec<f64>,
    /// Their standard errors from the Jacobian, None when it is singular.
    pub std_errors: Option<Vec<f64>>,
}

#[derive(Clone, Copy, Debug)]
struct Segment {
    run: usize,
    k0: usize,
    len: usize,
}

/// Contact-free segments of every run.
fn segments(model: &Model, runs: &[Recording], opt: &RefineOptions) -> Vec<Segment> {
    let mut out = Vec::new();
    for (ri, run) in runs.iter().enumerate() {
        let len = run.len();
        let margin = (opt.margin / run.dt).ceil() as usize;
        let (lmax, lmin) = ((opt.segment / run.dt) as usize, ((opt.min_segment / run.dt) as usize).max(8));
        let mut contact = vec![false; len];
        for c in &model.constraints {
            for k in 0..len {
                let g = c.offset + (0..model.dof()).map(|i| c.w[i] * run.q[i][k]).sum::<f64>();
                if g < opt.gap_tol {
                    let (a, b) = (k.saturating_sub(margin), (k + margin).min(len - 1));
                    contact[a..=b].iter_mut().for_each(|x| *x = true);
                }
            }
        }
        let mut k = 0;
        while k < len {
            if contact[k] {
                k += 1;
                continue;
            }
            let start = k;
            while k < len && !contact[k] {
                k += 1;
            }
            let mut s = start;
            while k - s >= lmin {
                let l = (k - s).min(lmax);
                out.push(Segment { run: ri, k0: s, len: l });
                s += l;
            }
        }
    }
    out
}

/// Simulates `len` samples of `run` from sample k0 with state (q0, u0)
/// and writes q_sim − q_meas averaged over bins of `bin` samples, times
/// √bin (so the residual keeps the per-sample noise scale). Bin means
/// keep what the samples say about the smooth motion at a fraction of
/// the rows (the motion is flat over a bin, the noise is not).
fn residual(ps: &mut PaoliSchatzman, run: &Recording, k0: usize, len: usize, bin: usize, state: &[f64], out: &mut [f64]) -> bool {
    let n = run.q.len();
    let f = run.f.as_ref().expect("force set before fitting");
    if ps.set_state(&state[..n], &state[n..2 * n]).is_err() {
        return false;
    }
    let bins = len / bin;
    let scale = 1.0 / (bin as f64).sqrt();
    out.fill(0.0);
    let mut fk = vec![0.0; f.len()];
    for k in 0..bins * bin {
        let row = (k / bin) * n;
        for i in 0..n {
            out[row + i] += (ps.q()[i] - run.q[i][k0 + k]) * scale;
        }
        if k + 1 < bins * bin {
            for (r, x) in fk.iter_mut().enumerate() {
                *x = f[r][k0 + k];
            }
            if ps.step(&fk).is_err() {
                return false;
            }
        }
    }
    out.len() == bins * n && out.iter().all(|x| x.is_finite())
}

/// Initial state of a segment: a quadratic through its first 2 ms.
fn start_state(run: &Recording, seg: &Segment) -> Vec<f64> {
    let n = run.q.len();
    let m = seg.len.min(((2e-3 / run.dt) as usize).max(8));
    let mut x = vec![0.0; 2 * n];
    for i in 0..n {
        let pts: Vec<(f64, f64)> = (0..m).map(|k| (k as f64 * run.dt, run.q[i][seg.k0 + k])).collect();
        let (c0, c1) = quadratic(&pts);
        x[i] = c0;
        x[n + i] = c1;
    }
    x
}

/// Least-squares quadratic c0 + c1 t + c2 t²: (c0, c1).
pub(super) fn quadratic(pts: &[(f64, f64)]) -> (f64, f64) {
    let scale = pts.last().map_or(1.0, |p| p.0.abs().max(1e-12));
    let mut h = nalgebra::Matrix3::<f64>::zeros();
    let mut b = nalgebra::Vector3::<f64>::zeros();
    for &(t, y) in pts {
        let x = t / scale;
        let v = nalgebra::Vector3::new(1.0, x, x * x);
        h += v * v.transpose();
        b += v * y;
    }
    match h.try_inverse() {
        Some(hi) => {
            let c = hi * b;
            (c[0], c[1] / scale)
        }
        None => (pts.first().map_or(0.0, |p| p.1), 0.0),
    }
}

struct Problem<'a> {
    model: &'a Model,
    params: &'a [(Param, bool)],
    /// Parameter values when `params` are not unknowns (a segment's state alone).
    fixed: Option<&'a [f64]>,
    runs: &'a [Recording],
    segs: Vec<Segment>,
    stride: usize,
}

impl Problem<'_> {
    fn globals_len(&self) -> usize {
        if self.fixed.is_some() {
            0
        } else {
            self.params.len()
        }
    }
}

impl Blocks for Problem<'_> {
    fn globals(&self) -> usize {
        self.globals_len()
    }
    fn blocks(&self) -> usize {
        self.segs.len()
    }
    fn rows(&self, b: usize) -> usize {
        self.model.dof() * (self.segs[b].len / self.stride)
    }
    fn local(&self, b: usize) -> Range<usize> {
        let (g, n2) = (self.globals_len(), 2 * self.model.dof());
        g + n2 * b..g + n2 * (b + 1)
    }
    fn residual(&self, b: usize, x: &[f64], out: &mut [f64]) -> bool {
        let theta = self.fixed.unwrap_or(&x[..self.params.len().min(x.len())]);
        let mut m = self.model.clone();
        for (&(p, tied), &v) in self.params.iter().zip(theta) {
            p.set(&mut m, v, tied);
        }
        if m.friction.iter().any(|c| c.mu < 0.0) {
            return false;
        }
        let seg = self.segs[b];
        let run = &self.runs[seg.run];
        let Ok(mut ps) = PaoliSchatzman::new(&m, run.dt) else {
            return false;
        };
        residual(&mut ps, run, seg.k0, seg.len, self.stride, &x[self.local(b)], out)
    }
}

/// Typical magnitudes of the state unknowns (difference steps).
fn state_typical(n: usize) -> Vec<f64> {
    let mut t = vec![1e-4; n];
    t.extend(vec![1e-2; n]);
    t
}

/// Refines `start` (values of `params`, the determined ones) on `runs`.
/// None when no contact-free segment is long enough.
pub fn refine(model: &Model, params: &[(Param, bool)], start: &[f64], runs: &[Recording], opt: &RefineOptions) -> Option<Refinement> {
    let all = segments(model, runs, opt);
    if all.is_empty() || params.is_empty() {
        return None;
    }
    let count = all.len().min(opt.max_segments);
    let segs: Vec<Segment> = (0..count).map(|i| all[i * all.len() / count]).collect();
    let n = model.dof();
    let samples: usize = segs.iter().map(|s| s.len).sum();
    let stride = (samples * n).div_ceil(opt.max_rows).max(1);
    // Each segment's initial state for the equation-error parameters.
    let mut x0: Vec<f64> = start.to_vec();
    let mut start_sse = 0.0;
    let mut rows = 0;
    for seg in &segs {
        let one = Problem { model, params, fixed: Some(start), runs, segs: vec![*seg], stride };
        let s0 = start_state(&runs[seg.run], seg);
        let sol = solve(&one, &s0, &state_typical(n), 50)?;
        start_sse += sol.rms * sol.rms * sol.rows as f64;
        rows += sol.rows;
        x0.extend(sol.x);
    }
    let joint = Problem { model, params, fixed: None, runs, segs: segs.clone(), stride };
    let mut typical: Vec<f64> = start.iter().map(|v| v.abs().max(1e-6)).collect();
    for _ in &segs {
        typical.extend(state_typical(n));
    }
    let sol = solve(&joint, &x0, &typical, 30)?;
    let g = params.len();
    let seconds = segs.iter().map(|s| s.len as f64 * runs[s.run].dt).sum();
    Some(Refinement {
        segments: segs.len(),
        seconds,
        rows: sol.rows,
        stride,
        start_rms: (start_sse / rows.max(1) as f64).sqrt(),
        residual_rms: sol.rms,
        evaluations: sol.evaluations,
        converged: sol.converged,
        values: sol.x[..g].to_vec(),
        std_errors: sol.cov.map(|c| (0..g).map(|i| c[(i, i)].max(0.0).sqrt()).collect()),
    })
}
