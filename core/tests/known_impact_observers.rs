//! The observers with known impact times (chapter 5) against independent
//! references: the schemes helper's Moreau stepper, a noise-free plant of
//! the same model, the position-jump condition of (5.19), the gain
//! conditions (7.4)/(7.5), and their own saved states.

use impactobs_core::excitation::Chapter7Excitation;
use impactobs_core::experiment::{
    chapter7_force, run_observer, run_plant, PlantConfig, Recording, RestitutionLaw, TruthStepper, CHAPTER7_FORCE_AMPLITUDE,
    CHAPTER7_Q0, CHAPTER7_U0,
};
use impactobs_core::metrics::{max_norm, norm};
use impactobs_core::moreau::Moreau;
use impactobs_core::observer::{build, ObserverConfig, ObserverError, ObserverKind, Sample};
use impactobs_core::Model;
use nalgebra::DMatrix;

const KNOWN_IMPACT: [ObserverKind; 4] =
    [ObserverKind::Simulation, ObserverKind::BaumannLeine, ObserverKind::TanwaniReduced, ObserverKind::TanwaniFull];

fn excitation() -> Chapter7Excitation {
    Chapter7Excitation { amplitude: CHAPTER7_FORCE_AMPLITUDE, ..Chapter7Excitation::default() }
}

/// Relative distance of two trajectories (flattened), by the larger norm.
fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let scale = a.iter().chain(b).fold(0.0f64, |m, x| m.max(x.abs())).max(f64::MIN_POSITIVE);
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

#[test]
fn simulation_observer_with_exact_initial_state_reproduces_the_moreau_plant() {
    let model = Model::thesis_oscillator();
    let dt = 1e-3;
    let ex = excitation();
    let mut plant = Moreau::new(&model, dt).unwrap();
    plant.set_state(&CHAPTER7_Q0, &CHAPTER7_U0).unwrap();
    let mut cfg = ObserverConfig::new(&model, ObserverKind::Simulation, dt);
    cfg.q0_hat = CHAPTER7_Q0.to_vec();
    cfg.u0_hat = CHAPTER7_U0.to_vec();
    let mut obs = build(&model, &cfg).unwrap();
    let y = [0.0, 0.0];
    let (mut xs_plant, mut xs_obs) = (Vec::new(), Vec::new());
    let mut impacts = 0;
    for k in 0..10_000 {
        let fk = [chapter7_force(&ex, k as f64 * dt)];
        if k > 0 {
            // The plant takes the force of (t_{k-1}, t_k] at the midpoint
            // as the average of the two samples, as the observer documents.
            let fm = [0.5 * (chapter7_force(&ex, (k - 1) as f64 * dt) + fk[0])];
            plant.step(&fm).unwrap();
            impacts += plant.contact(0) as usize;
        }
        obs.step(&Sample { y: &y, f: &fk, contact: &[false] }).unwrap();
        assert_eq!(obs.estimate_offset(), 0);
        xs_plant.extend_from_slice(plant.q());
        xs_plant.extend_from_slice(plant.u());
        xs_obs.extend_from_slice(obs.q_hat());
        xs_obs.extend_from_slice(obs.u_hat());
    }
    assert!(impacts > 50, "the run should contain impacts, got {}", impacts);
    let d = rel_diff(&xs_plant, &xs_obs);
    assert!(d <= 1e-12, "simulation observer departs from the plant by {:e} (relative)", d);
}

#[test]
fn truth_stepper_with_nominal_restitution_is_moreaus_scheme() {
    // The experiment's truth (and with it the switched Moreau step the
    // Baumann & Leine observer uses) against the independent Moreau stepper.
    let model = Model::thesis_oscillator();
    let h = 5e-5;
    let ex = excitation();
    let mut a = Moreau::new(&model, h).unwrap();
    a.set_state(&CHAPTER7_Q0, &CHAPTER7_U0).unwrap();
    let mut b = TruthStepper::new(&model, h, RestitutionLaw::Nominal, &CHAPTER7_Q0, &CHAPTER7_U0).unwrap();
    let (mut xa, mut xb) = (Vec::new(), Vec::new());
    let mut contacts = 0;
    for j in 0..100_000 {
        let f = [chapter7_force(&ex, (j as f64 + 0.5) * h)];
        a.step(&f).unwrap();
        b.step(&f).unwrap();
        contacts += b.active()[0] as usize;
        xa.extend_from_slice(a.q());
        xa.extend_from_slice(a.u());
        xb.extend_from_slice(b.q());
        xb.extend_from_slice(b.u());
    }
    assert!(contacts > 100, "expected contact steps, got {}", contacts);
    let d = rel_diff(&xa, &xb);
    assert!(d <= 1e-10, "truth stepper departs from Moreau's scheme by {:e}", d);
}

/// Per-sample relative error norms ‖x̃_k‖ / max_k ‖x_k‖ for t in [from, to).
fn relative_errors(rec: &Recording, model: &Model, kind: ObserverKind, from: f64, to: f64) -> (Vec<f64>, Vec<f64>) {
    let cfg = ObserverConfig::new(model, kind, rec.dt);
    let run = run_observer(model, &cfg, rec).unwrap();
    let (eq, eu) = run.error_norms(rec);
    let qs: Vec<&[f64]> = (0..rec.len()).map(|k| rec.q(k)).collect();
    let us: Vec<&[f64]> = (0..rec.len()).map(|k| rec.u(k)).collect();
    let (qm, um) = (max_norm(&qs), max_norm(&us));
    let (a, b) = ((from / rec.dt).round() as usize, ((to / rec.dt).round() as usize).min(rec.len()));
    (eq[a..b].iter().map(|e| e / qm).collect(), eu[a..b].iter().map(|e| e / um).collect())
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn quantile(v: &[f64], p: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.partial_cmp(b).unwrap());
    s[((s.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn known_impact_observers_converge_to_a_noise_free_plant_of_the_same_model() {
    // Plant: the same model, Moreau's scheme at Δt/20, exact sensors and
    // contact signal, zero initial estimates; observers at Δt = 1 ms.
    let model = Model::thesis_oscillator();
    let rec = run_plant(&model, &PlantConfig::noise_free(10.0, 1e-3)).unwrap();
    let contact_samples = (0..rec.len()).filter(|&k| rec.contact(k)[0]).count();
    assert!(contact_samples > 100, "the plant must hit its stop ({} contact samples)", contact_samples);

    // (kind, bound on the mean relative error over [2, 10] s for q and u,
    // bound on the 90 % quantile of the per-sample relative error).
    for (kind, mean_bound, q90_bound) in [
        (ObserverKind::BaumannLeine, 0.006, 0.0075),
        (ObserverKind::TanwaniReduced, 0.0015, 0.001),
        (ObserverKind::TanwaniFull, 0.0015, 0.002),
    ] {
        let (eq, eu) = relative_errors(&rec, &model, kind, 2.0, 10.0);
        let (mq, mu) = (mean(&eq), mean(&eu));
        let (q90q, q90u) = (quantile(&eq, 0.9), quantile(&eu, 0.9));
        println!("{}: mean over 2-10 s q {:.3}% u {:.3}%, 90% quantile q {:.3}% u {:.3}%", kind, 100.0 * mq, 100.0 * mu, 100.0 * q90q, 100.0 * q90u);
        assert!(mq < mean_bound && mu < mean_bound, "{}: mean relative errors {:e} / {:e} over 2-10 s", kind, mq, mu);
        assert!(q90q < q90_bound && q90u < q90_bound, "{}: 90% quantiles {:e} / {:e}", kind, q90q, q90u);
        // Keeps tracking: every 0.5 s window from 2.5 s on is well under 1 %.
        let (eq, eu) = relative_errors(&rec, &model, kind, 2.5, 10.0);
        for (w, (cq, cu)) in eq.chunks(500).zip(eu.chunks(500)).enumerate() {
            assert!(mean(cq) < 0.008 && mean(cu) < 0.008, "{}: window {} after 2.5 s: {:e} / {:e}", kind, w, mean(cq), mean(cu));
        }
        // ... while at the start the zero initial estimate is far off.
        let (_, eu0) = relative_errors(&rec, &model, kind, 0.0, 0.002);
        assert!(eu0[0] > 0.5, "{}: the initial error should be large", kind);
    }
    // Without any correction, the open-loop simulation from the zero
    // estimate is still far off in the same window.
    let (eq, eu) = relative_errors(&rec, &model, ObserverKind::Simulation, 2.0, 10.0);
    assert!(mean(&eq) > 0.01 && mean(&eu) > 0.01, "simulation: {:e} / {:e}", mean(&eq), mean(&eu));
}

#[test]
fn baumann_leine_position_jump_puts_the_estimate_on_the_constraint() {
    // (5.19): after a step with χ = 1 the estimated gap is zero, and the
    // jump q̂⁺ − q̂⁻ lies in K⁻¹ W_N (checked on a 3-DOF, 2-stop model).
    let text = r#"
name = "three-dof"
[system]
mass = [[1.0, 0.1, 0.0], [0.1, 2.0, 0.0], [0.0, 0.0, 1.5]]
damping = [[0.5, 0.0, 0.0], [0.0, 0.4, 0.0], [0.0, 0.0, 0.3]]
stiffness = [[300.0, -100.0, 0.0], [-100.0, 250.0, -80.0], [0.0, -80.0, 200.0]]
force_input = [[1.0], [0.0], [0.0]]
[[constraint]]
w = [0.0, -1.0, 0.0]
offset = 0.002
restitution = 0.5
[[constraint]]
w = [0.0, 0.3, -1.0]
offset = 0.001
restitution = 0.2
[measurement]
output = [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]]
"#;
    let model = Model::from_toml_str(text).unwrap();
    let mut cfg = ObserverConfig::new(&model, ObserverKind::BaumannLeine, 1e-3);
    cfg.q0_hat = vec![0.004, 0.001, -0.003];
    cfg.u0_hat = vec![0.1, -0.2, 0.05];
    let y = [0.0; 3];
    for chi in [[true, false], [false, true], [true, true]] {
        let mut a = build(&model, &cfg).unwrap();
        a.step(&Sample { y: &y, f: &[0.3], contact: &[false, false] }).unwrap();
        a.step(&Sample { y: &y, f: &[0.3], contact: &chi }).unwrap();
        let q = a.q_hat();
        let mut gaps = [0.0; 2];
        model.gaps_into(q, &mut gaps);
        for i in 0..2 {
            if chi[i] {
                assert!(gaps[i].abs() < 1e-15, "gap {} = {:e} after the jump", i, gaps[i]);
            }
        }
        // K (q̂⁺ − q̂⁻) must be a combination of the active constraint
        // directions; q̂⁻ is recovered from a twin run without contact.
        let mut b = build(&model, &cfg).unwrap();
        b.step(&Sample { y: &y, f: &[0.3], contact: &[false, false] }).unwrap();
        b.step(&Sample { y: &y, f: &[0.3], contact: &[false, false] }).unwrap();
        // Velocities may differ through the contact law; positions before
        // the jump differ by ½Δt(û_a − û_b), so compare after removing it.
        let dq: Vec<f64> = (0..3).map(|i| q[i] - b.q_hat()[i] - 0.5e-3 * (a.u_hat()[i] - b.u_hat()[i])).collect();
        let kdq = &model.stiffness * nalgebra::DVector::from_column_slice(&dq);
        let cols: Vec<nalgebra::DVector<f64>> = (0..2).filter(|&i| chi[i]).map(|i| model.constraints[i].w.clone()).collect();
        let w = DMatrix::from_columns(&cols);
        let coeff = w.clone().svd(true, true).solve(&kdq, 1e-14).unwrap();
        let resid = (&w * coeff - &kdq).norm();
        assert!(resid <= 1e-9 * kdq.norm().max(1e-12), "K Δq̂ is not in span W_N: residual {:e}", resid);
    }
}

#[test]
fn gain_conditions_are_checked_at_construction() {
    let model = Model::thesis_oscillator();
    // (7.4) for the diagonal oscillator: L > max(−d1/m1, −d2/m2) = −1.3158.
    let bound = f64::max(-1.00 / 0.760, -1.15 / 0.696);
    let mut cfg = ObserverConfig::new(&model, ObserverKind::TanwaniReduced, 1e-3);
    cfg.gains.l = bound - 1e-6;
    let e = build(&model, &cfg).err().expect("L below the bound of (7.4) must be refused");
    assert!(matches!(&e, ObserverError::Config(s) if s.contains("(7.4)")), "{}", e);
    cfg.gains.l = bound + 1e-3;
    assert!(build(&model, &cfg).is_ok(), "L just above the bound of (7.4) satisfies it");

    let mut full = ObserverConfig::new(&model, ObserverKind::TanwaniFull, 1e-3);
    assert!(build(&model, &full).is_ok());
    full.gains.l = 0.0;
    assert!(matches!(build(&model, &full).err(), Some(ObserverError::Config(s)) if s.contains("L > 0")));
    full.gains.l = 150.0;
    full.gains.l1 = DMatrix::from_row_slice(2, 2, &[150.0, 0.0, 0.0, -1.0]);
    assert!(matches!(build(&model, &full).err(), Some(ObserverError::Config(s)) if s.contains("L1")));
    full.gains.l1 = DMatrix::from_row_slice(2, 2, &[150.0, 10.0, 0.0, 150.0]);
    assert!(matches!(build(&model, &full).err(), Some(ObserverError::Config(s)) if s.contains("symmetric")));
    // L1, L2 SPD but L1 L2 indefinite violates (7.5).
    full.gains.l1 = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 100.0]);
    full.gains.l2 = DMatrix::from_row_slice(2, 2, &[50.0, 49.0, 49.0, 50.0]);
    assert!(matches!(build(&model, &full).err(), Some(ObserverError::Config(s)) if s.contains("(7.5)")));
    full.gains.l1 = DMatrix::zeros(0, 0);
    assert!(matches!(build(&model, &full).err(), Some(ObserverError::Config(s)) if s.contains("must be 2×2")));

    // Tanwani observers need every position measured.
    let mut m1 = model.clone();
    m1.output = DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0]);
    let cfg = ObserverConfig::new(&m1, ObserverKind::TanwaniReduced, 1e-3);
    assert!(matches!(build(&m1, &cfg).err(), Some(ObserverError::Config(s)) if s.contains("positions")));
}

#[test]
fn save_and_load_continue_bit_identically() {
    let model = Model::thesis_oscillator();
    let rec = run_plant(&model, &PlantConfig::chapter7(1.0, 7)).unwrap();
    for kind in KNOWN_IMPACT {
        let cfg = ObserverConfig::new(&model, kind, rec.dt);
        let mut a = build(&model, &cfg).unwrap();
        for k in 0..600 {
            a.step(&rec.sample(k)).unwrap();
        }
        let mut bytes = Vec::new();
        a.save_state(&mut bytes);
        let mut b = build(&model, &cfg).unwrap();
        b.load_state(&bytes).unwrap();
        for k in 600..rec.len() {
            a.step(&rec.sample(k)).unwrap();
            b.step(&rec.sample(k)).unwrap();
            for (x, y) in a.q_hat().iter().chain(a.u_hat()).zip(b.q_hat().iter().chain(b.u_hat())) {
                assert_eq!(x.to_bits(), y.to_bits(), "{}: continuation differs at sample {}", kind, k);
            }
        }
        // Restoring into the same instance rewinds it.
        let mut again = Vec::new();
        b.save_state(&mut again);
        a.load_state(&again).unwrap();

        // Wrong kind, truncated, trailing and corrupted states are refused
        // with a message, and leave the observer usable.
        let other = if kind == ObserverKind::Simulation { ObserverKind::BaumannLeine } else { ObserverKind::Simulation };
        let mut c = build(&model, &ObserverConfig::new(&model, other, rec.dt)).unwrap();
        let e = c.load_state(&bytes).unwrap_err();
        assert!(e.to_string().contains("saved by a"), "{}", e);
        assert!(b.load_state(&bytes[..bytes.len() - 1]).is_err());
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(b.load_state(&longer).is_err());
        let mut nan = bytes.clone();
        nan[24..32].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(b.load_state(&nan).unwrap_err().to_string().contains("non-finite"));
        let mut bad_magic = bytes.clone();
        bad_magic[0] = b'X';
        assert!(b.load_state(&bad_magic).is_err());
        b.step(&rec.sample(0)).unwrap();
    }
}

#[test]
fn bad_samples_are_refused_and_leave_the_state_unchanged() {
    let model = Model::thesis_oscillator();
    let rec = run_plant(&model, &PlantConfig::chapter7(0.2, 3)).unwrap();
    for kind in KNOWN_IMPACT {
        let mut obs = build(&model, &ObserverConfig::new(&model, kind, rec.dt)).unwrap();
        for k in 0..100 {
            obs.step(&rec.sample(k)).unwrap();
        }
        let (q, u) = (obs.q_hat().to_vec(), obs.u_hat().to_vec());
        let bad = [
            Sample { y: &[0.0], f: &[0.0], contact: &[false] },
            Sample { y: &[0.0, 0.0], f: &[f64::NAN], contact: &[false] },
            Sample { y: &[0.0, f64::INFINITY], f: &[0.0], contact: &[false] },
            Sample { y: &[0.0, 0.0], f: &[0.0], contact: &[] },
        ];
        for s in bad {
            assert!(matches!(obs.step(&s), Err(ObserverError::BadSample(_))), "{}", kind);
            assert_eq!(obs.q_hat(), &q[..]);
            assert_eq!(obs.u_hat(), &u[..]);
        }
        obs.step(&rec.sample(100)).unwrap();
    }
}

#[test]
fn observers_work_for_more_degrees_of_freedom_and_constraints() {
    // Nothing is hard-wired to 2 DOF: a 3-DOF chain with two stops.
    let text = r#"
name = "chain3"
[system]
mass = [[0.5, 0.0, 0.0], [0.0, 0.7, 0.0], [0.0, 0.0, 0.6]]
damping = [[0.8, 0.0, 0.0], [0.0, 0.8, 0.0], [0.0, 0.0, 0.8]]
stiffness = [[3000.0, -1000.0, 0.0], [-1000.0, 2500.0, -800.0], [0.0, -800.0, 1800.0]]
force_input = [[1.0], [0.0], [0.0]]
[[constraint]]
w = [0.0, -1.0, 0.0]
offset = 0.0005
restitution = 0.3
[[constraint]]
w = [0.0, 0.0, 1.0]
offset = 0.0008
restitution = 0.1
[[friction]]
w = [-1.0, 0.0, 0.0]
mu = 0.03
normal_force = 4.9
[measurement]
output = [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]]
"#;
    let model = Model::from_toml_str(text).unwrap();
    let mut cfg = PlantConfig::noise_free(10.0, 1e-3);
    cfg.q0 = vec![0.001, -0.0002, 0.0003];
    cfg.u0 = vec![0.1, 0.05, -0.05];
    cfg.excitation.amplitude = 6.0;
    let rec = run_plant(&model, &cfg).unwrap();
    for j in 0..2 {
        let closed = (0..rec.len()).filter(|&k| rec.contact(k)[j]).count();
        assert!(closed > 20, "constraint {} should be hit ({} samples)", j, closed);
    }
    for (kind, bound) in
        [(ObserverKind::BaumannLeine, 0.015), (ObserverKind::TanwaniReduced, 0.005), (ObserverKind::TanwaniFull, 0.005)]
    {
        let (eq0, eu0) = relative_errors(&rec, &model, kind, 0.0, 0.5);
        let (eq, eu) = relative_errors(&rec, &model, kind, 5.0, 10.0);
        println!("{}: mean over 5-10 s q {:.3}% u {:.3}% (0-0.5 s: {:.3}% {:.3}%)", kind, 100.0 * mean(&eq), 100.0 * mean(&eu), 100.0 * mean(&eq0), 100.0 * mean(&eu0));
        assert!(mean(&eq) < bound && mean(&eu) < bound, "{}: {:e} / {:e}", kind, mean(&eq), mean(&eu));
    }
    let qs: Vec<f64> = (0..rec.len()).map(|k| norm(rec.q(k))).collect();
    assert!(qs.iter().cloned().fold(0.0, f64::max) > 1e-3);
}
