//! The discrete observers' steps allocate nothing: counted with a global
//! allocator over many steps that include impacts (own test binary, so the
//! counting allocator sees only this test).


use impactobs_design::{design, DesignOptions};
use impactobs_core::observer::{build, ObserverConfig, ObserverKind, Sample};
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::{DiscreteLcs, Model};

#[path = "../../core/tests/common_alloc/mod.rs"]
mod common_alloc;

#[test]
fn steps_do_not_allocate() {
    let dt = 1e-3;
    let model = Model::two_mass(None);
    let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
    ps.set_state(&[0.0, -1e-4], &[1.0, 2.0]).unwrap();
    let (mut ys, mut fs, mut impacts) = (vec![], vec![], 0);
    for k in 0..2000 {
        let f = 10.0 * (5.25 * 2.0 * std::f64::consts::PI * k as f64 * dt).sin();
        ys.push(ps.q().to_vec());
        fs.push([f]);
        ps.step(&[f]).unwrap();
        impacts += (ps.percussion()[0] > 0.0) as usize;
    }
    assert!(impacts > 10);
    // The counter is live.
    assert!(common_alloc::count(|| assert_eq!(std::hint::black_box(vec![0u8; 16]).len(), 16)) > 0);
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity, ObserverKind::Deadbeat] {
        let mut cfg = ObserverConfig::new(&model, kind, dt);
        if kind.is_passivity_type() {
            cfg.gains = design(&DiscreteLcs::new(&model, dt), kind, &DesignOptions::default()).unwrap().gains.unwrap();
        }
        let mut obs = build(&model, &cfg).unwrap();
        let contact = [false];
        let used = common_alloc::count(|| {
            for k in 0..ys.len() {
                obs.step(&Sample { y: &ys[k], f: &fs[k], contact: &contact }).unwrap();
            }
        });
        assert_eq!(used, 0, "{}: {} allocations in {} steps", kind, used, ys.len());
    }
}
