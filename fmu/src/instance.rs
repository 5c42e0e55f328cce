//! One FMU instance: the FMI 2.0 Co-Simulation state machine, variable
//! access by value reference, doStep with the internal step rules, reset
//! and FMU state. Everything an instance needs lives in it (no globals).
//!
//! Internal step rules (documented in fmu/README.md): time is kept as a
//! step count (T_k = t_start + k·u, u = h or dt), so it never drifts; a
//! doStep(t, H) must start at T_k and end at a grid point T_{k+N}, each to
//! [`TIME_RTOL`]·|T| + [`STEP_RTOL`]·u, and then runs N internal steps on
//! the inputs held (N = 0: a residual step, no-op; N <= [`MAX_SUBSTEPS`]).

pub use crate::boundary::{Failure, Mode, R};
use crate::engine::{Engine, ObserverEngine, PlantEngine};
use crate::ffi::*;
use crate::log::{Category, Logger};
use impactobs_core::observer::Sample;
use impactobs_core::Model;
use impactobs_model_description::layout::{Causality, FmuKind, Layout, Param, Parameters, Role, VarType};
use impactobs_model_description::{guid, GainsFile, GAINS_RESOURCE, MODEL_RESOURCE};
use std::ops::Range;
use std::path::PathBuf;

/// Value-reference ranges of the input and output blocks.
#[derive(Clone, Debug, Default)]
struct Blocks {
    f: Range<usize>,
    y: Range<usize>,
    contact: Range<usize>,
    q: Range<usize>,
    u: Range<usize>,
    gap: Range<usize>,
    perc: Range<usize>,
    q_hat: Range<usize>,
    u_hat: Range<usize>,
    est_time: usize,
}

fn block(layout: &Layout, pred: impl Fn(&Role) -> bool) -> Range<usize> {
    let idx: Vec<usize> = layout.variables.iter().enumerate().filter(|(_, v)| pred(&v.role)).map(|(i, _)| i).collect();
    match (idx.first(), idx.last()) {
        (Some(&a), Some(&b)) => {
            debug_assert_eq!(b + 1 - a, idx.len(), "layout blocks are contiguous");
            a..b + 1
        }
        _ => 0..0,
    }
}

impl Blocks {
    fn new(layout: &Layout) -> Blocks {
        Blocks {
            f: block(layout, |r| matches!(r, Role::Force(_))),
            y: block(layout, |r| matches!(r, Role::Y(_))),
            contact: block(layout, |r| matches!(r, Role::Contact(_))),
            q: block(layout, |r| matches!(r, Role::Q(_))),
            u: block(layout, |r| matches!(r, Role::U(_))),
            gap: block(layout, |r| matches!(r, Role::Gap(_))),
            perc: block(layout, |r| matches!(r, Role::Percussion(_))),
            q_hat: block(layout, |r| matches!(r, Role::QHat(_))),
            u_hat: block(layout, |r| matches!(r, Role::UHat(_))),
            est_time: block(layout, |r| matches!(r, Role::EstimateTime)).start,
        }
    }
}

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

pub struct Instance {
    pub log: Logger,
    pub kind: FmuKind,
    pub mode: Mode,
    pub guid: String,
    pub layout: Layout,
    gains_file: GainsFile,
    base: Parameters,
    pub params: Parameters,
    /// Inputs and outputs by value reference (parameters live in `params`).
    io: Vec<f64>,
    io_start: Vec<f64>,
    blocks: Blocks,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    /// Internal steps (h or dt) since start_time.
    pub steps: u64,
    /// doStep calls completed (observer: samples processed).
    pub samples: u64,
    pub engine: Option<Engine>,
    /// Parameter values (bit patterns) the engine was built from.
    engine_params: Vec<u64>,
    perc: Vec<f64>,
    contact: Vec<bool>,
    /// The one-time warnings of the step rules were sent.
    warned_residual: bool,
    warned_multi: bool,
    /// The last fmi2ExitInitializationMode failed (fmi2Terminate is then
    /// accepted as a no-op, for importers' clean-up paths).
    init_failed: bool,
}

/// Path of a `file:` URI (fmi2Instantiate's fmuResourceLocation).
pub fn uri_to_path(uri: &str) -> Result<PathBuf, String> {
    let rest = uri
        .strip_prefix("file://")
        .map(|r| r.strip_prefix("localhost").unwrap_or(r))
        .or_else(|| uri.strip_prefix("file:"))
        .ok_or_else(|| format!("resource location `{}` is not a file: URI", uri))?;
    if !rest.starts_with('/') {
        return Err(format!("resource location `{}` is not an absolute file: URI", uri));
    }
    let decoded = percent_encoding::percent_decode_str(rest)
        .decode_utf8()
        .map_err(|_| format!("resource location `{}` is not valid UTF-8 after percent-decoding", uri))?;
    Ok(PathBuf::from(decoded.as_ref()))
}

impl Instance {
    /// fmi2Instantiate. Reads the resources, identifies the FMU by its GUID.
    pub fn new(name: &str, fmu_type: fmi2Type, fmu_guid: &str, resource_uri: Option<&str>, log: Logger) -> Result<Instance, String> {
        if name.is_empty() {
            return Err("instanceName must not be empty".into());
        }
        if fmu_type != fmi2CoSimulation {
            return Err(format!(
                "this FMU supports Co-Simulation only (fmuType = fmi2CoSimulation), got fmuType = {}",
                fmu_type
            ));
        }
        let uri = resource_uri.ok_or("fmuResourceLocation is NULL; the FMU needs its resources (model.toml)")?;
        let dir = uri_to_path(uri)?;
        let model_path = dir.join(MODEL_RESOURCE);
        let model_text = std::fs::read_to_string(&model_path)
            .map_err(|e| format!("cannot read {}: {} (fmuResourceLocation = {})", model_path.display(), e, uri))?;
        let gains_path = dir.join(GAINS_RESOURCE);
        let gains_text = match std::fs::read_to_string(&gains_path) {
            Ok(t) => Some(t),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(format!("cannot read {}: {}", gains_path.display(), e)),
        };
        let plant_guid = guid(FmuKind::Plant, &model_text, None);
        let observer_guid = gains_text.as_deref().map(|g| guid(FmuKind::Observer, &model_text, Some(g)));
        let kind = if fmu_guid == plant_guid && gains_text.is_none() {
            FmuKind::Plant
        } else if Some(fmu_guid) == observer_guid.as_deref() {
            FmuKind::Observer
        } else {
            return Err(format!(
                "GUID mismatch: the importer passed {} but this binary with the resources in {} is {}; \
                 the modelDescription.xml, binary and resources come from different builds: re-run `impactobs fmu`",
                fmu_guid,
                dir.display(),
                observer_guid.unwrap_or(plant_guid)
            ));
        };
        let model = Model::from_toml_str(&model_text).map_err(|e| format!("resources/{}: {}", MODEL_RESOURCE, e))?;
        let gains_file = match &gains_text {
            Some(t) => GainsFile::from_json(t)?,
            None => GainsFile::empty(impactobs_model_description::layout::DEFAULT_OBSERVER_DT, impactobs_core::observer::ObserverKind::Simulation, 0.0),
        };
        let base = Parameters::new(&model, &gains_file)?;
        let layout = Layout::new(kind, &base);
        let blocks = Blocks::new(&layout);
        let io_start: Vec<f64> = layout.variables.iter().map(|v| v.start.unwrap_or(0.0)).collect();
        let m = model.num_constraints();
        let mut inst = Instance {
            log,
            kind,
            mode: Mode::Instantiated,
            guid: fmu_guid.to_string(),
            layout,
            gains_file,
            params: base.clone(),
            base,
            io: io_start.clone(),
            io_start,
            blocks,
            start_time: 0.0,
            stop_time: None,
            steps: 0,
            samples: 0,
            engine: None,
            engine_params: Vec::new(),
            perc: vec![0.0; m],
            contact: vec![false; m],
            warned_residual: false,
            warned_multi: false,
            init_failed: false,
        };
        inst.initial_outputs();
        Ok(inst)
    }

    /// Length of one internal step: h (plant) or dt (observer).
    fn unit(&self) -> f64 {
        match self.kind {
            FmuKind::Plant => self.params.h,
            FmuKind::Observer => self.params.dt,
        }
    }

    pub fn time(&self) -> f64 {
        self.start_time + self.steps as f64 * self.unit()
    }

    /// Outputs before the first step: the initial state / initial estimate.
    fn initial_outputs(&mut self) {
        let p = &self.params;
        let b = &self.blocks;
        match self.kind {
            FmuKind::Plant => {
                self.io[b.q.clone()].copy_from_slice(&p.q0);
                self.io[b.u.clone()].copy_from_slice(&p.u0);
                let mut g = vec![0.0; b.gap.len()];
                p.model.gaps_into(&p.q0, &mut g);
                self.io[b.gap.clone()].copy_from_slice(&g);
                self.io[b.perc.clone()].fill(0.0);
                self.io[b.contact.clone()].fill(0.0);
            }
            FmuKind::Observer => {
                self.io[b.q_hat.clone()].copy_from_slice(&p.q0_hat);
                self.io[b.u_hat.clone()].copy_from_slice(&p.u0_hat);
                self.io[b.est_time] = self.start_time;
            }
        }
    }

    /// Outputs from the engine after initialisation or a step.
    fn engine_outputs(&mut self) {
        let b = &self.blocks;
        match &self.engine {
            Some(Engine::Plant(e)) => {
                self.io[b.q.clone()].copy_from_slice(e.q());
                self.io[b.u.clone()].copy_from_slice(e.u());
                self.io[b.gap.clone()].copy_from_slice(e.gaps());
                self.io[b.perc.clone()].copy_from_slice(&self.perc);
                for (x, &c) in self.io[b.contact.clone()].iter_mut().zip(&self.contact) {
                    *x = c as u8 as f64;
                }
            }
            Some(Engine::Observer(e)) => {
                self.io[b.q_hat.clone()].copy_from_slice(e.q_hat());
                self.io[b.u_hat.clone()].copy_from_slice(e.u_hat());
                let index = if self.samples == 0 { 0 } else { (self.samples as i64 - 1 + e.offset() as i64).max(0) };
                self.io[b.est_time] = self.start_time + index as f64 * self.params.dt;
            }
            None => {}
        }
    }

    fn variable(&self, vr: fmi2ValueReference, ty: VarType) -> R<&impactobs_model_description::Variable> {
        let v = self.layout.get(vr).ok_or_else(|| {
            Failure::Refused(format!("unknown value reference {} ({} has value references 0..{})", vr, self.kind.model_identifier(), self.layout.variables.len()))
        })?;
        if v.ty != ty {
            return Err(Failure::Refused(format!("value reference {} (`{}`) is of type {:?}, not {:?}", vr, v.name, v.ty, ty)));
        }
        Ok(v)
    }

    fn value(&self, vr: fmi2ValueReference, ty: VarType) -> R<f64> {
        let v = self.variable(vr, ty)?;
        Ok(match v.role {
            Role::Param(p) => self.params.get(p),
            _ => self.io[vr as usize],
        })
    }

    pub fn get(&mut self, vrs: &[fmi2ValueReference], ty: VarType, out: &mut dyn FnMut(usize, f64)) -> R {
        if self.mode == Mode::InitializationMode {
            self.initial_outputs();
        }
        // Check all first so a failing call writes nothing.
        for &vr in vrs {
            self.variable(vr, ty)?;
        }
        for (i, &vr) in vrs.iter().enumerate() {
            out(i, self.value(vr, ty)?);
        }
        Ok(())
    }

    /// Set values of type `ty`; all are checked before any is applied.
    pub fn set(&mut self, vrs: &[fmi2ValueReference], ty: VarType, vals: &dyn Fn(usize) -> f64) -> R {
        let before_init = matches!(self.mode, Mode::Instantiated | Mode::InitializationMode);
        for (i, &vr) in vrs.iter().enumerate() {
            let v = self.variable(vr, ty)?;
            let x = vals(i);
            match (v.causality, v.role) {
                (Causality::Output, _) => {
                    return Err(Failure::Refused(format!("`{}` (value reference {}) is an output and cannot be set", v.name, vr)))
                }
                (Causality::Parameter, Role::Param(p)) => {
                    if !before_init {
                        return Err(Failure::Refused(format!(
                            "`{}` is a fixed parameter: set it before fmi2ExitInitializationMode (or fmi2Reset first)",
                            v.name
                        )));
                    }
                    Parameters::check(p, x).map_err(|e| Failure::Refused(format!("`{}` = {} rejected: {}", v.name, x, e)))?;
                }
                _ => {
                    if !x.is_finite() {
                        return Err(Failure::Refused(format!("input `{}` = {} rejected: inputs must be finite numbers", v.name, x)));
                    }
                }
            }
        }
        for (i, &vr) in vrs.iter().enumerate() {
            let x = vals(i);
            match self.layout.variables[vr as usize].role {
                Role::Param(p) => self.params.set(p, x).map_err(Failure::Refused)?,
                _ => self.io[vr as usize] = x,
            }
        }
        Ok(())
    }

    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> R {
        if !start.is_finite() {
            return Err(Failure::Refused(format!("startTime {} is not finite", start)));
        }
        if let Some(s) = stop {
            if !(s.is_finite() && s >= start) {
                return Err(Failure::Refused(format!("stopTime {} must be finite and >= startTime {}", s, start)));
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

    fn param_bits(&self) -> Vec<u64> {
        self.layout
            .variables
            .iter()
            .filter_map(|v| match v.role {
                Role::Param(p) => Some(self.params.get(p).to_bits()),
                _ => None,
            })
            .collect()
    }

    /// Builds the engine for the current parameters.
    fn build_engine(&self) -> Result<Engine, String> {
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
            return Err(Failure::Refused(format!("communicationStepSize must be positive and finite, got {:e}", h)));
        }
        if !t.is_finite() || (t - now).abs() > self.time_tol(now) {
            return Err(Failure::Refused(format!(
                "currentCommunicationPoint {} does not match the FMU time {} (steps must follow each other without gaps)",
                t, now
            )));
        }
        let ratio = (t + h - now) / unit;
        let n = ratio.round().max(0.0);
        if n > MAX_SUBSTEPS as f64 {
            return Err(Failure::Refused(format!(
                "communicationStepSize {} is {:e} internal steps of {}; at most {:e} are allowed in one doStep \
                 (a doStep cannot be cancelled, so its length is bounded): split it into steps of at most {} s",
                h,
                n,
                unit,
                MAX_SUBSTEPS as f64,
                MAX_SUBSTEPS as f64 * unit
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
                h, what, unit, h / unit
            )));
        }
        if let Some(stop) = self.stop_time {
            if end > stop + self.time_tol(stop) {
                return Err(Failure::Refused(format!("the step to t = {} would pass stopTime = {}", end, stop)));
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
                        "fmi2DoStep: step of {:e} s at t = {} is far shorter than one internal step ({} s): \
                         taken as a no-op, outputs unchanged (further such steps are logged under logEvents only)",
                        h,
                        t,
                        self.unit()
                    ),
                );
            } else if self.log.enabled(Category::Events) {
                self.log.log(fmi2OK, Category::Events, &format!("residual step of {:e} s at t = {}: no-op", h, t));
            }
            return Ok(());
        }
        let b = self.blocks.clone();
        match self.engine.as_mut() {
            Some(Engine::Plant(e)) => {
                match e.step(&self.io[b.f.clone()], n, &mut self.perc, &mut self.contact, &self.log, now) {
                    Ok(_) => self.steps += n,
                    Err((done, fail)) => {
                        self.steps += done;
                        return Err(match fail {
                            Failure::Refused(m) if done == 0 => Failure::Refused(m),
                            Failure::Refused(m) | Failure::Failed(m) => {
                                Failure::Failed(format!("doStep at t = {} failed after {} of {} internal steps: {}", now, done, n, m))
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
                            h,
                            n,
                            self.params.dt
                        ),
                    );
                }
                for (c, x) in self.contact.iter_mut().zip(&self.io[b.contact.clone()]) {
                    *c = *x != 0.0;
                }
                let sample = Sample { y: &self.io[b.y.clone()], f: &self.io[b.f.clone()], contact: &self.contact };
                for k in 0..n {
                    let tk = now + k as f64 * self.params.dt;
                    e.step(&sample).map_err(|f| match f {
                        Failure::Refused(m) if k == 0 => Failure::Refused(m),
                        Failure::Refused(m) | Failure::Failed(m) => Failure::Failed(format!("observer step at t = {} failed: {}", tk, m)),
                    })?;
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

    // ------------------------------------------------------------ FMU state

    pub fn snapshot(&mut self) -> R<Snapshot> {
        let mut engine = None;
        match self.engine.as_mut() {
            Some(Engine::Plant(e)) => {
                let mut v = Vec::new();
                e.save(&mut v);
                engine = Some(v);
            }
            Some(Engine::Observer(e)) => {
                let mut v = Vec::new();
                e.save(&mut v);
                engine = Some(v);
            }
            None => {}
        }
        Ok(Snapshot {
            guid: self.guid.clone(),
            mode: self.mode,
            start_time: self.start_time,
            stop_time: self.stop_time,
            steps: self.steps,
            samples: self.samples,
            params: self.param_bits().into_iter().map(f64::from_bits).collect(),
            io: self.io.clone(),
            perc: self.perc.clone(),
            contact: self.contact.clone(),
            engine,
        })
    }

    /// Restores a snapshot; all-or-nothing.
    pub fn restore(&mut self, s: &Snapshot) -> R {
        s.check_fits(self).map_err(Failure::Refused)?;
        let mut params = self.params.clone();
        let mut pi = 0;
        for v in &self.layout.variables {
            if let Role::Param(p) = v.role {
                params.set(p, s.params[pi]).map_err(|e| Failure::Refused(format!("FMU state: parameter `{}`: {}", v.name, e)))?;
                pi += 1;
            }
        }
        let bits: Vec<u64> = s.params.iter().map(|x| x.to_bits()).collect();
        let old_params = std::mem::replace(&mut self.params, params);
        let mut engine = None;
        if let Some(bytes) = &s.engine {
            let reuse = self.engine.is_some() && self.engine_params == bits;
            let mut e = if reuse {
                self.engine.take().expect("checked")
            } else {
                match self.build_engine() {
                    Ok(e) => e,
                    Err(m) => {
                        self.params = old_params;
                        return Err(Failure::Refused(format!("FMU state: cannot rebuild the engine: {}", m)));
                    }
                }
            };
            let loaded = match &mut e {
                Engine::Plant(p) => p.load(bytes),
                Engine::Observer(o) => o.load(bytes),
            };
            if let Err(m) = loaded {
                if reuse {
                    // A failed load leaves the engine as it was (core guarantee).
                    self.engine = Some(e);
                }
                self.params = old_params;
                return Err(Failure::Refused(format!("FMU state: {}", m)));
            }
            engine = Some(e);
        }
        self.engine = engine;
        self.engine_params = if self.engine.is_some() { bits } else { Vec::new() };
        self.mode = s.mode;
        self.start_time = s.start_time;
        self.stop_time = s.stop_time;
        self.steps = s.steps;
        self.samples = s.samples;
        self.io.copy_from_slice(&s.io);
        self.perc.copy_from_slice(&s.perc);
        self.contact.copy_from_slice(&s.contact);
        Ok(())
    }

    pub fn last_successful_time(&self) -> f64 {
        self.time()
    }

    pub fn io_len(&self) -> usize {
        self.io.len()
    }
    pub fn constraints(&self) -> usize {
        self.perc.len()
    }
    pub fn num_params(&self) -> usize {
        self.layout.variables.iter().filter(|v| matches!(v.role, Role::Param(_))).count()
    }
    pub fn param_of(&self, vr: usize) -> Option<Param> {
        match self.layout.variables.get(vr)?.role {
            Role::Param(p) => Some(p),
            _ => None,
        }
    }
    pub fn debug_calls(&self) -> bool {
        self.log.enabled(Category::Calls)
    }
}

/// A complete, pointer-free copy of an instance's state (fmi2FMUstate).
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    pub guid: String,
    pub mode: Mode,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    pub steps: u64,
    pub samples: u64,
    /// Parameter values in layout order.
    pub params: Vec<f64>,
    pub io: Vec<f64>,
    pub perc: Vec<f64>,
    pub contact: Vec<bool>,
    pub engine: Option<Vec<u8>>,
}

impl Snapshot {
    fn check_fits(&self, inst: &Instance) -> Result<(), String> {
        if self.guid != inst.guid {
            return Err(format!("the FMU state belongs to an FMU with GUID {}, this one is {}", self.guid, inst.guid));
        }
        if self.params.len() != inst.num_params() || self.io.len() != inst.io_len() || self.perc.len() != inst.constraints() || self.contact.len() != inst.constraints() {
            return Err("the FMU state does not fit this FMU's variables".into());
        }
        if self.engine.is_some() != matches!(self.mode, Mode::StepComplete | Mode::Terminated) {
            return Err("the FMU state is inconsistent (engine data does not match its mode)".into());
        }
        Ok(())
    }
}
