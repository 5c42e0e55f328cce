//! Why the Kalman designs of issue 17 diverge, and that no design offered
//! does (docs/divergence.md): the mode-wise test of
//! `impactobs_design::stability` against runs of the observer on the
//! virtual chapter-7 experiment, and the levels `tune::tune_noise` picks
//! against a hand sweep of σ_w (docs/tuning.md).

use impactobs_core::experiment::{run_observer, run_plant, PlantConfig, Recording, CHAPTER7_SIGMA_Q};
use impactobs_core::kalman::{kalman_gains, NoiseLevels};
use impactobs_core::observer::{Gains, ObserverConfig, ObserverError, ObserverKind, DEFAULT_CONTACT_THRESHOLD};
use impactobs_core::{DiscreteLcs, Model};
use impactobs_design::stability::mode_stability;
use impactobs_design::tune::{tune_noise, RunData, TuneOptions};
use impactobs_design::{self as design, DesignOptions, Objective};
use nalgebra::DMatrix;

const DT: f64 = 1e-4;

fn with_output(row: &[f64]) -> Model {
    let mut m = Model::thesis_oscillator();
    m.output = DMatrix::from_row_slice(row.len() / 4, 4, row);
    m
}

fn record(model: &Model, secs: f64, seed: u64) -> Recording {
    run_plant(model, &PlantConfig::chapter7(secs, seed).resampled(DT).unwrap()).unwrap()
}

/// e_u^rel (7.7) of `kind` with `gains` over all of `rec`; NaN if it diverged.
fn e_u_rel(model: &Model, rec: &Recording, kind: ObserverKind, gains: &Gains) -> f64 {
    let mut cfg = ObserverConfig::new(model, kind, rec.dt);
    cfg.contact_threshold = DEFAULT_CONTACT_THRESHOLD.max(2.5 * CHAPTER7_SIGMA_Q);
    cfg.gains = gains.clone();
    let run = match run_observer(model, &cfg, rec) {
        Ok(run) => run,
        Err(ObserverError::Config(e)) => panic!("the observer refused the gains: {e}"),
        Err(_) => return f64::NAN, // non-finite estimate
    };
    let s = run.summary(rec, 0, rec.len());
    if s.e_u_rel.is_finite() && s.e_u_rel < 1.0 { s.e_u_rel } else { f64::NAN }
}

fn kalman(lcs: &DiscreteLcs, kind: ObserverKind, model_error: f64) -> Gains {
    kalman_gains(lcs, kind, &NoiseLevels { model_error, ..NoiseLevels::default() }, design::DEFAULT_MU).unwrap().gains
}

/// The two measurements of issue 17 whose Kalman rows went non-finite:
/// at σ_w = 0.3 N their contact mode expands (ρ > 1, the same with and
/// without friction channels), and the observer diverges on a 3 s run;
/// at 0.01 N every mode is non-expanding and the run stays accurate. The
/// test accepts exactly the gains that run.
#[test]
fn the_mode_test_refuses_the_gains_that_diverge_and_accepts_those_that_run() {
    for row in [[1.0, 1.0, 0.0, 0.0], [1.0, -0.5, 0.0, 0.0]] {
        let model = with_output(&row);
        let rec = record(&model, 3.0, 1);
        let lcs = DiscreteLcs::with_friction(&model, DT);
        for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
            let bad = kalman(&lcs, kind, 0.3);
            let st = mode_stability(&lcs, kind, &bad).unwrap();
            assert!(!st.stable && st.modes.max_spectral_radius > 1.05, "{row:?} {kind}: {st:?}");
            assert!(st.modes.worst_mode & 1 == 1, "{row:?} {kind}: the expanding mode has the stop in contact: {st:?}");
            let plain = DiscreteLcs::new(&model, DT);
            assert!(!mode_stability(&plain, kind, &kalman(&plain, kind, 0.3)).unwrap().stable, "{row:?} {kind} without friction");
            assert!(e_u_rel(&model, &rec, kind, &bad).is_nan(), "{row:?} {kind}: these gains diverge");
            let good = kalman(&lcs, kind, 0.01);
            let st = mode_stability(&lcs, kind, &good).unwrap();
            assert!(st.stable, "{row:?} {kind}: {st:?}");
            let e = e_u_rel(&model, &rec, kind, &good);
            assert!(e < 0.01, "{row:?} {kind}: e_u_rel {e}");
        }
    }
}

/// What `design_for_model` offers with the Kalman objective at the
/// defaults (σ_w = 0.3 N) for those measurements: on main, gains that
/// diverge within a second; now the design is refused with the reason,
/// and whatever it offers runs.
#[test]
fn the_default_kalman_design_does_not_diverge() {
    for row in [[1.0, 1.0, 0.0, 0.0], [1.0, -0.5, 0.0, 0.0]] {
        let model = with_output(&row);
        let rec = record(&model, 3.0, 1);
        for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
            let opts = DesignOptions { objective: Objective::Kalman, ..DesignOptions::default() };
            let (d, _) = design::design_for_model(&model, DT, kind, &opts).unwrap();
            match (&d.gains, d.feasible()) {
                (Some(g), true) => assert!(e_u_rel(&model, &rec, kind, g).is_finite(), "{row:?} {kind}: offered gains diverge"),
                _ => {
                    let note = d.note.clone().unwrap_or_default();
                    assert!(note.contains("spectral radius"), "{row:?} {kind}: refused without the reason: {note}");
                    assert!(d.stability.as_ref().is_some_and(|s| !s.stable));
                }
            }
        }
    }
}

/// Tuned levels against a hand sweep of σ_w on the same evaluation run
/// (seed 1, 6 s at 0.1 ms; the tuning run is seed 2, disjoint noise):
/// e_u^rel within 10 % of the sweep's best, for y = q and y = q1.
#[test]
fn tuned_levels_are_within_ten_percent_of_the_best_hand_sweep_point() {
    for row in [vec![1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0], vec![1.0, 0.0, 0.0, 0.0]] {
        let model = with_output(&row);
        let eval = record(&model, 6.0, 1);
        let tune_rec = record(&model, 6.0, 2);
        let lcs = DiscreteLcs::with_friction(&model, DT);
        let best = [1e-4, 3e-4, 1e-3, 3e-3, 0.01, 0.03, 0.1, 0.3, 1.0]
            .iter()
            .map(|&me| e_u_rel(&model, &eval, ObserverKind::Passivity, &kalman(&lcs, ObserverKind::Passivity, me)))
            .filter(|e| e.is_finite())
            .fold(f64::INFINITY, f64::min);
        let tuned = tune_noise(&model, &RunData::from_recording(&tune_rec, 0, tune_rec.len()), &NoiseLevels::default(), &TuneOptions::default()).unwrap();
        let e = e_u_rel(&model, &eval, ObserverKind::Passivity, &kalman(&lcs, ObserverKind::Passivity, tuned.noise.model_error));
        println!("{row:?}: tuned σ_w = {:.3e} N (NIS {:.3}): e_u_rel {:.4} %, sweep best {:.4} %", tuned.noise.model_error, tuned.nis, 100.0 * e, 100.0 * best);
        assert!(e <= 1.1 * best, "{row:?}: tuned {e} vs best {best}");
        assert!((0.8..1.25).contains(&tuned.nis), "{row:?}: NIS {}", tuned.nis);
    }
}

/// A measurement where the mode test refuses every Kalman level (r02 of
/// docs/sweeps.md, y = 0.4377 q1 − q2: a mode with block 1 sticking
/// expands), at the seed's 1 ms. Along a 10 s tuning run the error maps of
/// the estimate's own mode sequence contract at σ_w = 0.01 N and expand at
/// 0.1 N; on a new run (other seed, 20 s) the accepted gains beat open-loop
/// simulation, the refused ones do not — the test accepts exactly the
/// gains that run. Without it (main before this test) the tuner found no
/// level and compare ran no Kalman row for this measurement.
#[test]
fn the_test_along_the_run_accepts_the_gains_that_run_where_the_mode_test_refuses_all() {
    use impactobs_design::tune::check_on_run;
    let model = with_output(&[0.4377, -1.0, 0.0, 0.0]);
    let dt = 1e-3;
    let tune_rec = run_plant(&model, &PlantConfig::chapter7(10.0, 7).resampled(dt).unwrap()).unwrap();
    let data = RunData::from_recording(&tune_rec, 0, tune_rec.len());
    let eval = run_plant(&model, &PlantConfig::chapter7(20.0, 1).resampled(dt).unwrap()).unwrap();
    let lcs = DiscreteLcs::with_friction(&model, dt);
    let open = e_u_rel(&model, &eval, ObserverKind::Simulation, &Gains::default());
    for (me, runs) in [(0.01, true), (0.1, false)] {
        let gains = kalman(&lcs, ObserverKind::Passivity, me);
        assert!(!mode_stability(&lcs, ObserverKind::Passivity, &gains).unwrap().stable, "σ_w = {me}: the mode test passes");
        let rg = check_on_run(&model, ObserverKind::Passivity, &NoiseLevels { model_error: me, ..NoiseLevels::default() }, &data).unwrap();
        let e = e_u_rel(&model, &eval, ObserverKind::Passivity, &gains);
        println!("σ_w = {me}: {} (exponent {:.3e}); e_u_rel {:.4} % vs open loop {:.4} %", rg.summary(), rg.exponent, 100.0 * e, 100.0 * open);
        assert_eq!(rg.holds(), runs, "σ_w = {me}: {rg:?}");
        if runs {
            assert!(e < 0.7 * open, "σ_w = {me}: accepted gains give {e}, open loop {open}");
        } else {
            assert!(!(e < open), "σ_w = {me}: refused gains give {e}, open loop {open}");
        }
    }
    // The design step takes the run's verdict for the same level only.
    let level = NoiseLevels { model_error: 0.01, ..NoiseLevels::default() };
    let check = check_on_run(&model, ObserverKind::Passivity, &level, &data).unwrap();
    let opts = DesignOptions { objective: Objective::Kalman, noise: level, run_check: Some(check), ..DesignOptions::default() };
    let (d, _) = design::design_for_model(&model, dt, ObserverKind::Passivity, &opts).unwrap();
    assert!(d.feasible() && d.stability.as_ref().is_some_and(|s| s.stable && s.run.is_some()), "{:?}", d.note);
    let other = DesignOptions { noise: NoiseLevels { model_error: 0.02, ..level }, ..opts };
    let (d, _) = design::design_for_model(&model, dt, ObserverKind::Passivity, &other).unwrap();
    assert!(!d.feasible(), "a verdict for 0.01 N must not pass gains of 0.02 N");
}

/// The guard must not take noise amplification for divergence: the
/// three-cart chain of docs/own-rig.md (carts 1 and 3 measured) at rest,
/// certified small-gains extended observer at 0.2 ms, 2 µm sensor noise.
/// Its gains amplify the noise to ~0.1 mm in the first steps while the
/// measured signal is µm; without the scale's floor (the largest stop gap,
/// 3 mm here) the guard restarted it at 2.6 ms (main e7d42e0, the FMU log
/// of the own-rig closed loop). A diverging estimate is still caught
/// (`diverging_kalman_gains_are_caught_and_restarted` in core).
#[test]
fn noise_amplification_at_rest_is_not_taken_for_divergence() {
    use impactobs_core::observer::{build, Sample};
    use impactobs_core::paoli_schatzman::PaoliSchatzman;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let model = Model::from_toml_str(
        r#"name = "three-cart-chain"
[system]
mass        = [[0.40, 0.0, 0.0], [0.0, 0.30, 0.0], [0.0, 0.0, 0.25]]
damping     = [[0.6, 0.0, 0.0], [0.0, 0.4, 0.0], [0.0, 0.0, 0.3]]
stiffness   = [[3000.0, -1000.0, 0.0], [-1000.0, 1800.0, -800.0], [0.0, -800.0, 800.0]]
force_input = [[1.0], [0.0], [0.0]]
[[constraint]]
w = [0.0, 0.0, -1.0]
offset = 0.003
restitution = 0.5
[measurement]
output = [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]]
"#,
    )
    .unwrap();
    let dt = 2e-4;
    let opts = DesignOptions { objective: Objective::SmallGains, ..DesignOptions::default() };
    let (d, _) = design::design_for_model(&model, dt, ObserverKind::ExtendedPassivity, &opts).unwrap();
    assert!(d.certified(), "{:?}", d.note);
    let mut cfg = ObserverConfig::new(&model, ObserverKind::ExtendedPassivity, dt);
    cfg.gains = d.gains.unwrap();
    let mut obs = build(&model, &cfg).unwrap();
    let mut plant = PaoliSchatzman::new(&model, dt).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let noise = Normal::new(0.0, 2e-6).unwrap();
    let mut q_hat_max = 0.0f64;
    for k in 0..2500 {
        let f = 8.0 * (2.0 * std::f64::consts::PI * 6.0 * k as f64 * dt).sin();
        let y = [plant.q()[0] + noise.sample(&mut rng), plant.q()[2] + noise.sample(&mut rng)];
        let contact = [plant.contact(0)];
        obs.step(&Sample { y: &y, f: &[f], contact: &contact }).unwrap();
        if k < 50 {
            q_hat_max = q_hat_max.max(obs.q_hat().iter().fold(0.0, |m, v| m.max(v.abs())));
        }
        plant.step(&[f]).unwrap();
    }
    assert!(q_hat_max > 20e-6, "the start must amplify the noise (|q̂| reached {q_hat_max} m), else the test shows nothing");
    assert_eq!(obs.resets(), 0, "the guard restarted a converging observer");
}
