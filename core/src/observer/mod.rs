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
//! The chapter-6 observers' `u_hat` is the velocity at that instant by the
//! half-step correction (E1) of docs/estimate-instant.md; q̂ is the
//! scheme's position, which refers to t_k as it is. [`build`] puts them
//! behind the divergence guard of `guard` ([`Observer::resets`]).
//!
//! # Saved state
//!
//! `save_state` writes little-endian bytes: the header of [`StateWriter`]
//! (magic, format version, kind, model dimensions) followed by the
//! observer's variables. `load_state` checks header and length and
//! rejects non-finite numbers, so a state can only be restored into an
//! observer of the same kind and dimensions.
//!
//! # Example
//!
//! The chapter-7 oscillator after the §7.5 kick, simulated at 0.1 ms and
//! sampled every 1 ms (y = q noise-free, the force, the contact flag of
//! each interval), observed from a zero initial estimate. The velocity
//! error over the last 2 s (rms over the largest velocity) of Tanwani's
//! full observer with the seed's gains must be small, and far below that
//! of open-loop simulation, which keeps the initial error; Baumann &
//! Leine, which reads only f and the contact flags, lies in between.
//! Passivity-type observers need gains from `impactobs-design`.
//!
//! ```
//! use impactobs_core::observer::{self, ObserverConfig, ObserverKind, Sample};
//! use impactobs_core::paoli_schatzman::PaoliSchatzman;
//! use impactobs_core::Model;
//!
//! let model = Model::thesis_oscillator();
//! let (h, every) = (1e-4, 10);
//! let dt = h * every as f64;
//! let mut plant = PaoliSchatzman::new(&model, h)?;
//! plant.set_state(&[1.88e-3, -4.19e-3], &[0.26, 0.87])?;
//! let kinds = [ObserverKind::TanwaniFull, ObserverKind::BaumannLeine, ObserverKind::Simulation];
//! let mut observers = Vec::new();
//! for kind in kinds {
//!     observers.push(observer::build(&model, &ObserverConfig::new(&model, kind, dt))?);
//! }
//! let force = |t: f64| 25.0 * (17.0 * std::f64::consts::PI * t).sin();
//! let (mut err2, mut u_max, mut samples) = ([0.0f64; 3], 0.0f64, 0);
//! let mut contact = [false];
//! for k in 0..3000 {
//!     if k > 0 {
//!         // Advance the plant to t_k; the flag covers (t_{k−1}, t_k].
//!         contact[0] = false;
//!         for j in 0..every {
//!             plant.step(&[force(((k - 1) * every + j) as f64 * h)])?;
//!             contact[0] |= plant.contact(0);
//!         }
//!     }
//!     let (q, u) = (plant.q().to_vec(), plant.u().to_vec());
//!     let sample = Sample { y: &q, f: &[force(k as f64 * dt)], contact: &contact };
//!     for (i, obs) in observers.iter_mut().enumerate() {
//!         obs.step(&sample)?;
//!         assert_eq!(obs.estimate_offset(), 0); // the estimate is x̂(t_k)
//!         if k >= 1000 {
//!             err2[i] += obs.u_hat().iter().zip(&u).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
//!         }
//!     }
//!     if k >= 1000 {
//!         u_max = u_max.max(u.iter().map(|x| x * x).sum::<f64>().sqrt());
//!         samples += 1;
//!     }
//! }
//! let [tanwani, baumann_leine, open_loop] = err2.map(|e| (e / samples as f64).sqrt() / u_max);
//! assert!(tanwani < 0.015, "Tanwani full: {tanwani}");
//! assert!(tanwani < open_loop / 5.0 && baumann_leine < open_loop, "{tanwani} {baumann_leine} {open_loop}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod simulation;
pub mod baumann_leine;
pub mod tanwani;
pub mod passivity;
pub mod deadbeat;
pub mod midpoint;
mod api;
mod discrete;
mod guard;
mod instant;
mod state;
mod step_range;

pub use crate::gains::{Gains, ObserverKind};
pub use api::{
    check_sample, model_dims, Observer, ObserverConfig, ObserverError, Sample, DEFAULT_CONTACT_THRESHOLD,
    SEED_TANWANI_GAIN,
};
pub use guard::{GUARD_RATIO, GUARD_STRIKES};
pub use state::{StateReader, StateWriter};
pub use step_range::{check_dt, DT_MAX, DT_MIN};

use crate::model::Model;

/// Build an observer for `model`.
pub fn build(model: &Model, cfg: &ObserverConfig) -> Result<Box<dyn Observer>, ObserverError> {
    if !(cfg.dt > 0.0 && cfg.dt.is_finite()) {
        return Err(ObserverError::Config(format!("dt must be positive and finite, got {}", crate::model::num(cfg.dt))));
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
    // Every front end (FMU, LCM node, compare, Python) builds through here.
    if !(cfg.contact_threshold >= 0.0 && cfg.contact_threshold.is_finite()) {
        return Err(ObserverError::Config(format!(
            "contact_threshold must be a finite number >= 0 (m), got {}",
            crate::model::num(cfg.contact_threshold)
        )));
    }
    let obs: Box<dyn Observer> = match cfg.kind {
        ObserverKind::Simulation => Box::new(simulation::SimulationObserver::new(model, cfg)?),
        ObserverKind::BaumannLeine => Box::new(baumann_leine::BaumannLeineObserver::new(model, cfg)?),
        ObserverKind::TanwaniReduced => Box::new(tanwani::TanwaniReducedObserver::new(model, cfg)?),
        ObserverKind::TanwaniFull => Box::new(tanwani::TanwaniFullObserver::new(model, cfg)?),
        ObserverKind::Passivity | ObserverKind::ExtendedPassivity => {
            Box::new(passivity::PassivityObserver::new(model, cfg)?)
        }
        ObserverKind::Deadbeat => Box::new(deadbeat::DeadbeatObserver::new(model, cfg)?),
    };
    // The chapter-6 observers (inputs f, y) run behind the divergence guard.
    Ok(if matches!(cfg.kind, ObserverKind::Passivity | ObserverKind::ExtendedPassivity | ObserverKind::Deadbeat) {
        Box::new(guard::Guarded::new(obs, model, &cfg.q0_hat, &cfg.u0_hat))
    } else {
        obs
    })
}
