//! Observers of the seed's chapters 5 and 6 behind one API.
//!
//! Every observer is built once from the model, its gains and Δt
//! (allocating), then stepped once per sample without allocating. All are
//! driven by the same measurement stream: outputs y_k = G x_k (+ noise),
//! force inputs f_k and contact flags χ ("contact occurred during this
//! step"). Which of them an observer reads is given by [`ObserverKind::inputs`].

pub mod simulation;
pub mod baumann_leine;
pub mod tanwani;
pub mod passivity;
pub mod deadbeat;

use crate::model::Model;
use nalgebra::DMatrix;
use std::fmt;

/// The observer kinds; the numbers are the FMU's `observer` parameter and
/// the names are used by the CLI, the LCM node and table.json.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ObserverKind {
    Simulation = 0,
    BaumannLeine = 1,
    TanwaniReduced = 2,
    TanwaniFull = 3,
    Passivity = 4,
    ExtendedPassivity = 5,
    Deadbeat = 6,
}

impl ObserverKind {
    pub const ALL: [ObserverKind; 7] = [
        ObserverKind::Simulation,
        ObserverKind::BaumannLeine,
        ObserverKind::TanwaniReduced,
        ObserverKind::TanwaniFull,
        ObserverKind::Passivity,
        ObserverKind::ExtendedPassivity,
        ObserverKind::Deadbeat,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ObserverKind::Simulation => "simulation",
            ObserverKind::BaumannLeine => "baumann-leine",
            ObserverKind::TanwaniReduced => "tanwani-reduced",
            ObserverKind::TanwaniFull => "tanwani-full",
            ObserverKind::Passivity => "passivity",
            ObserverKind::ExtendedPassivity => "extended-passivity",
            ObserverKind::Deadbeat => "deadbeat",
        }
    }

    pub fn from_name(s: &str) -> Option<ObserverKind> {
        ObserverKind::ALL.iter().copied().find(|k| k.name() == s)
    }

    pub fn from_index(i: i64) -> Option<ObserverKind> {
        ObserverKind::ALL.iter().copied().find(|k| *k as i64 == i)
    }

    /// Measured signals the observer reads, as in Table 7.2's "Inputs" row:
    /// "f", "q"/"y" (outputs), "chi" (contact flags).
    pub fn inputs(self) -> &'static [&'static str] {
        match self {
            ObserverKind::Simulation => &["f"],
            ObserverKind::BaumannLeine => &["f", "chi"],
            ObserverKind::TanwaniReduced | ObserverKind::TanwaniFull => &["f", "q"],
            ObserverKind::Passivity | ObserverKind::ExtendedPassivity | ObserverKind::Deadbeat => &["f", "y"],
        }
    }

    /// True for the observers whose gains come from an LMI certificate.
    pub fn is_passivity_type(self) -> bool {
        matches!(self, ObserverKind::Passivity | ObserverKind::ExtendedPassivity)
    }
}

impl fmt::Display for ObserverKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One sample of the measurement stream. Lengths: y = p (model outputs),
/// f = s (model inputs), contact = m (model constraints).
#[derive(Clone, Copy, Debug)]
pub struct Sample<'a> {
    pub y: &'a [f64],
    pub f: &'a [f64],
    pub contact: &'a [bool],
}

/// Observer gains. Unused entries stay empty (0×0).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Gains {
    /// Scalar gain L of the Tanwani observers (7.4), (7.5).
    pub l: f64,
    /// Tanwani full: L1 (n×n, SPD) and L2 (n×n, SPD) of (5.26).
    /// Passivity (6.34): L1 (2n×p), L2 (m×p); extended (6.42): L1..L6.
    pub l1: DMatrix<f64>,
    pub l2: DMatrix<f64>,
    pub l3: DMatrix<f64>,
    pub l4: DMatrix<f64>,
    pub l5: DMatrix<f64>,
    pub l6: DMatrix<f64>,
    /// Certificate P of (6.40) for the passivity-type observers (2n×2n).
    pub p: DMatrix<f64>,
    /// Decay rate μ used with P in (6.40).
    pub mu: f64,
}

#[derive(Clone, Debug)]
pub struct ObserverConfig {
    pub kind: ObserverKind,
    /// Observer step Δt (s).
    pub dt: f64,
    pub gains: Gains,
    /// Initial estimate (length n each).
    pub q0_hat: Vec<f64>,
    pub u0_hat: Vec<f64>,
    /// Tanwani observers: contact is taken as closed when the gap computed
    /// from measured positions is below this (m), as in §7.5.
    pub contact_threshold: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub enum ObserverError {
    /// Configuration that cannot work (wrong gain sizes, uncertified gains, ...).
    Config(String),
    /// A sample of the wrong size or with non-finite numbers; the observer
    /// state is unchanged.
    BadSample(String),
    /// Numerical failure inside a step (e.g. an LCP without solution).
    Numerics(String),
}

impl fmt::Display for ObserverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ObserverError::Config(s) => write!(f, "observer configuration: {}", s),
            ObserverError::BadSample(s) => write!(f, "bad sample: {}", s),
            ObserverError::Numerics(s) => write!(f, "observer numerics: {}", s),
        }
    }
}

impl std::error::Error for ObserverError {}

/// The one observer API the CLI, the FMU and the LCM node use.
pub trait Observer: Send {
    fn kind(&self) -> ObserverKind;
    fn dt(&self) -> f64;
    /// Restart from an initial estimate (length n each).
    fn reset(&mut self, q0_hat: &[f64], u0_hat: &[f64]);
    /// Process sample k (taken at t_k). Must not allocate.
    fn step(&mut self, sample: &Sample) -> Result<(), ObserverError>;
    /// Current estimate of q (length n).
    fn q_hat(&self) -> &[f64];
    /// Current estimate of u (length n).
    fn u_hat(&self) -> &[f64];
    /// Time of the current estimate relative to the last sample's t_k, in
    /// steps: +1 = x̂_{k+1} (predictor), 0 = x̂_k, -1 = x̂_{k-1} (one-step latency).
    fn estimate_offset(&self) -> i32;
    /// Append the complete internal state as self-contained bytes.
    fn save_state(&self, out: &mut Vec<u8>);
    /// Restore from bytes written by `save_state` of an observer built with
    /// the same model and configuration.
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), ObserverError>;
}

/// Build an observer for `model`.
pub fn build(model: &Model, cfg: &ObserverConfig) -> Result<Box<dyn Observer>, ObserverError> {
    if !(cfg.dt > 0.0 && cfg.dt.is_finite()) {
        return Err(ObserverError::Config(format!("dt must be positive and finite, got {}", cfg.dt)));
    }
    let n = model.dof();
    if cfg.q0_hat.len() != n || cfg.u0_hat.len() != n {
        return Err(ObserverError::Config(format!(
            "initial estimate needs {} positions and {} velocities, got {} and {}",
            n,
            n,
            cfg.q0_hat.len(),
            cfg.u0_hat.len()
        )));
    }
    if cfg.q0_hat.iter().chain(&cfg.u0_hat).any(|x| !x.is_finite()) {
        return Err(ObserverError::Config("initial estimate contains a non-finite number".into()));
    }
    Ok(match cfg.kind {
        ObserverKind::Simulation => Box::new(simulation::SimulationObserver::new(model, cfg)?),
        ObserverKind::BaumannLeine => Box::new(baumann_leine::BaumannLeineObserver::new(model, cfg)?),
        ObserverKind::TanwaniReduced => Box::new(tanwani::TanwaniReducedObserver::new(model, cfg)?),
        ObserverKind::TanwaniFull => Box::new(tanwani::TanwaniFullObserver::new(model, cfg)?),
        ObserverKind::Passivity | ObserverKind::ExtendedPassivity => {
            Box::new(passivity::PassivityObserver::new(model, cfg)?)
        }
        ObserverKind::Deadbeat => Box::new(deadbeat::DeadbeatObserver::new(model, cfg)?),
    })
}

/// Checks a sample's sizes and finiteness against the model (shared by all observers).
pub fn check_sample(model_dims: (usize, usize, usize), s: &Sample) -> Result<(), ObserverError> {
    let (p, inputs, m) = model_dims;
    if s.y.len() != p || s.f.len() != inputs || s.contact.len() != m {
        return Err(ObserverError::BadSample(format!(
            "expected {} outputs, {} inputs, {} contact flags; got {}, {}, {}",
            p,
            inputs,
            m,
            s.y.len(),
            s.f.len(),
            s.contact.len()
        )));
    }
    if s.y.iter().chain(s.f).any(|x| !x.is_finite()) {
        return Err(ObserverError::BadSample("non-finite number in y or f".into()));
    }
    Ok(())
}
