//! One FMU instance: the FMI 2.0 Co-Simulation state machine, variable
//! access by value reference, doStep with the internal step rules, reset
//! and FMU state. Everything an instance needs lives in it (no globals).
//! Which function may run in which state is not decided here but in
//! crate::boundary's table, checked before any of these methods runs.
//!
//! Private children: `variables` (get/set by value reference, outputs),
//! `life_cycle` (setup, initialization, doStep and its internal step rules,
//! terminate, reset), `snapshots` (fmi2FMUstate: snapshot and restore).

mod life_cycle;
mod snapshots;
mod variables;

use crate::boundary::Mode;
use crate::engine::Engine;
use crate::ffi::*;
use crate::log::{Category, Logger};
use impactobs_core::Model;
use impactobs_model_description::layout::{FmuKind, Layout, Parameters, Role};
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

pub struct Instance {
    /// [`INSTANCE_TAG`] while alive; cleared when dropped, so a component
    /// freed twice or used after fmi2FreeInstance is recognised (issue 22
    /// item 20) instead of freed again.
    tag: u64,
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
    /// Plant: doStep returns early at an impact (FMI 3.0 earlyReturnAllowed;
    /// always false for FMI 2.0). Kept by reset, like the logger.
    pub early_return: bool,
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

/// [`Instance`]'s tag while it is alive.
const INSTANCE_TAG: u64 = 0x696d_7061_6374_6f62; // "impactob"

impl Drop for Instance {
    fn drop(&mut self) {
        // Volatile: the store must survive although the memory is freed next.
        // SAFETY: `self.tag` is a valid, aligned u64 of a live value.
        unsafe { std::ptr::write_volatile(&mut self.tag, 0) };
    }
}

impl Instance {
    /// Whether `p` points at a live instance (its tag is set). Reads the
    /// tag of a freed instance from memory the allocator keeps mapped (a
    /// small block): a best effort for one load per call, as the FMI
    /// standard leaves such calls undefined.
    ///
    /// # Safety
    /// `p` is non-NULL and came from `Box::into_raw` of an instance, freed or not.
    pub unsafe fn is_live(p: *const Instance) -> bool {
        std::ptr::read_volatile(std::ptr::addr_of!((*p).tag)) == INSTANCE_TAG
    }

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
            tag: INSTANCE_TAG,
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
            early_return: false,
        };
        inst.initial_outputs();
        Ok(inst)
    }

    /// Length of one internal step: h (plant) or dt (observer).
    pub(super) fn unit(&self) -> f64 {
        match self.kind {
            FmuKind::Plant => self.params.h,
            FmuKind::Observer => self.params.dt,
        }
    }

    pub fn time(&self) -> f64 {
        self.start_time + self.steps as f64 * self.unit()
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
    pub fn debug_calls(&self) -> bool {
        self.log.enabled(Category::Calls)
    }
}

