//! `impactobs fmu [--model FILE] --out DIR [--fmi-version 2|3|both]`: writes
//! DIR/impactobs_observer.fmu and DIR/impactobs_plant.fmu (FMI 2.0; with 3:
//! impactobs_observer_fmi3.fmu and impactobs_plant_fmi3.fmu) for a model
//! (default: the embedded chapter-7 oscillator).
//!
//! Both archives carry the same shared library, libimpactobs_fmu.so of the
//! `impactobs-fmu` crate, renamed to `binaries/linux64/<modelIdentifier>.so`.
//! It is taken from `--so PATH`, else $IMPACTOBS_FMU_SO, else from this
//! executable's directory `target/<profile>/`, where `cargo build --release
//! --workspace` puts both (the root Cargo.toml strips the library's debug
//! info). The LMI design lives in impactobs-design, which the FMU crate does
//! not link, so the library needs only the C runtime; one that needs more is
//! refused.
//!
//! The FMU binary carries no LMI solver (it must need nothing beyond the C
//! runtime), so this command designs default gains for each passivity-type
//! observer with `--objective` (default small-gains; the noise flags as in
//! `impactobs design`) at `--dt`, checks a certificate with the eigenvalues
//! and embeds them in resources/gains.json (and as parameter start values),
//! recording objective and certified. LMI objectives embed certified gains
//! or none; Kalman gains are embedded uncertified (P = 0) when no
//! certificate exists, and the FMU logs which at initialisation.

use impactobs_core::observer::{self, ObserverConfig, ObserverKind};
use impactobs_core::model::num;
use impactobs_core::Model;
use impactobs_model_description::bundle::{check_c_runtime_only, fmu_file_name, write_fmu_version, FmiVersion, FMU_LIBRARY_MAX_BYTES};
use impactobs_model_description::layout::FmuKind;
use impactobs_design::defaults::default_gains_with;
use impactobs_model_description::layout::DEFAULT_OBSERVER_DT;
use impactobs_model_description::{GainsFile, Parameters};
use crate::output::{self, Staged};
use std::path::{Path, PathBuf};

pub const SO_NAME: &str = "libimpactobs_fmu.so";

#[derive(clap::Args)]
pub struct Args {
    /// Model file (TOML); default: the embedded chapter-7 oscillator.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Observer step the default gains are designed and certified for (s).
    #[arg(long, default_value_t = DEFAULT_OBSERVER_DT)]
    dt: f64,
    /// Observer selected by default (kind name); default: extended-passivity
    /// or passivity if certified gains exist, else tanwani-reduced if all
    /// positions are measured, else simulation.
    #[arg(long)]
    observer: Option<String>,
    /// The FMU shared library to bundle; default: libimpactobs_fmu.so next
    /// to this executable.
    #[arg(long)]
    so: Option<PathBuf>,
    /// FMI version of the FMUs written: 2 (impactobs_*.fmu), 3
    /// (impactobs_*_fmi3.fmu: arrays, early return) or both.
    #[arg(long, default_value = "2", value_parser = ["2", "3", "both"])]
    fmi_version: String,
    /// Design of the embedded passivity-type gains (as `impactobs design`).
    #[command(flatten)]
    design: crate::cmd_design::DesignFlags,
}

/// Where the FMU library is looked for, in order: the profile directory of
/// this executable (the same `cargo build` built both), then its deps/.
fn so_candidates() -> Result<Vec<PathBuf>, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate the impactobs executable: {}", e))?;
    let dir = exe.parent().ok_or("the impactobs executable has no parent directory")?;
    Ok(vec![dir.join(SO_NAME), dir.join("deps").join(SO_NAME)])
}

fn default_so() -> Result<PathBuf, String> {
    if let Ok(p) = std::env::var("IMPACTOBS_FMU_SO") {
        return Ok(PathBuf::from(p));
    }
    let candidates = so_candidates()?;
    candidates.iter().find(|p| p.is_file()).cloned().ok_or_else(|| {
        format!(
            "cannot find {} (looked in {}): build it with \
             `cargo build --release --workspace` or pass --so PATH",
            SO_NAME,
            candidates.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        )
    })
}

/// Whether the observer FMU can initialise with `kind` selected and its
/// default parameters: what fmi2ExitInitializationMode does (passivity-type
/// gains must be certified, then the core builds the observer).
fn observer_runs(model: &Model, gains: &GainsFile, kind: ObserverKind) -> Result<(), String> {
    if kind.is_passivity_type() {
        // Certified gains, or gains without P that passed the contact-mode
        // test (the engine re-runs it at initialisation).
        match gains.entry(kind) {
            Some(e) if e.certified || e.L1.is_some() => {}
            Some(e) => return Err(format!("no certified gains ({})", e.note.as_deref().unwrap_or("LMI not feasible"))),
            None => return Err("no certified gains".into()),
        }
    }
    let p = Parameters::new(model, gains)?;
    let mut g = p.gains[kind as usize].clone();
    if kind.is_passivity_type() && !gains.entry(kind).is_some_and(|e| e.certified) {
        // Gains without P run uncertified (as the FMU engine takes them).
        g.p.resize_mut(0, 0, 0.0);
    }
    let cfg = ObserverConfig {
        kind,
        dt: p.dt,
        gains: g,
        q0_hat: p.q0_hat.clone(),
        u0_hat: p.u0_hat.clone(),
        contact_threshold: p.contact_threshold,
    };
    observer::build(model, &cfg).map(|_| ()).map_err(|e| e.to_string())
}

pub fn run(args: Args) -> Result<(), String> {
    // The observer step range of every front end (core::observer::check_dt).
    impactobs_core::observer::check_dt("--dt", args.dt)?;
    let model = match &args.model {
        Some(p) => Model::from_file(p).map_err(|e| e.to_string())?,
        None => Model::thesis_oscillator(),
    };
    let default_observer = match &args.observer {
        Some(name) => Some(ObserverKind::from_name(name).ok_or_else(|| {
            let names: Vec<&str> = ObserverKind::ALL.iter().map(|k| k.name()).collect();
            format!("unknown observer `{}` (one of: {})", name, names.join(", "))
        })?),
        None => None,
    };
    let so = match &args.so {
        Some(p) => p.clone(),
        None => default_so()?,
    };
    // The output policy (crate::output) before any work: no archive may
    // replace the model or the library read, and each is written to a
    // temporary that replaces an existing FMU only once all are written.
    let versions: &[FmiVersion] = match args.fmi_version.as_str() {
        "2" => &[FmiVersion::V2],
        "3" => &[FmiVersion::V3],
        _ => &[FmiVersion::V2, FmiVersion::V3],
    };
    let mut inputs: Vec<(&str, &Path)> = vec![("--so", so.as_path())];
    if let Some(m) = &args.model {
        inputs.push(("--model", m.as_path()));
    }
    let mut staged = Staged::new(&inputs);
    let mut outputs = Vec::new();
    for &version in versions {
        for kind in [FmuKind::Observer, FmuKind::Plant] {
            let target = args.out.join(fmu_file_name(kind, version));
            let write_to = staged.add("--out", &target)?;
            outputs.push((kind, version, write_to, target));
        }
    }
    let so_bytes = impactobs_core::model::read_file_bytes(&so, FMU_LIBRARY_MAX_BYTES, "the FMU library")?;
    check_c_runtime_only(&so_bytes).map_err(|e| format!("{}: {}", so.display(), e))?;
    let opts = args.design.objectives(&model)?;
    let gains = default_gains_with(&model, args.dt, default_observer, &opts);
    let chosen = ObserverKind::from_name(&gains.default_observer).ok_or("internal: unknown default observer")?;
    // Never write an FMU whose default observer cannot initialise.
    if let Err(why) = observer_runs(&model, &gains, chosen) {
        let runs: Vec<&str> = ObserverKind::ALL.iter().filter(|&&k| observer_runs(&model, &gains, k).is_ok()).map(|k| k.name()).collect();
        return Err(format!(
            "the {} observer cannot run on model `{}` at dt = {}: {}; observers that can: {} (pass one with --observer)",
            chosen,
            model.name,
            num(args.dt),
            why,
            if runs.is_empty() { "none".to_string() } else { runs.join(", ") }
        ));
    }
    // From here on a signal stops the run at the next archive and removes
    // the temporaries (before, nothing had been written).
    output::watch_signals();
    let model_toml = model.to_toml_string();
    for (kind, version, write_to, _) in &outputs {
        if let Some(sig) = output::interrupted() {
            return Err(output::interrupted_message(sig));
        }
        write_fmu_version(write_to, *kind, *version, &model_toml, &gains, &so_bytes)?;
    }
    staged.commit()?;
    let written: Vec<&PathBuf> = outputs.iter().map(|(_, _, _, target)| target).collect();
    println!("model `{}`: n = {}, m = {}, inputs = {}, outputs = {}", model.name, model.dof(), model.num_constraints(), model.num_inputs(), model.num_outputs());
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        let objective = |e: &impactobs_model_description::gains::GainEntry| e.objective.clone().unwrap_or_default();
        match gains.entry(kind) {
            Some(e) if e.certified => println!(
                "  {}: certified {} gains embedded (dt = {}){}",
                kind,
                objective(e),
                num(args.dt),
                e.note.as_deref().map(|n| format!("; {}", n)).unwrap_or_default()
            ),
            Some(e) if e.L1.is_some() => println!(
                "  {}: UNCERTIFIED {} gains embedded (dt = {}; {}{})",
                kind,
                objective(e),
                num(args.dt),
                e.note.as_deref().unwrap_or("no certificate P"),
                e.model_error.map(|s| format!("; sigma_w = {} N", num(s))).unwrap_or_default()
            ),
            Some(e) => println!("  {}: no gains ({})", kind, e.note.as_deref().unwrap_or("not feasible")),
            None => {}
        }
    }
    println!("  default observer: {}", gains.default_observer);
    for p in &written {
        println!("wrote {}", p.display());
    }
    Ok(())
}
