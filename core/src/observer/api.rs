//! The one observer API: the trait every observer implements, the sample
//! it reads, its configuration and errors, and the sample checks all
//! observers share.

use crate::gains::{Gains, ObserverKind};
use crate::model::Model;
use nalgebra::DMatrix;
use std::fmt;

/// One sample of the measurement stream. Lengths: y = p (model outputs),
/// f = s (model inputs), contact = m (model constraints).
#[derive(Clone, Copy, Debug)]
pub struct Sample<'a> {
    /// Outputs y_k (p).
    pub y: &'a [f64],
    /// Force inputs f_k (s).
    pub f: &'a [f64],
    /// Contact flags χ of the interval the sample closes (m).
    pub contact: &'a [bool],
}

#[derive(Clone, Debug)]
/// What [`build`](super::build) needs besides the model.
pub struct ObserverConfig {
    /// Which observer.
    pub kind: ObserverKind,
    /// Observer step Δt (s).
    pub dt: f64,
    /// Gains (unused entries empty).
    pub gains: Gains,
    /// Initial estimate (length n each).
    pub q0_hat: Vec<f64>,
    /// See `q0_hat`.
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
/// Why an observer was not built or a step was refused.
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
    /// Which observer this is.
    fn kind(&self) -> ObserverKind;
    /// Its step Δt (s).
    fn dt(&self) -> f64;
    /// Restart from an initial estimate (length n each).
    fn reset(&mut self, q0_hat: &[f64], u0_hat: &[f64]);
    /// Process sample k (taken at t_k). Must not allocate.
    fn step(&mut self, sample: &Sample) -> Result<(), ObserverError>;
    /// Current estimate of q (length n).
    fn q_hat(&self) -> &[f64];
    /// Current estimate of u (length n), the velocity at the estimate's
    /// instant (for the chapter-6 observers u(t) by (E1) of
    /// docs/estimate-instant.md, not the scheme's backward difference).
    fn u_hat(&self) -> &[f64];
    /// The velocity of the observer's own scheme state: for the
    /// Paoli–Schatzman-based chapter-6 observers the backward difference
    /// (q̂_k − q̂_{k−1})/Δt of (6.4), which their error dynamics and (6.40)
    /// are about; `u_hat` for every other observer.
    fn scheme_u_hat(&self) -> &[f64] {
        self.u_hat()
    }
    /// How often the run-time divergence guard restarted the observer
    /// (docs/estimate-instant.md §4; 0 for observers without a guard).
    /// Tools report it: FMU log, LCM `resets`, compare rows.
    fn resets(&self) -> u64 {
        0
    }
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
