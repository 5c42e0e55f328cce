//! Observer settings from the command line: model file, kind, Δt, gains
//! (a JSON written by `impactobs design --json`, or the scalar Tanwani
//! gain), initial estimate and contact threshold.

use impactobs_design::{self as design, DesignOptions, NoiseLevels, Objective};
use crate::numfmt::num;
use impactobs_core::model::{read_text_file, Model};
use impactobs_core::observer::{ObserverConfig, ObserverKind};
use nalgebra::DMatrix;
use std::path::{Path, PathBuf};

/// utime counts microseconds: no stream has a shorter period (s).
pub const UTIME_RESOLUTION_S: f64 = 1e-6;

/// The node's `--dt`: the range every front end accepts
/// ([`impactobs_core::observer::check_dt`]), and no shorter than one tick
/// of utime ([`UTIME_RESOLUTION_S`]). Checked when the flag is parsed and
/// again by [`ObserverArgs::build`].
pub fn check_node_dt(dt: f64) -> Result<(), String> {
    if dt > 0.0 && dt < UTIME_RESOLUTION_S {
        return Err(format!(
            "--dt {} s is shorter than 1 µs, the resolution of utime: no measurement stream has that period (the seed's rig: 5e-5 s)",
            num(dt)
        ));
    }
    impactobs_core::observer::check_dt("--dt", dt)
}

fn parse_dt(s: &str) -> Result<f64, String> {
    let dt: f64 = s.trim().parse().map_err(|_| format!("`{}` is not a number of seconds", s.trim()))?;
    check_node_dt(dt)?;
    Ok(dt)
}

/// Largest `--gains` file read (a design JSON is a few kB; the file is
/// refused up front when larger or not a regular file, e.g. `/dev/zero`).
pub const GAINS_FILE_MAX_BYTES: u64 = 16 << 20;

#[derive(clap::Args, Clone, Debug)]
/// The node's observer flags (shared by `run` and `replay`).
pub struct ObserverArgs {
    /// Model file (TOML, see DESIGN.md).
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    /// Observer kind: simulation, baumann-leine, tanwani-reduced,
    /// tanwani-full, passivity, extended-passivity, deadbeat.
    #[arg(long, value_name = "KIND")]
    pub observer: String,
    /// Observer step Δt (s): the measurement period, or a whole multiple
    /// N of it (the node then steps once per N samples, see --decimate).
    #[arg(long, value_name = "H", allow_hyphen_values = true, value_parser = parse_dt)]
    pub dt: f64,
    /// Gains from `impactobs design --json` (passivity-type observers;
    /// without it they are designed, and certified, at start-up).
    #[arg(long, value_name = "FILE")]
    pub gains: Option<PathBuf>,
    /// Scalar Tanwani gain L (tanwani-full: also L1 = L2 = L·I).
    #[arg(long, value_name = "L", allow_hyphen_values = true)]
    pub gain: Option<f64>,
    /// Initial position estimate q1,..,qn (default zero).
    #[arg(long, value_name = "Q", value_delimiter = ',', allow_hyphen_values = true)]
    pub q0: Option<Vec<f64>>,
    /// Initial velocity estimate u1,..,un (default zero).
    #[arg(long, value_name = "U", value_delimiter = ',', allow_hyphen_values = true)]
    pub u0: Option<Vec<f64>>,
    /// Tanwani observers: gap (m) below which contact is taken as closed.
    #[arg(long, value_name = "M", allow_hyphen_values = true)]
    pub contact_threshold: Option<f64>,
    #[command(flatten)]
    /// Gain design when no --gains are given.
    pub design: DesignArgs,
}

/// Gain design at start-up when no --gains are given (passivity-type observers).
#[derive(clap::Args, Clone, Debug)]
pub struct DesignArgs {
    /// feasibility, small-gains, kalman or robust, as in `impactobs design
    /// --objective`. Kalman gains may be uncertified (they then passed the
    /// contact-mode stability test). Default: kalman, and the certified
    /// small-gains design where the Kalman gains are refused
    /// (impactobs_design::defaults::default_design).
    #[arg(long, value_name = "OBJECTIVE")]
    pub objective: Option<String>,
    /// Output noise σ for --objective kalman/robust (unit of y).
    #[arg(long, value_name = "S", default_value_t = NoiseLevels::default().sigma_y)]
    pub sigma_y: f64,
    /// Force-sensor noise σ (N) for --objective kalman/robust.
    #[arg(long, value_name = "S", default_value_t = NoiseLevels::default().sigma_f)]
    pub sigma_f: f64,
    /// Model-error level (N per DOF and step) for the Kalman and robust
    /// designs; default 0.3 N where the output measures every position,
    /// else 1e-4 N (docs/tuning.md, "Partial measurement").
    #[arg(long, value_name = "S")]
    pub model_error: Option<f64>,
}

impl Default for DesignArgs {
    fn default() -> Self {
        let n = NoiseLevels::default();
        DesignArgs { objective: None, sigma_y: n.sigma_y, sigma_f: n.sigma_f, model_error: None }
    }
}

/// Designs passivity-type gains for `cfg` with the objective and noise of `a`.
fn design_gains(a: &DesignArgs, model: &Model, cfg: &mut ObserverConfig) -> Result<(), String> {
    let objective = a
        .objective
        .as_deref()
        .map(|name| {
            Objective::from_name(name).ok_or_else(|| {
                let names: Vec<&str> = Objective::ALL.iter().map(|o| o.name()).collect();
                format!("--objective must be one of {}, not `{}`", names.join(", "), name)
            })
        })
        .transpose()?;
    let model_error = a.model_error.unwrap_or_else(|| design::defaults::default_model_error(model));
    let noise = NoiseLevels { sigma_y: a.sigma_y, sigma_f: a.sigma_f, model_error };
    noise.validate()?;
    // With the model's friction contacts as LCS channels where that works.
    let d = match objective {
        Some(objective) => {
            let opts = DesignOptions { objective, noise, ..DesignOptions::default() };
            design::design_for_model(model, cfg.dt, cfg.kind, &opts).map_err(|e| e.to_string())?.0
        }
        None => {
            let (d, _, fallback) = design::defaults::default_design(model, cfg.dt, cfg.kind, &noise).map_err(|e| e.to_string())?;
            if let Some(why) = fallback {
                eprintln!("impactobs-lcm: {} at dt = {}: {}", cfg.kind, num(cfg.dt), why);
            }
            d
        }
    };
    let objective = d.objective;
    match d.gains {
        Some(g) if d.feasible() => {
            cfg.gains = g;
            Ok(())
        }
        _ => Err(format!(
            "no {} gains ({}) for this model at dt = {}: LMI {:?}{}",
            cfg.kind,
            objective.name(),
            num(cfg.dt),
            d.outcome,
            d.note.map(|n| format!(" ({})", n)).unwrap_or_default()
        )),
    }
}

fn matrix(v: &serde_json::Value, key: &str) -> Result<DMatrix<f64>, String> {
    let rows = v.as_array().ok_or_else(|| format!("gains `{}` is not a list of rows", key))?;
    if rows.is_empty() {
        return Ok(DMatrix::zeros(0, 0));
    }
    let mut data: Vec<Vec<f64>> = Vec::with_capacity(rows.len());
    for (i, r) in rows.iter().enumerate() {
        let r = r.as_array().ok_or_else(|| format!("gains `{}` row {} is not a list", key, i + 1))?;
        let row: Option<Vec<f64>> = r.iter().map(|x| x.as_f64()).collect();
        let row = row.ok_or_else(|| format!("gains `{}` row {} holds a non-number", key, i + 1))?;
        if row.iter().any(|x| !x.is_finite()) {
            return Err(format!("gains `{}` row {} holds a non-finite number", key, i + 1));
        }
        if i > 0 && row.len() != data[0].len() {
            return Err(format!("gains `{}` row {} has {} entries, row 1 has {}", key, i + 1, row.len(), data[0].len()));
        }
        data.push(row);
    }
    Ok(DMatrix::from_fn(data.len(), data[0].len(), |i, j| data[i][j]))
}

/// Read the JSON of `impactobs design --json` into `cfg.gains`, checking
/// that it is for this observer and Δt and that the LMI was feasible.
pub fn load_gains(path: &Path, cfg: &mut ObserverConfig) -> Result<(), String> {
    let text = read_text_file(path, GAINS_FILE_MAX_BYTES, "gains")?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("gains {}: not valid JSON: {}", path.display(), e))?;
    let ctx = |m: String| format!("gains {}: {}", path.display(), m);
    if let Some(obs) = v.get("observer").and_then(|o| o.as_str()) {
        if obs != cfg.kind.name() {
            return Err(ctx(format!("designed for observer `{}`, not `{}`", obs, cfg.kind.name())));
        }
    }
    if let Some(dt) = v.get("dt").and_then(|d| d.as_f64()) {
        if (dt - cfg.dt).abs() > 1e-12 * cfg.dt.abs().max(dt.abs()) {
            return Err(ctx(format!("designed for dt = {}, the node runs dt = {}", num(dt), num(cfg.dt))));
        }
    }
    if v.get("feasible").and_then(|f| f.as_bool()) == Some(false) {
        return Err(ctx("the design was infeasible: there are no certified gains in it".into()));
    }
    let g = v.get("gains").ok_or_else(|| ctx("no `gains` object".into()))?;
    let g = g.as_object().ok_or_else(|| ctx("`gains` is not an object".into()))?;
    let gains = &mut cfg.gains;
    for (key, slot) in [
        ("L1", &mut gains.l1),
        ("L2", &mut gains.l2),
        ("L3", &mut gains.l3),
        ("L4", &mut gains.l4),
        ("L5", &mut gains.l5),
        ("L6", &mut gains.l6),
        ("P", &mut gains.p),
    ] {
        match g.get(key) {
            // Uncertified gains (e.g. --objective kalman) come with "P": null.
            Some(serde_json::Value::Null) if key == "P" => *slot = DMatrix::zeros(0, 0),
            Some(m) => *slot = matrix(m, key).map_err(ctx)?,
            None => {}
        }
    }
    if let Some(l) = g.get("L").and_then(|x| x.as_f64()) {
        gains.l = l;
    }
    if let Some(mu) = v.get("mu").or_else(|| g.get("mu")).and_then(|x| x.as_f64()) {
        gains.mu = mu;
    }
    Ok(())
}

impl ObserverArgs {
    /// The flags `--model MODEL --observer OBSERVER --dt DT` alone: every
    /// other setting at its command-line default.
    pub fn new(model: impl Into<PathBuf>, observer: &str, dt: f64) -> ObserverArgs {
        ObserverArgs {
            model: model.into(),
            observer: observer.to_string(),
            dt,
            gains: None,
            gain: None,
            q0: None,
            u0: None,
            contact_threshold: None,
            design: DesignArgs::default(),
        }
    }

    /// The model and the observer configuration these flags describe.
    pub fn build(&self) -> Result<(Model, ObserverConfig), String> {
        let model = Model::from_file(&self.model).map_err(|e| format!("{}: {}", self.model.display(), e))?;
        let kind = ObserverKind::from_name(&self.observer).ok_or_else(|| {
            let names: Vec<&str> = ObserverKind::ALL.iter().map(|k| k.name()).collect();
            format!("unknown observer `{}` (one of: {})", self.observer, names.join(", "))
        })?;
        // Before the observer (and any gain design) is built.
        check_node_dt(self.dt)?;
        let n = model.dof();
        let mut cfg = ObserverConfig::new(&model, kind, self.dt);
        if let Some(path) = &self.gains {
            load_gains(path, &mut cfg)?;
        } else if kind.is_passivity_type() {
            design_gains(&self.design, &model, &mut cfg)?;
        }
        if let Some(l) = self.gain {
            if !l.is_finite() {
                return Err(format!("--gain must be finite, got {}", num(l)));
            }
            cfg.gains.l = l;
            if kind == ObserverKind::TanwaniFull {
                cfg.gains.l1 = DMatrix::identity(n, n) * l;
                cfg.gains.l2 = DMatrix::identity(n, n) * l;
            }
        }
        for (flag, given, slot) in [("--q0", &self.q0, &mut cfg.q0_hat), ("--u0", &self.u0, &mut cfg.u0_hat)] {
            if let Some(v) = given {
                if v.len() != n {
                    return Err(format!("{} needs {} values (one per degree of freedom), got {}", flag, n, v.len()));
                }
                slot.clone_from(v);
            }
        }
        if let Some(t) = self.contact_threshold {
            cfg.contact_threshold = t;
        }
        Ok((model, cfg))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(kind: ObserverKind, dt: f64) -> ObserverConfig {
        ObserverConfig::new(&Model::two_mass(None), kind, dt)
    }

    fn write(dir: &Path, text: &str) -> PathBuf {
        let p = dir.join("gains.json");
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn design_json_is_read_into_gains() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            r#"{"observer": "passivity", "dt": 0.001, "feasible": true,
                "observability": {"rank": 4, "states": 4, "p_matrix": true},
                "gains": {"L1": [[1, 2], [3, 4], [5, 6], [7, 8]], "L2": [[0.5, -0.5]],
                          "P": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
                "mu": 1e-5}"#,
        );
        let mut c = cfg(ObserverKind::Passivity, 1e-3);
        load_gains(&p, &mut c).unwrap();
        assert_eq!(c.gains.l1, DMatrix::from_row_slice(4, 2, &[1., 2., 3., 4., 5., 6., 7., 8.]));
        assert_eq!(c.gains.l2, DMatrix::from_row_slice(1, 2, &[0.5, -0.5]));
        assert_eq!(c.gains.p, DMatrix::identity(4, 4));
        assert_eq!(c.gains.mu, 1e-5);
        assert_eq!(c.gains.l3.len(), 0);
    }

    #[test]
    fn gains_for_something_else_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            (r#"{"observer": "extended-passivity", "dt": 0.001, "feasible": true, "gains": {}}"#, "designed for observer"),
            (r#"{"observer": "passivity", "dt": 0.002, "feasible": true, "gains": {}}"#, "designed for dt"),
            (r#"{"observer": "passivity", "dt": 0.001, "feasible": false, "gains": {}}"#, "infeasible"),
            (r#"{"observer": "passivity", "dt": 0.001, "feasible": true}"#, "no `gains`"),
            (r#"{"observer": "passivity", "dt": 0.001, "gains": {"L1": [[1, 2], [3]]}}"#, "row 2 has 1 entries"),
            (r#"{"observer": "passivity", "dt": 0.001, "gains": {"L1": [[1, "x"]]}}"#, "non-number"),
            ("not json", "not valid JSON"),
        ];
        for (text, want) in cases {
            let p = write(dir.path(), text);
            let e = load_gains(&p, &mut cfg(ObserverKind::Passivity, 1e-3)).unwrap_err();
            assert!(e.contains(want), "{:?}: {}", text, e);
        }
        let e = load_gains(&dir.path().join("missing.json"), &mut cfg(ObserverKind::Passivity, 1e-3)).unwrap_err();
        assert!(e.contains("cannot read gains"), "{}", e);
    }

    /// `ObserverArgs::new` is what clap makes of the three required flags.
    #[test]
    fn new_is_the_command_line_with_only_the_required_flags() {
        use clap::Parser;
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            obs: ObserverArgs,
        }
        let cli = Cli::try_parse_from(["node", "--model", "m.toml", "--observer", "deadbeat", "--dt", "2e-3"]).unwrap();
        assert_eq!(format!("{:?}", cli.obs), format!("{:?}", ObserverArgs::new("m.toml", "deadbeat", 2e-3)));
    }

    #[test]
    fn flags_build_the_config() {
        let dir = tempfile::tempdir().unwrap();
        let model = dir.path().join("m.toml");
        std::fs::write(&model, impactobs_core::model::TWO_MASS_TOML).unwrap();
        let args = |observer: &str, q0: Option<Vec<f64>>| ObserverArgs {
            gain: Some(42.0),
            q0,
            contact_threshold: Some(1e-4),
            ..ObserverArgs::new(&model, observer, 1e-3)
        };
        let (m, c) = args("tanwani-full", Some(vec![0.1, 0.2])).build().unwrap();
        assert_eq!(m.dof(), 2);
        assert_eq!((c.kind, c.dt, c.gains.l, c.contact_threshold), (ObserverKind::TanwaniFull, 1e-3, 42.0, 1e-4));
        assert_eq!(c.gains.l1, DMatrix::identity(2, 2) * 42.0);
        assert_eq!((c.q0_hat, c.u0_hat), (vec![0.1, 0.2], vec![0.0, 0.0]));
        let e = args("tanwani-full", Some(vec![0.1])).build().unwrap_err();
        assert!(e.contains("--q0 needs 2 values"), "{}", e);
        let e = args("kalman", None).build().unwrap_err();
        assert!(e.contains("unknown observer `kalman`") && e.contains("extended-passivity"), "{}", e);
    }

    /// `--objective kalman` without --gains designs Kalman gains at start-up
    /// (uncertified for the two-mass case I at 1 ms: no P); a design JSON
    /// with `"P": null` loads as gains without P.
    #[test]
    fn kalman_objective_and_uncertified_gains_files() {
        let dir = tempfile::tempdir().unwrap();
        let model = dir.path().join("m.toml");
        std::fs::write(&model, impactobs_core::model::TWO_MASS_TOML).unwrap();
        let args = ObserverArgs {
            design: DesignArgs { objective: Some("kalman".into()), ..DesignArgs::default() },
            ..ObserverArgs::new(model, "passivity", 1e-3)
        };
        let (m, c) = args.build().unwrap();
        let lcs = impactobs_core::DiscreteLcs::new(&m, 1e-3);
        let k = impactobs_core::kalman::kalman_gains(&lcs, ObserverKind::Passivity, &NoiseLevels::default(), c.gains.mu).unwrap();
        assert_eq!(c.gains.l1, k.gains.l1);
        assert!(c.gains.p.is_empty());
        let bad = ObserverArgs { design: DesignArgs { objective: Some("best".into()), ..DesignArgs::default() }, ..args };
        assert!(bad.build().unwrap_err().contains("--objective"));
        let p = write(dir.path(), r#"{"observer": "passivity", "dt": 0.001, "feasible": true, "certified": false,
            "gains": {"L1": [[1, 2], [3, 4], [5, 6], [7, 8]], "L2": [[0.5, -0.5]], "P": null}, "mu": 1e-5}"#);
        let mut c = cfg(ObserverKind::Passivity, 1e-3);
        load_gains(&p, &mut c).unwrap();
        assert!(c.gains.p.is_empty() && c.gains.l1[(3, 1)] == 8.0);
    }
}
