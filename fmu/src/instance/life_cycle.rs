//! The life cycle: setupExperiment, initialization, doStep with the
//! internal step rules, terminate and reset.
//!
//! Internal step rules (documented in fmu/README.md): time is kept as a
//! step count (T_k = t_start + k·u, u = h or dt), so it never drifts; a
//! doStep(t, H) must start at T_k and end at a grid point T_{k+N}, each to
//! [`TIME_RTOL`]·|T| + [`STEP_RTOL`]·u, and then runs N internal steps on
//! the inputs held (N = 0: a residual step, no-op; N <= [`MAX_SUBSTEPS`]).

use super::Instance;
use crate::boundary::{Failure, Mode, R};
use crate::engine::{Engine, ObserverEngine, PlantEngine};
use crate::ffi::{fmi2OK, fmi2Warning};
use crate::log::Category;
use impactobs_core::{num, num_exact};
use impactobs_core::observer::Sample;
use impactobs_model_description::layout::FmuKind;

/// Tolerance of time points: t and t + h of a doStep must be within
/// TIME_RTOL·|T| + STEP_RTOL·unit of the FMU's grid point T (capped at a
/// quarter step). Importers that add their step to their time drift by
/// about k·ε·T after k steps; 1e-9 leaves room for ~1e7 steps.
const TIME_RTOL: f64 = 1e-9;
const STEP_RTOL: f64 = 1e-6;
/// At most this many internal steps in one doStep: a doStep cannot be
/// cancelled, so its length is bounded (~0.6 s of work for the plant,
/// 0.4-2.6 s for the observers; fmu/README.md).
pub const MAX_SUBSTEPS: u64 = 1_000_000;

impl Instance {
    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> R {
        if !start.is_finite() {
            return Err(Failure::Refused(format!("startTime {} is not finite", num(start))));
        }
        if let Some(s) = stop {
            if !(s.is_finite() && s >= start) {
                return Err(Failure::Refused(format!("stopTime {} must be finite and >= startTime {}", num(s), num(start))));
            }
        }
        self.start_time = start;
        self.stop_time = stop;
        Ok(())
    }

    pub fn enter_initialization_mode(&mut self) -> R {
        self.mode = Mode::InitializationMode;
        self.initial_outputs();
        Ok(())
    }

    /// Builds the engine for the current parameters.
    pub(super) fn build_engine(&self) -> Result<Engine, String> {
        self.params.model.validate().map_err(|e| format!("invalid model parameters: {}", e))?;
        Ok(match self.kind {
            FmuKind::Plant => Engine::Plant(Box::new(PlantEngine::new(&self.params)?)),
            FmuKind::Observer => Engine::Observer(ObserverEngine::new(&self.params, &self.gains_file)?),
        })
    }

    /// Validates the parameters and builds the engine. On failure the
    /// instance stays in initialization mode, so parameters can be fixed.
    pub fn exit_initialization_mode(&mut self) -> R {
        let engine = match self.build_engine() {
            Ok(e) => e,
            Err(e) => {
                self.init_failed = true;
                return Err(Failure::Refused(format!("initialisation failed: {}", e)));
            }
        };
        self.init_failed = false;
        if let Engine::Observer(o) = &engine {
            self.log.log(fmi2OK, Category::Events, &o.status_line());
        }
        self.engine = Some(engine);
        self.engine_params = self.param_bits();
        self.steps = 0;
        self.samples = 0;
        self.perc.fill(0.0);
        self.contact.fill(false);
        self.engine_outputs();
        self.mode = Mode::StepComplete;
        Ok(())
    }

    /// After a failed initialisation and in the error state fmi2Terminate
    /// is accepted and changes nothing: importers call it on their
    /// clean-up path before fmi2FreeInstance.
    pub fn terminate(&mut self) -> R {
        match self.mode {
            Mode::Error => return Ok(()),
            Mode::InitializationMode if self.init_failed => return Ok(()),
            Mode::InitializationMode => {
                return Err(Failure::Refused(
                    "fmi2Terminate is not allowed in state `initialization mode` (allowed in: step complete, error; \
                     in initialization mode only after a failed fmi2ExitInitializationMode, as a no-op)"
                        .into(),
                ))
            }
            _ => {}
        }
        self.mode = Mode::Terminated;
        Ok(())
    }

    /// fmi2Reset: back to the state right after fmi2Instantiate (default
    /// parameters and inputs); debug-logging settings are kept.
    pub fn reset(&mut self) -> R {
        self.params = self.base.clone();
        self.io.copy_from_slice(&self.io_start);
        self.engine = None;
        self.engine_params.clear();
        self.start_time = 0.0;
        self.stop_time = None;
        self.steps = 0;
        self.samples = 0;
        self.warned_residual = false;
        self.warned_multi = false;
        self.init_failed = false;
        self.mode = Mode::Instantiated;
        self.initial_outputs();
        Ok(())
    }

    /// Tolerance of a time point near `t` (see [`TIME_RTOL`]).
    fn time_tol(&self, t: f64) -> f64 {
        let unit = self.unit();
        (TIME_RTOL * t.abs() + STEP_RTOL * unit).min(0.25 * unit)
    }

    /// The number of internal steps a doStep(t, h) asks for, by the rules
    /// of fmu/README.md ("Internal step rules"): `t` must be the FMU's own
    /// time T_k and `t + h` a grid point T_{k+N}, each to within
    /// [`time_tol`](Self::time_tol). N = 0 is a residual step (no-op).
    fn substeps(&self, t: f64, h: f64) -> R<u64> {
        let unit = self.unit();
        let now = self.time();
        if !(h > 0.0 && h.is_finite()) {
            return Err(Failure::Refused(format!("communicationStepSize must be positive and finite, got {}", num(h))));
        }
        if !t.is_finite() || (t - now).abs() > self.time_tol(now) {
            return Err(Failure::Refused(format!(
                "currentCommunicationPoint {} does not match the FMU time {} (steps must follow each other without gaps)",
                num_exact(t),
                num_exact(now)
            )));
        }
        let ratio = (t + h - now) / unit;
        let n = ratio.round().max(0.0);
        if n > MAX_SUBSTEPS as f64 {
            return Err(Failure::Refused(format!(
                "communicationStepSize {} is {} internal steps of {}; at most {} are allowed in one doStep \
                 (a doStep cannot be cancelled, so its length is bounded): split it into steps of at most {} s",
                num(h),
                if n.is_finite() { num(n) } else { "more than 1e308".into() },
                num(unit),
                num(MAX_SUBSTEPS as f64),
                num(MAX_SUBSTEPS as f64 * unit)
            )));
        }
        let end = self.start_time + (self.steps as f64 + n) * unit;
        if (t + h - end).abs() > self.time_tol(end) {
            let what = match self.kind {
                FmuKind::Plant => "the internal step h",
                FmuKind::Observer => "the observer step dt",
            };
            return Err(Failure::Refused(format!(
                "communicationStepSize {} is not a whole multiple of {} = {} (it is {} of them); \
                 use a multiple of it (or set that parameter before initialisation)",
                num_exact(h),
                what,
                num_exact(unit),
                num_exact(h / unit)
            )));
        }
        if let Some(stop) = self.stop_time {
            if end > stop + self.time_tol(stop) {
                return Err(Failure::Refused(format!("the step to t = {} would pass stopTime = {}", num(end), num(stop))));
            }
        }
        Ok(n as u64)
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> R {
        let n = self.substeps(t, h)?;
        let now = self.time();
        if n == 0 {
            // An importer clipping its last step to stopTime, or drift of
            // its time by addition: nothing to compute, outputs unchanged.
            if !self.warned_residual {
                self.warned_residual = true;
                self.log.status(
                    fmi2Warning,
                    &format!(
                        "fmi2DoStep: step of {} s at t = {} is far shorter than one internal step ({} s): \
                         taken as a no-op, outputs unchanged (further such steps are logged under logEvents only)",
                        num(h),
                        num(t),
                        num(self.unit())
                    ),
                );
            } else if self.log.enabled(Category::Events) {
                self.log.log(fmi2OK, Category::Events, &format!("residual step of {} s at t = {}: no-op", num(h), num(t)));
            }
            return Ok(());
        }
        let b = self.blocks.clone();
        match self.engine.as_mut() {
            Some(Engine::Plant(e)) => {
                match e.step(&self.io[b.f.clone()], n, &mut self.perc, &mut self.contact, &self.log, now, self.early_return) {
                    // Fewer than n only with early return (FMI 3.0) at an impact.
                    Ok(done) => self.steps += done,
                    Err((done, fail)) => {
                        self.steps += done;
                        return Err(match fail {
                            Failure::Refused(m) if done == 0 => Failure::Refused(m),
                            Failure::Refused(m) | Failure::Failed(m) => {
                                Failure::Failed(format!("doStep at t = {} failed after {} of {} internal steps: {}", num(now), done, n, m))
                            }
                        });
                    }
                }
            }
            Some(Engine::Observer(e)) => {
                if n > 1 && !self.warned_multi {
                    self.warned_multi = true;
                    self.log.status(
                        fmi2Warning,
                        &format!(
                            "fmi2DoStep: communicationStepSize {} is {} observer steps of dt = {}: each such doStep runs \
                             that many observer steps on the inputs held over the step (y, f and the contact flags \
                             as set at its start); logged once",
                            num(h),
                            n,
                            num(self.params.dt)
                        ),
                    );
                }
                for (c, x) in self.contact.iter_mut().zip(&self.io[b.contact.clone()]) {
                    *c = *x != 0.0;
                }
                let sample = Sample { y: &self.io[b.y.clone()], f: &self.io[b.f.clone()], contact: &self.contact };
                for k in 0..n {
                    let tk = now + k as f64 * self.params.dt;
                    let resets = e.resets();
                    e.step(&sample).map_err(|f| match f {
                        Failure::Refused(m) if k == 0 => Failure::Refused(m),
                        Failure::Refused(m) | Failure::Failed(m) => Failure::Failed(format!("observer step at t = {} failed: {}", num(tk), m)),
                    })?;
                    if e.resets() > resets {
                        let msg = format!("observer diverged at t = {}: restarted by the divergence guard ({} restarts so far)", tk, e.resets());
                        self.log.log(fmi2Warning, Category::StatusWarning, &msg);
                    }
                    self.steps += 1;
                    self.samples += 1;
                }
            }
            None => return Err(Failure::Failed("internal: no engine in step-complete state".into())),
        }
        if self.kind == FmuKind::Plant {
            self.samples += 1;
        }
        self.engine_outputs();
        Ok(())
    }
}
