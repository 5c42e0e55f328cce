//! Wall time of LMI gain designs.
//!
//! - §6.5 case II (y = q1), extended observer, Δt = 1e-3, default options
//!   (phase 1 + small-gain phase 2); the robust (ℓ2) objective on the
//!   two-mass model and the chapter-7 oscillator (frictionless LCS), y = q.
//! - The n-DOF series (n = 2, 5, 10, 15, 20, 30), y = q, Δt = 1e-3, basic
//!   observer: `diagonal` (uncoupled masses, a stop on each: the LMI splits
//!   into n exact 1-DOF blocks), `diagonal_undivided` (the same LMI solved
//!   whole, as cvxpy sees it) and `chain` (masses coupled by springs and
//!   dampers, one stop on the last mass: one block of order 4n + 1).
//! - `kalman_chain` (n = 2, 5, 10, 15, 20, 30): the chain with the Kalman
//!   objective, i.e. the Kalman gains and their certificate, an LMI in P
//!   alone of order 2n + 1 (`design/src/fixed.rs`).
//!
//! Criterion measures the undivided and chain LMIs up to n = 10;
//! `DESIGN_TABLE=1 cargo bench -p impactobs-design --bench design` skips
//! criterion and prints one timed design per model as the README table
//! (`DESIGN_ONLY=chain/20,...` selects rows); `DESIGN_EXPORT=DIR` also
//! writes each model's undivided phase-1 LMI to DIR/<name>.json for
//! `benches/cvxpy_design.py`, and `DESIGN_MODELS=DIR` each model as
//! DIR/<name>.toml (to time `impactobs design` on it).

use criterion::{criterion_group, criterion_main, Criterion};
use impactobs_core::observer::ObserverKind;
use impactobs_core::{DiscreteLcs, Model};
use impactobs_design::{self as design, DesignOptions, Objective};
use nalgebra::DMatrix;
use std::time::{Duration, Instant};

const SERIES: [usize; 6] = [2, 5, 10, 15, 20, 30];

/// Chains designed with the Kalman objective.
const KALMAN_SERIES: [usize; 6] = [2, 5, 10, 15, 20, 30];



fn models() -> Vec<(String, Model, bool)> {
    let mut v = Vec::new();
    for n in SERIES {
        v.push((format!("diagonal/{}", n), Model::uncoupled(n), true));
        v.push((format!("diagonal_undivided/{}", n), Model::uncoupled(n), false));
        v.push((format!("chain/{}", n), Model::chain(n), true));
    }
    for n in KALMAN_SERIES {
        v.push((format!("kalman_chain/{}", n), Model::chain(n), true));
    }
    v
}

fn is_kalman(name: &str) -> bool {
    name.starts_with("kalman")
}

fn try_run(name: &str, lcs: &DiscreteLcs, split: bool) -> Result<design::Design, design::DesignError> {
    let opts = DesignOptions::default();
    if is_kalman(name) {
        design::design(lcs, ObserverKind::Passivity, &DesignOptions { objective: Objective::Kalman, ..opts })
    } else if split {
        design::design(lcs, ObserverKind::Passivity, &opts)
    } else {
        design::design_passivity(lcs, ObserverKind::Passivity, &opts, None, false, &mut design::Diagnostics::default())
    }
}

fn run(name: &str, lcs: &DiscreteLcs, split: bool) -> design::Design {
    try_run(name, lcs, split).expect("design runs")
}

/// User + system CPU time of this process (Linux /proc, 10 ms ticks):
/// on a loaded machine the wall time mostly measures the queue.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<f64> = after.split_whitespace().map(|x| x.parse().unwrap_or(0.0)).collect();
    if f.len() > 13 { (f[11] + f[12]) / 100.0 } else { f64::NAN }
}

fn table() {
    let export = std::env::var("DESIGN_EXPORT").ok();
    let models_dir = std::env::var("DESIGN_MODELS").ok();
    println!("| model | LMI order (blocks) | variables | design wall time (CPU) | outcome | iterations |");
    println!("|---|---|---|---|---|---|");
    let only = std::env::var("DESIGN_ONLY").ok();
    for (name, model, split) in models() {
        if let Some(o) = &only {
            if !o.split(',').any(|x| x == name) {
                continue;
            }
        }
        let lcs = DiscreteLcs::new(&model, 1e-3);
        if let Some(dir) = &models_dir {
            std::fs::write(format!("{}/{}.toml", dir, name.replace('/', "-")), model.to_toml_string()).unwrap();
        }
        if let Some(dir) = &export {
            if (!split || name.starts_with("chain")) && !is_kalman(&name) {
                let json = design::lmi_data_json(&lcs, ObserverKind::Passivity, &DesignOptions::default()).unwrap();
                let file = format!("{}/{}.json", dir, name.replace('/', "-"));
                std::fs::write(&file, json).unwrap();
            }
        }
        let (n, m) = (model.dof(), model.num_constraints());
        let (order, blocks, vars) = if is_kalman(&name) {
            // The certificate LMI: P (nx×nx symmetric) and t.
            let nx = 2 * n;
            (nx + m, 1, nx * (nx + 1) / 2 + 1)
        } else if split && name.starts_with("diagonal") {
            // Per block: P (2×2 symmetric), S (2×1), L̄2 (1×1), t or g.
            (5, n, n * (3 + 2 + 1 + 1))
        } else {
            let nx = 2 * n;
            (2 * nx + m, 1, nx * (nx + 1) / 2 + nx * n + m * n + 1)
        };
        let (t0, c0) = (Instant::now(), cpu_seconds());
        let d = match try_run(&name, &lcs, split) {
            Ok(d) => d,
            Err(e) => {
                println!("| {} | {} (1) | {} | refused: {} | | |", name, order, vars, e);
                continue;
            }
        };
        let (dt, cpu) = (t0.elapsed(), cpu_seconds() - c0);
        println!(
            "| {} | {} ({}) | {} | {:.3} s (CPU {:.2} s) | {:?}{} | {} |",
            name,
            order,
            blocks,
            if blocks > 1 { format!("{} × {}", blocks, vars / blocks) } else { vars.to_string() },
            dt.as_secs_f64(),
            cpu,
            d.outcome,
            if is_kalman(&name) { format!(", certified {}, t* = {:.3e}", d.certified(), d.margin_t) } else { String::new() },
            d.iterations
        );
    }
}

fn bench_design(c: &mut Criterion) {
    if std::env::var("DESIGN_TABLE").is_ok() {
        table();
        return;
    }
    let model = Model::two_mass(Some(DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0])));
    let lcs = DiscreteLcs::new(&model, 1e-3);
    let opts = DesignOptions::default();
    let mut group = c.benchmark_group("design");
    group.sample_size(20);
    group.bench_function("extended_case2_dt1e-3", |b| {
        b.iter(|| {
            let d = design::design(&lcs, ObserverKind::ExtendedPassivity, &opts).unwrap();
            assert!(d.feasible());
            d
        })
    });
    let robust = DesignOptions { objective: Objective::Robust, ..DesignOptions::default() };
    let two_mass = DiscreteLcs::new(&Model::two_mass(None), 1e-3);
    let osc = DiscreteLcs::new(&Model::thesis_oscillator(), 1e-3);
    for (name, lcs) in [("robust_two_mass_basic_dt1e-3", &two_mass), ("robust_oscillator_extended_dt1e-3", &osc)] {
        let kind = if name.contains("extended") { ObserverKind::ExtendedPassivity } else { ObserverKind::Passivity };
        group.bench_function(name, |b| {
            b.iter(|| {
                let d = design::design(lcs, kind, &robust).unwrap();
                assert!(d.gamma.is_some(), "{name}: {:?}", d.note);
                d
            })
        });
    }
    group.finish();
    let mut series = c.benchmark_group("design_series");
    series.sample_size(10).warm_up_time(Duration::from_millis(100)).measurement_time(Duration::from_secs(1));
    // Criterion runs ≥ 10 designs per entry: the undivided and coupled
    // LMIs only up to n = 10 (larger ones are in the DESIGN_TABLE run).
    for (name, model, split) in models() {
        let n = model.dof();
        if name.starts_with("diagonal/") || n <= 10 {
            let lcs = DiscreteLcs::new(&model, 1e-3);
            series.bench_function(name.as_str(), |b| b.iter(|| run(&name, &lcs, split)));
        }
    }
    series.finish();
}

criterion_group!(benches, bench_design);
criterion_main!(benches);
