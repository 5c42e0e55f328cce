//! The experiment `compare` runs: which observer at which Δt, the truth
//! (its model and perturbations) and the plant configuration.

use super::args::Args;
use impactobs_core::experiment::{PlantConfig, SpringMode};
use impactobs_core::metrics::TRANSIENT_END;
use impactobs_core::Model;
use serde_json::json;

/// Shortest run: the after-transient window (t >= TRANSIENT_END) must
/// hold as many instants as the transient.
pub const MIN_DURATION: f64 = 2.0 * TRANSIENT_END;
/// Longest run (s): a day of lab time; the run streams, so memory does not
/// grow with it, only the time does (about 1 s per 20 s simulated at 1 ms).
pub const MAX_DURATION: f64 = 1e5;

/// One Δt of the run and which observer families run at it.
#[derive(Clone, Copy, Debug)]
pub struct Rate {
    pub dt: f64,
    pub chapter5: bool,
    pub chapter6: bool,
}

/// The Δt of the run, largest first: `--dt LIST` runs everything at each;
/// `--dt6 H` runs the chapter-5 observers at the base step and at H, the
/// chapter-6 ones at H; neither: everything at the base step.
pub fn rates(args: &Args, plant: &PlantConfig) -> Result<Vec<Rate>, String> {
    let check = |what: &str, dt: f64| -> Result<f64, String> {
        let stride = plant.stride(dt).ok().filter(|&s| plant.substeps % s == 0);
        match stride {
            Some(_) if dt <= plant.dt => Ok(dt),
            _ => Err(format!(
                "{} must divide the chapter-5 step {:e} s into whole steps of the {:e} s truth, not {:e}",
                what,
                plant.dt,
                plant.dt / plant.substeps as f64,
                dt
            )),
        }
    };
    let mut out: Vec<Rate> = Vec::new();
    if !args.dt.is_empty() {
        for &dt in &args.dt {
            let dt = check("every --dt", dt)?;
            if !out.iter().any(|r| r.dt == dt) {
                out.push(Rate { dt, chapter5: true, chapter6: true });
            }
        }
    } else {
        let dt6 = match args.dt6 {
            Some(h) => check("--dt6", h)?,
            None => plant.dt,
        };
        out.push(Rate { dt: plant.dt, chapter5: true, chapter6: dt6 == plant.dt });
        if dt6 != plant.dt {
            out.push(Rate { dt: dt6, chapter5: true, chapter6: true });
        }
    }
    out.sort_by(|a, b| b.dt.total_cmp(&a.dt));
    Ok(out)
}

pub fn check_duration(d: f64) -> Result<(), String> {
    if !(d.is_finite() && (MIN_DURATION..=MAX_DURATION).contains(&d)) {
        return Err(format!(
            "--duration must be a number of seconds in [{}, {:e}] (the after-transient metric needs t >= {} s and as long again), not {}",
            MIN_DURATION, MAX_DURATION, TRANSIENT_END, impactobs_core::num(d)
        ));
    }
    Ok(())
}

fn scale(name: &str, s: f64, zero_ok: bool) -> Result<f64, String> {
    if s.is_finite() && (s > 0.0 || (zero_ok && s == 0.0)) && s <= 1e3 {
        Ok(s)
    } else {
        Err(format!("--{} must be a finite factor in {}0, 1e3], not {}", name, if zero_ok { "[" } else { "(" }, impactobs_core::num(s)))
    }
}

/// The truth's model: `--truth-model` (or the observers' model) with the
/// `--truth-*-scale` factors; and what table.json says about it.
pub fn truth_model(args: &Args, model: &Model) -> Result<(Model, serde_json::Value), String> {
    let mut truth = match &args.truth_model {
        Some(p) => Model::from_file(p).map_err(|e| format!("--truth-model: {}", e))?,
        None => model.clone(),
    };
    let (ms, ks, ds, fs) = (
        scale("truth-mass-scale", args.truth_mass_scale, false)?,
        scale("truth-stiffness-scale", args.truth_stiffness_scale, true)?,
        scale("truth-damping-scale", args.truth_damping_scale, true)?,
        scale("truth-friction-scale", args.truth_friction_scale, true)?,
    );
    scale("truth-restitution-scale", args.truth_restitution_scale, true)?;
    scale("noise-scale", args.noise_scale, true)?;
    truth.mass *= ms;
    truth.stiffness *= ks;
    truth.damping *= ds;
    for c in truth.friction.iter_mut() {
        c.mu *= fs;
    }
    truth.validate().map_err(|e| format!("the perturbed truth model: {}", e))?;
    let same = (truth.dof(), truth.num_constraints(), truth.num_inputs()) == (model.dof(), model.num_constraints(), model.num_inputs());
    if !same {
        return Err(format!(
            "the truth model has {} DOF, {} constraints and {} inputs; the observers' model {}, {} and {}: they must agree",
            truth.dof(),
            truth.num_constraints(),
            truth.num_inputs(),
            model.dof(),
            model.num_constraints(),
            model.num_inputs()
        ));
    }
    let differs = truth != *model || args.truth_restitution_scale != 1.0 || args.noise_scale != 1.0;
    let info = json!({
        "model": args.truth_model.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "the observers' model".into()),
        "mass_scale": ms,
        "stiffness_scale": ks,
        "damping_scale": ds,
        "friction_scale": fs,
        "restitution": "Fig. 7.5 law (restitution_chapter7)",
        "restitution_scale": args.truth_restitution_scale,
        "noise_scale": args.noise_scale,
        "differs_from_observers_model": differs,
        "outputs": "the observers' model's G",
    });
    Ok((truth, info))
}

/// The plant of §7.5 for the truth model, with `--spring-mode` and the
/// restitution and noise factors.
pub fn plant(args: &Args, truth: &Model) -> PlantConfig {
    let mut plant = PlantConfig::chapter7(args.duration, args.seed);
    let n = truth.dof();
    if n != 2 {
        eprintln!("impactobs compare: the model has {} degrees of freedom; the truth starts at rest instead of §7.5's state", n);
        plant.q0 = vec![0.0; n];
        plant.u0 = vec![0.0; n];
    }
    if args.spring_mode {
        plant.spring_mode = Some(SpringMode::chapter7(truth));
    }
    plant.restitution_scale = args.truth_restitution_scale;
    plant.sigma_y *= args.noise_scale;
    plant.sigma_f *= args.noise_scale;
    plant
}

/// `--daq-rate`: the node's sensor, a DAQ of period `dt` decimated to
/// every observer Δt (impactobs_core::experiment::DaqSink).
#[derive(Clone, Copy, Debug)]
pub struct Daq {
    /// Sampling rate (Hz), as given.
    pub rate: f64,
    /// Its period (s), 1/rate.
    pub dt: f64,
    pub decimate: impactobs_core::decimate::Decimate,
}

impl Daq {
    /// Stem of its LCM log (`--dump-lcm`).
    pub fn stem(&self) -> String {
        format!("daq_dt{:e}", self.dt)
    }

    pub fn json(&self) -> serde_json::Value {
        json!({"rate_hz": self.rate, "period": self.dt, "decimate": self.decimate.name()})
    }
}

/// The DAQ of `--daq-rate`, if given: its period a whole number of truth
/// steps, every Δt of `dts` a whole multiple of it.
pub fn daq(args: &Args, plant: &PlantConfig, dts: &[f64]) -> Result<Option<Daq>, String> {
    let Some(rate) = args.daq_rate else { return Ok(None) };
    let h = plant.dt / plant.substeps as f64;
    if !(rate.is_finite() && rate > 0.0) || plant.stride(1.0 / rate).is_err() {
        return Err(format!(
            "--daq-rate must be a rate whose period is a whole number of the {:e} s truth steps (e.g. {:.0} Hz), not {}",
            h,
            1.0 / h,
            impactobs_core::num(rate)
        ));
    }
    let dt = 1.0 / rate;
    if let Some(bad) = dts.iter().find(|&&d| impactobs_core::experiment::daq_factor(dt, d).is_none()) {
        return Err(format!("every observer Δt must be a whole multiple of the DAQ period {:e} s (--daq-rate {}), not {:e}", dt, impactobs_core::num(rate), bad));
    }
    Ok(Some(Daq { rate, dt, decimate: args.decimate.into() }))
}
