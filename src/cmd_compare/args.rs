//! The options of `impactobs compare`.

use impactobs_lcm::node::Decimate;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Model file of the observers (TOML, see DESIGN.md); default: the seed's chapter-7 oscillator.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Simulated time (s), at least 2 s (the after-transient window starts at 1 s).
    #[arg(long, default_value_t = 100.0)]
    pub duration: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory for table.json and the figures.
    #[arg(long, default_value = "out/compare")]
    pub out: PathBuf,
    /// Add the unmodelled ≈100 Hz spring-internal mode of §7.5 to the truth
    /// (on mass 2; the observers keep the nominal model).
    #[arg(long)]
    pub spring_mode: bool,
    /// Observer time steps (s), comma separated, each dividing 1 ms into
    /// whole 50 µs truth steps: every observer runs at each of them.
    #[arg(long, value_delimiter = ',', conflicts_with = "dt6")]
    pub dt: Vec<f64>,
    /// Time step of the chapter-6 observers (s), dividing 1 ms into whole
    /// 50 µs truth steps; the chapter-5 observers run at 1 ms and at this
    /// step too, so that every Δt has its open-loop row.
    #[arg(long)]
    pub dt6: Option<f64>,
    /// Model-error level of the Kalman gains (N per DOF and step); default:
    /// tuned per chapter-6 Δt on a separate run of the truth
    /// (impactobs_design::tune::tune_on_separate_run).
    #[arg(long)]
    pub model_error: Option<f64>,
    /// Model file of the truth (same DOF, constraints and inputs as --model);
    /// the observers keep --model, and the sensors measure --model's outputs.
    #[arg(long)]
    pub truth_model: Option<PathBuf>,
    /// Factor on the truth's mass matrix.
    #[arg(long, default_value_t = 1.0)]
    pub truth_mass_scale: f64,
    /// Factor on the truth's stiffness matrix.
    #[arg(long, default_value_t = 1.0)]
    pub truth_stiffness_scale: f64,
    /// Factor on the truth's damping matrix.
    #[arg(long, default_value_t = 1.0)]
    pub truth_damping_scale: f64,
    /// Factor on the truth's friction coefficients μ.
    #[arg(long, default_value_t = 1.0)]
    pub truth_friction_scale: f64,
    /// Factor on the truth's restitution law (capped at 1).
    #[arg(long, default_value_t = 1.0)]
    pub truth_restitution_scale: f64,
    /// Factor on the sensor noise σ_q, σ_f (the observers' designs keep the nominal levels).
    #[arg(long, default_value_t = 1.0)]
    pub noise_scale: f64,
    /// Directory for the truth, the measurements and every row's estimates as CSV.
    #[arg(long)]
    pub dump: Option<PathBuf>,
    /// Directory for the measurements of every Δt as LCM logs of
    /// measurement_t (measurements_dt{Δt}.lcmlog, channel
    /// IMPACTOBS_MEASUREMENT, utime = t in µs), for `impactobs-lcm replay`;
    /// with --daq-rate the DAQ's stream instead (daq_dt{P}.lcmlog), the
    /// samples that were decimated.
    #[arg(long)]
    pub dump_lcm: Option<PathBuf>,
    /// The LCM node's sensor: a DAQ sampling the truth at HZ (e.g. 20000,
    /// the seed's rig; its period a whole number of 50 µs truth steps and
    /// every Δt a whole multiple of it), decimated to each observer Δt as
    /// `impactobs-lcm` does it (--decimate). Default: off, one sample per Δt.
    #[arg(long, value_name = "HZ")]
    pub daq_rate: Option<f64>,
    /// With --daq-rate: what one observer step sees of its N DAQ samples,
    /// as the node's --decimate (mean: the least-squares line through the
    /// window centred on t_k, at t_k; last: the sample at t_k).
    #[arg(long, value_enum, default_value_t = Decimate::Mean, requires = "daq_rate")]
    pub decimate: Decimate,
    /// Run only these rows (comma separated): observer names (simulation,
    /// baumann-leine, tanwani-reduced, tanwani-full, passivity,
    /// extended-passivity, deadbeat), for the passivity type optionally
    /// KIND:OBJECTIVE (e.g. passivity:kalman); open-loop simulation always
    /// runs. Default: every observer and design.
    #[arg(long, value_delimiter = ',')]
    pub observers: Vec<String>,
    /// Seconds between progress lines on stderr when it is not a terminal.
    #[arg(long, default_value_t = 5.0)]
    pub progress_every: f64,
}
