//! The run-time divergence guard of the chapter-6 observers
//! (docs/estimate-instant.md §4): gain sets that diverge on the virtual
//! chapter-7 experiment (issue 17: y = q1 + q2 and y = q1 − 0.5 q2 with
//! Kalman gains at Δt = 1e-4, model error 0.3, non-finite after 0.67 s
//! and 0.88 s) are caught and restarted, and the estimate stays finite and
//! bounded; on runs that converge the guard never fires.

use impactobs_core::experiment::{run_plant, PlantConfig, Recording};
use impactobs_core::kalman::{kalman_gains, NoiseLevels, DEFAULT_MODEL_ERROR};
use impactobs_core::observer::{build, Observer, ObserverConfig, ObserverKind};
use impactobs_core::{DiscreteLcs, Model};
use nalgebra::DMatrix;

fn with_output(row: [f64; 2]) -> Model {
    let mut m = Model::thesis_oscillator();
    m.output = DMatrix::from_row_slice(1, 4, &[row[0], row[1], 0.0, 0.0]);
    m
}

fn recording(model: &Model, seconds: f64, dt: f64) -> Recording {
    let plant = PlantConfig::chapter7(seconds, 1);
    let plant = if (plant.dt - dt).abs() > 1e-15 { plant.resampled(dt).unwrap() } else { plant };
    run_plant(model, &plant).unwrap()
}

/// A Kalman-gain observer on the friction LCS, as `design --objective
/// kalman` makes it (P empty: uncertified).
fn kalman_observer(model: &Model, kind: ObserverKind, dt: f64, model_error: f64) -> Box<dyn Observer> {
    let lcs = DiscreteLcs::with_friction(model, dt);
    let noise = NoiseLevels { model_error, ..NoiseLevels::default() };
    let mut cfg = ObserverConfig::new(model, kind, dt);
    cfg.gains = kalman_gains(&lcs, kind, &noise, 0.0).unwrap().gains;
    build(model, &cfg).unwrap()
}

/// Steps through the recording; returns (max ‖q̂‖, max ‖û‖) over the run.
fn run(obs: &mut dyn Observer, rec: &Recording, what: &str) -> (f64, f64) {
    let (mut q_max, mut u_max) = (0.0f64, 0.0f64);
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    for k in 0..rec.len() {
        obs.step(&rec.sample(k)).unwrap_or_else(|e| panic!("{what}: step {k} (t = {:.4} s) failed: {e}", rec.t(k)));
        let (q, u) = (obs.q_hat(), obs.u_hat());
        assert!(q.iter().chain(u).all(|x| x.is_finite()), "{what}: non-finite estimate at t = {:.4} s", rec.t(k));
        q_max = q_max.max(norm(q));
        u_max = u_max.max(norm(u));
    }
    (q_max, u_max)
}

#[test]
fn diverging_kalman_gains_are_caught_and_restarted() {
    let dt = 1e-4;
    for row in [[1.0, 1.0], [1.0, -0.5]] {
        let model = with_output(row);
        let rec = recording(&model, 1.5, dt);
        let y_max = (0..rec.len()).map(|k| rec.y(k)[0].abs()).fold(0.0, f64::max);
        let u_true = (0..rec.len()).map(|k| rec.u(k).iter().map(|x| x * x).sum::<f64>().sqrt()).fold(0.0, f64::max);
        for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
            let what = format!("{kind}, y = {}·q1 + {}·q2", row[0], row[1]);
            let mut obs = kalman_observer(&model, kind, dt, DEFAULT_MODEL_ERROR);
            let (q_max, u_max) = run(obs.as_mut(), &rec, &what);
            eprintln!("{what}: {} resets, max |q̂| {q_max:.3e} m (|y| <= {y_max:.3e}), max |û| {u_max:.3e} m/s (truth <= {u_true:.3})", obs.resets());
            assert!(obs.resets() >= 1, "{what}: the guard never fired");
            // Bounded on the scale of the motion, far below overflow: the
            // guard acts within GUARD_STRIKES samples of ‖r‖ > 10 s_k.
            assert!(q_max < 1.0, "{what}: |q̂| reached {q_max} m");
            assert!(u_max < 1e4, "{what}: |û| reached {u_max} m/s");
        }
    }
}

#[test]
fn converging_observers_are_never_restarted() {
    let model = Model::thesis_oscillator();
    let q1 = with_output([1.0, 0.0]);
    for dt in [1e-3, 1e-4] {
        for m in [&model, &q1] {
            let rec = recording(m, 5.0, dt);
            for model_error in [0.03, DEFAULT_MODEL_ERROR] {
                for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
                    let what = format!("{kind} (kalman {model_error}), {} outputs, dt {dt}", m.num_outputs());
                    let mut obs = kalman_observer(m, kind, dt, model_error);
                    run(obs.as_mut(), &rec, &what);
                    assert_eq!(obs.resets(), 0, "{what}: false alarm");
                }
            }
            // The deadbeat window (6.24) is a P-matrix with y = q1 only.
            if m.num_outputs() == 1 {
                let mut obs = build(m, &ObserverConfig::new(m, ObserverKind::Deadbeat, dt)).unwrap();
                run(obs.as_mut(), &rec, "deadbeat");
                assert_eq!(obs.resets(), 0, "deadbeat, dt {dt}: false alarm");
            }
        }
    }
}
