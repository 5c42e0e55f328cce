//! Issue 22 in the core: every observer build ends promptly on models or
//! steps beyond the doubles (item 11: the deadbeat window's SVD looped
//! forever; it is the path of the FMU's ExitInitializationMode, replay and
//! compare), a step that cannot be resolved is refused (item 6), and one
//! contact-threshold check serves every front end (item 19).

use impactobs_core::model::Model;
use impactobs_core::observer::{self, ObserverConfig, ObserverKind};
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::moreau::Moreau;
use std::sync::mpsc;
use std::time::Duration;

fn thesis_with(f: impl FnOnce(&mut Model)) -> Model {
    let mut m = Model::thesis_oscillator();
    f(&mut m);
    m
}

/// `build` on another thread, so that a hang fails the test instead of
/// blocking it.
fn build_within(model: Model, cfg: ObserverConfig, limit: Duration) -> Result<(), String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(observer::build(&model, &cfg).map(|_| ()).map_err(|e| e.to_string()));
    });
    rx.recv_timeout(limit).unwrap_or_else(|_| panic!("observer::build did not return within {limit:?}"))
}

fn config(model: &Model, kind: ObserverKind, dt: f64) -> ObserverConfig {
    ObserverConfig::new(model, kind, dt)
}

#[test]
fn a_deadbeat_window_beyond_the_doubles_is_refused_promptly() {
    let cases: Vec<(Model, f64)> = vec![
        (Model::thesis_oscillator(), 1e300),
        (thesis_with(|m| m.stiffness = m.stiffness.map(|x| if x != 0.0 { x.signum() * 1e160 } else { 0.0 })), 1e-3),
        (thesis_with(|m| m.stiffness[(0, 0)] = 1e308), 1e-3),
        (thesis_with(|m| m.damping[(1, 1)] = 1e308), 1e-3),
    ];
    for (model, dt) in cases {
        let cfg = config(&model, ObserverKind::Deadbeat, dt);
        let e = build_within(model, cfg, Duration::from_secs(20)).expect_err("no deadbeat window exists here");
        assert!(e.contains("deadbeat window") && (e.contains("overflows") || e.contains("non-finite")), "{e}");
        assert!(!e.contains("00000000000"), "{e}");
    }
    // The ordinary model gets past the window to the seed's own test (its
    // output makes (6.24) no P-matrix): the new refusal does not fire.
    let m = Model::thesis_oscillator();
    let e = build_within(m.clone(), config(&m, ObserverKind::Deadbeat, 1e-3), Duration::from_secs(20)).unwrap_err();
    assert!(e.contains("P-matrix") && !e.contains("overflows"), "{e}");
}

#[test]
fn a_step_whose_update_cancels_every_digit_is_refused_naming_stiffness_and_dt() {
    // K = 1e40 with gap 1 mm open: the state stayed frozen, P = 1e33 every step.
    for k in [1e40, 1e160] {
        let model = thesis_with(|m| m.stiffness = nalgebra::DMatrix::from_diagonal_element(2, 2, k));
        for e in [PaoliSchatzman::new(&model, 1e-3).map(|_| ()).unwrap_err().to_string(), Moreau::new(&model, 1e-3).map(|_| ()).unwrap_err().to_string()] {
            assert!(e.contains("system.stiffness") && e.contains("dt = 0.001 s") && e.contains("1/ε"), "{e}");
        }
    }
    let damped = thesis_with(|m| m.damping = nalgebra::DMatrix::from_diagonal_element(2, 2, 1e30));
    let e = PaoliSchatzman::new(&damped, 1e-3).map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("system.damping"), "{e}");
    // Just inside the limit the scheme resolves the contact: the mass moves
    // onto the stop (gap 1 mm closes) instead of freezing with P > 0.
    let k = 0.5 * impactobs_core::paoli_schatzman::STEP_STIFFNESS_MAX / 1e-6 * 0.696 / 4.0;
    let model = thesis_with(|m| m.stiffness = nalgebra::DMatrix::from_diagonal_element(2, 2, k));
    let mut ps = PaoliSchatzman::new(&model, 1e-3).unwrap();
    ps.set_state(&[0.0, -1e-3], &[0.0, 0.0]).unwrap();
    ps.step(&[0.0]).unwrap();
    assert!(ps.q()[1] > -1e-3, "the state froze: q = {:?}, P = {:?}", ps.q(), ps.percussion());
}

#[test]
fn a_negative_or_non_finite_contact_threshold_is_refused_for_every_observer() {
    let model = Model::thesis_oscillator();
    for kind in ObserverKind::ALL {
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let mut cfg = config(&model, kind, 1e-3);
            cfg.contact_threshold = bad;
            let e = observer::build(&model, &cfg).map(|_| ()).unwrap_err().to_string();
            assert!(e.contains("contact_threshold"), "{kind}: {e}");
        }
    }
}
