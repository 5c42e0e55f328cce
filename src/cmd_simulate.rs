//! `impactobs simulate`: step a model with the Paoli–Schatzman or Moreau
//! scheme and write the trajectory as CSV (contract in DESIGN.md).
//!
//! Row k is the state at t = k·H (row 0 the initial state), the gaps
//! g(q_k) and the normal percussions of the step that ended at t_k (0 in
//! row 0). Inputs are evaluated where the scheme evaluates forces: t_k for
//! Paoli–Schatzman, t_k + H/2 for Moreau. Without `--model` the embedded
//! chapter-7 oscillator is used.
//!
//! Output: CSV (shortest round-trip text of every double, formatted on the
//! spare cores by [`crate::csv_pipeline`]) or, for `--out X.npy`, a numpy v1.0 array of little-endian f8
//! in C order, shape (rows, columns), with the CSV's header line written
//! to `X.npy.columns`. `--every N` keeps rows k = 0, N, 2N, ….
//! Files are written to a temporary file beside `--out` and renamed into
//! place only when the run succeeds, so a failing run never replaces an
//! existing file. Limits (refused up front): `--steps` <= [`MAX_STEPS`],
//! rows × columns written <= [`MAX_VALUES`].

use impactobs_core::excitation::Chapter7Excitation;
use impactobs_core::model::num;
use impactobs_core::stepper::{self, StepFailure, Stepper};
use impactobs_core::Model;
use crate::csv_pipeline::{default_formatters, CsvPipeline, CHUNK_ROWS};
use crate::output::{self, Staged};
use impactobs_plot::{save_png, Panel, Series, Style};
use nalgebra::DMatrix;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Largest `--steps` (about 10 minutes of stepping for a small model).
pub const MAX_STEPS: u64 = 10_000_000_000;
/// Largest number of values written (rows × columns): 8 GB as .npy,
/// up to about 25 GB as CSV.
pub const MAX_VALUES: u64 = 1_000_000_000;
/// Output buffer: flushed in chunks of this size.
const CHUNK: usize = 1 << 20;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Scheme {
    /// Paoli–Schatzman (3.63–3.67, 6.4–6.5); forces at t_k.
    PaoliSchatzman,
    /// Moreau's midpoint scheme (3.59–3.62); forces at t_k + H/2.
    Moreau,
}

impl Scheme {
    /// The core's scheme (the flag's values and help are the CLI's).
    fn core(self) -> stepper::Scheme {
        match self {
            Scheme::PaoliSchatzman => stepper::Scheme::PaoliSchatzman,
            Scheme::Moreau => stepper::Scheme::Moreau,
        }
    }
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
    /// Output file: CSV, or a numpy array if the name ends in `.npy` (column
    /// names then in FILE.npy.columns).
    #[arg(long, value_name = "FILE.csv|FILE.npy")]
    pub out: PathBuf,
    /// Write every Nth row only (rows k = 0, N, 2N, … at t = k·H).
    #[arg(long, value_name = "N", default_value = "1", allow_hyphen_values = true)]
    pub every: String,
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

pub fn run(a: Args) -> Result<(), String> {
    let model = match &a.model {
        Some(p) => Model::from_file(p).map_err(|e| format!("invalid model: {}", e))?,
        None => Model::thesis_oscillator(),
    };
    let (n, m, s) = (model.dof(), model.num_constraints(), model.num_inputs());
    let dt = parse_f64("--dt", &a.dt)?;
    if dt <= 0.0 {
        return Err(format!("--dt must be positive, got {}", num(dt)));
    }
    let steps: u64 = a.steps.trim().parse().map_err(|_| format!("--steps: {:?} is not a non-negative integer", a.steps.trim()))?;
    if steps == 0 {
        return Err("--steps must be at least 1".into());
    }
    if steps > MAX_STEPS {
        return Err(format!("--steps {} is more than the limit of {} steps", steps, MAX_STEPS));
    }
    let every: u64 = a.every.trim().parse().map_err(|_| format!("--every: {:?} is not a positive integer", a.every.trim()))?;
    if every == 0 {
        return Err("--every must be at least 1".into());
    }
    let npy = a.out.extension().is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    let columns = 1 + 2 * n as u64 + 2 * m as u64;
    let rows = steps / every + 1;
    if rows.saturating_mul(columns) > MAX_VALUES {
        return Err(format!(
            "--steps {} with --every {} writes {} rows × {} columns = {} values, more than the limit of {} \
             ({} GB as .npy); use --every {} or more, or fewer steps",
            steps,
            every,
            rows,
            columns,
            rows.saturating_mul(columns),
            MAX_VALUES,
            MAX_VALUES * 8 / 1_000_000_000,
            (steps * columns).div_ceil(MAX_VALUES - columns).max(1)
        ));
    }
    // The last row's t must be a double too (item 5 of issue 22).
    if !(steps as f64 * dt).is_finite() {
        return Err(format!(
            "--dt {} × --steps {} overflows the range of doubles (the column t would reach inf); \
             take fewer steps or a smaller --dt",
            num(dt),
            steps
        ));
    }
    // Before any work: refusals of the output policy come first. Declared
    // before `out`, so dropped after it: the writer threads stop before
    // their temporaries are removed.
    let (staged, write_to, columns_to, plot_to) = stage_outputs(&a, npy)?;
    if let Some(w) = stability_warning(&model, a.scheme, dt)? {
        eprintln!("impactobs: warning: {}", w);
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

    let mut stepper = Stepper::new(&model, a.scheme.core(), dt).map_err(|e| e.to_string())?;
    stepper.set_state(&x0[..n], &x0[n..]).map_err(|e| e.to_string())?;
    let t_shift = a.scheme.core().input_offset(dt);

    let mut header = String::from("t");
    for (prefix, count) in [("q", n), ("u", n), ("g", m), ("p", m)] {
        for i in 1..=count {
            header.push_str(&format!(",{}{}", prefix, i));
        }
    }
    header.push('\n');
    let mut out = Output::create(&write_to, &a.out, npy, rows, &header, columns_to.as_deref())?;

    // Rows kept for the figure (at most ~20000 points per series).
    let fig_every = steps / 20_000 + 1;
    let mut fig: Vec<Vec<f64>> = vec![Vec::new(); 1 + 2 * n + m];
    let record = |k: u64, st: &Stepper, fig: &mut Vec<Vec<f64>>| {
        if a.plot.is_some() && k % fig_every == 0 {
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
    let mut row = vec![0.0; columns as usize];
    let mut progress = Progress::new(steps);
    for k in 0..=steps {
        if k & PROGRESS_CHECK_MASK == 0 {
            if let Some(sig) = output::interrupted() {
                return Err(output::interrupted_message(sig));
            }
            progress.tick(k);
        }
        if k > 0 {
            let t = (k - 1) as f64 * dt + t_shift;
            f.copy_from_slice(&f_const);
            if let Some((amp, hz)) = sine {
                f[0] += amp * (2.0 * std::f64::consts::PI * hz * t).sin();
            }
            if let Some(ex) = &chapter7 {
                f[0] += ex.force(t);
            }
            stepper.advance(&f).map_err(|e| match e {
                StepFailure::Diverged { .. } => format!("{}; try a smaller --dt; {} was not written", e, a.out.display()),
                StepFailure::Step { .. } => e.to_string(),
            })?;
        }
        if k % every == 0 {
            row[0] = k as f64 * dt;
            for (dst, &x) in row[1..].iter_mut().zip(stepper.q().iter().chain(stepper.u()).chain(stepper.gaps()).chain(stepper.percussion())) {
                *dst = x;
            }
            out.row(&row)?;
        }
        record(k, &stepper, &mut fig);
    }
    out.finish()?;

    if let Some(path) = &plot_to {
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
        let title = format!("{} — {}, Δt = {} s", model.name, scheme, num(dt));
        save_png(path, &title, "t (s)", &panels, 1000, 250 * panels.len() as u32 + 100)
            .map_err(|e| format!("cannot write figure {}: {}", a.plot.as_deref().unwrap_or(path).display(), e))?;
    }
    staged.commit()?;
    Ok(())
}

/// Registers the outputs with the output policy (crate::output): the data
/// file, its `.columns` side file for `.npy` (none for a device), the
/// figure; the model file is the input they must not replace. Returns the
/// paths to write them to.
fn stage_outputs(a: &Args, npy: bool) -> Result<(Staged, PathBuf, Option<PathBuf>, Option<PathBuf>), String> {
    output::watch_signals();
    let inputs: Vec<(&str, &Path)> = a.model.iter().map(|p| ("--model", p.as_path())).collect();
    let mut staged = Staged::new(&inputs);
    let data = staged.add("--out", &a.out)?;
    let columns = if npy && !staged.is_direct(0) {
        let mut name = staged.target(0).as_os_str().to_owned();
        name.push(".columns");
        Some(staged.add("--out (its .columns file)", Path::new(&name))?)
    } else {
        None
    };
    let plot = a.plot.as_deref().map(|p| staged.add("--plot", p)).transpose()?;
    Ok((staged, data, columns, plot))
}

/// Steps between checks for a signal and the progress clock (a power of
/// two minus one, as a mask).
const PROGRESS_CHECK_MASK: u64 = (1 << 14) - 1;
/// A run reports progress on stderr once it has lasted
/// [`PROGRESS_FIRST`], then every [`PROGRESS_INTERVAL`] (also when stderr
/// is not a terminal: a log shows that a long run is alive).
pub const PROGRESS_FIRST: std::time::Duration = std::time::Duration::from_secs(1);
/// See [`PROGRESS_FIRST`].
pub const PROGRESS_INTERVAL: std::time::Duration = std::time::Duration::from_secs(5);

/// Progress lines of a long run.
struct Progress {
    steps: u64,
    start: std::time::Instant,
    next: std::time::Duration,
}

impl Progress {
    fn new(steps: u64) -> Progress {
        Progress { steps, start: std::time::Instant::now(), next: PROGRESS_FIRST }
    }

    fn tick(&mut self, k: u64) {
        let elapsed = self.start.elapsed();
        if elapsed < self.next {
            return;
        }
        self.next = elapsed + PROGRESS_INTERVAL;
        let done = k as f64 / self.steps as f64;
        let left = if done > 0.0 { format!(", about {:.0} s left", elapsed.as_secs_f64() * (1.0 - done) / done) } else { String::new() };
        eprintln!("impactobs: simulate: step {} of {} ({:.1} %) after {:.0} s{}", k, self.steps, 100.0 * done, elapsed.as_secs_f64(), left);
    }
}

/// The trajectory file being written to the path [`Staged`] gave it (a
/// temporary, or a device); `X.npy.columns` is written at once when asked.
///
/// CSV text is made by [`CsvPipeline`] on the cores the stepping leaves
/// free; `.npy` rows are plain bytes, written from the stepping thread.
/// Every value is checked finite before it is written.
struct Output {
    target: PathBuf,
    names: Vec<String>,
    sink: Sink,
}

enum Sink {
    Npy { file: std::fs::File, buf: Vec<u8> },
    Csv(CsvPipeline<std::fs::File>),
    /// After `finish`.
    Closed,
}

impl Output {
    /// `write_to` is where the data go, `target` the name shown in
    /// messages, `columns_file` the side file for the header of `.npy`.
    fn create(write_to: &Path, target: &Path, npy: bool, rows: u64, header: &str, columns_file: Option<&Path>) -> Result<Output, String> {
        let cannot = |e: std::io::Error| format!("cannot write {}: {}", target.display(), e);
        let names: Vec<String> = header.trim_end().split(',').map(String::from).collect();
        let columns = names.len();
        let file = std::fs::File::create(write_to).map_err(cannot)?;
        let sink = if npy {
            if let Some(path) = columns_file {
                std::fs::write(path, header).map_err(|e| format!("cannot write {}.columns: {}", target.display(), e))?;
            }
            let mut buf = Vec::with_capacity(CHUNK + 8 * columns);
            buf.extend_from_slice(&npy_header(rows, columns));
            Sink::Npy { file, buf }
        } else {
            Sink::Csv(CsvPipeline::start(file, header, columns, CHUNK_ROWS, default_formatters()).map_err(cannot)?)
        };
        Ok(Output { target: target.to_path_buf(), names, sink })
    }

    /// Appends one row of finite values (a non-finite one is refused,
    /// naming its column).
    #[inline]
    fn row(&mut self, row: &[f64]) -> Result<(), String> {
        debug_assert_eq!(row.len(), self.names.len());
        if let Some(i) = row.iter().position(|x| !x.is_finite()) {
            return Err(format!(
                "column {} of the row at t = {} s is {}, which the output must not carry; {} was not written",
                self.names[i],
                num(row[0]),
                num(row[i]),
                self.target.display()
            ));
        }
        match &mut self.sink {
            Sink::Npy { file, buf } => {
                for x in row {
                    buf.extend_from_slice(&x.to_le_bytes());
                }
                if buf.len() >= CHUNK {
                    file.write_all(buf).map_err(|e| format!("cannot write {}: {}", self.target.display(), e))?;
                    buf.clear();
                }
            }
            Sink::Csv(p) => p.row(row).map_err(|e| format!("cannot write {}: {}", self.target.display(), e))?,
            Sink::Closed => return Err(format!("cannot write {}: already closed", self.target.display())),
        }
        Ok(())
    }

    /// Writes the rest and closes the file (the rename is [`Staged::commit`]'s).
    fn finish(mut self) -> Result<(), String> {
        let cannot = |e: std::io::Error| format!("cannot write {}: {}", self.target.display(), e);
        match std::mem::replace(&mut self.sink, Sink::Closed) {
            Sink::Npy { mut file, buf } => file.write_all(&buf).map_err(cannot)?,
            Sink::Csv(p) => drop(p.finish().map_err(cannot)?),
            Sink::Closed => return Err(cannot(std::io::Error::other("already closed"))),
        }
        Ok(())
    }
}

/// numpy format 1.0 header for a C-order little-endian f8 array of
/// shape (rows, columns): magic, version, header length (u16 LE), and the
/// dict padded with spaces and a newline to a multiple of 64 bytes.
fn npy_header(rows: u64, columns: usize) -> Vec<u8> {
    let dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({}, {}), }}", rows, columns);
    let unpadded = 10 + dict.len() + 1;
    let total = unpadded.div_ceil(64) * 64;
    let mut h = Vec::with_capacity(total);
    h.extend_from_slice(b"\x93NUMPY\x01\x00");
    h.extend_from_slice(&((total - 10) as u16).to_le_bytes());
    h.extend_from_slice(dict.as_bytes());
    h.resize(total - 1, b' ');
    h.push(b'\n');
    h
}

/// A warning when the free motion (no contacts, no friction, no input)
/// grows under the scheme at this Δt: the spectral radius of the one-step
/// map, obtained by stepping each unit state once, exceeds 1.
fn stability_warning(model: &Model, scheme: Scheme, dt: f64) -> Result<Option<String>, String> {
    let n = model.dof();
    let mut free = model.clone();
    free.constraints.clear();
    free.friction.clear();
    let zeros = vec![0.0; free.num_inputs()];
    let mut phi = DMatrix::<f64>::zeros(2 * n, 2 * n);
    for c in 0..2 * n {
        let mut x0 = vec![0.0; 2 * n];
        x0[c] = 1.0;
        let mut st = Stepper::new(&free, scheme.core(), dt).map_err(|e| e.to_string())?;
        st.set_state(&x0[..n], &x0[n..]).map_err(|e| e.to_string())?;
        st.step(&zeros).map_err(|e| e.to_string())?;
        for (r, &x) in st.q().iter().chain(st.u()).enumerate() {
            phi[(r, c)] = x;
        }
    }
    if phi.iter().any(|x| !x.is_finite()) {
        return Ok(Some(format!("--dt {} overflows the one-step map of the scheme for this model; the run will diverge", num(dt))));
    }
    let rho = impactobs_core::linalg::bounded_spectral_radius(&phi).map_err(|e| format!("the stability check of --dt {} (the scheme's one-step map): {}", num(dt), e))?;
    if rho <= 1.0 + 1e-9 {
        return Ok(None);
    }
    // Stiffest mode: largest eigenvalue of M⁻¹K (symmetric form L⁻¹KL⁻ᵀ).
    let l = model.mass.clone().cholesky().expect("validated").l();
    let linv = l.try_inverse().unwrap_or_else(|| DMatrix::identity(n, n));
    let kk = &linv * &model.stiffness * linv.transpose();
    let omega = match impactobs_core::linalg::bounded_symmetric_eigenvalues(&((&kk + kk.transpose()) * 0.5)) {
        Ok(e) => e.max().max(0.0).sqrt(),
        Err(_) => 0.0, // only the hint is lost
    };
    let hint = if omega > 0.0 {
        format!("; the stiffest mode has ω = {} rad/s, and without damping the scheme needs Δt·ω < 2, i.e. --dt < {}", num(omega), num(2.0 / omega))
    } else {
        String::new()
    };
    Ok(Some(format!(
        "--dt {} is beyond the stability limit of the scheme for this model: free motion grows by a factor {} per step{}",
        num(dt),
        num(rho),
        hint
    )))
}
