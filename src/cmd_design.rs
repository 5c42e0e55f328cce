//! `impactobs design --model FILE --observer passivity|extended-passivity
//! --dt H [--objective feasibility|small-gains|kalman|robust]
//! [--sigma-y S] [--sigma-f S] [--model-error S] [--json]`: observability
//! of the discrete LCS (rank of O, the P-matrix test of (6.24)) and gain
//! design: the LMI (6.41) or its extended counterpart (feasibility,
//! small-gains, robust), or steady-state Kalman gains for the given noise
//! (`impactobs_core::kalman`) with a search for their certificate P. An
//! infeasible (or undecided) LMI is a result: exit 0 with `"feasible":
//! false` and `"gains": null`. Kalman gains without a certificate are a
//! result too: `"feasible": true, "certified": false`, `"P": null`.
//! Errors (unreadable model, dt <= 0, a velocity output for the extended
//! observer, ...) exit non-zero.
//!
//! JSON: `{"observer", "dt", "objective", "feasible", "certified",
//! "certificate": {"holds", "margin_t", "max_eig", "p_min_eig",
//! "lcp_p_matrix", "reason", ("gamma")}, "noise": {"sigma_y", "sigma_f",
//! "model_error"}, "observability": {"rank", "states", "p_matrix"},
//! "gains": {"L1", "L2", ("L3".."L6"), "P"} | null, "mu", "friction_channels"}`
//! (friction_channels > 0: the gains were designed on the LCS with the
//! model's Coulomb contacts, and L2, L4, L6 have a row for each); gains and P in
//! the physical coordinates of (6.34)/(6.45) (x = (q, u), w = P_k),
//! row-major nested arrays, so (6.40) or its extended analogue can be
//! checked with them directly. `mu` is the decay rate used in the LMI (also
//! when infeasible). The reason for an undecided or uncertified answer goes
//! to stderr. A dt outside the model's usable range
//! (`design::model_dt_range`), a badly scaled model or an LMI block above
//! `design::MAX_LMI_DIM` is an error naming the range or limit.
//! `"observability"` is null (with a note on stderr) when the deadbeat
//! window would be too large to analyse. A design running longer than a
//! second reports its progress on stderr, one line a second at most
//! (`IMPACTOBS_PROGRESS_INTERVAL_MS` sets another interval).

use impactobs_core::analysis::{self, PMatrixTest};
use impactobs_design::{self as design, DesignOptions, NoiseLevels, Objective, Outcome};
use impactobs_design::defaults::Objectives;
use impactobs_core::observer::ObserverKind;
use impactobs_core::{DiscreteLcs, Model};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Model file (TOML, see DESIGN.md).
    #[arg(long)]
    pub model: PathBuf,
    /// passivity (6.34) or extended-passivity (6.42).
    #[arg(long)]
    pub observer: String,
    /// Observer time step Δt (s), > 0.
    #[arg(long)]
    pub dt: f64,
    #[command(flatten)]
    pub design: DesignFlags,
    /// Choose the model-error level σ_w of the Kalman gains from a recorded
    /// run (CSV with a `t` column, outputs `y1..yp` or the states
    /// `q1..qn,u1..un` of `simulate`, forces `f1..fs` (else 0), contact
    /// flags `c1..cm` or gaps `g1..gm` (contact where g <= 0)) by maximum
    /// likelihood of the innovations (docs/tuning.md); implies
    /// `--objective kalman` and overrides `--model-error`.
    #[arg(long)]
    pub tune_from: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Gain-design flags shared by `design` and `fmu`.
#[derive(clap::Args, Clone, Debug)]
pub struct DesignFlags {
    /// Gain design: feasibility (largest LMI margin), small-gains (LMI,
    /// smallest gain entries), kalman (steady-state Kalman gains for the
    /// noise flags; certified only if an LMI certificate P is found for
    /// them, refused if a contact mode's error map expands) or robust
    /// (certified, smallest ℓ2 gain from noise to velocity error).
    /// Default: small-gains for `design` (the seed's §6.5); for `fmu`
    /// kalman, and small-gains where the Kalman gains are refused.
    #[arg(long)]
    pub objective: Option<String>,
    /// Output noise σ (unit of y, m for positions); default: the virtual
    /// chapter-7 experiment's 2 µm.
    #[arg(long, default_value_t = NoiseLevels::default().sigma_y)]
    pub sigma_y: f64,
    /// Force-sensor noise σ (N); default the experiment's 0.05 N.
    #[arg(long, default_value_t = NoiseLevels::default().sigma_f)]
    pub sigma_f: f64,
    /// Model-error level σ_w: unmodelled generalised force per DOF and
    /// step (N); default 0.3 N (the size of the oscillator's Coulomb
    /// friction) where the output measures every position, else 1e-4 N
    /// (docs/tuning.md, "Partial measurement").
    #[arg(long)]
    pub model_error: Option<f64>,
}

impl DesignFlags {
    /// The options of `design`: the named objective, small-gains if none.
    pub fn options(&self, model: &Model) -> Result<DesignOptions, String> {
        let noise = self.noise(model)?;
        let objective = self.named()?.unwrap_or(Objective::SmallGains);
        Ok(DesignOptions { objective, noise, ..DesignOptions::default() })
    }

    /// What `fmu` designs: the named objective, else the default design
    /// (impactobs_design::defaults::default_design).
    pub fn objectives(&self, model: &Model) -> Result<Objectives, String> {
        let noise = self.noise(model)?;
        Ok(match self.named()? {
            Some(objective) => Objectives::Named(DesignOptions { objective, noise, ..DesignOptions::default() }),
            None => Objectives::Default(noise),
        })
    }

    fn named(&self) -> Result<Option<Objective>, String> {
        self.objective
            .as_deref()
            .map(|name| {
                Objective::from_name(name).ok_or_else(|| {
                    let names: Vec<&str> = Objective::ALL.iter().map(|o| o.name()).collect();
                    format!("--objective must be one of {}, not {:?}", names.join(", "), name)
                })
            })
            .transpose()
    }

    fn noise(&self, model: &Model) -> Result<NoiseLevels, String> {
        let model_error = self.model_error.unwrap_or_else(|| design::defaults::default_model_error(model));
        let noise = NoiseLevels { sigma_y: self.sigma_y, sigma_f: self.sigma_f, model_error };
        noise.validate().map_err(|e| format!("noise flags: {}", e))?;
        Ok(noise)
    }
}

/// "margin t* = …", or why there is none (the SDP was not solved: no NaN
/// in the report).
fn margin_text(t: f64) -> String {
    if t.is_finite() {
        format!("margin t* = {:.3e}", t)
    } else {
        "margin t* not computed: the SDP was not solved".into()
    }
}

pub fn run(args: Args) -> Result<(), String> {
    let kind = ObserverKind::from_name(&args.observer)
        .filter(|k| k.is_passivity_type())
        .ok_or_else(|| format!("--observer must be passivity or extended-passivity, not {:?}", args.observer))?;
    if !(args.dt.is_finite() && args.dt > 0.0) {
        return Err(format!("--dt must be a positive number, not {}", impactobs_core::num(args.dt)));
    }
    let model = Model::from_file(&args.model).map_err(|e| format!("{}: {}", args.model.display(), e))?;
    if kind == ObserverKind::ExtendedPassivity && !analysis::output_is_position_only(&model.output) {
        return Err("the extended observer needs a position-only output: measurement.output must have zero velocity columns".into());
    }
    // The usable Δt range from the model's time scales, before any discrete
    // model is built (1/Δt and Δt² overflow outside it).
    design::check_model_dt(&model, kind, args.dt).map_err(|e| e.to_string())?;
    // Within it, the observer step range of every front end (core::observer::check_dt).
    impactobs_core::observer::check_dt("--dt", args.dt)?;
    let mut opts = args.design.options(&model)?;
    let tuning = match &args.tune_from {
        Some(path) => {
            let data = read_run(path, &model)?;
            if (data.dt - args.dt).abs() > 1e-9 * args.dt {
                return Err(format!("{}: the run is sampled every {} s, the design is for --dt {}", path.display(), data.dt, args.dt));
            }
            let t = design::tune::tune_noise(&model, &data, &opts.noise, &design::tune::TuneOptions::default()).map_err(|e| format!("{}: {}", path.display(), e))?;
            eprintln!(
                "impactobs design: tuned on {} ({} samples): sigma_w = {:.4e} N by the {} (sigma_y = {:e}, sigma_f = {:e} kept), NIS {:.3}",
                path.display(),
                t.samples,
                t.noise.model_error,
                t.rule.name(),
                t.noise.sigma_y,
                t.noise.sigma_f,
                t.nis
            );
            // Whether the run fits the model at all: the best-fitting level's
            // NIS (with partial measurement the chosen least level is
            // overconfident by design, docs/tuning.md).
            let best_fit = t.candidates.iter().filter(|c| c.nll.is_finite()).min_by(|a, b| a.nll.total_cmp(&b.nll));
            if let Some(b) = best_fit.filter(|b| b.noise.model_error != t.noise.model_error) {
                eprintln!(
                    "impactobs design: the likelihood's best level would be sigma_w = {:.4e} N (NIS {:.3}); with partial measurement the least stable level estimates the velocities better (docs/tuning.md)",
                    b.noise.model_error, b.nis
                );
            }
            if let Some(nis) = best_fit.map(|b| b.nis).filter(|&nis| nis > 10.0) {
                eprintln!("impactobs design: warning: the innovations are {:.0}× larger than the best-fitting filter expects: the run does not fit the model (forces missing from the file? another model?)", nis);
            }
            opts.objective = Objective::Kalman;
            opts.noise = t.noise;
            // Gains the mode test refuses may still pass along this run.
            opts.run_check = if kind.is_passivity_type() { design::tune::check_on_run(&model, kind, &t.noise, &data).ok() } else { None };
            Some(t)
        }
        None => None,
    };
    // With the model's friction contacts as LCS channels where that works
    // (the observer then predicts with friction), else the seed's (6.14).
    let progress = progress_on_stderr();
    let (d, lcs) = design::design_for_model_with_progress(&model, args.dt, kind, &opts, Some(progress)).map_err(|e| e.to_string())?;
    let obs = observability_if_small(&DiscreteLcs::new(&model, args.dt));
    if let Some(note) = &d.note {
        eprintln!("impactobs design: {}", note);
    }
    let feasible = d.outcome == Outcome::Feasible;
    let certified = d.certified();
    if args.json {
        let from = args.tune_from.as_ref().map(|p| p.display().to_string());
        let report = design::report::DesignReport {
            design: &d,
            opts: &opts,
            lcs: &lcs,
            observability: obs.as_ref(),
            tuning: tuning.as_ref().zip(from.as_deref()).map(|(tuned, from)| design::report::TuningSource { from, tuned }),
        };
        let doc = report.to_json();
        return emit(&format!("{}\n", doc));
    }
    let mut out = String::new();
    out += &format!(
        "model {} ({} states, {} outputs, {} constraints{}), dt = {} s\n",
        model.name,
        lcs.states(),
        lcs.g.nrows(),
        lcs.normal,
        if lcs.friction() > 0 { format!(", {} friction channels in the LCS", lcs.friction()) } else { String::new() },
        args.dt
    );
    match &obs {
        Some(obs) => {
            out += &format!(
                "observability: rank O = {} of {} (cond {:.2e}); M̄ − Ō O† M P-matrix: {}\n",
                obs.rank,
                obs.states,
                obs.o_condition,
                match obs.p_matrix {
                    PMatrixTest::Yes => "yes",
                    PMatrixTest::No => "no",
                    PMatrixTest::Undetermined => "undetermined",
                }
            )
        }
        None => out += "observability: not analysed (window too large, see stderr)\n",
    }
    if opts.objective == Objective::Kalman {
        out += &format!(
            "Kalman gains for sigma_y = {:e}, sigma_f = {:e} N, model error {:e} N per DOF: {} (LMI in P for these gains: {})\n",
            opts.noise.sigma_y,
            opts.noise.sigma_f,
            opts.noise.model_error,
            if certified { "certified (P found, checked independently of the solver)" } else { "UNCERTIFIED (no certificate P of (6.40) found for them)" },
            margin_text(d.margin_t)
        );
    } else {
        let verdict = match d.outcome {
            Outcome::Feasible => "feasible (gains certified independently of the solver)",
            Outcome::Infeasible => "infeasible",
            Outcome::Undetermined => "undetermined (treated as not feasible)",
        };
        out += &format!("{} LMI ({}): {} (phase-1 {})\n", kind.name(), opts.objective.name(), verdict, margin_text(d.margin_t));
        if let Some(gamma) = d.gamma {
            out += &format!("l2-gain bound gamma = {:.4e}\n", gamma);
        }
    }
    if let Some(st) = &d.stability {
        out += &format!(
            "mode-wise test of the error dynamics (docs/divergence.md): {} (largest spectral radius {:.6} over {} contact modes{})\n",
            if st.stable { "passed" } else { "FAILED, gains refused" },
            st.modes.max_spectral_radius,
            st.modes.spectral_radius.len(),
            st.reason.as_ref().map(|r| format!(": {}", r)).unwrap_or_default()
        );
    }
    out += &format!("gains: {}\n", if certified { "certified" } else if feasible { "uncertified" } else { "none" });
    if let (Some(g), true) = (&d.gains, feasible) {
        out += &format!("mu = {:e}, largest gain entry {:.4e} (scaled system of §6.5: {:.4e})\n", g.mu, design::max_gain_entry(g), d.scaled_gains.as_ref().map(design::max_gain_entry).unwrap_or(f64::NAN));
        let mut named: Vec<_> = design::report::named_gains(kind, g).collect();
        if certified {
            named.push(("P", &g.p));
        }
        for (name, m) in named {
            out += &format!("{} =\n", name);
            for i in 0..m.nrows() {
                out += "  ";
                out += &m.row(i).iter().map(|x| format!("{:>14.6e}", x)).collect::<Vec<_>>().join(" ");
                out += "\n";
            }
        }
    }
    emit(&out)
}

/// A recorded run for `--tune-from` (see `Args::tune_from`).
fn read_run(path: &std::path::Path, model: &Model) -> Result<design::tune::RunData, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {}", path.display(), e))?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<String> = lines.next().ok_or_else(|| format!("{}: empty file", path.display()))?.split(',').map(|s| s.trim().to_string()).collect();
    let col = |name: &str| header.iter().position(|h| h == name);
    let cols = |prefix: &str, k: usize| (1..=k).map(|i| col(&format!("{}{}", prefix, i))).collect::<Option<Vec<usize>>>();
    let (n, p, s, m) = (model.dof(), model.num_outputs(), model.num_inputs(), model.num_constraints());
    let t_col = col("t").ok_or_else(|| format!("{}: no column t", path.display()))?;
    let y_cols = cols("y", p);
    let x_cols = match (cols("q", n), cols("u", n)) {
        (Some(q), Some(u)) => Some([q, u].concat()),
        _ => None,
    };
    if y_cols.is_none() && x_cols.is_none() {
        return Err(format!("{}: needs columns y1..y{} or q1..q{},u1..u{}", path.display(), p, n, n));
    }
    let (f_cols, c_cols, g_cols) = (cols("f", s), cols("c", m), cols("g", m));
    let (mut t, mut data) = (Vec::new(), design::tune::RunData { dt: 0.0, dims: (p, s, m), y: Vec::new(), f: Vec::new(), contact: Vec::new() });
    for (i, line) in lines.enumerate() {
        let v: Vec<f64> = line.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|e| format!("{}: row {}: {}", path.display(), i + 2, e))?;
        if v.len() != header.len() || v.iter().any(|x| !x.is_finite()) {
            return Err(format!("{}: row {} has {} finite numbers, the header {} columns", path.display(), i + 2, v.len(), header.len()));
        }
        t.push(v[t_col]);
        match (&y_cols, &x_cols) {
            (Some(y), _) => data.y.extend(y.iter().map(|&c| v[c])),
            (None, Some(x)) => {
                let xv = nalgebra::DVector::from_iterator(2 * n, x.iter().map(|&c| v[c]));
                data.y.extend((&model.output * xv).iter().copied());
            }
            _ => unreachable!(),
        }
        data.f.extend((0..s).map(|j| f_cols.as_ref().map_or(0.0, |f| v[f[j]])));
        data.contact.extend((0..m).map(|j| match (&c_cols, &g_cols) {
            (Some(c), _) => v[c[j]] != 0.0,
            (None, Some(g)) => v[g[j]] <= 0.0,
            _ => false,
        }));
    }
    if t.len() < 100 {
        return Err(format!("{}: {} samples are too few to tune from (at least 100)", path.display(), t.len()));
    }
    data.dt = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    if !(data.dt > 0.0) || t.windows(2).any(|w| ((w[1] - w[0]) - data.dt).abs() > 1e-6 * data.dt) {
        return Err(format!("{}: the samples must be evenly spaced in t", path.display()));
    }
    Ok(data)
}

fn observability_if_small(lcs: &DiscreteLcs) -> Option<analysis::Observability> {
    design::report::observability_if_small(lcs).map_err(|note| eprintln!("impactobs design: {}", note)).ok()
}

/// Progress on stderr once the design has run for an interval (a second;
/// `IMPACTOBS_PROGRESS_INTERVAL_MS` sets another): one line per interval at
/// most, naming the stage, the block and the interior-point iteration.
fn progress_on_stderr() -> design::ProgressFn {
    use std::sync::atomic::{AtomicU64, Ordering};
    let interval = std::env::var("IMPACTOBS_PROGRESS_INTERVAL_MS").ok().and_then(|s| s.parse::<u64>().ok()).filter(|&ms| ms > 0).unwrap_or(1000);
    let start = std::time::Instant::now();
    let last = AtomicU64::new(0);
    std::sync::Arc::new(move |p: &design::Progress| {
        let elapsed = start.elapsed();
        let ticks = elapsed.as_millis() as u64 / interval;
        if ticks >= 1 && last.swap(ticks, Ordering::Relaxed) < ticks {
            eprintln!(
                "impactobs design: {:.1} s: {}, block {}/{} (LMI order {}, {} variables), iteration {}",
                elapsed.as_secs_f64(),
                p.stage,
                p.block + 1,
                p.blocks,
                p.lmi_dim,
                p.variables,
                p.iteration
            );
        }
    })
}

fn emit(text: &str) -> Result<(), String> {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    match stdout.write_all(text.as_bytes()).and_then(|_| stdout.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(format!("cannot write output: {}", e)),
        _ => Ok(()),
    }
}
