//! One doStep allocates nothing, through the FMI 2.0 and the FMI 3.0
//! entry points alike: the plant (FMI 3.0 also with early return at
//! impacts) and every observer kind that initialises on the chapter-7
//! oscillator. The library is linked as an rlib, so the counting allocator
//! of this test sees every allocation the FMU code makes. FMI 3.0 array
//! get/set between steps is allocation-free too.

#[path = "../../core/tests/common_alloc/mod.rs"]
mod common_alloc;

use impactobs_core::observer::ObserverKind;
use impactobs_core::Model;
use impactobs_design::defaults::default_gains;
use impactobs_fmu::ffi::*;
use impactobs_fmu::*;
use impactobs_fmu::fmi3::exports::*;
use impactobs_model_description::bundle::fmu_texts;
use impactobs_model_description::layout::{FmuKind, Layout, Parameters};
use impactobs_model_description::{Layout3, GAINS_RESOURCE, MODEL_RESOURCE};
use std::ffi::CString;

struct Fixture {
    dir: std::path::PathBuf,
    guid: CString,
    layout: Layout,
}

impl Drop for Fixture {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Resources of `kind` for the oscillator, in a temporary directory.
fn fixture(kind: FmuKind) -> Fixture {
    let model = Model::thesis_oscillator();
    let gains = default_gains(&model, 1e-3, None);
    let toml = model.to_toml_string();
    let texts = fmu_texts(kind, &toml, &gains).unwrap();
    let dir = std::env::temp_dir().join(format!("impactobs-noalloc-{}-{:?}", std::process::id(), kind));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(MODEL_RESOURCE), &texts.model_toml).unwrap();
    if let Some(g) = &texts.gains_json {
        std::fs::write(dir.join(GAINS_RESOURCE), g).unwrap();
    }
    let layout = Layout::new(kind, &Parameters::new(&model, &gains).unwrap());
    Fixture { dir, guid: CString::new(texts.guid).unwrap(), layout }
}

fn vr(layout: &Layout, name: &str) -> u32 {
    layout.variables.iter().find(|v| v.name == name).unwrap_or_else(|| panic!("no {}", name)).vr
}

/// Allocations of 200 doSteps of 1 ms after 20 warm-up steps, FMI 2.0.
fn fmi2_allocations(fx: &Fixture, observer: Option<ObserverKind>) -> Option<usize> {
    let uri = CString::new(format!("file://{}", fx.dir.display())).unwrap();
    unsafe {
        let c = fmi2Instantiate(c"a".as_ptr(), fmi2CoSimulation, fx.guid.as_ptr(), uri.as_ptr(), std::ptr::null(), 0, 0);
        assert!(!c.is_null());
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), fmi2OK);
        if let Some(k) = observer {
            let r = vr(&fx.layout, "observer");
            assert_eq!(fmi2SetInteger(c, &r, 1, &(k as i32)), fmi2OK);
        } else {
            let r = vr(&fx.layout, "u0[2]");
            assert_eq!(fmi2SetReal(c, &r, 1, &0.87), fmi2OK);
        }
        assert_eq!(fmi2EnterInitializationMode(c), fmi2OK);
        if fmi2ExitInitializationMode(c) != fmi2OK {
            fmi2FreeInstance(c);
            return None;
        }
        let step = |k: usize| assert_eq!(fmi2DoStep(c, k as f64 * 1e-3, 1e-3, 1), fmi2OK);
        (0..20).for_each(step);
        let n = common_alloc::count(|| (20..220).for_each(step));
        // The counter sees the library's allocations: the first residual
        // step formats its one-time warning.
        let warned = common_alloc::count(|| assert_eq!(fmi2DoStep(c, 0.22, 1e-12, 1), fmi2OK));
        assert!(warned > 0);
        fmi2FreeInstance(c);
        Some(n)
    }
}

/// The same through FMI 3.0 (`early`: earlyReturnAllowed), with the array
/// inputs set and the outputs read between the steps, counted too.
fn fmi3_allocations(fx: &Fixture, observer: Option<ObserverKind>, early: bool) -> Option<(usize, usize)> {
    let l3 = Layout3::new(&fx.layout);
    let v3 = |n: &str| l3.by_name(n).unwrap().vr;
    let path = CString::new(format!("{}/", fx.dir.display())).unwrap();
    unsafe {
        let c = fmi3InstantiateCoSimulation(
            c"a".as_ptr(), fx.guid.as_ptr(), path.as_ptr(), false, false, false, early, std::ptr::null(), 0,
            std::ptr::null_mut(), None, None,
        );
        assert!(!c.is_null());
        if let Some(k) = observer {
            assert_eq!(fmi3SetInt32(c, &v3("observer"), 1, &(k as i32), 1), 0);
        } else {
            assert_eq!(fmi3SetFloat64(c, &v3("u0"), 1, [0.26, 0.87].as_ptr(), 2), 0);
        }
        assert_eq!(fmi3EnterInitializationMode(c, false, 0.0, 0.0, false, 0.0), 0);
        if fmi3ExitInitializationMode(c) != 0 {
            fmi3FreeInstance(c);
            return None;
        }
        let (mut ev, mut term, mut er, mut last) = (false, false, false, 0.0);
        let mut returns = 0;
        let mut step = |k: usize| {
            let end = (k + 1) as f64 * 1e-3;
            let mut t = k as f64 * 1e-3;
            loop {
                assert_eq!(fmi3DoStep(c, t, end - t, true, &mut ev, &mut term, &mut er, &mut last), 0);
                if !er {
                    break;
                }
                returns += 1;
                t = last;
            }
        };
        (0..20).for_each(&mut step);
        let n_step = common_alloc::count(|| (20..220).for_each(&mut step));
        let mut out = [0.0; 8];
        let mut io = || {
            if observer.is_some() {
                assert_eq!(fmi3SetFloat64(c, [v3("y"), v3("f")].as_ptr(), 2, [1e-3, 2e-3, 0.1].as_ptr(), 3), 0);
                assert_eq!(fmi3SetBoolean(c, &v3("contact"), 1, &true, 1), 0);
                assert_eq!(fmi3GetFloat64(c, [v3("q_hat"), v3("u_hat")].as_ptr(), 2, out.as_mut_ptr(), 4), 0);
            } else {
                assert_eq!(fmi3SetFloat64(c, &v3("f"), 1, &0.3, 1), 0);
                assert_eq!(fmi3GetFloat64(c, [v3("q"), v3("u"), v3("gap")].as_ptr(), 3, out.as_mut_ptr(), 5), 0);
            }
        };
        io();
        let n_io = common_alloc::count(|| (0..100).for_each(|_| io()));
        fmi3FreeInstance(c);
        if early {
            assert!(returns > 0, "the oscillator hits its stop within 0.22 s");
        }
        Some((n_step, n_io))
    }
}

#[test]
fn plant_do_step_allocates_nothing_fmi2_and_fmi3() {
    let fx = fixture(FmuKind::Plant);
    assert_eq!(fmi2_allocations(&fx, None), Some(0));
    assert_eq!(fmi3_allocations(&fx, None, false), Some((0, 0)));
    assert_eq!(fmi3_allocations(&fx, None, true), Some((0, 0)));
}

#[test]
fn observer_do_step_allocates_nothing_for_every_kind_fmi2_and_fmi3() {
    let fx = fixture(FmuKind::Observer);
    let mut ran = 0;
    for kind in ObserverKind::ALL {
        let a2 = fmi2_allocations(&fx, Some(kind));
        let a3 = fmi3_allocations(&fx, Some(kind), false);
        assert_eq!(a2.is_some(), a3.is_some(), "{}: both entry points initialise, or neither", kind);
        if let (Some(a2), Some(a3)) = (a2, a3) {
            assert_eq!((a2, a3), (0, (0, 0)), "{}", kind);
            ran += 1;
        }
    }
    assert!(ran >= 6, "only {} observer kinds initialised", ran);
}
