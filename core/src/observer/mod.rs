//! Observers of the seed's chapters 5 and 6 behind one API.
//!
//! Every observer is built once from the model, its gains and Δt
//! (allocating), then stepped once per sample without allocating. All are
//! driven by the same measurement stream: outputs y_k = G x_k (+ noise),
//! force inputs f_k and contact flags χ ("contact occurred during this
//! step"). Which of them an observer reads is given by [`ObserverKind::inputs`].
//!
//! # Timing
//!
//! Sample k is taken at t_k = t_0 + kΔt. Its contact flags cover the
//! interval (t_{k−1}, t_k] that the sample closes. What the estimate after
//! `step(sample k)` refers to is [`Observer::estimate_offset`]:
//!
//! - simulation, baumann-leine, tanwani-reduced, tanwani-full: **0**, the
//!   estimate is x̂(t_k). Sample k advances the observer over
//!   (t_{k−1}, t_k] with the force at the midpoint taken as ½(f_{k−1} + f_k),
//!   the measured positions at both ends (Tanwani) and the contact flags
//!   of that interval (Baumann & Leine). The first sample after
//!   construction or `reset` only anchors the initial estimate at t_0: it
//!   is stored, the estimate stays the initial one (Tanwani reduced takes
//!   its positions from the sample, as always).
//! - the discrete observers of chapter 6 state their own offset in their
//!   module: +1 for the predictor (6.34), 0 for the extended and deadbeat
//!   observers.
//!
//! # Saved state
//!
//! `save_state` writes little-endian bytes: the header of [`StateWriter`]
//! (magic, format version, kind, model dimensions) followed by the
//! observer's variables. `load_state` checks header and length and
//! rejects non-finite numbers, so a state can only be restored into an
//! observer of the same kind and dimensions.

pub mod simulation;
pub mod baumann_leine;
pub mod tanwani;
pub mod passivity;
pub mod deadbeat;
pub mod midpoint;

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

/// Default [`ObserverConfig::contact_threshold`] (m): 5 µm, 2.5 σ of the
/// position noise of the virtual chapter-7 experiment (σ = 2 µm). The
/// Tanwani observers also test the gap extrapolated over the step (see
/// `tanwani`), so the threshold only has to absorb noise; scale it with
/// the noise of other sensors.
pub const DEFAULT_CONTACT_THRESHOLD: f64 = 5e-6;

/// The Tanwani gains of the seed's experiment (§7.3): L = 150 and
/// L1 = L2 = 150 I.
pub const SEED_TANWANI_GAIN: f64 = 150.0;

impl ObserverConfig {
    /// True for a passivity-type configuration without any gains (to be
    /// designed, e.g. by `impactobs_design::build_observer`).
    pub fn gains_missing(&self) -> bool {
        let g = &self.gains;
        let mut all = vec![&g.l1, &g.l2, &g.p];
        if self.kind == ObserverKind::ExtendedPassivity {
            all.extend([&g.l3, &g.l4, &g.l5, &g.l6]);
        }
        self.kind.is_passivity_type() && all.iter().all(|m| m.is_empty())
    }


    /// A configuration with zero initial estimate (as in §7.5), the default
    /// contact threshold and default gains where the seed gives them:
    /// Tanwani L = 150, L1 = L2 = 150 I (§7.3). Passivity-type observers
    /// get empty gains (design them with the `impactobs-design` crate).
    pub fn new(model: &Model, kind: ObserverKind, dt: f64) -> ObserverConfig {
        let n = model.dof();
        let mut gains = Gains::default();
        match kind {
            ObserverKind::TanwaniReduced => gains.l = SEED_TANWANI_GAIN,
            ObserverKind::TanwaniFull => {
                gains.l = SEED_TANWANI_GAIN;
                gains.l1 = DMatrix::identity(n, n) * SEED_TANWANI_GAIN;
                gains.l2 = DMatrix::identity(n, n) * SEED_TANWANI_GAIN;
            }
            _ => {}
        }
        ObserverConfig {
            kind,
            dt,
            gains,
            q0_hat: vec![0.0; n],
            u0_hat: vec![0.0; n],
            contact_threshold: DEFAULT_CONTACT_THRESHOLD,
        }
    }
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
    /// steps: +1 = x̂_{k+1} (the one-step predictor (6.34)), 0 = x̂_k (every
    /// other observer). No observer lags behind its newest sample.
    fn estimate_offset(&self) -> i32;
    /// Append the complete internal state as self-contained bytes.
    fn save_state(&self, out: &mut Vec<u8>);
    /// Restore from bytes written by `save_state` of an observer built with
    /// the same model and configuration.
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), ObserverError>;
    /// Whether the gains carry a convergence certificate: None for
    /// observers without that concept, Some(true/false) for the
    /// passivity-type ones (false: gains run without P, e.g. Kalman gains
    /// that (6.40) cannot certify).
    fn certified(&self) -> Option<bool> {
        None
    }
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

/// [`check_sample`] against dimensions from [`model_dims`].
pub(crate) fn check_sample_dims(d: [u32; 4], s: &Sample) -> Result<(), ObserverError> {
    check_sample((d[3] as usize, d[2] as usize, d[1] as usize), s)
}

/// Force over the step (t_{k−1}, t_k] at its midpoint, ½(f_{k−1} + f_k).
pub(crate) fn midpoint_force(f_prev: &[f64], f: &[f64], out: &mut [f64]) {
    for j in 0..out.len() {
        // Halves first: the sum of two finite forces may overflow; scaling by
        // 0.5 is exact above the subnormal range, so the bits are unchanged.
        out[j] = 0.5 * f_prev[j] + 0.5 * f[j];
    }
}

/// Model dimensions an observer state is tied to: (n, m, s, p).
pub fn model_dims(model: &Model) -> [u32; 4] {
    [model.dof() as u32, model.num_constraints() as u32, model.num_inputs() as u32, model.num_outputs() as u32]
}

const STATE_MAGIC: &[u8; 4] = b"IOBS";
const STATE_VERSION: u8 = 1;
const STATE_HEADER_LEN: usize = 4 + 1 + 1 + 2 + 16;

/// Writes an observer state: header `IOBS`, format version (u8), kind
/// (u8), two reserved zero bytes, n, m, s, p (u32 each), then the values
/// appended with [`StateWriter::f64s`] / [`StateWriter::flag`], all
/// little-endian.
pub struct StateWriter<'a> {
    out: &'a mut Vec<u8>,
}

impl<'a> StateWriter<'a> {
    pub fn new(out: &'a mut Vec<u8>, kind: ObserverKind, dims: [u32; 4]) -> StateWriter<'a> {
        out.extend_from_slice(STATE_MAGIC);
        out.push(STATE_VERSION);
        out.push(kind as u8);
        out.extend_from_slice(&[0, 0]);
        for d in dims {
            out.extend_from_slice(&d.to_le_bytes());
        }
        StateWriter { out }
    }
    pub fn f64s(&mut self, xs: &[f64]) -> &mut Self {
        for x in xs {
            self.out.extend_from_slice(&x.to_le_bytes());
        }
        self
    }
    pub fn flag(&mut self, b: bool) -> &mut Self {
        self.out.push(b as u8);
        self
    }
    /// Small codes (e.g. a contact solver's warm start), one byte each.
    pub fn codes(&mut self, c: &[u8]) -> &mut Self {
        self.out.extend_from_slice(c);
        self
    }
}

/// Reads what [`StateWriter`] wrote, checking every field.
pub struct StateReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> StateReader<'a> {
    /// Checks the header against the expected kind and dimensions.
    pub fn new(bytes: &'a [u8], kind: ObserverKind, dims: [u32; 4]) -> Result<StateReader<'a>, ObserverError> {
        let bad = |m: String| ObserverError::Config(format!("cannot load observer state: {}", m));
        if bytes.len() < STATE_HEADER_LEN || &bytes[..4] != STATE_MAGIC {
            return Err(bad("not an impactobs observer state (bad header)".into()));
        }
        if bytes[4] != STATE_VERSION {
            return Err(bad(format!("format version {} is not supported (expected {})", bytes[4], STATE_VERSION)));
        }
        if bytes[5] != kind as u8 {
            let saved = ObserverKind::from_index(bytes[5] as i64).map(|k| k.name()).unwrap_or("unknown");
            return Err(bad(format!("it was saved by a {} observer, this is {}", saved, kind.name())));
        }
        let mut saved = [0u32; 4];
        for (i, d) in saved.iter_mut().enumerate() {
            let o = 8 + 4 * i;
            *d = u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
        }
        if saved != dims {
            return Err(bad(format!(
                "model dimensions (n, m, s, p) = {:?} differ from this observer's {:?}",
                saved, dims
            )));
        }
        Ok(StateReader { bytes, pos: STATE_HEADER_LEN })
    }
    pub fn f64s(&mut self, xs: &mut [f64]) -> Result<&mut Self, ObserverError> {
        let need = 8 * xs.len();
        if self.bytes.len() < self.pos + need {
            return Err(ObserverError::Config("cannot load observer state: it is truncated".into()));
        }
        for x in xs.iter_mut() {
            let mut b = [0u8; 8];
            b.copy_from_slice(&self.bytes[self.pos..self.pos + 8]);
            *x = f64::from_le_bytes(b);
            self.pos += 8;
            if !x.is_finite() {
                return Err(ObserverError::Config("cannot load observer state: it contains a non-finite number".into()));
            }
        }
        Ok(self)
    }
    pub fn flag(&mut self) -> Result<bool, ObserverError> {
        if self.bytes.len() <= self.pos {
            return Err(ObserverError::Config("cannot load observer state: it is truncated".into()));
        }
        let b = self.bytes[self.pos];
        self.pos += 1;
        match b {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(ObserverError::Config("cannot load observer state: a flag byte is neither 0 nor 1".into())),
        }
    }
    /// Reads `c.len()` code bytes (validated by the caller).
    pub fn codes(&mut self, c: &mut [u8]) -> Result<&mut Self, ObserverError> {
        if self.bytes.len() < self.pos + c.len() {
            return Err(ObserverError::Config("cannot load observer state: it is truncated".into()));
        }
        c.copy_from_slice(&self.bytes[self.pos..self.pos + c.len()]);
        self.pos += c.len();
        Ok(self)
    }
    /// Fails if bytes are left over.
    pub fn finish(&self) -> Result<(), ObserverError> {
        if self.pos != self.bytes.len() {
            return Err(ObserverError::Config(format!(
                "cannot load observer state: {} unexpected trailing bytes",
                self.bytes.len() - self.pos
            )));
        }
        Ok(())
    }
}
