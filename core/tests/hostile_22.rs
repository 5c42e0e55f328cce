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

/// `f` on another thread: its result, or a panic if it runs beyond `limit`.
fn within<T: Send + 'static>(limit: Duration, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(limit).unwrap_or_else(|_| panic!("did not return within {limit:?}"))
}

/// Every eigen/singular-value kernel is bounded (`linalg::bounded_*`):
/// non-finite data and values that overflow are errors naming the
/// overflow, at once; ordinary data give the values of independent
/// references (a companion matrix's roots, a rotation's modulus, a
/// diagonal's entries, the closed-form 2×2 symmetric eigenvalues).
#[test]
fn every_decomposition_is_bounded_and_refuses_data_beyond_the_doubles() {
    use impactobs_core::linalg::*;
    use nalgebra::DMatrix;
    let hostile = [
        DMatrix::from_row_slice(3, 3, &[f64::NAN, 1.0, 0.0, 1.0, 2.0, 0.0, 0.0, 0.0, 3.0]),
        DMatrix::from_row_slice(3, 3, &[f64::INFINITY, 1.0, 0.0, 1.0, -f64::INFINITY, 0.0, 0.0, 0.0, 3.0]),
        DMatrix::from_element(3, 3, f64::MAX),
    ];
    for m in hostile {
        let shown = format!("{m:?}");
        let non_finite = m.iter().any(|x| !x.is_finite());
        let r = within(Duration::from_secs(10), move || {
            [
                bounded_svd(&m, true, true).map(|_| ()),
                bounded_singular_values(&m).map(|_| ()),
                bounded_pseudo_inverse(&m, 0.0).map(|_| ()),
                bounded_symmetric_eigen(&m).map(|_| ()),
                bounded_symmetric_eigenvalues(&m).map(|_| ()),
                bounded_complex_eigenvalues(&m).map(|_| ()),
                bounded_spectral_radius(&m).map(|_| ()),
            ]
        });
        for (i, e) in r.iter().enumerate() {
            // f64::MAX entries are finite: a kernel may answer them (its
            // values are then checked finite), or refuse as they overflow.
            match e {
                Err(e) => assert!(e.contains("overflow") && !e.contains("00000000000"), "kernel {i} on {shown}: {e}"),
                Ok(()) => assert!(!non_finite, "kernel {i} accepted {shown}"),
            }
        }
    }
    // (x − 1)(x − 2)(x − 3) = x³ − 6x² + 11x − 6: the companion matrix's eigenvalues are its roots.
    let companion = DMatrix::from_row_slice(3, 3, &[6.0, -11.0, 6.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let mut roots: Vec<f64> = bounded_complex_eigenvalues(&companion).unwrap().iter().map(|z| {
        assert!(z.im.abs() < 1e-9);
        z.re
    }).collect();
    roots.sort_by(f64::total_cmp);
    for (r, want) in roots.iter().zip([1.0, 2.0, 3.0]) {
        assert!((r - want).abs() < 1e-9, "{roots:?}");
    }
    // 0.9 × a rotation by 0.3 rad, in a 3×3 block with 0.5: radius 0.9.
    let (c, s) = (0.9 * 0.3f64.cos(), 0.9 * 0.3f64.sin());
    let rot = DMatrix::from_row_slice(3, 3, &[c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 0.5]);
    assert!((bounded_spectral_radius(&rot).unwrap() - 0.9).abs() < 1e-12);
    let d = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![3.0, -5.0, 0.25]));
    let mut sv: Vec<f64> = bounded_singular_values(&d).unwrap().iter().copied().collect();
    sv.sort_by(f64::total_cmp);
    assert_eq!(sv, [0.25, 3.0, 5.0]);
    // [[a, b], [b, c]]: (a + c)/2 ± sqrt(((a − c)/2)² + b²).
    let (a, b, cc) = (2.0, 1.5, -1.0);
    let mut ev: Vec<f64> = bounded_symmetric_eigenvalues(&DMatrix::from_row_slice(2, 2, &[a, b, b, cc])).unwrap().iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    let h = (((a - cc) / 2.0f64).powi(2) + b * b).sqrt();
    assert!((ev[0] - ((a + cc) / 2.0 - h)).abs() < 1e-12 && (ev[1] - ((a + cc) / 2.0 + h)).abs() < 1e-12, "{ev:?}");
}
