//! Identification of a model from recorded runs (the seed's §7.2): the
//! template's free stiffness, damping, force-input entries and friction
//! coefficients by equation-error least squares in weak form on the
//! contact-free, slipping stretches (`linear.rs`, kernels in `weak.rs`),
//! refined by output error on contact-free segments simulated with
//! Paoli–Schatzman (`refine.rs`) when the force is clean enough not to
//! bias it; restitution per impact by output error through each contact
//! and as a constant (`impact.rs`, `restitution.rs`, Fig. 7.5); `lsq.rs`
//! hands the output-error problems to the levenberg-marquardt crate;
//! `data.rs` reads runs, `spec.rs` the template's free groups, `fit.rs`
//! puts the stages together. Method and limits: docs/identify.md.
//!
//! # Example
//!
//! A 4 s run of a mass on a spring hitting a stop (k = 2000 N/m,
//! d = 0.8 N s/m, ε = 0.3), positions only, with the force it was driven
//! by; the template starts far off and gets the values back:
//!
//! ```
//! use impactobs_core::identify::{identify, FreeGroups, IdentifyOptions, Recording};
//! use impactobs_core::paoli_schatzman::PaoliSchatzman;
//! use impactobs_core::Model;
//!
//! let truth = Model::from_toml_str(
//!     r#"
//!     name = "rig"
//!     [system]
//!     mass = [[0.5]]
//!     damping = [[0.8]]
//!     stiffness = [[2000.0]]
//!     force_input = [[1.0]]
//!     [[constraint]]
//!     w = [-1.0]
//!     offset = 0.002
//!     restitution = 0.3
//!     [measurement]
//!     output = [[1.0, 0.0]]
//!     "#,
//! )?;
//! let dt = 1e-4;
//! let mut plant = PaoliSchatzman::new(&truth, dt)?;
//! let (mut t, mut q) = (Vec::new(), Vec::new());
//! for k in 0..40_000 {
//!     t.push(k as f64 * dt);
//!     q.push(plant.q()[0]);
//!     plant.step(&[8.0 * (2.0 * std::f64::consts::PI * 6.0 * k as f64 * dt).sin()])?;
//! }
//! let header = ["t".to_string(), "q1".to_string()];
//! let mut run = Recording::from_columns("rig run", &header, vec![t, q], &truth)?;
//! run.set_force(&[0.0], Some((8.0, 6.0))); // 8 N at 6 Hz on input 1
//!
//! let mut template = truth.clone();
//! template.stiffness[(0, 0)] = 1500.0;
//! template.damping[(0, 0)] = 2.0;
//! template.constraints[0].restitution = 0.8;
//! let id = identify(&template, &FreeGroups::default(), &[run], &IdentifyOptions::default())?;
//! let fitted = id.model.ok_or("a parameter is undetermined")?;
//! assert!((fitted.stiffness[(0, 0)] / 2000.0 - 1.0).abs() < 1e-3);
//! assert!((fitted.damping[(0, 0)] / 0.8 - 1.0).abs() < 1e-2);
//! assert!((fitted.constraints[0].restitution - 0.3).abs() < 5e-3);
//! assert!(id.impacts_used[0] > 20);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod data;
mod fit;
mod impact;
mod linear;
mod lsq;
mod refine;
mod restitution;
mod spec;
mod weak;

pub use data::{position_map, Recording, RUN_FILE_MAX_BYTES};
pub use fit::{identify, Identification, IdentifyOptions};
pub use linear::{Estimate, LinearFit, LinearOptions};
pub use refine::{RefineOptions, Refinement};
pub use restitution::{Impact, RestitutionOptions};
pub use spec::{read_template, FreeGroups, Param, GROUPS};
pub use weak::Kernel;
