//! The FMI 3.0 Co-Simulation glue: a thin adapter over the same
//! `Instance` the FMI 2.0 glue drives (parameters, engine, step rules,
//! FMU state, logging). What is FMI 3.0's own lives here: the array
//! variables (each element one FMI 2.0 scalar of the instance, by the
//! [`Layout3`] of impactobs-model-description), the state table
//! (`boundary`), early return of the plant at an impact, and the C types
//! (`ffi`). The exported functions are in `exports`.
//!
//! The instantiationToken is the FMI 2.0 GUID of the same FMU kind and
//! resources: it ties the modelDescription.xml to the binary and the
//! resources, which both archives share.

mod boundary;
pub mod exports;
pub mod ffi;

use crate::boundary::{Failure, R};
use crate::instance::Instance;
use crate::log::Category;
use ffi::*;
use impactobs_model_description::layout3::{Content, Layout3, Type3};

/// One FMI 3.0 instance: the shared instance and its array view.
pub struct Instance3 {
    inst: Instance,
    layout: Layout3,
    /// The FMI 2.0 value references of one set call (capacity for every
    /// scalar, so sets do not allocate).
    scalars: Vec<u32>,
}

impl Instance3 {
    fn new(inst: Instance) -> Instance3 {
        let layout = Layout3::new(&inst.layout);
        let scalars = Vec::with_capacity(layout.scalars());
        Instance3 { inst, layout, scalars }
    }

    /// The variables behind `vrs`, checked to be of type `ty`, and the
    /// number of values they hold (must be `n_values`).
    fn check_vrs(&self, vrs: &[u32], ty: Type3, n_values: usize) -> R {
        let mut total = 0;
        for &vr in vrs {
            let v = self.layout.get(vr).ok_or_else(|| {
                Failure::Refused(format!(
                    "unknown value reference {} ({} has value references 0..{})",
                    vr,
                    self.inst.kind.model_identifier(),
                    self.layout.variables.len()
                ))
            })?;
            if v.ty != ty {
                return Err(Failure::Refused(format!("value reference {} (`{}`) is of type {}, not {}", vr, v.name, v.ty.tag(), ty.tag())));
            }
            total += v.len();
        }
        if total != n_values {
            return Err(Failure::Refused(format!(
                "the {} value reference(s) hold {} value(s) (arrays count all their elements), but nValues = {}",
                vrs.len(),
                total,
                n_values
            )));
        }
        Ok(())
    }

    /// Values of `vrs` (of type `ty`), row-major, into `out`; all checked first.
    fn get(&mut self, vrs: &[u32], ty: Type3, n_values: usize, out: &mut dyn FnMut(usize, f64)) -> R {
        self.check_vrs(vrs, ty, n_values)?;
        let mut pos = 0;
        for &vr in vrs {
            let v = &self.layout.variables[vr as usize];
            match &v.content {
                Content::Time => out(pos, self.inst.time()),
                Content::Structural(n) => out(pos, *n as f64),
                Content::Scalars(el) => {
                    let scalar = ty.scalar().expect("arrays have an FMI 2.0 type");
                    self.inst.get(el, scalar, &mut |i, x| out(pos + i, x))?;
                }
            }
            pos += v.len();
        }
        Ok(())
    }

    /// Sets `vrs` (of type `ty`) from `vals`; all-or-nothing: every value is
    /// checked (by the shared instance) before any is applied.
    fn set(&mut self, vrs: &[u32], ty: Type3, n_values: usize, vals: &dyn Fn(usize) -> f64) -> R {
        self.check_vrs(vrs, ty, n_values)?;
        self.scalars.clear();
        for &vr in vrs {
            let v = &self.layout.variables[vr as usize];
            match &v.content {
                Content::Time => return Err(Failure::Refused("`time` is the independent variable and cannot be set".into())),
                Content::Structural(n) => {
                    return Err(Failure::Refused(format!(
                        "`{}` is a structural parameter fixed by the model in resources/model.toml ({} = {}); \
                         to change the sizes write a new FMU: `impactobs fmu --model FILE --fmi-version 3`",
                        v.name, v.name, n
                    )))
                }
                Content::Scalars(el) => self.scalars.extend_from_slice(el),
            }
        }
        let scalar = ty.scalar().expect("arrays have an FMI 2.0 type");
        self.inst.set(&self.scalars, scalar, vals)
    }

    /// fmi3DoStep: the shared doStep, then whether it returned early (the
    /// plant stops at an impact when the importer allowed early return).
    /// Returns (earlyReturn, lastSuccessfulTime).
    fn do_step(&mut self, t: f64, h: f64) -> R<(bool, f64)> {
        self.inst.do_step(t, h)?;
        let now = self.inst.time();
        // A completed step ends within a quarter internal step of t + h
        // (the step rules' tolerance); an early one at least one step short.
        let early = t + h - now > 0.5 * self.inst.unit();
        if early && self.inst.log.enabled(Category::Events) {
            self.inst.log.log(fmi3OK, Category::Events, &format!("impact: doStep returns early at t = {} (asked for {})", impactobs_core::num_exact(now), impactobs_core::num_exact(t + h)));
        }
        Ok((early, now))
    }
}

impl crate::Entry for Instance3 {
    type Version = boundary::Fmi3;
    const FREE_INSTANCE: &'static str = "fmi3FreeInstance";
    fn instance(&mut self) -> &mut Instance {
        &mut self.inst
    }
    /// Not checked for FMI 3.0 (the FMI 2.0 glue's tag check is not used here).
    unsafe fn is_live(_: *const Instance3) -> bool {
        true
    }
}

/// fmi3InstantiateCoSimulation's resourcePath (a directory path) as the
/// file: URI the shared instance reads its resources from.
fn resource_uri(path: &str) -> String {
    use percent_encoding::{utf8_percent_encode, AsciiSet, CONTROLS};
    // Only what the URI decoder would misread ('%') or what is not a URI
    // character needs escaping.
    const SET: &AsciiSet = &CONTROLS.add(b'%').add(b' ').add(b'#').add(b'?');
    format!("file://{}", utf8_percent_encode(path, SET))
}

