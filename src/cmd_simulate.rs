//! `impactobs simulate`: step a model with the Paoli–Schatzman or Moreau
//! scheme and write the trajectory as CSV (contract in DESIGN.md).
//!
//! Row k is the state at t = k·H (row 0 the initial state), the gaps
//! g(q_k) and the normal percussions of the step that ended at t_k (0 in
//! row 0). Inputs are evaluated where the scheme evaluates forces: t_k for
//! Paoli–Schatzman, t_k + H/2 for Moreau. Without `--model` the embedded
//! chapter-7 oscillator is used.

use impactobs_core::excitation::Chapter7Excitation;
use impactobs_core::moreau::Moreau;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::Model;
use impactobs_plot::{save_png, Panel, Series, Style};
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Scheme {
    /// Paoli–Schatzman (3.63–3.67, 6.4–6.5); forces at t_k.
    PaoliSchatzman,
    /// Moreau's midpoint scheme (3.59–3.62); forces at t_k + H/2.
    Moreau,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Excitation {
    /// The seed's (7.9): a(t) sin(∫ω dt), ω = 17π + sin(0.2π t) rad/s,
    /// a(t) = 25 N (1 + 0.3 sin(2π t / 40 s)); see impactobs_core::excitation.
    Chapter7,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Model file (TOML, see DESIGN.md). Default: the embedded chapter-7 oscillator.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Time-stepping scheme.
    #[arg(long, value_enum, default_value_t = Scheme::PaoliSchatzman)]
    pub scheme: Scheme,
    /// Step size H (s), > 0.
    #[arg(long, value_name = "H", allow_hyphen_values = true)]
    pub dt: String,
    /// Number of steps N (>= 1); the CSV has N + 1 rows.
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub steps: String,
    /// Initial state q1,..,qn,u1,..,un (default: zeros).
    #[arg(long, value_name = "Q,..,U", allow_hyphen_values = true)]
    pub x0: Option<String>,
    /// Constant inputs F1,..,Fs (one per model input).
    #[arg(long, value_name = "F1,..,Fs", allow_hyphen_values = true)]
    pub force_const: Option<String>,
    /// Adds AMP·sin(2π·FREQ_HZ·t) to input 1.
    #[arg(long, value_name = "AMP,FREQ_HZ", allow_hyphen_values = true)]
    pub force_sine: Option<String>,
    /// Adds a predefined excitation to input 1.
    #[arg(long, value_enum)]
    pub excitation: Option<Excitation>,
    /// Output CSV file.
    #[arg(long, value_name = "FILE.csv")]
    pub out: PathBuf,
    /// Also draw q, u and contact over time (PNG).
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<PathBuf>,
}

fn parse_f64(flag: &str, s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("{}: {:?} is not a number", flag, s.trim()))?;
    if !v.is_finite() {
        return Err(format!("{}: {:?} is not a finite number", flag, s.trim()));
    }
    Ok(v)
}

fn parse_list(flag: &str, s: &str, expected: usize, what: &str) -> Result<Vec<f64>, String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != expected {
        return Err(format!("{} needs {} comma-separated numbers ({}), got {}", flag, expected, what, parts.len()));
    }
    parts.iter().map(|p| parse_f64(flag, p)).collect()
}

/// Both schemes behind the few calls the command needs.
enum Stepper {
    Ps(PaoliSchatzman),
    Mo(Moreau),
}

impl Stepper {
    fn step(&mut self, f: &[f64]) -> Result<(), String> {
        match self {
            Stepper::Ps(s) => s.step(f),
            Stepper::Mo(s) => s.step(f),
        }
        .map_err(|e| e.to_string())
    }
    fn q(&self) -> &[f64] {
        match self {
            Stepper::Ps(s) => s.q(),
            Stepper::Mo(s) => s.q(),
        }
    }
    fn u(&self) -> &[f64] {
        match self {
            Stepper::Ps(s) => s.u(),
            Stepper::Mo(s) => s.u(),
        }
    }
    fn gaps(&self) -> &[f64] {
        match self {
            Stepper::Ps(s) => s.gaps(),
            Stepper::Mo(s) => s.gaps(),
        }
    }
    fn percussion(&self) -> &[f64] {
        match self {
            Stepper::Ps(s) => s.percussion(),
            Stepper::Mo(s) => s.percussion(),
        }
    }
}

pub fn run(a: Args) -> Result<(), String> {
    let model = match &a.model {
        Some(p) => Model::from_file(p).map_err(|e| format!("invalid model: {}", e))?,
        None => Model::thesis_oscillator(),
    };
    let (n, m, s) = (model.dof(), model.num_constraints(), model.num_inputs());
    let dt = parse_f64("--dt", &a.dt)?;
    if dt <= 0.0 {
        return Err(format!("--dt must be positive, got {}", dt));
    }
    let steps: u64 = a.steps.trim().parse().map_err(|_| format!("--steps: {:?} is not a non-negative integer", a.steps.trim()))?;
    if steps == 0 {
        return Err("--steps must be at least 1".into());
    }
    let x0 = match &a.x0 {
        Some(t) => parse_list("--x0", t, 2 * n, &format!("q1..q{n}, u1..u{n} for the model's {n} degrees of freedom"))?,
        None => vec![0.0; 2 * n],
    };
    let f_const = match &a.force_const {
        Some(t) => parse_list("--force-const", t, s, &format!("one per model input, the model has {s}"))?,
        None => vec![0.0; s],
    };
    let sine = match &a.force_sine {
        Some(t) => {
            let v = parse_list("--force-sine", t, 2, "AMP,FREQ_HZ")?;
            Some((v[0], v[1]))
        }
        None => None,
    };
    let chapter7 = a.excitation.map(|Excitation::Chapter7| Chapter7Excitation::default());

    let (mut stepper, t_shift) = match a.scheme {
        Scheme::PaoliSchatzman => {
            let mut st = PaoliSchatzman::new(&model, dt).map_err(|e| e.to_string())?;
            st.set_state(&x0[..n], &x0[n..]).map_err(|e| e.to_string())?;
            (Stepper::Ps(st), 0.0)
        }
        Scheme::Moreau => {
            let mut st = Moreau::new(&model, dt).map_err(|e| e.to_string())?;
            st.set_state(&x0[..n], &x0[n..]).map_err(|e| e.to_string())?;
            (Stepper::Mo(st), 0.5 * dt)
        }
    };

    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {}", dir.display(), e))?;
    }
    let file = std::fs::File::create(&a.out).map_err(|e| format!("cannot write {}: {}", a.out.display(), e))?;
    let mut out = std::io::BufWriter::new(file);
    let mut line = String::with_capacity(32 * (1 + 2 * n + 2 * m));
    line.push('t');
    for (prefix, count) in [("q", n), ("u", n), ("g", m), ("p", m)] {
        for i in 1..=count {
            let _ = write!(line, ",{}{}", prefix, i);
        }
    }
    line.push('\n');

    // Rows kept for the figure (at most ~20000 points per series).
    let every = (steps / 20_000 + 1) as usize;
    let mut fig: Vec<Vec<f64>> = vec![Vec::new(); 1 + 2 * n + m];
    let record = |k: u64, st: &Stepper, fig: &mut Vec<Vec<f64>>| {
        if a.plot.is_some() && (k as usize) % every == 0 {
            fig[0].push(k as f64 * dt);
            for i in 0..n {
                fig[1 + i].push(st.q()[i]);
                fig[1 + n + i].push(st.u()[i]);
            }
            for j in 0..m {
                fig[1 + 2 * n + j].push(if st.percussion()[j] > 0.0 { 1.0 } else { 0.0 });
            }
        }
    };

    let mut f = f_const.clone();
    for k in 0..=steps {
        if k > 0 {
            let t = (k - 1) as f64 * dt + t_shift;
            f.copy_from_slice(&f_const);
            if let Some((amp, hz)) = sine {
                f[0] += amp * (2.0 * std::f64::consts::PI * hz * t).sin();
            }
            if let Some(ex) = &chapter7 {
                f[0] += ex.force(t);
            }
            stepper.step(&f).map_err(|e| format!("step {} (t = {} s): {}", k, (k - 1) as f64 * dt, e))?;
            if stepper.q().iter().chain(stepper.u()).any(|x| !x.is_finite()) {
                return Err(format!("the simulation diverged at step {} (t = {} s); try a smaller --dt", k, k as f64 * dt));
            }
        }
        let _ = write!(line, "{:?}", k as f64 * dt);
        for x in stepper.q().iter().chain(stepper.u()).chain(stepper.gaps()).chain(stepper.percussion()) {
            let _ = write!(line, ",{:?}", x);
        }
        line.push('\n');
        out.write_all(line.as_bytes()).map_err(|e| format!("cannot write {}: {}", a.out.display(), e))?;
        line.clear();
        record(k, &stepper, &mut fig);
    }
    out.flush().map_err(|e| format!("cannot write {}: {}", a.out.display(), e))?;

    if let Some(path) = &a.plot {
        let t = fig[0].clone();
        let panel = |label: &str, cols: std::ops::Range<usize>, name: &str, style: Style| Panel {
            y_label: label.into(),
            series: cols
                .enumerate()
                .map(|(i, c)| Series { label: format!("{}{}", name, i + 1), x: t.clone(), y: fig[c].clone(), style })
                .collect(),
            log_x: false,
            log_y: false,
        };
        let mut panels = vec![panel("q (m)", 1..1 + n, "q", Style::Line), panel("u (m/s)", 1 + n..1 + 2 * n, "u", Style::Line)];
        if m > 0 {
            panels.push(panel("contact", 1 + 2 * n..1 + 2 * n + m, "contact ", Style::Line));
        }
        let scheme = match a.scheme {
            Scheme::PaoliSchatzman => "Paoli–Schatzman",
            Scheme::Moreau => "Moreau",
        };
        let title = format!("{} — {}, Δt = {} s", model.name, scheme, dt);
        save_png(path, &title, "t (s)", &panels, 1000, 250 * panels.len() as u32 + 100)
            .map_err(|e| format!("cannot write figure {}: {}", path.display(), e))?;
    }
    Ok(())
}
