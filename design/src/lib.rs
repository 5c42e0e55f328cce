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
//! `limits` (what is refused up front), `error`, `report` (the JSON
//! report of `impactobs design --json` and the Python `Design`). [`design`] dispatches on
//! the objective.
//!
//! # Example: design gains, check the certificate yourself, run the observer
//!
//! The seed's §6.5 two-mass oscillator, y = q, Δt = 2 ms. Every objective
//! gives certified gains for the basic observer (6.34); the example
//! rebuilds the matrix of (6.40) from A, B, C, D, the gains and P and
//! checks H ⪯ 0 and P ≻ 0 by eigenvalues, independently of the solver
//! and of [`analysis::certify`](impactobs_core::analysis::certify). The
//! Kalman gains are certified afterwards by an LMI in P alone
//! ([`certify_fixed_gains`]). With y = q1 the basic LMI is infeasible and
//! the extended one feasible, as in the seed. Finally [`build_observer`]
//! designs gains itself, and on a same-model plant the estimate converges
//! to the state.
//!
//! ```
//! use impactobs_core::observer::{Gains, ObserverConfig, ObserverKind, Sample};
//! use impactobs_core::paoli_schatzman::PaoliSchatzman;
//! use impactobs_core::{analysis, DiscreteLcs, Model};
//! use impactobs_design::{self as design, certify_fixed_gains, DesignOptions, Objective, Outcome};
//! use nalgebra::DMatrix;
//!
//! /// Symmetric H of (6.40): [AᵀPA − (1 − μ)P, AᵀPB − Cᵀ; ·, BᵀPB − (D + Dᵀ)]
//! /// with A = A − L1 G, C = C − L2 G.
//! fn h_640(lcs: &DiscreteLcs, g: &Gains, p: &DMatrix<f64>) -> DMatrix<f64> {
//!     let (a, b, c, d) = (&lcs.a - &g.l1 * &lcs.g, &lcs.b, &lcs.c - &g.l2 * &lcs.g, &lcs.d);
//!     let top_right = a.transpose() * p * b - c.transpose();
//!     let (nx, m) = (a.nrows(), b.ncols());
//!     let mut h = DMatrix::zeros(nx + m, nx + m);
//!     h.view_mut((0, 0), (nx, nx)).copy_from(&(a.transpose() * p * &a - p * (1.0 - g.mu)));
//!     h.view_mut((0, nx), (nx, m)).copy_from(&top_right);
//!     h.view_mut((nx, 0), (m, nx)).copy_from(&top_right.transpose());
//!     h.view_mut((nx, nx), (m, m)).copy_from(&(b.transpose() * p * b - (d + d.transpose())));
//!     (&h + h.transpose()) * 0.5
//! }
//! /// Largest eigenvalue after scaling to unit diagonal (H's entries span
//! /// many decades).
//! fn max_eig_scaled(h: &DMatrix<f64>) -> f64 {
//!     let s: Vec<f64> = (0..h.nrows()).map(|i| 1.0 / h[(i, i)].abs().sqrt()).collect();
//!     DMatrix::from_fn(h.nrows(), h.ncols(), |i, j| h[(i, j)] * s[i] * s[j]).symmetric_eigenvalues().max()
//! }
//! let certified_by_hand = |lcs: &DiscreteLcs, g: &Gains, p: &DMatrix<f64>| {
//!     max_eig_scaled(&h_640(lcs, g, p)) <= 1e-9 && p.clone().symmetric_eigenvalues().min() > 0.0
//! };
//!
//! let dt = 2e-3;
//! let lcs = DiscreteLcs::new(&Model::two_mass(None), dt);
//! let basic = ObserverKind::Passivity;
//! for objective in [Objective::Feasibility, Objective::SmallGains, Objective::Robust] {
//!     let d = design::design(&lcs, basic, &DesignOptions { objective, ..DesignOptions::default() })?;
//!     assert!(d.certified(), "{objective:?}: {:?}", d.note);
//!     let g = d.gains.as_ref().unwrap();
//!     assert!(certified_by_hand(&lcs, g, &g.p), "{objective:?}");
//!     assert!(analysis::certify(&lcs, basic, g).holds);
//! }
//!
//! // Kalman gains for the noise levels of `DesignOptions::noise`; their
//! // free-flight error map A − L1 G is stable by construction.
//! let opts = DesignOptions { objective: Objective::Kalman, ..DesignOptions::default() };
//! let g = design::design(&lcs, basic, &opts)?.gains.unwrap();
//! let a_err = &lcs.a - &g.l1 * &lcs.g;
//! assert!(a_err.complex_eigenvalues().iter().all(|z| z.norm() < 1.0));
//! let fixed = certify_fixed_gains(&lcs, basic, &g, design::DEFAULT_MU)?;
//! assert_eq!(fixed.outcome, Outcome::Feasible);
//! assert!(certified_by_hand(&lcs, &Gains { mu: design::DEFAULT_MU, ..g }, fixed.p.as_ref().unwrap()));
//!
//! // §6.5 case II, y = q1.
//! let y_q1 = Model::two_mass(Some(DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0])));
//! let lcs_q1 = DiscreteLcs::new(&y_q1, dt);
//! assert_eq!(design::design(&lcs_q1, basic, &DesignOptions::default())?.outcome, Outcome::Infeasible);
//! let ext = ObserverKind::ExtendedPassivity;
//! assert!(design::design(&lcs_q1, ext, &DesignOptions::default())?.certified());
//!
//! // An observer with gains designed on the spot, on a same-model plant
//! // from a wrong initial estimate.
//! let model = Model::two_mass(None);
//! let mut obs = design::build_observer(&model, &ObserverConfig::new(&model, basic, dt))?;
//! assert_eq!((obs.certified(), obs.estimate_offset()), (Some(true), 1));
//! let mut plant = PaoliSchatzman::new(&model, dt)?;
//! plant.set_state(&[0.0, -0.01], &[0.5, 1.0])?;
//! let mut err = f64::NAN;
//! for k in 0..2000 {
//!     let f = [10.0 * (2.0 * std::f64::consts::PI * 5.0 * k as f64 * dt).sin()];
//!     let (q, contact) = (plant.q().to_vec(), [plant.contact(0)]);
//!     obs.step(&Sample { y: &q, f: &f, contact: &contact })?;
//!     plant.step(&f)?; // the estimate is for t_{k+1} (offset +1)
//!     // u_hat is u(t_k) by (E1); the scheme state it comes from is scheme_u_hat.
//!     err = obs.q_hat().iter().chain(obs.scheme_u_hat()).zip(plant.q().iter().chain(plant.u())).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
//! }
//! assert!(err < 1e-9, "error after 4 s: {err:e}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![deny(missing_docs)]

pub mod blas;
pub mod defaults;
mod error;
mod fixed;
mod limits;
mod lmi;
pub mod report;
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
