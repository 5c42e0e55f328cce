//! `impactobs fmu [--model FILE] --out DIR`: writes DIR/impactobs_observer.fmu
//! and DIR/impactobs_plant.fmu for a model (default: the embedded
//! chapter-7 oscillator).
//!
//! Both archives carry the same shared library, libimpactobs_fmu.so of the
//! `impactobs-fmu` crate, renamed to binaries/linux64/<modelIdentifier>.so.
//! It is looked up next to this executable (target/<profile>/, where cargo
//! puts both) unless `--so PATH` is given; build it with
//! `cargo build --release -p impactobs-fmu`.
//!
//! The FMU binary carries no LMI solver (it must need nothing beyond the C
//! runtime), so this command designs certified default gains for each
//! passivity-type observer whose LMI is feasible for the model's
//! measurement at `--dt`, checks them with the eigenvalue certificate and
//! embeds them in resources/gains.json (and as parameter start values).

use impactobs_core::analysis;
use impactobs_core::design::{self, DesignOptions, Outcome};
use impactobs_core::lcs::DiscreteLcs;
use impactobs_core::observer::{ObserverConfig, ObserverKind, DEFAULT_CONTACT_THRESHOLD};
use impactobs_core::Model;
use impactobs_model_description::bundle::{fmu_texts, write_fmu};
use impactobs_model_description::layout::DEFAULT_OBSERVER_DT;
use impactobs_model_description::{FmuKind, GainEntry, GainsFile};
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
}

/// The shared library next to the running executable.
fn default_so() -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate the impactobs executable: {}", e))?;
    let dir = exe.parent().ok_or("the impactobs executable has no parent directory")?;
    let candidates = [dir.join(SO_NAME), dir.join("deps").join(SO_NAME)];
    candidates.iter().find(|p| p.is_file()).cloned().ok_or_else(|| {
        format!(
            "cannot find {} next to {} (looked in {} and {}): build it with \
             `cargo build --release -p impactobs-fmu` (same target directory and profile as this \
             executable) or pass --so PATH",
            SO_NAME,
            exe.display(),
            candidates[0].display(),
            candidates[1].display()
        )
    })
}

/// True if y = q exactly (G = [I 0]), what the Tanwani observers read.
fn measures_all_positions(model: &Model) -> bool {
    let n = model.dof();
    model.num_outputs() == n
        && (0..n).all(|i| (0..2 * n).all(|j| model.output[(i, j)] == if i == j { 1.0 } else { 0.0 }))
}

/// Designs and certifies the gains of one passivity-type observer.
fn passivity_entry(model: &Model, lcs: &DiscreteLcs, kind: ObserverKind) -> GainEntry {
    let note = |s: String| GainEntry { certified: false, note: Some(s), ..Default::default() };
    if kind == ObserverKind::ExtendedPassivity && !model.output_is_position_only() {
        return note("the extended observer needs an output of positions only".into());
    }
    let d = match design::design(lcs, kind, &DesignOptions::default()) {
        Ok(d) => d,
        Err(e) => return note(e.to_string()),
    };
    match (d.outcome, d.gains) {
        (Outcome::Feasible, Some(g)) => {
            let cert = analysis::certify(lcs, kind, &g);
            if cert.holds {
                GainEntry::from_gains(kind, model, &g, true)
            } else {
                note(format!("designed gains failed the certificate check: {}", cert.reason.unwrap_or_default()))
            }
        }
        (Outcome::Infeasible, _) => note(format!("LMI infeasible for this model's measurement at dt = {}", lcs.dt)),
        (_, _) => note(format!(
            "LMI undetermined at dt = {} ({}{})",
            lcs.dt,
            d.solver_status.join(", "),
            d.note.map(|n| format!(": {}", n)).unwrap_or_default()
        )),
    }
}

/// The gains file for `model` at `dt`.
pub fn default_gains(model: &Model, dt: f64, default_observer: Option<ObserverKind>) -> GainsFile {
    let lcs = DiscreteLcs::new(model, dt);
    let mut file = GainsFile::empty(dt, ObserverKind::Simulation, DEFAULT_CONTACT_THRESHOLD);
    for kind in [ObserverKind::TanwaniReduced, ObserverKind::TanwaniFull] {
        let cfg = ObserverConfig::new(model, kind, dt);
        file.observers.insert(kind.name().into(), GainEntry::from_gains(kind, model, &cfg.gains, false));
    }
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        file.observers.insert(kind.name().into(), passivity_entry(model, &lcs, kind));
    }
    let certified = |k: ObserverKind| file.entry(k).map(|e| e.certified).unwrap_or(false);
    let chosen = default_observer.unwrap_or_else(|| {
        if certified(ObserverKind::ExtendedPassivity) {
            ObserverKind::ExtendedPassivity
        } else if certified(ObserverKind::Passivity) {
            ObserverKind::Passivity
        } else if measures_all_positions(model) {
            ObserverKind::TanwaniReduced
        } else {
            ObserverKind::Simulation
        }
    });
    file.default_observer = chosen.name().into();
    file
}

/// Writes both FMUs into `out`; returns their paths (observer, plant).
pub fn bundle(model: &Model, gains: &GainsFile, so: &Path, out: &Path) -> Result<(PathBuf, PathBuf), String> {
    let so_bytes = std::fs::read(so).map_err(|e| format!("cannot read {}: {}", so.display(), e))?;
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {}", out.display(), e))?;
    let model_toml = model.to_toml_string();
    let mut paths = Vec::new();
    for kind in [FmuKind::Observer, FmuKind::Plant] {
        let texts = fmu_texts(kind, &model_toml, gains)?;
        let path = out.join(format!("{}.fmu", kind.model_identifier()));
        write_fmu(&path, kind, &texts, &so_bytes)?;
        paths.push(path);
    }
    Ok((paths[0].clone(), paths[1].clone()))
}

pub fn run(args: Args) -> Result<(), String> {
    if !(args.dt > 0.0 && args.dt.is_finite()) {
        return Err(format!("--dt must be positive, got {}", args.dt));
    }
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
        Some(p) if p.is_file() => p.clone(),
        Some(p) => return Err(format!("--so {}: no such file", p.display())),
        None => default_so()?,
    };
    let gains = default_gains(&model, args.dt, default_observer);
    let (obs, plant) = bundle(&model, &gains, &so, &args.out)?;
    println!("model `{}`: n = {}, m = {}, inputs = {}, outputs = {}", model.name, model.dof(), model.num_constraints(), model.num_inputs(), model.num_outputs());
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        match gains.entry(kind) {
            Some(e) if e.certified => println!("  {}: certified gains embedded (dt = {})", kind, args.dt),
            Some(e) => println!("  {}: no gains ({})", kind, e.note.as_deref().unwrap_or("not feasible")),
            None => {}
        }
    }
    println!("  default observer: {}", gains.default_observer);
    println!("wrote {}", obs.display());
    println!("wrote {}", plant.display());
    Ok(())
}
