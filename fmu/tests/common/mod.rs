//! Shared helpers: bundle FMUs from the freshly built shared library.
#![allow(dead_code)]

use impactobs_core::Model;
use impactobs_model_description::bundle::bundle;
use std::path::PathBuf;

/// libimpactobs_fmu.so of this build (cargo puts it in deps/ next to the
/// test executable and in the profile directory above it).
pub fn so_path() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    let deps = exe.parent().expect("deps dir");
    for p in [deps.join("libimpactobs_fmu.so"), deps.parent().expect("profile dir").join("libimpactobs_fmu.so")] {
        if p.is_file() {
            return p;
        }
    }
    panic!("libimpactobs_fmu.so not found next to {}", exe.display());
}

pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("impactobs-fmu-test-{}-{}", std::process::id(), name));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Both FMUs of a model in a temporary directory, removed on drop.
pub struct Bundle {
    pub dir: PathBuf,
    pub observer: PathBuf,
    pub plant: PathBuf,
}

impl Drop for Bundle {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// Both FMUs for `model` with default gains at dt = 1 ms.
pub fn fmus(model: &Model, name: &str) -> Bundle {
    fmus_with(model, name, &impactobs_design::defaults::Objectives::Default(Default::default()))
}

/// Both FMUs for `model` with passivity-type gains designed by `opts` at dt = 1 ms.
#[allow(dead_code)]
pub fn fmus_with(model: &Model, name: &str, opts: &impactobs_design::defaults::Objectives) -> Bundle {
    let gains = impactobs_design::defaults::default_gains_with(model, 1e-3, None, opts);
    let dir = temp_dir(name);
    let (observer, plant) = bundle(model, &gains, &so_path(), &dir).expect("bundle");
    Bundle { dir, observer, plant }
}

/// The 3-DOF fixture both FMU harnesses use (Rust here, Python in tests/fmu).
pub const THREE_DOF: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../core/models/three-dof-two-stops.toml"));

/// Eq. (7.9) with the amplitude modulation of the core's excitation.
pub fn chapter7_force(t: f64) -> f64 {
    impactobs_core::excitation::Chapter7Excitation::default().force(t)
}
