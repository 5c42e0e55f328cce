//! The figures of `compare` in the manner of Figs. 7.5, 7.6 and 7.8, from
//! traces kept while the run streams: a few thousand points per figure,
//! whatever the duration.

use super::rows::title;
use impactobs_core::experiment::{restitution_chapter7, Evaluated, ImpactEstimate};
use impactobs_core::metrics::{error_norm, MovingWindowMean};
use impactobs_core::observer::{tanwani, ObserverConfig, ObserverKind};
use impactobs_core::Model;
use impactobs_plot::{save_png, Panel, Series};
use std::path::PathBuf;

/// Impacts kept for Fig. 7.5 (the first ones of a long run).
pub const MAX_FIGURE_IMPACTS: usize = 20_000;

/// Every `step`-th grid index in [a, b).
#[derive(Clone, Copy)]
struct Window {
    a: usize,
    b: usize,
    step: usize,
}

impl Window {
    /// The indices of [t0, t1) on a grid of `len` instants `dt` apart, at most about `max_points`.
    fn new(dt: f64, len: usize, t0: f64, t1: f64, max_points: usize) -> Window {
        let a = ((t0 / dt).round() as usize).min(len);
        let b = ((t1 / dt).round() as usize).min(len);
        Window { a, b, step: ((b - a) / max_points.max(1)).max(1) }
    }
    fn contains(&self, g: usize) -> bool {
        g >= self.a && g < self.b && (g - self.a) % self.step == 0
    }
}

/// Points (t, q, u) of one trajectory at the selected instants.
#[derive(Default)]
struct Points {
    t: Vec<f64>,
    q: Vec<Vec<f64>>,
    u: Vec<Vec<f64>>,
}

impl Points {
    fn push(&mut self, t: f64, q: &[f64], u: &[f64]) {
        self.t.push(t);
        self.q.push(q.to_vec());
        self.u.push(u.to_vec());
    }
}

/// One chapter-5 row of the figure Δt.
struct Traced {
    kind: ObserverKind,
    transient: Points,
    converged: Points,
    mq: MovingWindowMean,
    mu: MovingWindowMean,
    moving: Vec<(f64, f64, f64)>,
}

/// What the figures need, collected on the evaluation grid (period `dt`).
pub struct Traces {
    windows: [Window; 3],
    window_len: usize,
    truth: [Points; 2],
    rows: Vec<Traced>,
    pub impacts: Vec<ImpactEstimate>,
}

impl Traces {
    /// For a run of `len` grid instants `dt` apart.
    pub fn new(dt: f64, len: usize) -> Traces {
        let d = len as f64 * dt;
        let span = 0.3f64.min(d);
        let mid = (0.5 * d).max(span) - span;
        Traces {
            windows: [Window::new(dt, len, 0.0, span, 3000), Window::new(dt, len, mid, mid + span, 3000), Window::new(dt, len, 0.0, d, 4000)],
            // Fig. 7.8's window: about two excitation cycles.
            window_len: ((2.0 / 8.5) / dt).round().max(1.0) as usize,
            truth: [Points::default(), Points::default()],
            rows: Vec::new(),
            impacts: Vec::new(),
        }
    }

    /// Registers a traced row; returns its index for [`Traces::estimate`].
    pub fn add_row(&mut self, kind: ObserverKind) -> usize {
        let w = self.window_len;
        self.rows.push(Traced {
            kind,
            transient: Points::default(),
            converged: Points::default(),
            mq: MovingWindowMean::new(w),
            mu: MovingWindowMean::new(w),
            moving: Vec::new(),
        });
        self.rows.len() - 1
    }

    /// The truth at grid instant g.
    pub fn truth(&mut self, g: usize, t: f64, q: &[f64], u: &[f64]) {
        for (w, p) in self.windows.iter().zip(self.truth.iter_mut()) {
            if w.contains(g) {
                p.push(t, q, u);
            }
        }
    }

    /// An estimate of row `i` at grid instant `g`.
    pub fn estimate(&mut self, i: usize, g: usize, e: &Evaluated) {
        let (w, r) = (self.windows, &mut self.rows[i]);
        if w[0].contains(g) {
            r.transient.push(e.t, e.q_hat, e.u_hat);
        }
        if w[1].contains(g) {
            r.converged.push(e.t, e.q_hat, e.u_hat);
        }
        let clean = |x: f64| if x.is_finite() { x } else { 0.0 };
        let (mq, mu) = (r.mq.push(clean(error_norm(e.q, e.q_hat))), r.mu.push(clean(error_norm(e.u, e.u_hat))));
        if w[2].contains(g) && g + 1 >= self.window_len {
            r.moving.push((e.t, mq, mu));
        }
    }

    pub fn impact(&mut self, i: &ImpactEstimate) {
        if i.gamma_pre <= -0.01 && self.impacts.len() < MAX_FIGURE_IMPACTS {
            self.impacts.push(*i);
        }
    }
}

fn state_panels(tr: &Traces, which_window: usize, model: &Model) -> Vec<Panel> {
    let n = model.dof();
    let truth = &tr.truth[which_window];
    let mut panels = Vec::new();
    for (which, unit, scale) in [("q", "mm", 1e3), ("u", "m/s", 1.0)] {
        let pick = |p: &Points, i: usize| -> Vec<f64> { (if which == "q" { &p.q } else { &p.u }).iter().map(|v| scale * v[i]).collect() };
        for i in 0..n {
            let mut p = Panel::new(format!("{}{} [{}]", which, i + 1, unit)).with(Series::line("measured (truth)", truth.t.clone(), pick(truth, i)));
            for r in &tr.rows {
                let pts = if which_window == 0 { &r.transient } else { &r.converged };
                let s = if r.kind == ObserverKind::Simulation {
                    Series::dashed(title(r.kind), pts.t.clone(), pick(pts, i))
                } else {
                    Series::line(title(r.kind), pts.t.clone(), pick(pts, i))
                };
                p = p.with(s);
            }
            panels.push(p);
        }
    }
    panels
}

/// The figures' file names under `--out`.
pub const FIGURES: [&str; 4] = ["fig_7_6_transient.png", "fig_7_6_converged.png", "fig_7_8_moving_window.png", "fig_7_5_restitution.png"];
/// The optional figure of the Tanwani gap.
pub const GAP_FIGURE: &str = "fig_tanwani_gap.png";

/// Draws [`FIGURES`], each to the path `at` gives for its name.
pub fn figures(at: &dyn Fn(&str) -> Result<PathBuf, String>, tr: &Traces, model: &Model) -> Result<(), String> {
    save_png(&at("fig_7_6_transient.png")?, "Transient (cf. Fig. 7.6, left)", "t [s]", &state_panels(tr, 0, model), 1200, 1000)?;
    save_png(&at("fig_7_6_converged.png")?, "Converged estimates (cf. Fig. 7.6, right)", "t [s]", &state_panels(tr, 1, model), 1200, 1000)?;

    let mut pq = Panel::new("e_q^mov [mm]");
    let mut pu = Panel::new("e_u^mov [m/s]");
    pq.log_y = true;
    pu.log_y = true;
    for r in &tr.rows {
        // The log axis needs positive values.
        let keep: Vec<&(f64, f64, f64)> = r.moving.iter().filter(|m| m.1 > 0.0 && m.2 > 0.0).collect();
        if !keep.is_empty() {
            pq = pq.with(Series::line(title(r.kind), keep.iter().map(|m| m.0).collect(), keep.iter().map(|m| 1e3 * m.1).collect()));
            pu = pu.with(Series::line(title(r.kind), keep.iter().map(|m| m.0).collect(), keep.iter().map(|m| m.2).collect()));
        } else if r.kind == ObserverKind::TanwaniReduced {
            // Noise-free positions: no position error to draw on a log axis.
            pu = pu.with(Series::line(title(r.kind), r.moving.iter().map(|m| m.0).collect(), r.moving.iter().map(|m| m.2.max(1e-12)).collect()));
        }
    }
    save_png(
        &at("fig_7_8_moving_window.png")?,
        &format!("Moving-window mean error norms (7.8), window {} samples (cf. Fig. 7.8)", tr.window_len),
        "t [s]",
        &[pq, pu],
        1200,
        700,
    )?;

    let imp = &tr.impacts;
    let mut p = Panel::new("restitution ε = −γ⁺/γ⁻");
    p = p.with(Series::points("estimated per impact (§7.2)", imp.iter().map(|i| i.gamma_pre).collect(), imp.iter().map(|i| i.restitution).collect()));
    let g: Vec<f64> = (0..=200).map(|j| -0.6 + 0.6 * j as f64 / 200.0).filter(|&v| v <= -0.005).collect();
    p = p.with(Series::line("truth law ε(|γ⁻|)", g.clone(), g.iter().map(|&v| restitution_chapter7(v)).collect()));
    let nominal = model.constraints.first().map(|c| c.restitution).unwrap_or(0.0);
    p = p.with(Series::dashed("nominal ε of the observers", vec![-0.6, 0.0], vec![nominal, nominal]));
    save_png(&at("fig_7_5_restitution.png")?, "Restitution per impact (cf. Fig. 7.5)", "pre-impact velocity γ⁻ [m/s]", &[p], 1000, 600)?;
    Ok(())
}

/// σ_max(G(jω)) of the Tanwani structural gap over frequency, with the
/// measured and the seed's split for scale.
pub fn gap_figure(at: &dyn Fn(&str) -> Result<PathBuf, String>, model: &Model, dt: f64, split: &serde_json::Value) -> Result<bool, String> {
    let (Some(measured), Some(seed)) = (split["measured"].as_f64(), split["seed"].as_f64()) else {
        return Ok(false);
    };
    let g = ObserverConfig::new(model, ObserverKind::TanwaniFull, dt).gains;
    let w = tanwani::gap_frequencies();
    let gap = tanwani::full_vs_reduced_gap_at(model, g.l, &g.l1, &g.l2, &w)?;
    let hz: Vec<f64> = w.iter().map(|x| x / std::f64::consts::TAU).collect();
    let flat = |v: f64| vec![100.0 * v; hz.len()];
    let panel = Panel { log_x: true, ..Panel::new("relative difference [%]") }
        .with(Series::line("structural bound σ_max(G(jω)) of full vs reduced", hz.clone(), gap.iter().map(|x| 100.0 * x).collect()))
        .with(Series::dashed(format!("measured |e_u,full/e_u,red − 1| = {:.3} %", 100.0 * measured.abs()), hz.clone(), flat(measured.abs())))
        .with(Series::dashed(format!("seed's Table 7.2: {:.1} %", 100.0 * seed), hz.clone(), flat(seed)));
    save_png(
        &at("fig_tanwani_gap.png")?,
        &format!("Tanwani full vs reduced: how far their velocity errors can differ (L = {}, L1 = L2 = {} I)", g.l, g.l2[(0, 0)]),
        "frequency of the model-error force [Hz]",
        &[panel],
        1000,
        500,
    )?;
    Ok(true)
}
