//! `impactobs identify`: from recorded runs to a model (the seed's §7.2;
//! method in impactobs_core::identify and docs/identify.md).
//!
//! Reads the template (a model file, optionally with an `[identify]`
//! section naming the free groups), the runs (`simulate` CSV/.npy column
//! layout: `t`, `q1..qn`, and `f1..fs` when recorded, else the force given
//! by `--force-sine`/`--force-const`), fits, and writes the validated
//! model, a JSON report and figures. A parameter the data do not
//! determine is named in the error; then no model is written (the report
//! still is, with the reason).

use impactobs_core::identify::{identify, read_template, FreeGroups, Identification, IdentifyOptions, Recording};
use impactobs_core::model::{num, read_text_file, MODEL_FILE_MAX_BYTES};
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::Model;
use impactobs_plot::{save_png, Panel, Series};
use serde_json::{json, Value};
use crate::output::{self, Staged};
use std::path::{Path, PathBuf};

/// Length of the measured-vs-simulated comparison (s).
const SIM_SECONDS: f64 = 1.0;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Template model file: its structure, masses and fixed entries; an
    /// optional `[identify]` section `free = [...]` names the free groups
    /// (default stiffness, damping, friction, restitution).
    #[arg(long, value_name = "MODEL.toml")]
    pub template: PathBuf,
    /// A recorded run: CSV or .npy in the `simulate` column layout (q1..qn,
    /// or outputs y1..yp when G measures positions only), or an LCM log of
    /// measurement_t; repeat for several.
    #[arg(long, value_name = "RUN", required = true)]
    pub data: Vec<PathBuf>,
    /// Where to write the identified model.
    #[arg(long, value_name = "MODEL.toml")]
    pub out: PathBuf,
    /// Also write a JSON report (estimates, standard errors, residuals, impacts).
    #[arg(long, value_name = "REPORT.json")]
    pub json: Option<PathBuf>,
    /// Write fit.png (measured vs simulated) and restitution.png here.
    #[arg(long, value_name = "DIR")]
    pub figures: Option<PathBuf>,
    /// Free groups, overriding the template's (comma-separated: stiffness,damping,force_input,friction,restitution).
    #[arg(long, value_name = "LIST")]
    pub free: Option<String>,
    /// For runs without f columns: the applied AMP·sin(2π·FREQ_HZ·t) on input 1 (as `simulate --force-sine`).
    #[arg(long, value_name = "AMP,FREQ_HZ", allow_hyphen_values = true)]
    pub force_sine: Option<String>,
    /// For runs without f columns: constant inputs F1,..,Fs.
    #[arg(long, value_name = "F1,..,Fs", allow_hyphen_values = true)]
    pub force_const: Option<String>,
    /// Pre-impact speed range |γ⁻| (m/s) of the constant restitution (default: all impacts).
    #[arg(long, value_name = "VMIN,VMAX")]
    pub restitution_range: Option<String>,
    /// Kernel width of the equation-error fit (s).
    #[arg(long, value_name = "S", default_value = "0.02")]
    pub window: String,
    /// Gap below which a constraint counts as closed (m).
    #[arg(long, value_name = "M", default_value = "1e-5")]
    pub gap_tol: String,
    /// LCM channel of the measurement_t events in an LCM log.
    #[arg(long, value_name = "CHANNEL", default_value = "IMPACTOBS_MEASUREMENT")]
    pub channel: String,
    /// Skip the output-error refinement (keep the equation-error estimates).
    #[arg(long)]
    pub no_refine: bool,
    /// Longest contact-free segment of the output-error refinement (s).
    #[arg(long, value_name = "S", default_value = "0.1")]
    pub segment: String,
}

fn number(flag: &str, s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("{}: {:?} is not a finite number", flag, s.trim())),
    }
}

fn list(flag: &str, s: &str, expected: usize, what: &str) -> Result<Vec<f64>, String> {
    let v: Vec<f64> = s.split(',').map(|p| number(flag, p)).collect::<Result<_, _>>()?;
    if v.len() != expected {
        return Err(format!("{} needs {} comma-separated numbers ({}), got {}", flag, expected, what, v.len()));
    }
    Ok(v)
}

fn positive(flag: &str, s: &str) -> Result<f64, String> {
    let v = number(flag, s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{} must be positive, got {}", flag, num(v)))
    }
}

/// The outputs, registered with the output policy (crate::output) before
/// any work: none may replace the template or a run, and none touches an
/// existing file before it is committed.
struct Outputs {
    staged: Staged,
    /// (index, path to write) of the model, the report and the two figures.
    model: (usize, PathBuf),
    json: Option<(usize, PathBuf)>,
    figures: Option<[(usize, PathBuf); 2]>,
}

fn stage(a: &Args) -> Result<Outputs, String> {
    let mut inputs: Vec<(&str, &Path)> = vec![("--template", a.template.as_path())];
    inputs.extend(a.data.iter().map(|p| ("--data", p.as_path())));
    let mut staged = Staged::new(&inputs);
    let mut next = 0;
    let mut add = |staged: &mut Staged, flag: &str, p: &Path| -> Result<(usize, PathBuf), String> {
        let w = staged.add(flag, p)?;
        next += 1;
        Ok((next - 1, w))
    };
    let model = add(&mut staged, "--out", &a.out)?;
    let json = a.json.as_deref().map(|p| add(&mut staged, "--json", p)).transpose()?;
    let figures = match &a.figures {
        Some(dir) => Some([add(&mut staged, "--figures", &dir.join("fit.png"))?, add(&mut staged, "--figures", &dir.join("restitution.png"))?]),
        None => None,
    };
    Ok(Outputs { staged, model, json, figures })
}

fn write_text(path: &Path, shown: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {}", shown.display(), e))
}

/// A run file: an LCM log (its first bytes are the event sync word) or
/// a CSV/.npy.
fn read_run(path: &Path, model: &Model, channel: &str) -> Result<Recording, String> {
    let mut head = [0u8; 4];
    let is_lcm = std::fs::File::open(path)
        .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut head))
        .is_ok_and(|_| u32::from_be_bytes(head) == impactobs_lcm::logfile::SYNC);
    if is_lcm {
        read_lcm(path, model, channel)
    } else {
        Recording::read(path, model)
    }
}

/// The measurement_t events of `channel` in an LCM log as columns t
/// (utime), y1..yp, f1..fs, through impactobs-lcm's log reader and codec.
/// A damaged stretch the reader skips is a gap in the time grid, refused
/// as such by [`Recording::from_columns`].
fn read_lcm(path: &Path, model: &Model, channel: &str) -> Result<Recording, String> {
    use impactobs_lcm::logfile::{Item, LogReader};
    use impactobs_lcm::types::Measurement;
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot read {}: {}", path.display(), e))?;
    if meta.len() > impactobs_core::identify::RUN_FILE_MAX_BYTES {
        return Err(format!("{}: {} bytes, more than the {} accepted", path.display(), meta.len(), impactobs_core::identify::RUN_FILE_MAX_BYTES));
    }
    let file = std::fs::File::open(path).map_err(|e| format!("cannot read {}: {}", path.display(), e))?;
    let mut reader = LogReader::new(std::io::BufReader::with_capacity(1 << 16, file));
    let (p, s) = (model.num_outputs(), model.num_inputs());
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); 1 + p + s];
    let (mut other, mut skipped) = (0usize, 0u64);
    let mut msg = Measurement::default();
    while let Some(item) = reader.next_item() {
        match item {
            Item::Event(ev) if ev.channel == channel.as_bytes() => {
                let k = cols[0].len();
                msg.decode_into(ev.data).map_err(|e| format!("{}: event {} (offset {}): not a measurement_t: {}", path.display(), k + 1, ev.offset, e))?;
                if msg.y.len() != p || msg.f.len() != s {
                    return Err(format!(
                        "{}: event {} has {} outputs and {} inputs; the template has {} and {}",
                        path.display(),
                        k + 1,
                        msg.y.len(),
                        msg.f.len(),
                        p,
                        s
                    ));
                }
                cols[0].push(msg.utime as f64 * 1e-6);
                for r in 0..p {
                    cols[1 + r].push(msg.y[r]);
                }
                for r in 0..s {
                    cols[1 + p + r].push(msg.f[r]);
                }
            }
            Item::Event(_) => other += 1,
            Item::Skipped(x) => skipped += x.len,
        }
    }
    if let Some(e) = reader.read_error() {
        return Err(format!("cannot read {}: {}", path.display(), e));
    }
    if cols[0].is_empty() {
        return Err(format!("{}: no measurement_t event on channel {:?} ({} event(s) on other channels; see --channel)", path.display(), channel, other));
    }
    if skipped > 0 {
        eprintln!("impactobs identify: {}: skipped {} damaged byte(s)", path.display(), skipped);
    }
    let mut header = vec!["t".to_string()];
    header.extend((1..=p).map(|r| format!("y{}", r)));
    header.extend((1..=s).map(|r| format!("f{}", r)));
    Recording::from_columns(&path.display().to_string(), &header, cols, model)
}

pub fn run(a: Args) -> Result<(), String> {
    let mut out = stage(&a)?;
    let text = read_text_file(&a.template, MODEL_FILE_MAX_BYTES, "template")?;
    let (template, mut groups) = read_template(&text).map_err(|e| format!("{}: {}", a.template.display(), e))?;
    if let Some(f) = &a.free {
        let names: Vec<&str> = f.split(',').collect();
        groups = FreeGroups::from_names(&names).map_err(|e| format!("--free: {}", e))?;
    }
    let (n, s) = (template.dof(), template.num_inputs());
    let mut opt = IdentifyOptions::default();
    opt.linear.window = positive("--window", &a.window)?;
    let gap_tol = positive("--gap-tol", &a.gap_tol)?;
    opt.linear.gap_tol = gap_tol;
    opt.restitution.gap_tol = gap_tol;
    opt.refine.gap_tol = gap_tol;
    opt.refine.enabled = !a.no_refine;
    opt.refine.segment = positive("--segment", &a.segment)?;
    opt.refine.min_segment = opt.refine.min_segment.min(opt.refine.segment);
    if let Some(r) = &a.restitution_range {
        let v = list("--restitution-range", r, 2, "VMIN,VMAX in m/s")?;
        if !(0.0 <= v[0] && v[0] < v[1]) {
            return Err(format!("--restitution-range: need 0 <= VMIN < VMAX, got {},{}", num(v[0]), num(v[1])));
        }
        opt.restitution.range = Some((v[0], v[1]));
    }
    let sine = match &a.force_sine {
        Some(t) => {
            let v = list("--force-sine", t, 2, "AMP,FREQ_HZ")?;
            Some((v[0], v[1]))
        }
        None => None,
    };
    let constant = match &a.force_const {
        Some(t) => list("--force-const", t, s, &format!("one per model input, the model has {s}"))?,
        None => vec![0.0; s],
    };
    let mut runs = Vec::new();
    for path in &a.data {
        let mut r = read_run(path, &template, &a.channel)?;
        if r.f.is_none() && (sine.is_some() || a.force_const.is_some()) {
            r.set_force(&constant, sine);
        } else if r.f.is_some() && (sine.is_some() || a.force_const.is_some()) {
            return Err(format!("{} has force columns; --force-sine/--force-const are for runs without them", path.display()));
        }
        runs.push(r);
    }
    let id = identify(&template, &groups, &runs, &opt)?;
    let sim = id.model.as_ref().map(|m| simulate_against(m, &runs[0]));
    output::watch_signals();
    if let (Some(path), Some((_, write_to))) = (&a.json, &out.json) {
        let report = report(&a, &id, sim.as_ref().map(|s| &s.1), &opt);
        write_text(write_to, path, &(serde_json::to_string_pretty(&report).expect("JSON") + "\n"))?;
    }
    if let Some(files) = &out.figures {
        let made = figures(files, &id, sim.as_ref(), n)?;
        for (made, (index, _)) in made.iter().zip(files) {
            if !made {
                out.staged.discard(*index);
            }
        }
    }
    for e in &id.estimates {
        eprintln!(
            "{:<28} {:>14} ± {:<10} (template {}){}",
            e.param.name(),
            e.value.map_or("undetermined".into(), num),
            e.std_error.map_or("-".into(), num),
            num(e.template),
            e.undetermined.as_ref().map_or(String::new(), |r| format!(": {}", r))
        );
    }
    // Without a model the report and figures (which say why) are still
    // written; the model file is left as it was.
    let no_model = if let Some(e) = &id.model_error {
        Some(format!("{}; no model was written", e))
    } else if id.model.is_none() {
        let missing = id.undetermined();
        Some(format!(
            "the data do not determine {} parameter(s), so no model was written:\n  {}\n(fix them in the template's [identify] free list, or record runs that excite them)",
            missing.len(),
            missing.join("\n  ")
        ))
    } else {
        None
    };
    match (no_model, &id.model) {
        (None, Some(model)) => {
            let mut named = model.clone();
            named.name = format!("{} (identified)", template.name);
            write_text(&out.model.1, &a.out, &named.to_toml_string())?;
            out.staged.commit()
        }
        (why, _) => {
            out.staged.discard(out.model.0);
            out.staged.commit()?;
            Err(why.unwrap_or_else(|| "internal: no model".into()))
        }
    }
}

/// Measured positions and the identified model simulated from the run's
/// smoothed initial state with its force, over its first [`SIM_SECONDS`]:
/// ((t, measured, simulated), RMS difference per DOF).
type SimCompare = ((Vec<f64>, Vec<Vec<f64>>, Vec<Vec<f64>>), Vec<f64>);

fn simulate_against(model: &Model, run: &Recording) -> SimCompare {
    let n = model.dof();
    let kern = impactobs_core::identify::Kernel::new(((0.002 / run.dt).round() as usize).max(2), run.dt);
    let start = kern.half;
    let steps = ((SIM_SECONDS / run.dt) as usize).min(run.len().saturating_sub(start + 1));
    let q0: Vec<f64> = (0..n).map(|i| kern.apply(&kern.w0, &run.q[i], start)).collect();
    let u0: Vec<f64> = (0..n).map(|i| kern.apply(&kern.w1, &run.q[i], start)).collect();
    let f = run.f.as_ref().expect("force set");
    let (mut t, mut meas, mut simu) = (Vec::new(), vec![Vec::new(); n], vec![Vec::new(); n]);
    let mut sq = vec![0.0; n];
    if let Ok(mut ps) = PaoliSchatzman::new(model, run.dt) {
        if ps.set_state(&q0, &u0).is_ok() {
            let mut fk = vec![0.0; f.len()];
            for k in 0..steps {
                let idx = start + k;
                t.push(run.t0 + idx as f64 * run.dt);
                for i in 0..n {
                    meas[i].push(run.q[i][idx]);
                    simu[i].push(ps.q()[i]);
                    sq[i] += (run.q[i][idx] - ps.q()[i]).powi(2);
                }
                for (r, x) in fk.iter_mut().enumerate() {
                    *x = f[r][idx];
                }
                if ps.step(&fk).is_err() {
                    break;
                }
            }
        }
    }
    let len = t.len().max(1) as f64;
    ((t, meas, simu), sq.iter().map(|x| (x / len).sqrt()).collect())
}

fn report(a: &Args, id: &Identification, sim_rms: Option<&Vec<f64>>, opt: &IdentifyOptions) -> Value {
    let params: Vec<Value> = id
        .estimates
        .iter()
        .map(|e| {
            json!({"name": e.param.name(), "template": e.template, "estimate": e.value, "std_error": e.std_error,
                   "determined": e.undetermined.is_none(), "reason": e.undetermined,
                   "equation_error": e.equation_error.map(|(v, se)| json!({"estimate": v, "std_error": se}))})
        })
        .collect();
    let impacts: Vec<Value> = id
        .impacts
        .iter()
        .map(|i| {
            json!({"constraint": i.constraint + 1, "run": i.run + 1, "t": i.time, "pre_velocity": i.pre,
                   "post_velocity": i.post, "restitution": i.restitution, "std_error": i.std_error})
        })
        .collect();
    let lin = &id.linear;
    let oe = id.refinement.as_ref().map(|r| {
        json!({"segments": r.segments, "seconds": r.seconds, "rows": r.rows, "stride": r.stride,
               "start_rms": r.start_rms, "residual_rms": r.residual_rms, "evaluations": r.evaluations,
               "converged": r.converged.is_ok(), "stopped": r.converged.as_ref().err()})
    });
    json!({
        "template": a.template.display().to_string(),
        "data": a.data.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "model": id.model.as_ref().map(|_| a.out.display().to_string()),
        "parameters": params,
        "fit": {"method": "equation error, weak form (kernel (1-(t/T)^2)^4), then output error (Paoli-Schatzman simulation, Levenberg-Marquardt)",
                "window": opt.linear.window,
                "rows_used": lin.rows_used, "rows_total": lin.rows_total,
                "residual_rms": lin.residual_rms, "response_rms": lin.response_rms,
                "relative_residual": lin.residual_rms / lin.response_rms.max(f64::MIN_POSITIVE),
                "output_error": oe, "output_error_adopted": oe.is_some() && id.refinement_note.is_none(),
                "output_error_note": id.refinement_note,
                "force_noise": id.force_noise, "force_noise_position": id.input_noise},
        "noise": id.noise,
        "restitution": {"range": opt.restitution.range.map(|(lo, hi)| vec![lo, hi]), "impacts_used": id.impacts_used, "impacts": impacts},
        "simulation": sim_rms.map(|r| json!({"run": 1, "duration": SIM_SECONDS, "rms_q": r})),
    })
}

/// Writes fit.png and restitution.png to the paths given; says which were
/// made (none without a simulation or impacts to show).
fn figures(files: &[(usize, PathBuf); 2], id: &Identification, sim: Option<&SimCompare>, n: usize) -> Result<[bool; 2], String> {
    let mut made = [false; 2];
    if let Some(((t, meas, simu), _)) = sim {
        let panels: Vec<Panel> = (0..n)
            .map(|i| {
                Panel::new(format!("q{} (m)", i + 1))
                    .with(Series::line("measured", t.clone(), meas[i].clone()))
                    .with(Series::dashed("identified model", t.clone(), simu[i].clone()))
            })
            .collect();
        save_png(&files[0].1, "measured vs identified model (run 1, open loop)", "t (s)", &panels, 1000, 250 * n as u32 + 100)?;
        made[0] = true;
    }
    if !id.impacts.is_empty() {
        let speed: Vec<f64> = id.impacts.iter().map(|i| -i.pre).collect();
        let eps: Vec<f64> = id.impacts.iter().map(|i| i.restitution).collect();
        let panel = Panel::new("restitution ε = −γ⁺/γ⁻").with(Series::points("impacts", speed, eps));
        save_png(&files[1].1, "restitution per impact (cf. Fig. 7.5)", "|γ⁻| (m/s)", &[panel], 900, 500)?;
        made[1] = true;
    }
    Ok(made)
}
