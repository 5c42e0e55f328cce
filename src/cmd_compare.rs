//! `impactobs compare [--model FILE] [--duration S] [--seed N] [--out DIR] [--spring-mode]
//! [--dt6 H] [--model-error S]`:
//! the virtual chapter-7 experiment (`impactobs_core::experiment`), every
//! observer on the same measurements, the Table 7.2 layout on stdout,
//! DIR/table.json and figures in the manner of Figs. 7.5, 7.6 and 7.8.
//!
//! The chapter-6 observers (passivity, extended-passivity, deadbeat) run
//! once per applicable gain design (objectives small-gains, feasibility,
//! kalman, robust; the deadbeat observer has none), at Δt = `--dt6` (default
//! the chapter-5 observers' 1 ms). A finer Δt6 samples the same 20 kHz truth
//! more often (`PlantConfig::resampled`: its own noise draws, the 1 ms
//! stream unchanged), and those rows are evaluated on the 1 ms grid, so
//! every row's (7.6)–(7.7) covers the same instants. Kalman gains use the
//! experiment's σ_q, σ_f and `--model-error`.
//!
//! table.json: `{"rows": [{"observer", "inputs", "estimates", "e_q", "e_u",
//! "e_q_rel", "e_u_rel", "estimate_offset", "dt", "objective", "certified"}],
//! "skipped": [{"observer", "objective", "reason"}], "experiment": {...},
//! "restitution": {...}}`; e_q in m, e_u
//! in m/s, the relative values as fractions (7.6)–(7.7), over all samples
//! that have an estimate; "objective" is the gain design of a passivity-type
//! row (null for the others), "certified" whether its gains carry a checked
//! certificate P (null for observers without that concept, e.g. deadbeat);
//! `"tanwani_split": {"measured", "structural_gap",
//! "seed"}` is (e_u,full − e_u,red)/e_u,red next to the bound of
//! `tanwani::full_vs_reduced_velocity_gap` and the seed's value. Observers whose conditions do not hold for the
//! model (LMI infeasible, deadbeat P-matrix test failing, ...) are listed
//! under "skipped" with the reason instead of being run.

use impactobs_core::experiment::{
    restitution_chapter7, run_built_observer, run_plant_with_progress, ObserverRun, PlantConfig, Recording, SpringMode,
};
use impactobs_core::metrics::{moving_window_mean, ErrorSummary};
use impactobs_design::{self as design, DesignOptions, NoiseLevels, Objective};
use impactobs_core::observer::{build, tanwani, ObserverConfig, ObserverKind, DEFAULT_CONTACT_THRESHOLD};
use impactobs_core::Model;
use impactobs_plot::{save_png, Panel, Series};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Model file (TOML, see DESIGN.md); default: the seed's chapter-7 oscillator.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Simulated time (s).
    #[arg(long, default_value_t = 100.0)]
    pub duration: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory for table.json and the figures.
    #[arg(long, default_value = "out/compare")]
    pub out: PathBuf,
    /// Add the unmodelled ≈100 Hz spring-internal mode of §7.5 to the truth
    /// (on mass 2; the observers keep the nominal model).
    #[arg(long)]
    pub spring_mode: bool,
    /// Time step of the chapter-6 observers (s), a multiple of the truth's
    /// 50 µs; default: the chapter-5 observers' 1 ms.
    #[arg(long)]
    pub dt6: Option<f64>,
    /// Model-error level of the Kalman gains (N per DOF and step); default:
    /// tuned from a separate run (impactobs_design::tune::tune_on_separate_run).
    #[arg(long)]
    pub model_error: Option<f64>,
}

/// Gain designs tried for the passivity-type observers, today's default first.
const OBJECTIVES: [Objective; 4] = [Objective::SmallGains, Objective::Feasibility, Objective::Kalman, Objective::Robust];

/// The observers in the order of Table 7.2, then the discrete ones.
const ORDER: [ObserverKind; 7] = [
    ObserverKind::BaumannLeine,
    ObserverKind::TanwaniReduced,
    ObserverKind::TanwaniFull,
    ObserverKind::Simulation,
    ObserverKind::Passivity,
    ObserverKind::ExtendedPassivity,
    ObserverKind::Deadbeat,
];

/// The seed's Table 7.2 (measured on the real setup): e_q^rel, e_u^rel (%),
/// e_q (mm), e_u (m/s).
fn seed_table(kind: ObserverKind) -> Option<[f64; 4]> {
    match kind {
        ObserverKind::BaumannLeine => Some([4.8, 4.2, 0.9005, 0.0489]),
        ObserverKind::TanwaniReduced => Some([0.0, 1.8, 0.0, 0.0210]),
        ObserverKind::TanwaniFull => Some([0.5, 2.0, 0.0838, 0.0228]),
        ObserverKind::Simulation => Some([26.4, 23.7, 4.9639, 0.2749]),
        _ => None,
    }
}

fn title(kind: ObserverKind) -> &'static str {
    match kind {
        ObserverKind::BaumannLeine => "Baumann & Leine",
        ObserverKind::TanwaniReduced => "Tanwani (reduced)",
        ObserverKind::TanwaniFull => "Tanwani (full)",
        ObserverKind::Simulation => "Simulation",
        ObserverKind::Passivity => "Passivity",
        ObserverKind::ExtendedPassivity => "Ext. passivity",
        ObserverKind::Deadbeat => "Deadbeat",
    }
}

fn estimates(kind: ObserverKind) -> &'static [&'static str] {
    match kind {
        ObserverKind::TanwaniReduced => &["u"],
        _ => &["q", "u"],
    }
}

struct Row {
    kind: ObserverKind,
    run: ObserverRun,
    summary: ErrorSummary,
    offset: i32,
    dt: f64,
    objective: Option<Objective>,
    certified: Option<bool>,
}

struct Skipped {
    kind: ObserverKind,
    objective: Option<Objective>,
    reason: String,
}

fn is_chapter6(kind: ObserverKind) -> bool {
    kind.is_passivity_type() || kind == ObserverKind::Deadbeat
}

pub fn run(args: Args) -> Result<(), String> {
    if !(args.duration.is_finite() && args.duration > 0.0 && args.duration <= 1e5) {
        return Err(format!("--duration must be a number of seconds in (0, 1e5], not {}", args.duration));
    }
    let model = match &args.model {
        Some(p) => Model::from_file(p).map_err(|e| e.to_string())?,
        None => Model::thesis_oscillator(),
    };
    let n = model.dof();
    let mut plant = PlantConfig::chapter7(args.duration, args.seed);
    if n != 2 {
        eprintln!("impactobs compare: the model has {} degrees of freedom; the truth starts at rest instead of §7.5's state", n);
        plant.q0 = vec![0.0; n];
        plant.u0 = vec![0.0; n];
    }
    if args.spring_mode {
        plant.spring_mode = Some(SpringMode::chapter7(&model));
    }
    std::fs::create_dir_all(&args.out).map_err(|e| format!("cannot create {}: {}", args.out.display(), e))?;

    let steps = (args.duration / plant.dt).round() as u64;
    let bar = ProgressBar::new(steps);
    bar.set_style(
        ProgressStyle::with_template("{msg:>24} [{bar:40}] {percent:>3}% {elapsed_precise} (eta {eta})")
            .map_err(|e| e.to_string())?
            .progress_chars("=> "),
    );
    bar.set_message(format!("truth at {:.0} kHz", plant.substeps as f64 / plant.dt / 1e3));
    let rec = run_plant_with_progress(&model, &plant, &mut |f| bar.set_position((f * steps as f64) as u64))?;
    bar.finish_and_clear();

    // The chapter-6 stream: the same truth sampled at Δt6.
    let dt6 = args.dt6.unwrap_or(plant.dt);
    let stride = (plant.dt / dt6).round() as usize;
    if !(dt6 > 0.0 && dt6 <= plant.dt && stride >= 1 && ((stride as f64) * dt6 - plant.dt).abs() <= 1e-9 * plant.dt) {
        return Err(format!("--dt6 must divide the chapter-5 step {} s into whole steps, not {}", plant.dt, dt6));
    }
    let plant6 = if stride == 1 { None } else { Some(plant.resampled(dt6)?) };
    let rec6 = match &plant6 {
        Some(p6) => {
            let bar6 = ProgressBar::new(steps);
            bar6.set_style(ProgressStyle::with_template("{msg:>24} [{bar:40}] {percent:>3}%").map_err(|e| e.to_string())?.progress_chars("=> "));
            bar6.set_message(format!("samples every {} s", dt6));
            let r = run_plant_with_progress(&model, p6, &mut |f| bar6.set_position((f * steps as f64) as u64))?;
            bar6.finish_and_clear();
            Some(r)
        }
        None => None,
    };
    let rec_of = |kind: ObserverKind| if is_chapter6(kind) { rec6.as_ref().unwrap_or(&rec) } else { &rec };

    let model_error = match args.model_error {
        Some(me) => me,
        None => {
            let (t, seed) = design::tune::tune_on_separate_run(&model, &model, &plant, dt6).map_err(|e| format!("tuning the Kalman levels: {}", e))?;
            println!("Kalman model error tuned on a separate run (seed {:#x}, {:.0} s, {} samples): sigma_w = {:.3e} N (NIS {:.3})", seed, plant.duration.min(design::tune::TUNING_RUN_MAX), t.samples, t.noise.model_error, t.nis);
            t.noise.model_error
        }
    };
    let noise = NoiseLevels { sigma_y: plant.sigma_y, sigma_f: plant.sigma_f, model_error };
    noise.validate().map_err(|e| format!("noise levels: {}", e))?;
    // One job per row: (kind, objective) with objective only for the passivity-type observers.
    let mut jobs: Vec<(ObserverKind, Option<Objective>)> = Vec::new();
    for kind in ORDER {
        if kind.is_passivity_type() {
            jobs.extend(OBJECTIVES.iter().map(|&o| (kind, Some(o))));
        } else {
            jobs.push((kind, None));
        }
    }
    let obs_bar = ProgressBar::new(jobs.len() as u64);
    obs_bar.set_style(
        ProgressStyle::with_template("{msg:>24} [{bar:40}] {pos}/{len}").map_err(|e| e.to_string())?.progress_chars("=> "),
    );
    let mut rows = Vec::new();
    let mut skipped = Vec::new();
    for (kind, objective) in jobs {
        obs_bar.set_message(format!("{} {}", kind.name(), objective.map(|o| o.name()).unwrap_or("")));
        let dt = if is_chapter6(kind) { dt6 } else { plant.dt };
        let r = rec_of(kind);
        let mut cfg = ObserverConfig::new(&model, kind, dt);
        cfg.contact_threshold = DEFAULT_CONTACT_THRESHOLD.max(2.5 * plant.sigma_y);
        let skip = |reason: String| Skipped { kind, objective, reason };
        if let Some(obj) = objective {
            // The tuned σ_w is the Kalman design's; robust keeps its default weighting.
            let noise = if obj == Objective::Kalman || args.model_error.is_some() { noise } else { NoiseLevels { model_error: NoiseLevels::default().model_error, ..noise } };
            let opts = DesignOptions { objective: obj, noise, ..DesignOptions::default() };
            match design::design_for_model(&model, dt6, kind, &opts).map(|(d, _)| d) {
                Ok(d) if d.feasible() => cfg.gains = d.gains.expect("feasible designs carry gains"),
                Ok(d) => {
                    skipped.push(skip(format!("no {} gains at dt = {}: LMI {:?}{}", obj.name(), dt, d.outcome, d.note.map(|n| format!(" ({})", n)).unwrap_or_default())));
                    obs_bar.inc(1);
                    continue;
                }
                Err(e) => {
                    skipped.push(skip(e.to_string()));
                    obs_bar.inc(1);
                    continue;
                }
            }
        }
        match build(&model, &cfg) {
            Ok(mut obs) => {
                let offset = obs.estimate_offset();
                let certified = obs.certified();
                match run_built_observer(obs.as_mut(), n, r) {
                    Ok(run) => {
                        let summary = if std::ptr::eq(r, &rec) { run.summary(&rec, 0, rec.len()) } else { run.summary_every(r, stride) };
                        rows.push(Row { kind, run, summary, offset, dt, objective, certified });
                    }
                    Err(e) => skipped.push(skip(format!("failed while running: {}", e))),
                }
            }
            Err(e) => skipped.push(skip(e.to_string())),
        }
        obs_bar.inc(1);
    }
    obs_bar.finish_and_clear();

    print_table(&rows, &skipped, &rec, &plant);
    let split = tanwani_split(&rows, &model, plant.dt);
    let restitution = restitution_report(&rec, &model);
    figures(&args, &rows, &rec, &model)?;
    let gap_fig = gap_figure(&args, &model, plant.dt, &split)?;
    write_json(&args, &rows, &skipped, &rec, &plant, restitution, split, plant6.as_ref(), model_error)?;
    println!(
        "wrote {}/table.json and figures fig_7_5_restitution.png, fig_7_6_transient.png, fig_7_6_converged.png, fig_7_8_moving_window.png{}",
        args.out.display(),
        if gap_fig { ", fig_tanwani_gap.png" } else { "" }
    );
    Ok(())
}

fn print_table(all_rows: &[Row], skipped: &[Skipped], rec: &Recording, plant: &PlantConfig) {
    println!(
        "Virtual chapter-7 experiment: {:.0} s, truth at {:.0} kHz (velocity-dependent restitution), observers at Δt = {} s \
         with the nominal model, noise σ_q = {:.1e} m, σ_f = {:.1e} N, seed {}",
        plant.duration,
        plant.substeps as f64 / plant.dt / 1e3,
        plant.dt,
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
    let primary: Vec<f64> = rec.impacts.iter().map(|i| -i.gamma_pre).filter(|&v| v >= 0.05).collect();
    let in_range = primary.iter().filter(|&&v| (0.2..=0.5).contains(&v)).count();
    println!(
        "impacts: {} contact intervals, {} with |γ⁻| >= 0.05 m/s, of which {:.0} % in [0.2, 0.5] m/s",
        rec.impacts.len(),
        primary.len(),
        if primary.is_empty() { 0.0 } else { 100.0 * in_range as f64 / primary.len() as f64 }
    );
    println!();
    let rows: Vec<&Row> = all_rows.iter().filter(|r| !is_chapter6(r.kind)).collect();
    let w = 18;
    let mut line = format!("{:<14}", "");
    for r in &rows {
        line += &format!("{:>w$}", title(r.kind));
    }
    println!("{}", line);
    let cell = |f: &dyn Fn(&Row) -> String| {
        let mut s = String::new();
        for r in &rows {
            s += &format!("{:>w$}", f(r));
        }
        s
    };
    println!("{:<14}{}", "Inputs", cell(&|r| r.kind.inputs().join(", ")));
    println!("{:<14}{}", "Estimates", cell(&|r| estimates(r.kind).iter().map(|s| format!("{}^", s)).collect::<Vec<_>>().join(", ")));
    println!("{:<14}{}", "e_q^rel [%]", cell(&|r| format!("{:.3}", 100.0 * r.summary.e_q_rel)));
    println!("{:<14}{}", "e_u^rel [%]", cell(&|r| format!("{:.3}", 100.0 * r.summary.e_u_rel)));
    println!("{:<14}{}", "e_q [mm]", cell(&|r| format!("{:.4}", 1e3 * r.summary.e_q)));
    println!("{:<14}{}", "e_u [m/s]", cell(&|r| format!("{:.4}", r.summary.e_u)));
    println!();
    println!("Seed's Table 7.2 (real setup) for the first four columns:");
    for (i, label) in ["e_q^rel [%]", "e_u^rel [%]", "e_q [mm]", "e_u [m/s]"].iter().enumerate() {
        println!("{:<14}{}", label, cell(&|r| seed_table(r.kind).map(|v| format!("{}", v[i])).unwrap_or_else(|| "-".into())));
    }
    if rows.iter().any(|r| r.kind == ObserverKind::TanwaniReduced) {
        println!("(Tanwani reduced outputs the measured positions: its e_q is the position noise.)");
    }
    let six: Vec<&Row> = all_rows.iter().filter(|r| is_chapter6(r.kind)).collect();
    if !six.is_empty() {
        println!();
        println!("Chapter-6 observers (errors on the {} s grid of the table above):", plant.dt);
        println!("{:<20}{:<14}{:<13}{:>10}{:>13}{:>13}{:>11}{:>11}", "observer", "gains", "certified", "dt [s]", "e_q^rel [%]", "e_u^rel [%]", "e_q [mm]", "e_u [m/s]");
        for r in six {
            println!(
                "{:<20}{:<14}{:<13}{:>10}{:>13.3}{:>13.3}{:>11.4}{:>11.4}",
                title(r.kind),
                r.objective.map(|o| o.name()).unwrap_or("-"),
                match r.certified {
                    Some(true) => "certified",
                    Some(false) => "UNCERTIFIED",
                    None => "-",
                },
                format!("{:e}", r.dt),
                100.0 * r.summary.e_q_rel,
                100.0 * r.summary.e_u_rel,
                1e3 * r.summary.e_q,
                r.summary.e_u
            );
        }
    }
    for sk in skipped {
        println!("not run: {}{}: {}", sk.kind.name(), sk.objective.map(|o| format!(" ({})", o.name())).unwrap_or_default(), sk.reason);
    }
}

/// The measured difference of the two Tanwani velocity errors next to the
/// most their structures allow (`tanwani::full_vs_reduced_velocity_gap`).
fn tanwani_split(rows: &[Row], model: &Model, dt: f64) -> serde_json::Value {
    let e_u = |k| rows.iter().find(|r| r.kind == k).map(|r| r.summary.e_u);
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
        "Tanwani full vs reduced: e_u differs by {:+.3} %; their structures allow at most {:.2} % (seed: {:+.1} %)",
        100.0 * measured,
        100.0 * gap,
        100.0 * seed
    );
    json!({"measured": measured, "structural_gap": gap, "seed": seed})
}

/// σ_max(G(jω)) of the Tanwani structural gap over frequency, with the
/// measured and the seed's split for scale.
fn gap_figure(args: &Args, model: &Model, dt: f64, split: &serde_json::Value) -> Result<bool, String> {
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
        &args.out.join("fig_tanwani_gap.png"),
        &format!("Tanwani full vs reduced: how far their velocity errors can differ (L = {}, L1 = L2 = {} I)", g.l, g.l2[(0, 0)]),
        "frequency of the model-error force [Hz]",
        &[panel],
        1000,
        500,
    )?;
    Ok(true)
}

/// §7.2's per-impact estimate: mean over |γ⁻| in [0.2, 0.5] m/s.
fn restitution_report(rec: &Recording, model: &Model) -> serde_json::Value {
    let sel: Vec<_> = rec.impacts.iter().filter(|i| (0.2..=0.5).contains(&-i.gamma_pre)).collect();
    let mean_est = sel.iter().map(|i| i.restitution).sum::<f64>() / sel.len().max(1) as f64;
    let mean_true = sel.iter().map(|i| restitution_chapter7(i.gamma_pre)).sum::<f64>() / sel.len().max(1) as f64;
    let nominal = model.constraints.first().map(|c| c.restitution).unwrap_or(f64::NAN);
    if !sel.is_empty() {
        println!(
            "restitution identified as in §7.2 (mean over {} impacts with |γ⁻| in [0.2, 0.5] m/s): {:.4} \
             (truth law there: {:.4}; observers' nominal value: {})",
            sel.len(),
            mean_est,
            mean_true,
            nominal
        );
    }
    json!({
        "impacts": rec.impacts.len(),
        "impacts_in_0.2_0.5": sel.len(),
        "mean_estimate_0.2_0.5": if sel.is_empty() { serde_json::Value::Null } else { json!(mean_est) },
        "mean_true_law_0.2_0.5": if sel.is_empty() { serde_json::Value::Null } else { json!(mean_true) },
        "nominal": nominal,
    })
}

#[allow(clippy::too_many_arguments)]
fn write_json(
    args: &Args,
    rows: &[Row],
    skipped: &[Skipped],
    rec: &Recording,
    plant: &PlantConfig,
    restitution: serde_json::Value,
    tanwani_split: serde_json::Value,
    plant6: Option<&PlantConfig>,
    model_error: f64,
) -> Result<(), String> {
    let primary: Vec<f64> = rec.impacts.iter().map(|i| -i.gamma_pre).filter(|&v| v >= 0.05).collect();
    let in_range = primary.iter().filter(|&&v| (0.2..=0.5).contains(&v)).count();
    let doc = json!({
        "rows": rows.iter().map(|r| json!({
            "observer": r.kind.name(),
            "inputs": r.kind.inputs(),
            "estimates": estimates(r.kind),
            "e_q": r.summary.e_q,
            "e_u": r.summary.e_u,
            "e_q_rel": r.summary.e_q_rel,
            "e_u_rel": r.summary.e_u_rel,
            "estimate_offset": r.offset,
            "dt": r.dt,
            "objective": r.objective.map(|o| o.name()),
            "certified": r.certified,
        })).collect::<Vec<_>>(),
        "skipped": skipped.iter().map(|sk| json!({"observer": sk.kind.name(), "objective": sk.objective.map(|o| o.name()), "reason": sk.reason})).collect::<Vec<_>>(),
        "experiment": {
            "model": args.model.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "thesis-oscillator (embedded)".into()),
            "duration": plant.duration,
            "dt": plant.dt,
            "dt6": plant6.map(|p| p.dt).unwrap_or(plant.dt),
            "model_error": model_error,
            "truth_steps_per_sample": plant.substeps,
            "seed": plant.seed,
            "sigma_y": plant.sigma_y,
            "sigma_f": plant.sigma_f,
            "force_amplitude": plant.excitation.amplitude,
            "spring_mode": plant.spring_mode.map(|s| json!({"dof": s.dof, "mass": s.mass, "stiffness": s.stiffness, "damping": s.damping})),
            "samples": rec.len(),
            "primary_impacts": primary.len(),
            "primary_impacts_in_0.2_0.5": in_range,
        },
        "restitution": restitution,
        "tanwani_split": tanwani_split,
    });
    let path = args.out.join("table.json");
    let text = serde_json::to_string_pretty(&doc).map_err(|e| e.to_string())?;
    std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {}", path.display(), e))
}

/// Every `step`-th sample index in [a, b).
fn range(rec: &Recording, t0: f64, t1: f64, max_points: usize) -> Vec<usize> {
    let a = ((t0 / rec.dt).round() as usize).min(rec.len());
    let b = ((t1 / rec.dt).round() as usize).min(rec.len());
    let step = ((b - a) / max_points.max(1)).max(1);
    (a..b).step_by(step).collect()
}

fn state_panels(rows: &[Row], rec: &Recording, model: &Model, idx: &[usize]) -> Vec<Panel> {
    let n = model.dof();
    let t: Vec<f64> = idx.iter().map(|&k| rec.t(k)).collect();
    let mut panels = Vec::new();
    for (which, unit, scale) in [("q", "mm", 1e3), ("u", "m/s", 1.0)] {
        for i in 0..n {
            let mut p = Panel::new(format!("{}{} [{}]", which, i + 1, unit));
            let truth = |k: usize| if which == "q" { rec.q(k)[i] } else { rec.u(k)[i] };
            p = p.with(Series::line("measured (truth)", t.clone(), idx.iter().map(|&k| scale * truth(k)).collect()));
            for r in rows.iter().filter(|r| !r.kind.is_passivity_type() && r.kind != ObserverKind::Deadbeat) {
                let (ts, ys): (Vec<f64>, Vec<f64>) = idx
                    .iter()
                    .filter_map(|&k| {
                        let v = if which == "q" { r.run.q_hat(k) } else { r.run.u_hat(k) };
                        v.map(|v| (rec.t(k), scale * v[i]))
                    })
                    .unzip();
                let s = if r.kind == ObserverKind::Simulation { Series::dashed(title(r.kind), ts, ys) } else { Series::line(title(r.kind), ts, ys) };
                p = p.with(s);
            }
            panels.push(p);
        }
    }
    panels
}

fn figures(args: &Args, rows: &[Row], rec: &Recording, model: &Model) -> Result<(), String> {
    let d = rec.len() as f64 * rec.dt;
    // Fig. 7.6: transient and converged extracts.
    let span = 0.3f64.min(d);
    let idx = range(rec, 0.0, span, 3000);
    save_png(&args.out.join("fig_7_6_transient.png"), "Transient (cf. Fig. 7.6, left)", "t [s]", &state_panels(rows, rec, model, &idx), 1200, 1000)?;
    let mid = (0.5 * d).max(span) - span;
    let idx = range(rec, mid, mid + span, 3000);
    save_png(&args.out.join("fig_7_6_converged.png"), "Converged estimates (cf. Fig. 7.6, right)", "t [s]", &state_panels(rows, rec, model, &idx), 1200, 1000)?;

    // Fig. 7.8: moving-window errors, window of about two excitation cycles.
    let window = ((2.0 / 8.5) / rec.dt).round().max(1.0) as usize;
    let idx = range(rec, 0.0, d, 4000);
    let t: Vec<f64> = idx.iter().map(|&k| rec.t(k)).collect();
    let mut pq = Panel::new("e_q^mov [mm]");
    let mut pu = Panel::new("e_u^mov [m/s]");
    pq.log_y = true;
    pu.log_y = true;
    for r in rows.iter().filter(|r| !r.kind.is_passivity_type() && r.kind != ObserverKind::Deadbeat) {
        let (eq, eu) = r.run.error_norms(rec);
        let clean = |v: Vec<f64>| v.into_iter().map(|x| if x.is_finite() { x } else { 0.0 }).collect::<Vec<_>>();
        let (mq, mu) = (moving_window_mean(&clean(eq), window), moving_window_mean(&clean(eu), window));
        // Start at one full window; the log axis needs positive values.
        let keep: Vec<usize> = idx.iter().copied().filter(|&k| k + 1 >= window && mq[k] > 0.0 && mu[k] > 0.0).collect();
        let tk: Vec<f64> = keep.iter().map(|&k| rec.t(k)).collect();
        if !keep.is_empty() {
            pq = pq.with(Series::line(title(r.kind), tk.clone(), keep.iter().map(|&k| 1e3 * mq[k]).collect()));
            pu = pu.with(Series::line(title(r.kind), tk, keep.iter().map(|&k| mu[k]).collect()));
        } else if r.kind == ObserverKind::TanwaniReduced {
            // Noise-free positions: no position error to draw on a log axis.
            pu = pu.with(Series::line(title(r.kind), t.clone(), idx.iter().map(|&k| mu[k].max(1e-12)).collect()));
        }
    }
    save_png(
        &args.out.join("fig_7_8_moving_window.png"),
        &format!("Moving-window mean error norms (7.8), window {} samples (cf. Fig. 7.8)", window),
        "t [s]",
        &[pq, pu],
        1200,
        700,
    )?;

    // Fig. 7.5: restitution per impact against the pre-impact velocity.
    let imp: Vec<_> = rec.impacts.iter().filter(|i| i.gamma_pre <= -0.01).collect();
    let mut p = Panel::new("restitution ε = −γ⁺/γ⁻");
    p = p.with(Series::points("estimated per impact (§7.2)", imp.iter().map(|i| i.gamma_pre).collect(), imp.iter().map(|i| i.restitution).collect()));
    let g: Vec<f64> = (0..=200).map(|j| -0.6 + 0.6 * j as f64 / 200.0).filter(|&v| v <= -0.005).collect();
    p = p.with(Series::line("truth law ε(|γ⁻|)", g.clone(), g.iter().map(|&v| restitution_chapter7(v)).collect()));
    let nominal = model.constraints.first().map(|c| c.restitution).unwrap_or(0.0);
    p = p.with(Series::dashed("nominal ε of the observers", vec![-0.6, 0.0], vec![nominal, nominal]));
    save_png(&args.out.join("fig_7_5_restitution.png"), "Restitution per impact (cf. Fig. 7.5)", "pre-impact velocity γ⁻ [m/s]", &[p], 1000, 600)?;
    Ok(())
}
