//! `impactobs compare`: the virtual chapter-7 experiment
//! (`impactobs_core::experiment`), every observer on the same truth, the
//! Table 7.2 layout on stdout, DIR/table.json and figures in the manner of
//! Figs. 7.5, 7.6 and 7.8.
//!
//! Fair at equal Δt: every observer runs at every Δt it is reported at
//! (`--dt LIST`: all at each; `--dt6 H`: the chapter-5 observers at 1 ms
//! and H, the chapter-6 ones at H), each Δt on its own sampling of the same
//! 20 kHz truth (own noise draws; the 1 ms stream is the same whatever else
//! runs), the printed rows grouped by Δt, and every row's errors taken on
//! the 1 ms grid. The chapter-6 observers (passivity, extended-passivity,
//! deadbeat) run once per applicable gain design (small-gains, feasibility,
//! kalman, robust; the deadbeat observer has none); Kalman gains use the
//! experiment's nominal σ_q, σ_f and `--model-error`.
//!
//! The truth may differ from the observers' model (`--truth-model`,
//! `--truth-*-scale`, `--noise-scale`); the observers keep `--model`. The run
//! streams: truth, measurements and observers advance together and the
//! metrics accumulate, so memory does not grow with `--duration`.
//!
//! table.json: `{"rows": [{"observer", "inputs", "estimates", "e_q", "e_u",
//! "e_q_rel", "e_u_rel", "e_q_after_transient", "e_u_after_transient",
//! "e_q_rel_after_transient", "e_u_rel_after_transient", "estimate_offset",
//! "dt", "objective", "certified", "resets"}], "not_run": [{"observer", "objective",
//! "dt", "reason"}], "experiment": {..., "truth": {...}, "evaluation": {...}},
//! "restitution": {...}, "tanwani_split": {...}}`; e_q in m, e_u in m/s,
//! the relative values fractions: (7.6)–(7.7) over the whole run as the
//! seed defines them, and the same over t >= 1 s relative to that window's
//! maximum. "not_run" lists the designs refused (LMI infeasible, deadbeat
//! P-matrix test failing, ...) and the runs that diverged, with the reason;
//! "resets" counts the divergence guard's restarts of a row's observer.
//! `--observers LIST` runs only the named rows (open loop always).
//! `--daq-rate HZ` (`--decimate`) gives the observers the LCM node's sensor:
//! one DAQ stream decimated to each Δt by the node's code (docs/compare.md).

mod args;
mod dump;
mod figures;
mod progress;
mod report;
mod rows;
mod setup;

pub use args::Args;

use dump::{Csv, LcmLog};
use figures::Traces;
use impactobs_core::experiment::{run_streams, DaqSink, CHAPTER7_SIGMA_F, CHAPTER7_SIGMA_Q, stream_samples, Evaluated, ImpactEstimate, PlantSink, StreamSample, StreamingRun};
use impactobs_core::metrics::TRANSIENT_END;
use impactobs_core::observer::{build, ObserverConfig, ObserverKind, DEFAULT_CONTACT_THRESHOLD};
use impactobs_core::Model;
use impactobs_design::{self as design, DesignOptions, NoiseLevels, Objective};
use progress::Progress;
use report::ImpactStats;
use rows::{is_chapter6, Job, NotRun, Row, Selection};
use crate::output::{self, Staged};
use std::path::Path;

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

/// One running job: its stream, its evaluation, where its figures and dump go.
struct Active {
    job: Job,
    stream: usize,
    run: StreamingRun,
    trace: Option<usize>,
    dump: Option<Csv>,
}

/// Feeds each stream's samples to its jobs, the dump and the figure traces.
struct Sink<'a> {
    active: Vec<Active>,
    grid: Vec<usize>,
    traces: Traces,
    trace_stream: usize,
    impacts: ImpactStats,
    truth_dump: Vec<(Csv, Csv)>,
    lcm_dump: Vec<LcmLog>,
    /// `--daq-rate` with `--dump-lcm`: the DAQ's stream (lcm_dump is then empty).
    daq_log: Option<LcmLog>,
    progress: &'a mut Progress,
    duration: f64,
}

impl PlantSink for Sink<'_> {
    fn sample(&mut self, s: &StreamSample) -> Result<(), String> {
        if s.k & SIGNAL_CHECK_MASK == 0 {
            stop_if_interrupted()?;
        }
        let grid = self.grid[s.stream];
        if s.stream == self.trace_stream && s.k % grid == 0 {
            self.traces.truth(s.k / grid, s.t, s.q, s.u);
        }
        if let Some((truth, meas)) = self.truth_dump.get_mut(s.stream) {
            truth.line(s.t, &[s.q, s.u])?;
            meas.line_flags(s.t, &[s.sample.y, s.sample.f], s.sample.contact)?;
        }
        if let Some(log) = self.lcm_dump.get_mut(s.stream) {
            log.sample(s.t, s.sample.y, s.sample.f, s.sample.contact)?;
        }
        let traces = &mut self.traces;
        for a in self.active.iter_mut().filter(|a| a.stream == s.stream) {
            let mut err = Ok(());
            let (trace, dump) = (a.trace, &mut a.dump);
            a.run.step(s.k, s.t, s.q, s.u, &s.sample, &mut |e: &Evaluated| {
                if let (Some(i), true) = (trace, e.on_grid) {
                    traces.estimate(i, e.j / grid, e);
                }
                if let Some(d) = dump.as_mut() {
                    if err.is_ok() {
                        err = d.line(e.t, &[e.q_hat, e.u_hat]);
                    }
                }
            });
            err?;
        }
        Ok(())
    }
    fn daq_sample(&mut self, s: &StreamSample) -> Result<(), String> {
        match self.daq_log.as_mut() {
            Some(log) => log.sample(s.t, s.sample.y, s.sample.f, s.sample.contact),
            None => Ok(()),
        }
    }
    fn impact(&mut self, i: &ImpactEstimate) {
        self.impacts.add(i);
        self.traces.impact(i);
    }
    fn progress(&mut self, f: f64) {
        self.progress.fraction(f, self.duration);
    }
}

/// Samples between checks for SIGINT/SIGTERM (a power of two minus one).
const SIGNAL_CHECK_MASK: usize = (1 << 12) - 1;

fn stop_if_interrupted() -> Result<(), String> {
    match output::interrupted() {
        Some(sig) => Err(output::interrupted_message(sig)),
        None => Ok(()),
    }
}

/// Every (stream, job) to run: at each Δt the observers that apply there
/// and `--observers` selects, the passivity-type ones once per gain design.
fn jobs(rates: &[setup::Rate], selection: &Selection) -> Vec<(usize, Job)> {
    let mut jobs = Vec::new();
    for (si, r) in rates.iter().enumerate() {
        for kind in ORDER {
            if !(if is_chapter6(kind) { r.chapter6 } else { r.chapter5 }) {
                continue;
            }
            if kind.is_passivity_type() {
                jobs.extend(OBJECTIVES.iter().filter(|&&o| selection.wants(kind, Some(o))).map(|&o| (si, Job { kind, objective: Some(o), dt: r.dt })));
            } else if selection.wants(kind, None) {
                jobs.push((si, Job { kind, objective: None, dt: r.dt }));
            }
        }
    }
    jobs
}

fn truth_stem(dt: f64) -> String {
    format!("truth_dt{:e}", dt)
}

fn measurements_stem(dt: f64) -> String {
    format!("measurements_dt{:e}", dt)
}

/// Registers every file of the run with the output policy (crate::output)
/// before any work: table.json and the figures in `--out`, and with
/// `--dump` the truth, measurements and estimates of every job (a job
/// that is not run has its file discarded). None may replace `--model` or
/// `--truth-model`; nothing existing is touched before the run succeeded.
fn stage(args: &Args, dts: &[f64], daq: Option<&setup::Daq>, jobs: &[(usize, Job)]) -> Result<Staged, String> {
    let inputs: Vec<(&str, &Path)> = [("--model", &args.model), ("--truth-model", &args.truth_model)]
        .into_iter()
        .filter_map(|(flag, p)| p.as_deref().map(|p| (flag, p)))
        .collect();
    let mut staged = Staged::new(&inputs);
    for name in std::iter::once("table.json").chain(figures::FIGURES).chain([figures::GAP_FIGURE]) {
        staged.add("--out", &args.out.join(name))?;
    }
    if let Some(d) = &args.dump_lcm {
        for stem in lcm_stems(dts, daq) {
            staged.add("--dump-lcm", &d.join(LcmLog::file_name(&stem)))?;
        }
    }
    if let Some(d) = &args.dump {
        for &dt in dts {
            staged.add("--dump", &d.join(Csv::file_name(&truth_stem(dt))))?;
            staged.add("--dump", &d.join(Csv::file_name(&measurements_stem(dt))))?;
        }
        for (_, job) in jobs {
            staged.add("--dump", &d.join(Csv::file_name(&job.stem())))?;
        }
    }
    Ok(staged)
}

/// The logs of `--dump-lcm`: the DAQ's stream, or each Δt's measurements.
fn lcm_stems(dts: &[f64], daq: Option<&setup::Daq>) -> Vec<String> {
    match daq {
        Some(q) => vec![q.stem()],
        None => dts.iter().map(|&dt| measurements_stem(dt)).collect(),
    }
}

fn create_dump(staged: &Staged, dir: &Path, stem: &str, header: &[String]) -> Result<Csv, String> {
    let shown = dir.join(Csv::file_name(stem));
    Csv::create(&staged.write_path(&shown)?, shown, header)
}

/// Designs (passivity type) and builds the observer of `job`.
fn make(model: &Model, job: Job, noise: NoiseLevels, run_check: Option<design::stability::RunGrowth>, contact_threshold: f64) -> Result<Box<dyn impactobs_core::observer::Observer>, String> {
    let mut cfg = ObserverConfig::new(model, job.kind, job.dt);
    cfg.contact_threshold = contact_threshold;
    if let Some(obj) = job.objective {
        let opts = DesignOptions { objective: obj, noise, run_check, ..DesignOptions::default() };
        let (d, _) = design::design_for_model(model, job.dt, job.kind, &opts).map_err(|e| e.to_string())?;
        if !d.feasible() {
            return Err(format!(
                "no {} gains at dt = {:e}: LMI {:?}{}",
                obj.name(),
                job.dt,
                d.outcome,
                d.note.map(|n| format!(" ({})", n)).unwrap_or_default()
            ));
        }
        cfg.gains = d.gains.ok_or("a feasible design without gains")?;
    }
    build(model, &cfg).map_err(|e| e.to_string())
}

pub fn run(args: Args) -> Result<(), String> {
    setup::check_duration(args.duration)?;
    if !(args.progress_every.is_finite() && args.progress_every > 0.0) {
        return Err(format!("--progress-every must be a positive number of seconds, not {}", impactobs_core::num(args.progress_every)));
    }
    let model = match &args.model {
        Some(p) => Model::from_file(p).map_err(|e| e.to_string())?,
        None => Model::thesis_oscillator(),
    };
    let (truth, truth_info) = setup::truth_model(&args, &model)?;
    let plant = setup::plant(&args, &truth);
    let rates = setup::rates(&args, &plant)?;
    let dts: Vec<f64> = rates.iter().map(|r| r.dt).collect();
    let dts6: Vec<f64> = rates.iter().filter(|r| r.chapter6).map(|r| r.dt).collect();
    let daq = setup::daq(&args, &plant, &dts)?;
    if let Some(q) = &daq {
        println!("Sensor: a DAQ at {} Hz decimated to each Δt as impactobs-lcm --decimate {} (the LCM node's sensor)", impactobs_core::num(q.rate), q.decimate.name());
    }
    let n = model.dof();
    let selection = Selection::parse(&args.observers)?;
    let jobs = jobs(&rates, &selection);
    let mut staged = stage(&args, &dts, daq.as_ref(), &jobs)?;
    output::watch_signals();

    // The observers' designs keep the nominal noise levels and model.
    // Without --model-error, the Kalman level of each chapter-6 Δt is tuned
    // on a separate run of the truth (own noise seed), as a user tunes on a
    // recorded run of the rig; robust rows keep the default weighting.
    let default_error = args.model_error.unwrap_or(NoiseLevels::default().model_error);
    let noise = NoiseLevels { sigma_y: CHAPTER7_SIGMA_Q, sigma_f: CHAPTER7_SIGMA_F, model_error: default_error };
    noise.validate().map_err(|e| format!("noise levels: {}", e))?;
    let mut tuned: Vec<(f64, f64)> = Vec::new();
    // The tuned gains' test along the tuning run, per observer and Δt.
    let mut run_checks: Vec<design::stability::RunGrowth> = Vec::new();
    // Δt where no level passed: their Kalman rows are refused with the
    // reason, the other rows run (one measurement without stable Kalman
    // gains is no reason to compare nothing).
    let mut untuned: Vec<(f64, String)> = Vec::new();
    if args.model_error.is_none() {
        // Only where a Kalman row runs (--observers may leave them out).
        let kalman_at = |dt: f64| jobs.iter().any(|(_, j)| j.dt == dt && j.objective == Some(Objective::Kalman));
        for &dt in dts6.iter().filter(|&&dt| kalman_at(dt)) {
            let (t, seed, data) = match design::tune::tune_on_separate_run(&model, &truth, &plant, dt) {
                Ok(x) => x,
                Err(e) => {
                    println!("Kalman model error at dt = {:e} s: not tuned ({}); the Kalman rows at this step are not run", dt, e);
                    untuned.push((dt, e.to_string()));
                    continue;
                }
            };
            println!(
                "Kalman model error at dt = {:e} s tuned on a separate run (seed {:#x}, {:.0} s, {} samples): sigma_w = {:.3e} N by the {} (NIS {:.3})",
                dt,
                seed,
                plant.duration.min(design::tune::TUNING_RUN_MAX),
                t.samples,
                t.noise.model_error,
                t.rule.name(),
                t.nis
            );
            tuned.push((dt, t.noise.model_error));
            let level = NoiseLevels { model_error: t.noise.model_error, ..noise };
            for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
                if !jobs.iter().any(|(_, j)| j.dt == dt && j.kind == kind && j.objective == Some(Objective::Kalman)) {
                    continue;
                }
                match design::tune::check_on_run(&model, kind, &level, &data) {
                    Ok(rg) => run_checks.push(rg),
                    Err(e) => println!("{} (kalman) at dt = {:e} s: no test along the tuning run ({})", kind.name(), dt, e),
                }
            }
        }
    }
    // The tuning run's test goes with its level: gains the mode test
    // refuses run if their error maps contract along that run.
    let noise_for = |job: &Job| match (job.objective, tuned.iter().find(|(dt, _)| *dt == job.dt)) {
        (Some(Objective::Kalman), Some(&(_, me))) => {
            (NoiseLevels { model_error: me, ..noise }, run_checks.iter().find(|r| r.kind == job.kind && r.dt == job.dt).copied())
        }
        _ => (noise, None),
    };
    let contact_threshold = DEFAULT_CONTACT_THRESHOLD.max(2.5 * CHAPTER7_SIGMA_Q);

    stop_if_interrupted()?;
    let mut progress = Progress::new(args.progress_every);
    let grid: Vec<usize> = dts.iter().map(|&dt| (plant.dt / dt).round() as usize).collect();
    let grid_len = stream_samples(&plant, plant.dt);
    let mut traces = Traces::new(plant.dt, grid_len);
    let mut active = Vec::new();
    let mut not_run = Vec::new();
    for (i, &(stream, job)) in jobs.iter().enumerate() {
        stop_if_interrupted()?;
        progress.note(&format!(
            "building {}{} at Δt = {:e} s ({} of {})",
            job.kind.name(),
            job.objective.map(|o| format!(" ({})", o.name())).unwrap_or_default(),
            job.dt,
            i + 1,
            jobs.len()
        ));
        let refused = untuned.iter().find(|(dt, _)| job.objective == Some(Objective::Kalman) && *dt == job.dt);
        if let Some((_, why)) = refused {
            not_run.push(NotRun { job, reason: format!("tuning the Kalman level on a separate run: {}", why) });
            continue;
        }
        let (job_noise, job_check) = noise_for(&job);
        match make(&model, job, job_noise, job_check, contact_threshold) {
            Ok(obs) => {
                let trace = (stream == 0 && !is_chapter6(job.kind)).then(|| traces.add_row(job.kind));
                let dump = match &args.dump {
                    Some(d) => Some(create_dump(&staged, d, &job.stem(), &dump::estimate_header(n))?),
                    None => None,
                };
                active.push(Active { job, stream, run: StreamingRun::new(obs, n, grid[stream], TRANSIENT_END), trace, dump });
            }
            Err(reason) => {
                if let Some(d) = &args.dump {
                    staged.discard_path(&d.join(Csv::file_name(&job.stem())));
                }
                not_run.push(NotRun { job, reason })
            }
        }
    }
    let mut truth_dump = Vec::new();
    if let Some(d) = &args.dump {
        for &dt in &dts {
            let mut th = vec!["t".to_string()];
            th.extend(dump::names("q", n).into_iter().chain(dump::names("u", n)));
            let mut mh = vec!["t".to_string()];
            mh.extend(dump::names("y", model.num_outputs()).into_iter().chain(dump::names("f", model.num_inputs())).chain(dump::names("contact", model.num_constraints())));
            truth_dump.push((create_dump(&staged, d, &truth_stem(dt), &th)?, create_dump(&staged, d, &measurements_stem(dt), &mh)?));
        }
    }

    let mut lcm_dump = Vec::new();
    if let Some(d) = &args.dump_lcm {
        for stem in lcm_stems(&dts, daq.as_ref()) {
            let shown = d.join(LcmLog::file_name(&stem));
            lcm_dump.push(LcmLog::create(&staged.write_path(&shown)?, shown, model.num_outputs(), model.num_inputs(), model.num_constraints())?);
        }
    }
    let daq_log = if daq.is_some() { lcm_dump.pop() } else { None };

    progress.note("truth and observers");
    let mut sink = Sink { active, grid, traces, trace_stream: 0, impacts: ImpactStats::default(), truth_dump, lcm_dump, daq_log, progress: &mut progress, duration: plant.duration };
    match &daq {
        // The node's sensor: one DAQ stream, decimated to every Δt.
        Some(q) => {
            let dims = (n, model.num_outputs(), model.num_inputs(), model.num_constraints());
            let mut daq_sink = DaqSink::new(&mut sink, q.dt, &dts, q.decimate, dims)?;
            run_streams(&truth, &model, &plant, &[q.dt], &mut daq_sink)?;
            daq_sink.finish()?;
        }
        None => run_streams(&truth, &model, &plant, &dts, &mut sink)?,
    }
    let Sink { active, traces, impacts, truth_dump, lcm_dump, daq_log, .. } = sink;
    progress.finish();

    let lcm_logs = lcm_dump.into_iter().chain(daq_log).map(LcmLog::finish).collect::<Result<Vec<_>, _>>()?;
    let mut dumped = Vec::new();
    for (t, m) in truth_dump {
        dumped.push(t.finish()?);
        dumped.push(m.finish()?);
    }
    let mut rows = Vec::new();
    for a in active {
        if let Some(d) = a.dump {
            dumped.push(d.finish()?);
        }
        match a.run.failure() {
            Some(why) => not_run.push(NotRun { job: a.job, reason: format!("diverged: {}", why) }),
            None => rows.push(Row {
                job: a.job,
                summary: a.run.summary(),
                after: a.run.summary_after_transient(),
                offset: a.run.observer().estimate_offset(),
                certified: a.run.observer().certified(),
                resets: a.run.observer().resets(),
            }),
        }
    }
    // Keep the job order (Δt, then Table 7.2's order) in not_run too.
    let pos = |j: &Job| jobs.iter().position(|(_, k)| k.kind == j.kind && k.objective == j.objective && k.dt == j.dt);
    not_run.sort_by_key(|r| pos(&r.job));

    let differs = truth_info["differs_from_observers_model"].as_bool().unwrap_or(false);
    report::print_table(&rows, &not_run, &dts, &plant, &impacts, differs);
    let split = report::tanwani_split(&rows, &model, dts[0]);
    let restitution = report::restitution_report(&impacts, &model);
    let at = |name: &str| staged.write_path(&args.out.join(name));
    figures::figures(&at, &traces, &model)?;
    let gap_fig = figures::gap_figure(&at, &model, dts[0], &split)?;
    let mut dump_info = match &args.dump {
        Some(d) => serde_json::json!({"dir": d.display().to_string(), "files": dumped}),
        None => serde_json::Value::Null,
    };
    if let Some(d) = &args.dump_lcm {
        let lcm = serde_json::json!({"dir": d.display().to_string(), "files": lcm_logs, "channel": dump::MEASUREMENT_CHANNEL});
        match dump_info.as_object_mut() {
            Some(o) => {
                o.insert("lcm".into(), lcm);
            }
            None => dump_info = serde_json::json!({ "lcm": lcm }),
        }
    }
    let setup = report::Setup { args: &args, plant: &plant, dts: &dts, dts6: &dts6, truth: truth_info, impacts: &impacts, samples: grid_len, dump: dump_info, model_error: default_error, tuned: &tuned, daq: daq.as_ref() };
    report::write_json(&staged.write_path(&args.out.join("table.json"))?, &setup, &rows, &not_run, restitution, split)?;
    if !gap_fig {
        staged.discard_path(&args.out.join(figures::GAP_FIGURE));
    }
    staged.commit()?;
    println!(
        "wrote {}/table.json and figures fig_7_5_restitution.png, fig_7_6_transient.png, fig_7_6_converged.png, fig_7_8_moving_window.png{}{}",
        args.out.display(),
        if gap_fig { ", fig_tanwani_gap.png" } else { "" },
        args.dump.as_ref().map(|d| format!("; truth, measurements and estimates in {}", d.display())).unwrap_or_default()
    );
    Ok(())
}
