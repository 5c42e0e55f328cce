//! impactobs-core: the mathematics of state estimation for mechanical
//! systems with impacts, after the seed monograph (equation numbers are
//! the seed's). Models, time-stepping, LCP, observers, certificates and
//! performance measures; the CLI, FMU and LCM crates are adapters over it.
//! The LMI gain synthesis lives in `impactobs-design`.
//!
//! Entry points, each with an example in its module: [`Model`] (read and
//! validate a model file; below), [`paoli_schatzman`] and [`moreau`]
//! (time-stepping; below), [`lcp`] (the LCP solver), [`observer`] (build
//! and step an observer), [`analysis`] (observability and certificates),
//! [`identify`] (parameters from recorded runs).
//!
//! # Example: load a model, simulate it, check the contact law
//!
//! The chapter-7 oscillator as shipped (the same text a `--model` file
//! holds), driven into its stop for 1 s at Δt = 0.1 ms. Every step must
//! satisfy the complementarity of (6.5), 0 ≤ ζ_k ⟂ P_k ≥ 0 with
//! ζ_k = g(q_{k+1}) + ε g(q_{k−1}), and Coulomb's bound |P_T| ≤ μNΔt:
//!
//! ```
//! use impactobs_core::model::THESIS_OSCILLATOR_TOML;
//! use impactobs_core::paoli_schatzman::PaoliSchatzman;
//! use impactobs_core::Model;
//!
//! let model = Model::from_toml_str(THESIS_OSCILLATOR_TOML)?;
//! assert_eq!((model.dof(), model.num_constraints(), model.num_inputs(), model.num_outputs()), (2, 1, 1, 2));
//!
//! // A bad file is refused with the field and line named.
//! let bad = THESIS_OSCILLATOR_TOML.replace("restitution = 0.056", "restitution = 1.5");
//! let err = Model::from_toml_str(&bad).unwrap_err().to_string();
//! assert!(err.contains("`constraint[1].restitution` (line 17)"), "{err}");
//!
//! let dt = 1e-4;
//! let mut ps = PaoliSchatzman::new(&model, dt)?;
//! ps.set_state(&[1.88e-3, -4.19e-3], &[0.26, 0.87])?; // the §7.5 kick
//! let eps = model.constraints[0].restitution;
//! let bounds: Vec<f64> = model.friction.iter().map(|c| c.max_force() * dt).collect();
//! let (mut g_prev, mut steps_with_percussion) = ([0.0], 0);
//! for k in 0..10_000 {
//!     let t = k as f64 * dt;
//!     model.gaps_into(ps.q_prev(), &mut g_prev); // g(q_{k−1})
//!     ps.step(&[25.0 * (17.0 * std::f64::consts::PI * t).sin()])?;
//!     let (zeta, p) = (ps.gaps()[0] + eps * g_prev[0], ps.percussion()[0]);
//!     assert!(zeta >= -1e-15 && p >= 0.0, "step {k}: ζ = {zeta:e}, P = {p:e}");
//!     if p > 0.0 {
//!         assert!(zeta.abs() <= 1e-15, "step {k}: P = {p:e} with ζ = {zeta:e}");
//!         steps_with_percussion += 1;
//!     }
//!     for (pt, bound) in ps.friction_percussion().iter().zip(&bounds) {
//!         assert!(pt.abs() <= bound * (1.0 + 1e-12));
//!     }
//! }
//! assert!(steps_with_percussion > 100, "the run must reach the stop");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![deny(missing_docs)]

pub mod gains;
pub mod linalg;
pub mod model;
pub mod lcs;
pub mod lcp;
pub mod contact;
pub mod excitation;
pub mod paoli_schatzman;
pub mod moreau;
pub mod stepper;
pub mod transforms;
pub mod observer;
pub mod analysis;
pub mod kalman;
pub mod metrics;
pub mod decimate;
pub mod experiment;
pub mod identify;

pub use model::{num, num_exact, Constraint, FrictionContact, Model, ModelError};
pub use lcs::DiscreteLcs;
