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

use impactobs_core::observer::ObserverKind;
use impactobs_core::Model;
use impactobs_model_description::bundle::bundle;
use impactobs_model_description::defaults::default_gains;
use impactobs_model_description::layout::DEFAULT_OBSERVER_DT;
use std::path::PathBuf;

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
