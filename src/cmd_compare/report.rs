//! The printed tables and table.json of `compare`.

use super::args::Args;
use super::rows::{estimates, is_chapter6, seed_table, title, NotRun, Row};
use impactobs_core::experiment::{restitution_chapter7, ImpactEstimate, PlantConfig};
use impactobs_core::metrics::{ErrorSummary, TRANSIENT_END};
use impactobs_core::observer::{tanwani, ObserverConfig, ObserverKind};
use impactobs_core::Model;
use serde_json::json;

/// The impacts of the run, counted as they come (§7.2's estimate over
/// |γ⁻| in [0.2, 0.5] m/s, the primary impacts |γ⁻| >= 0.05 m/s).
#[derive(Default)]
pub struct ImpactStats {
    total: usize,
    primary: usize,
    primary_in_range: usize,
    sum_est: f64,
    sum_law: f64,
}

impl ImpactStats {
    pub fn add(&mut self, i: &ImpactEstimate) {
        self.total += 1;
        let v = -i.gamma_pre;
        if v >= 0.05 {
            self.primary += 1;
        }
        if (0.2..=0.5).contains(&v) {
            self.primary_in_range += 1;
            self.sum_est += i.restitution;
            self.sum_law += restitution_chapter7(i.gamma_pre);
        }
    }
}

/// The line printed for one Δt group; the 7.7 columns are "whole run" and "t >= 1 s".
fn group_lines(dt: f64, rows: &[&Row], not_run: &[&NotRun]) {
    println!();
    println!("Δt = {:e} s: every observer at this step", dt);
    println!(
        "{:<20}{:<14}{:<13}{:>12}{:>12}{:>12}{:>12}{:>11}{:>11}",
        "observer", "gains", "certified", "e_q^rel [%]", "e_u^rel [%]", "e_q^rel [%]", "e_u^rel [%]", "e_q [mm]", "e_u [m/s]"
    );
    println!("{:<47}{:>24}{:>24}", "", "whole run (7.7)", format!("t >= {} s", TRANSIENT_END));
    for r in rows {
        println!(
            "{:<20}{:<14}{:<13}{:>12.3}{:>12.3}{:>12.3}{:>12.3}{:>11.4}{:>11.4}",
            title(r.job.kind),
            r.job.objective.map(|o| o.name()).unwrap_or("-"),
            match r.certified {
                Some(true) => "certified",
                Some(false) => "UNCERTIFIED",
                None => "-",
            },
            100.0 * r.summary.e_q_rel,
            100.0 * r.summary.e_u_rel,
            100.0 * r.after.e_q_rel,
            100.0 * r.after.e_u_rel,
            1e3 * r.summary.e_q,
            r.summary.e_u
        );
    }
    for r in rows.iter().filter(|r| r.resets > 0) {
        println!("divergence-guard restarts: {}{}: {}", r.job.kind.name(), r.job.objective.map(|o| format!(" ({})", o.name())).unwrap_or_default(), r.resets);
    }
    for sk in not_run {
        println!("not run: {}{}: {}", sk.job.kind.name(), sk.job.objective.map(|o| format!(" ({})", o.name())).unwrap_or_default(), sk.reason);
    }
}

pub fn print_table(rows: &[Row], not_run: &[NotRun], dts: &[f64], plant: &PlantConfig, impacts: &ImpactStats, truth_differs: bool) {
    println!(
        "Virtual chapter-7 experiment: {:.0} s, truth at {:.0} kHz (velocity-dependent restitution{}), observers at Δt = {} s \
         with the nominal model, noise σ_q = {:.1e} m, σ_f = {:.1e} N, seed {}",
        plant.duration,
        plant.substeps as f64 / plant.dt / 1e3,
        if truth_differs { "; the truth's model differs from the observers', see table.json \"experiment.truth\"" } else { "" },
        dts.iter().map(|d| format!("{:e}", d)).collect::<Vec<_>>().join(", "),
        plant.sigma_y,
        plant.sigma_f,
        plant.seed
    );
    if let Some(s) = plant.spring_mode {
        println!(
            "truth with an unmodelled spring-internal mode on DOF {}: m_s = {} kg, k_s = {:.0} N/m, c_s = {:.3} N s/m",
            s.dof + 1,
            s.mass,
            s.stiffness,
            s.damping
        );
    }
    println!(
        "impacts: {} contact intervals, {} with |γ⁻| >= 0.05 m/s, of which {:.0} % in [0.2, 0.5] m/s",
        impacts.total,
        impacts.primary,
        if impacts.primary == 0 { 0.0 } else { 100.0 * impacts.primary_in_range as f64 / impacts.primary as f64 }
    );
    println!(
        "errors on the {:e} s grid; e^rel \"whole run\" is (7.7) as the seed defines it (max over the whole run), \
         \"t >= {} s\" the same after the observers' transient, relative to that window's own maximum",
        plant.dt, TRANSIENT_END
    );
    println!();
    // Table 7.2's layout: the chapter-5 observers at the largest Δt.
    let top = dts[0];
    let cols: Vec<&Row> = rows.iter().filter(|r| !is_chapter6(r.job.kind) && r.job.dt == top).collect();
    let w = 18;
    let mut line = format!("{:<20}", format!("Δt = {:e} s", top));
    for r in &cols {
        line += &format!("{:>w$}", title(r.job.kind));
    }
    println!("{}", line);
    let cell = |f: &dyn Fn(&Row) -> String| cols.iter().map(|r| format!("{:>w$}", f(r))).collect::<String>();
    println!("{:<20}{}", "Inputs", cell(&|r| r.job.kind.inputs().join(", ")));
    println!("{:<20}{}", "Estimates", cell(&|r| estimates(r.job.kind).iter().map(|s| format!("{}^", s)).collect::<Vec<_>>().join(", ")));
    println!("{:<20}{}", "e_q^rel [%]", cell(&|r| format!("{:.3}", 100.0 * r.summary.e_q_rel)));
    println!("{:<20}{}", "e_u^rel [%]", cell(&|r| format!("{:.3}", 100.0 * r.summary.e_u_rel)));
    println!("{:<20}{}", "e_q [mm]", cell(&|r| format!("{:.4}", 1e3 * r.summary.e_q)));
    println!("{:<20}{}", "e_u [m/s]", cell(&|r| format!("{:.4}", r.summary.e_u)));
    println!("{:<20}{}", format!("e_q^rel t>={}s [%]", TRANSIENT_END), cell(&|r| format!("{:.3}", 100.0 * r.after.e_q_rel)));
    println!("{:<20}{}", format!("e_u^rel t>={}s [%]", TRANSIENT_END), cell(&|r| format!("{:.3}", 100.0 * r.after.e_u_rel)));
    println!();
    println!("Seed's Table 7.2 (real setup) for the first four columns:");
    for (i, label) in ["e_q^rel [%]", "e_u^rel [%]", "e_q [mm]", "e_u [m/s]"].iter().enumerate() {
        println!("{:<20}{}", label, cell(&|r| seed_table(r.job.kind).map(|v| format!("{}", v[i])).unwrap_or_else(|| "-".into())));
    }
    if cols.iter().any(|r| r.job.kind == ObserverKind::TanwaniReduced) {
        println!("(Tanwani reduced outputs the measured positions: its e_q is the position noise.)");
    }
    for &dt in dts {
        let g: Vec<&Row> = rows.iter().filter(|r| r.job.dt == dt).collect();
        let s: Vec<&NotRun> = not_run.iter().filter(|r| r.job.dt == dt).collect();
        group_lines(dt, &g, &s);
    }
}

/// The measured difference of the two Tanwani velocity errors at Δt `dt`
/// next to the most their structures allow (`tanwani::full_vs_reduced_velocity_gap`).
pub fn tanwani_split(rows: &[Row], model: &Model, dt: f64) -> serde_json::Value {
    let e_u = |k| rows.iter().find(|r| r.job.kind == k && r.job.dt == dt).map(|r| r.summary.e_u);
    let (Some(red), Some(full)) = (e_u(ObserverKind::TanwaniReduced), e_u(ObserverKind::TanwaniFull)) else {
        return serde_json::Value::Null;
    };
    let g = ObserverConfig::new(model, ObserverKind::TanwaniFull, dt).gains;
    let gap = match tanwani::full_vs_reduced_velocity_gap(model, g.l, &g.l1, &g.l2) {
        Ok(gap) => gap,
        Err(e) => {
            eprintln!("impactobs compare: no structural bound for the Tanwani split: {}", e);
            return serde_json::Value::Null;
        }
    };
    let measured = (full - red) / red;
    // Table 7.2's e_u [m/s] of the two columns.
    let seed = match (seed_table(ObserverKind::TanwaniFull), seed_table(ObserverKind::TanwaniReduced)) {
        (Some(f), Some(r)) => f[3] / r[3] - 1.0,
        _ => f64::NAN,
    };
    println!(
        "Tanwani full vs reduced (Δt = {:e} s): e_u differs by {:+.3} %; their structures allow at most {:.2} % (seed: {:+.1} %)",
        dt,
        100.0 * measured,
        100.0 * gap,
        100.0 * seed
    );
    json!({"measured": measured, "structural_gap": gap, "seed": seed, "dt": dt})
}

/// §7.2's per-impact estimate: mean over |γ⁻| in [0.2, 0.5] m/s.
pub fn restitution_report(s: &ImpactStats, model: &Model) -> serde_json::Value {
    let n = s.primary_in_range;
    let (mean_est, mean_true) = (s.sum_est / n.max(1) as f64, s.sum_law / n.max(1) as f64);
    let nominal = model.constraints.first().map(|c| c.restitution).unwrap_or(f64::NAN);
    if n > 0 {
        println!(
            "restitution identified as in §7.2 (mean over {} impacts with |γ⁻| in [0.2, 0.5] m/s): {:.4} \
             (truth law there: {:.4}; observers' nominal value: {})",
            n, mean_est, mean_true, nominal
        );
    }
    json!({
        "impacts": s.total,
        "impacts_in_0.2_0.5": n,
        "mean_estimate_0.2_0.5": if n == 0 { serde_json::Value::Null } else { json!(mean_est) },
        "mean_true_law_0.2_0.5": if n == 0 { serde_json::Value::Null } else { json!(mean_true) },
        "nominal": nominal,
    })
}

fn summary_json(s: &ErrorSummary) -> [f64; 4] {
    [s.e_q, s.e_u, s.e_q_rel, s.e_u_rel]
}

/// What the run was, for table.json's "experiment".
pub struct Setup<'a> {
    pub args: &'a Args,
    pub plant: &'a PlantConfig,
    pub dts: &'a [f64],
    pub dts6: &'a [f64],
    pub truth: serde_json::Value,
    pub impacts: &'a ImpactStats,
    pub samples: usize,
    pub dump: serde_json::Value,
    /// The model-error level of the non-Kalman designs (N).
    pub model_error: f64,
    /// (Δt, σ_w) tuned for the Kalman rows; empty when --model-error was given.
    pub tuned: &'a [(f64, f64)],
    /// `--daq-rate`: the sensor is the node's decimated DAQ.
    pub daq: Option<&'a super::setup::Daq>,
}

pub fn write_json(write_to: &std::path::Path, s: &Setup, rows: &[Row], not_run: &[NotRun], restitution: serde_json::Value, tanwani_split: serde_json::Value) -> Result<(), String> {
    let (args, plant) = (s.args, s.plant);
    let doc = json!({
        "rows": rows.iter().map(|r| {
            let [e_q, e_u, e_q_rel, e_u_rel] = summary_json(&r.summary);
            let [a_q, a_u, a_q_rel, a_u_rel] = summary_json(&r.after);
            json!({
                "observer": r.job.kind.name(),
                "inputs": r.job.kind.inputs(),
                "estimates": estimates(r.job.kind),
                "e_q": e_q, "e_u": e_u, "e_q_rel": e_q_rel, "e_u_rel": e_u_rel,
                "e_q_after_transient": a_q, "e_u_after_transient": a_u,
                "e_q_rel_after_transient": a_q_rel, "e_u_rel_after_transient": a_u_rel,
                "estimate_offset": r.offset,
                "dt": r.job.dt,
                "objective": r.job.objective.map(|o| o.name()),
                "certified": r.certified,
                "resets": r.resets,
            })
        }).collect::<Vec<_>>(),
        "not_run": not_run.iter().map(|sk| json!({
            "observer": sk.job.kind.name(), "objective": sk.job.objective.map(|o| o.name()), "dt": sk.job.dt, "reason": sk.reason,
        })).collect::<Vec<_>>(),
        "experiment": {
            "model": args.model.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "thesis-oscillator (embedded)".into()),
            "truth": s.truth,
            "duration": plant.duration,
            "dt": plant.dt,
            "dts": s.dts,
            "dt6": s.dts6.last().copied().unwrap_or(plant.dt),
            "evaluation": {
                "grid": plant.dt,
                "whole_run": "e_q/e_u (7.6) and e_q_rel/e_u_rel (7.7) over every grid instant with an estimate",
                "after_transient": format!("the same over t >= {} s, relative to the maximum over that window", TRANSIENT_END),
                "transient_end": TRANSIENT_END,
            },
            "model_error": s.model_error,
            "model_error_tuned": s.tuned.iter().map(|(dt, me)| serde_json::json!({"dt": dt, "model_error": me})).collect::<Vec<_>>(),
            "truth_steps_per_sample": plant.substeps,
            "seed": plant.seed,
            "sigma_y": plant.sigma_y,
            "sigma_f": plant.sigma_f,
            "force_amplitude": plant.excitation.amplitude,
            "spring_mode": plant.spring_mode.map(|s| json!({"dof": s.dof, "mass": s.mass, "stiffness": s.stiffness, "damping": s.damping})),
            "samples": s.samples,
            "daq": s.daq.map(|q| q.json()),
            "primary_impacts": s.impacts.primary,
            "primary_impacts_in_0.2_0.5": s.impacts.primary_in_range,
            "dump": s.dump,
        },
        "restitution": restitution,
        "tanwani_split": tanwani_split,
    });
    let path = args.out.join("table.json");
    let text = serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())?;
    std::fs::write(write_to, text).map_err(|e| format!("cannot write {}: {}", path.display(), e))
}
