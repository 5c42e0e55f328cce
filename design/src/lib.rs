//! impactobs-design: LMI gain synthesis for the passivity-type observers
//! of the seed's §6.4 ((6.41) and its extended counterpart), solved as
//! SDPs with clarabel over system OpenBLAS.
//!
//! Kept out of impactobs-core so that the observers only *use* gains and
//! check certificates (eigenvalues, no BLAS): the FMU library links the
//! core alone and needs nothing beyond the C runtime. The CLI, the LCM
//! node and the FMU bundler design gains here, then build observers with
//! [`build_observer`].

mod limits;
mod lmi;
mod robust;

pub use limits::{check_model_dt, model_dt_range, usable_dt_range, EXTENDED_DIRECTION_MIN, SCALED_RATE_MAX};
pub use lmi::*;
pub use robust::design_robust;

use impactobs_core::observer::{self, Observer, ObserverConfig, ObserverError};
use impactobs_core::observer::ObserverKind;
use impactobs_core::{DiscreteLcs, Model};

/// Designs gains for `model` at `dt` on the LCS with the model's friction
/// contacts as channels (the plant's own step, docs/discrete-friction.md)
/// and, if that gives no gains, on the seed's frictionless (6.14). Returns
/// the design and the LCS it was made for (`lcs.friction() > 0` means the
/// observer will predict with friction).
pub fn design_for_model(model: &Model, dt: f64, kind: ObserverKind, opts: &DesignOptions) -> Result<(Design, DiscreteLcs), DesignError> {
    let fric = DiscreteLcs::with_friction(model, dt);
    let first = design(&fric, kind, opts)?;
    if first.gains.is_some() || fric.friction() == 0 {
        return Ok((first, fric));
    }
    let plain = DiscreteLcs::new(model, dt);
    match design(&plain, kind, opts)? {
        d if d.gains.is_some() => Ok((d, plain)),
        // Neither: report the friction LCS's answer (the model's own).
        _ => Ok((first, fric)),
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
        return Err(ObserverError::Config(format!("dt must be positive and finite, got {}", cfg.dt)));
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
