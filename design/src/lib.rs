//! impactobs-design: LMI gain synthesis for the passivity-type observers
//! of the seed's §6.4 ((6.41) and its extended counterpart), solved as
//! SDPs with clarabel over system OpenBLAS.
//!
//! Kept out of impactobs-core so that the observers only *use* gains and
//! check certificates (eigenvalues, no BLAS): the FMU library links the
//! core alone and needs nothing beyond the C runtime. The CLI, the LCM
//! node and the FMU bundler design gains here, then build observers with
//! [`build_observer`].
//!
//! Modules: `lmi` (the passivity LMI: options, outcome, the two phases;
//! `lmi::assembly` the sparse triplets, `lmi::scaled` the scaling of
//! §6.5, `lmi::groups` the exact split), `fixed` (the certificate of given
//! gains, the Kalman objective), `robust` (the ℓ2-gain objective),
//! `limits` (what is refused up front), `error`. [`design`] dispatches on
//! the objective.

#![deny(missing_docs)]

pub mod blas;
pub mod defaults;
mod error;
mod fixed;
mod limits;
mod lmi;
mod robust;
pub mod stability;
pub mod tune;

pub use error::DesignError;
pub use fixed::{certify_fixed_gains, certify_fixed_gains_with_progress, FixedGainCertificate};
pub use limits::{
    check_model_dt, lmi_memory_estimate, model_dt_range, usable_dt_range, CHANNEL_SCALE_MAX, EXTENDED_DIRECTION_MIN, MAX_LMI_DIM,
    SCALED_RATE_MAX, SOLVER_TIME_LIMIT,
};
pub use lmi::assembly::{Progress, ProgressFn};
pub use lmi::scaled::{to_physical, P_FLOOR_REL};
pub use lmi::{
    design_passivity, lmi_data_json, max_gain_entry, Design, DesignOptions, Diagnostics, NoiseLevels, Objective, Outcome, DEFAULT_MARGIN,
    DEFAULT_MU, FEASIBLE_TOL, INFEASIBLE_TOL, PHASE1_CAP,
};
pub use robust::{design_robust, design_robust_with_progress, ROBUST_MARGINS};

use impactobs_core::observer::{self, Observer, ObserverConfig, ObserverError};
use impactobs_core::observer::ObserverKind;
use impactobs_core::{DiscreteLcs, Model};

/// Designs gains for `kind` (passivity or extended-passivity) for `lcs`
/// with the objective of `opts`. Infeasibility is a result
/// (`Outcome::Infeasible`), not an error; a step, model or size outside
/// the limits (`limits`) is refused before any SDP is built.
pub fn design(lcs: &DiscreteLcs, kind: ObserverKind, opts: &DesignOptions) -> Result<Design, DesignError> {
    design_with_progress(lcs, kind, opts, None)
}

/// [`design`] reporting [`Progress`] to `progress` (the library is quiet
/// otherwise).
pub fn design_with_progress(lcs: &DiscreteLcs, kind: ObserverKind, opts: &DesignOptions, progress: Option<ProgressFn>) -> Result<Design, DesignError> {
    if kind.is_passivity_type() {
        // Before anything is scaled by 1/Δt.
        limits::check_dt(lcs, kind)?;
    }
    let progress = progress.as_ref();
    match opts.objective {
        Objective::Kalman => fixed::design_kalman(lcs, kind, opts, progress),
        Objective::Robust => robust::design_robust_with_progress(lcs, kind, opts, progress),
        Objective::Feasibility | Objective::SmallGains => lmi::design_passivity(lcs, kind, opts, progress, true, &mut Diagnostics::default()),
    }
}

/// Designs gains for `model` at `dt` on the LCS with the model's friction
/// contacts as channels (the plant's own step, docs/discrete-friction.md)
/// and, if that gives no gains, on the seed's frictionless (6.14). Returns
/// the design and the LCS it was made for (`lcs.friction() > 0` means the
/// observer will predict with friction).
pub fn design_for_model(model: &Model, dt: f64, kind: ObserverKind, opts: &DesignOptions) -> Result<(Design, DiscreteLcs), DesignError> {
    design_for_model_with_progress(model, dt, kind, opts, None)
}

/// [`design_for_model`] reporting [`Progress`].
pub fn design_for_model_with_progress(
    model: &Model,
    dt: f64,
    kind: ObserverKind,
    opts: &DesignOptions,
    progress: Option<ProgressFn>,
) -> Result<(Design, DiscreteLcs), DesignError> {
    let fric = DiscreteLcs::with_friction(model, dt);
    let first = design_with_progress(&fric, kind, opts, progress.clone());
    if fric.friction() == 0 || first.as_ref().is_ok_and(|d| d.gains.is_some()) {
        return first.map(|d| (d, fric));
    }
    // The friction channels add to the LMI order and scale: a refusal there
    // (size, channel scale) still leaves the frictionless LCS to try.
    let plain = DiscreteLcs::new(model, dt);
    match (design_with_progress(&plain, kind, opts, progress), first) {
        (Ok(d), _) if d.gains.is_some() => Ok((d, plain)),
        // Neither gave gains: the friction LCS's answer (the model's own).
        (_, Ok(d)) => Ok((d, fric)),
        (Ok(d), Err(_)) => Ok((d, plain)),
        (Err(_), Err(e)) => Err(e),
    }
}

/// Builds an observer like [`observer::build`], first designing certified
/// gains (default options) for a passivity-type observer configured
/// without any: with the model's friction contacts as LCS channels when
/// that LMI is feasible, else without them.
pub fn build_observer(model: &Model, cfg: &ObserverConfig) -> Result<Box<dyn Observer>, ObserverError> {
    if !(cfg.kind.is_passivity_type() && cfg.gains_missing()) {
        return observer::build(model, cfg);
    }
    if !(cfg.dt > 0.0 && cfg.dt.is_finite()) {
        return Err(ObserverError::Config(format!("dt must be positive and finite, got {}", impactobs_core::num(cfg.dt))));
    }
    let (d, _) = design_for_model(model, cfg.dt, cfg.kind, &DesignOptions::default())
        .map_err(|e| ObserverError::Config(format!("{} observer: {}", cfg.kind, e)))?;
    match d.gains {
        Some(g) if d.feasible() => {
            let mut cfg = cfg.clone();
            cfg.gains = g;
            observer::build(model, &cfg)
        }
        _ => Err(ObserverError::Config(format!(
            "no certified {} gains for this model's output at dt = {} (LMI {:?}{}); \
             the observer cannot run with this measurement",
            cfg.kind,
            cfg.dt,
            d.outcome,
            d.note.map(|n| format!(": {}", n)).unwrap_or_default()
        ))),
    }
}
