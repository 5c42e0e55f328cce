//! Cost of one fmi2DoStep of the observer FMU (chapter-7 oscillator, 2 DOF,
//! one observer step per doStep) through the FMI API: the shared library is
//! loaded with libloading and called through its C symbols, as an importer
//! would. Also: the full exchange of one co-simulation step (set y, f,
//! contact; doStep; get q_hat, u_hat, estimate_time), the plant FMU's
//! doStep with one internal step, and the core observer step alone (what
//! the glue adds is the difference).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use impactobs_core::observer::{self, ObserverConfig, ObserverKind, Sample};
use impactobs_core::Model;
use impactobs_fmu::ffi::*;
use impactobs_design::defaults::default_gains;
use impactobs_model_description::{guid, FmuKind, Layout, Parameters, GAINS_RESOURCE, MODEL_RESOURCE};
use libloading::{Library, Symbol};
use std::ffi::CString;
use std::hint::black_box;
use std::path::PathBuf;

type Instantiate = unsafe extern "C" fn(fmi2String, fmi2Type, fmi2String, fmi2String, *const fmi2CallbackFunctions, fmi2Boolean, fmi2Boolean) -> fmi2Component;
type Setup = unsafe extern "C" fn(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real) -> fmi2Status;
type Simple = unsafe extern "C" fn(fmi2Component) -> fmi2Status;
type Free = unsafe extern "C" fn(fmi2Component);
type DoStep = unsafe extern "C" fn(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean) -> fmi2Status;
type SetReal = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Real) -> fmi2Status;
type GetReal = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *mut fmi2Real) -> fmi2Status;
type SetInteger = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Integer) -> fmi2Status;
type SetBoolean = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Boolean) -> fmi2Status;

fn so_path() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let deps = exe.parent().unwrap();
    [deps.join("libimpactobs_fmu.so"), deps.parent().unwrap().join("libimpactobs_fmu.so")]
        .into_iter()
        .find(|p| p.is_file())
        .expect("libimpactobs_fmu.so next to the bench executable")
}

struct Api<'l> {
    instantiate: Symbol<'l, Instantiate>,
    setup: Symbol<'l, Setup>,
    enter: Symbol<'l, Simple>,
    exit: Symbol<'l, Simple>,
    free: Symbol<'l, Free>,
    do_step: Symbol<'l, DoStep>,
    set_real: Symbol<'l, SetReal>,
    get_real: Symbol<'l, GetReal>,
    set_integer: Symbol<'l, SetInteger>,
    set_boolean: Symbol<'l, SetBoolean>,
}

impl<'l> Api<'l> {
    fn new(lib: &'l Library) -> Api<'l> {
        unsafe {
            Api {
                instantiate: lib.get(b"fmi2Instantiate").unwrap(),
                setup: lib.get(b"fmi2SetupExperiment").unwrap(),
                enter: lib.get(b"fmi2EnterInitializationMode").unwrap(),
                exit: lib.get(b"fmi2ExitInitializationMode").unwrap(),
                free: lib.get(b"fmi2FreeInstance").unwrap(),
                do_step: lib.get(b"fmi2DoStep").unwrap(),
                set_real: lib.get(b"fmi2SetReal").unwrap(),
                get_real: lib.get(b"fmi2GetReal").unwrap(),
                set_integer: lib.get(b"fmi2SetInteger").unwrap(),
                set_boolean: lib.get(b"fmi2SetBoolean").unwrap(),
            }
        }
    }
}

/// Resources directory and GUIDs for the oscillator at dt = 1 ms.
fn resources() -> (PathBuf, String, String) {
    let model = Model::thesis_oscillator();
    let text = model.to_toml_string();
    let gains = default_gains(&model, 1e-3, None).to_json();
    let dir = std::env::temp_dir().join(format!("impactobs-fmu-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(MODEL_RESOURCE), &text).unwrap();
    let obs_guid = guid(FmuKind::Observer, &text, Some(&gains));
    std::fs::write(dir.join(GAINS_RESOURCE), &gains).unwrap();
    let plant_dir = dir.join("plant");
    std::fs::create_dir_all(&plant_dir).unwrap();
    std::fs::write(plant_dir.join(MODEL_RESOURCE), &text).unwrap();
    (dir, obs_guid, guid(FmuKind::Plant, &text, None))
}

fn instantiate(api: &Api, dir: &std::path::Path, guid: &str) -> fmi2Component {
    let name = CString::new("bench").unwrap();
    let g = CString::new(guid).unwrap();
    let uri = CString::new(format!("file://{}", dir.display())).unwrap();
    let c = unsafe { (api.instantiate)(name.as_ptr(), fmi2CoSimulation, g.as_ptr(), uri.as_ptr(), std::ptr::null(), fmi2False, fmi2False) };
    assert!(!c.is_null());
    c
}

/// Value references by name, from the same layout the FMU uses.
fn vrs(kind: FmuKind, names: &[&str]) -> Vec<u32> {
    let model = Model::thesis_oscillator();
    let params = Parameters::new(&model, &default_gains(&model, 1e-3, None)).unwrap();
    let layout = Layout::new(kind, &params);
    names.iter().map(|n| layout.variables.iter().find(|v| v.name == *n).expect(n).vr).collect()
}

fn bench(c: &mut Criterion) {
    let lib = unsafe { Library::new(so_path()).unwrap() };
    let api = Api::new(&lib);
    let (dir, obs_guid, plant_guid) = resources();
    let dt = 1e-3;
    let y_f = vrs(FmuKind::Observer, &["y[1]", "y[2]", "f[1]"]);
    let contact_vr = vrs(FmuKind::Observer, &["contact[1]"]);
    let out_vr = vrs(FmuKind::Observer, &["q_hat[1]", "q_hat[2]", "u_hat[1]", "u_hat[2]", "estimate_time"]);
    let observer_vr = vrs(FmuKind::Observer, &["observer"]);
    let mut g = c.benchmark_group("observer_fmu");
    for kind in [ObserverKind::Simulation, ObserverKind::TanwaniReduced, ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        let comp = instantiate(&api, &dir, &obs_guid);
        unsafe {
            assert_eq!((api.setup)(comp, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
            assert_eq!((api.set_integer)(comp, observer_vr.as_ptr(), 1, &(kind as i32)), fmi2OK);
            assert_eq!((api.enter)(comp), fmi2OK);
            assert_eq!((api.exit)(comp), fmi2OK);
        }
        let mut k = 0u64;
        let y = [1.0e-3, -2.0e-3, 0.5];
        unsafe { assert_eq!((api.set_real)(comp, y_f.as_ptr(), 3, y.as_ptr()), fmi2OK) };
        g.bench_function(BenchmarkId::new("doStep", kind.name()), |b| {
            b.iter(|| {
                let s = unsafe { (api.do_step)(comp, k as f64 * dt, dt, fmi2True) };
                k += 1;
                black_box(s)
            })
        });
        let mut out = [0.0; 5];
        g.bench_function(BenchmarkId::new("set_doStep_get", kind.name()), |b| {
            b.iter(|| unsafe {
                let yk = [1.0e-3 + 1e-9 * (k % 7) as f64, -2.0e-3, 0.5];
                (api.set_real)(comp, y_f.as_ptr(), 3, yk.as_ptr());
                (api.set_boolean)(comp, contact_vr.as_ptr(), 1, &fmi2False);
                let s = (api.do_step)(comp, k as f64 * dt, dt, fmi2True);
                k += 1;
                (api.get_real)(comp, out_vr.as_ptr(), 5, out.as_mut_ptr());
                black_box((s, out[0]))
            })
        });
        unsafe { (api.free)(comp) };

        // The core observer alone, same model, gains and inputs.
        let model = Model::thesis_oscillator();
        let mut cfg = ObserverConfig::new(&model, kind, dt);
        if kind.is_passivity_type() {
            let lcs = impactobs_core::lcs::DiscreteLcs::new(&model, dt);
            cfg.gains = impactobs_design::design(&lcs, kind, &Default::default()).unwrap().gains.unwrap();
        }
        let mut obs = observer::build(&model, &cfg).unwrap();
        let (yq, f, contact) = ([1.0e-3, -2.0e-3], [0.5], [false]);
        g.bench_function(BenchmarkId::new("core_step", kind.name()), |b| {
            b.iter(|| black_box(obs.step(&Sample { y: &yq, f: &f, contact: &contact })))
        });
    }
    g.finish();

    let comp = instantiate(&api, &dir.join("plant"), &plant_guid);
    let h = 5e-5;
    unsafe {
        (api.setup)(comp, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        (api.set_real)(comp, vrs(FmuKind::Plant, &["h"]).as_ptr(), 1, &h);
        (api.enter)(comp);
        assert_eq!((api.exit)(comp), fmi2OK);
    }
    let mut k = 0u64;
    c.bench_function("plant_fmu/doStep_one_internal_step", |b| {
        b.iter(|| {
            let s = unsafe { (api.do_step)(comp, k as f64 * h, h, fmi2True) };
            k += 1;
            black_box(s)
        })
    });
    unsafe { (api.free)(comp) };
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
