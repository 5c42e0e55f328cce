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

/// With friction channels (docs/discrete-friction.md) the steps solve the
/// plant's contact/friction problem; they allocate nothing either. Model:
/// the §6.5 two-mass example with a Coulomb contact on mass 1's guide.
#[test]
fn friction_steps_do_not_allocate() {
    let toml = r#"
name = "two-mass-friction"
[system]
mass        = [[1.0, 0.0], [0.0, 1.0]]
damping     = [[1.0, -0.5], [-0.5, 0.5]]
stiffness   = [[3000.0, -1500.0], [-1500.0, 1500.0]]
force_input = [[1.0], [0.0]]
[[constraint]]
w = [0.0, -1.0]
restitution = 0.8
[[friction]]
w = [1.0, 0.0]
mu = 0.3
normal_force = 9.81
"#;
    let model = Model::from_toml_str(toml).unwrap();
    let dt = 1e-3;
    let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
    ps.set_state(&[0.0, -1e-4], &[0.2, 0.4]).unwrap();
    let c = model.friction[0].max_force() * dt;
    let (mut ys, mut fs, mut impacts, mut stick, mut slip) = (vec![], vec![], 0, 0, 0);
    for k in 0..2000 {
        let t = k as f64 * dt;
        let f = if (t % 1.0) < 0.6 { 8.0 * (5.25 * 2.0 * std::f64::consts::PI * t).sin() } else { 0.0 };
        ys.push(ps.q().to_vec());
        fs.push([f]);
        ps.step(&[f]).unwrap();
        impacts += (ps.percussion()[0] > 0.0) as usize;
        if ps.friction_percussion()[0].abs() < c * (1.0 - 1e-9) { stick += 1 } else { slip += 1 }
    }
    assert!(impacts > 10 && stick > 100 && slip > 100, "impacts {impacts}, stick {stick}, slip {slip}");
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity, ObserverKind::Deadbeat] {
        let mut cfg = ObserverConfig::new(&model, kind, dt);
        if kind.is_passivity_type() {
            cfg.gains = design(&DiscreteLcs::with_friction(&model, dt), kind, &DesignOptions::default()).unwrap().gains.unwrap();
            assert_eq!(cfg.gains.l2.nrows(), 2, "gains for the friction LCS");
        }
        let mut obs = build(&model, &cfg).unwrap();
        let contact = [false];
        let used = common_alloc::count(|| {
            for k in 0..ys.len() {
                obs.step(&Sample { y: &ys[k], f: &fs[k], contact: &contact }).unwrap();
            }
        });
        assert_eq!(used, 0, "{} with friction: {} allocations in {} steps", kind, used, ys.len());
    }
    // The chapter-7 oscillator's extended observer with both friction
    // contacts (D̄ singular along the stop/guide direction: the solver's
    // dependent-direction and Lemke paths).
    let osc = Model::thesis_oscillator();
    let mut ps = PaoliSchatzman::new(&osc, dt).unwrap();
    ps.set_state(&[0.0, -1e-4], &[0.2, 0.4]).unwrap();
    let (mut ys, mut fs, mut impacts) = (vec![], vec![], 0);
    for k in 0..2000 {
        let t = k as f64 * dt;
        let f = if (t % 1.0) < 0.6 { 8.0 * (5.25 * 2.0 * std::f64::consts::PI * t).sin() } else { 0.0 };
        ys.push(ps.q().to_vec());
        fs.push([f]);
        ps.step(&[f]).unwrap();
        impacts += (ps.percussion()[0] > 0.0) as usize;
    }
    assert!(impacts > 10);
    let kind = ObserverKind::ExtendedPassivity;
    let mut cfg = ObserverConfig::new(&osc, kind, dt);
    cfg.gains = design(&DiscreteLcs::with_friction(&osc, dt), kind, &DesignOptions::default()).unwrap().gains.unwrap();
    assert_eq!(cfg.gains.l2.nrows(), 3);
    let mut obs = build(&osc, &cfg).unwrap();
    let contact = [false];
    let used = common_alloc::count(|| {
        for k in 0..ys.len() {
            obs.step(&Sample { y: &ys[k], f: &fs[k], contact: &contact }).unwrap();
        }
    });
    assert_eq!(used, 0, "oscillator {} with friction: {} allocations", kind, used);
}
