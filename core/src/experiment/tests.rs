//! Unit tests of the virtual experiment.

use super::config::{PlantConfig, CHAPTER7_DT, CHAPTER7_SUBSTEPS};
use super::recording::run_plant;
use super::run::ObserverRun;
use super::truth::{RestitutionLaw, SpringMode, TruthStepper};
use crate::model::Model;
use crate::observer::ObserverKind;
use nalgebra::DMatrix;

/// The truth with the spring mode, started on the highest mode of the
/// undamped 3-DOF system (block 1, block 2 without m_s, spring mass),
/// oscillates at that mode's eigenfrequency (linear vibration theory,
/// computed here independently), which is the §7.5 ≈ 100 Hz.
#[test]
fn spring_mode_oscillates_at_the_eigenfrequency_of_the_three_mass_system() {
    let mut model = Model::thesis_oscillator();
    model.friction.clear();
    model.constraints[0].offset = 1.0; // stop far away: free vibration
    let mode = SpringMode::chapter7(&model);
    let j = mode.dof;
    // 3-DOF reference: coordinates (q1, q2, x_s).
    let mut m = DMatrix::zeros(3, 3);
    let mut k = DMatrix::zeros(3, 3);
    for a in 0..2 {
        m[(a, a)] = model.mass[(a, a)];
        for b in 0..2 {
            k[(a, b)] = model.stiffness[(a, b)];
        }
    }
    m[(j, j)] -= mode.mass;
    m[(2, 2)] = mode.mass;
    k[(j, j)] += mode.stiffness;
    k[(2, 2)] += mode.stiffness;
    k[(j, 2)] -= mode.stiffness;
    k[(2, j)] -= mode.stiffness;
    let s = DMatrix::from_diagonal(&m.diagonal().map(|x| 1.0 / x.sqrt()));
    let eig = (&s * &k * &s).symmetric_eigen();
    let top = (0..3).max_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b])).unwrap();
    let f_ref = eig.eigenvalues[top].sqrt() / (2.0 * std::f64::consts::PI);
    assert!((f_ref - 100.0).abs() < 5.0, "reference frequency {} Hz", f_ref);
    let shape = &s * eig.eigenvectors.column(top) * (1e-4 / (&s * eig.eigenvectors.column(top)).amax());

    let h = CHAPTER7_DT / CHAPTER7_SUBSTEPS as f64;
    let q0 = [shape[0], shape[1]];
    let mut t = TruthStepper::with_spring_mode(&model, h, RestitutionLaw::Nominal, &q0, &[0.0, 0.0], mode).unwrap();
    t.spring.as_mut().unwrap().x = shape[2];
    let rel = |t: &TruthStepper| t.spring.as_ref().unwrap().x - t.q()[j];
    let (mut prev, mut crossings) = (rel(&t), Vec::new());
    for step in 1..=4000 {
        t.step(&[0.0]).unwrap();
        let r = rel(&t);
        if prev < 0.0 && r >= 0.0 {
            crossings.push(step as f64 * h - h * r / (r - prev));
        }
        prev = r;
    }
    assert!(crossings.len() >= 10, "{} upward crossings", crossings.len());
    let f = (crossings.len() - 1) as f64 / (crossings.last().unwrap() - crossings[0]);
    assert!((f - f_ref).abs() < 0.01 * f_ref, "simulated {} Hz vs eigenfrequency {} Hz", f, f_ref);
    assert!(t.active().iter().all(|a| !a), "no contact expected");
}

/// A resampled recording sees the same truth at the shared instants,
/// with its own noise draws; the original stream is not affected.
#[test]
fn resampled_recording_has_the_same_truth_on_the_common_grid() {
    let model = Model::thesis_oscillator();
    let coarse = PlantConfig::chapter7(0.5, 3);
    let fine = coarse.resampled(2e-4).unwrap();
    assert_eq!(fine.substeps, 4);
    assert!(coarse.resampled(1.2e-4).is_err(), "not a whole number of 50 µs truth steps");
    let (a, b) = (run_plant(&model, &coarse).unwrap(), run_plant(&model, &fine).unwrap());
    assert_eq!(b.len(), 5 * (a.len() - 1) + 1);
    let mut worst = 0.0f64;
    for k in 0..a.len() {
        for (x, y) in a.q(k).iter().zip(b.q(5 * k)).chain(a.u(k).iter().zip(b.u(5 * k))) {
            worst = worst.max((x - y).abs());
        }
    }
    assert!(worst < 1e-12, "truths differ by {:e}", worst);
    assert_ne!(a.y(1), b.y(5), "the fine stream has its own noise draws");
    assert!(!a.impacts.is_empty() && a.impacts.len() == b.impacts.len());
    // Evaluated every 5th fine sample, a run that copies the truth has no error.
    let run = ObserverRun {
        kind: ObserverKind::Simulation,
        n: 2,
        q_hat: b.q.clone(),
        u_hat: b.u.clone(),
        valid: vec![true; b.len()],
    };
    assert_eq!(run.summary_every(&b, 5).e_u, 0.0);
}

/// Without the model's springs and dampers, block and spring mass only
/// exchange momentum: m_block u_j + m_s v_s stays at its initial value.
#[test]
fn spring_mode_conserves_momentum_between_block_and_spring_mass() {
    let mut model = Model::thesis_oscillator();
    model.friction.clear();
    model.constraints[0].offset = 1.0;
    model.stiffness.fill(0.0);
    model.damping.fill(0.0);
    let mode = SpringMode::chapter7(&model);
    let j = mode.dof;
    let m_b = model.mass[(j, j)] - mode.mass;
    let h = CHAPTER7_DT / CHAPTER7_SUBSTEPS as f64;
    let mut t = TruthStepper::with_spring_mode(&model, h, RestitutionLaw::Nominal, &[0.0, 0.0], &[0.0, 0.1], mode).unwrap();
    t.spring.as_mut().unwrap().v = 0.0;
    let p0 = m_b * 0.1;
    let (mut max_rel, mut swing) = (0.0f64, 0.0f64);
    for _ in 0..2000 {
        t.step(&[0.0]).unwrap();
        let p = m_b * t.u()[j] + mode.mass * t.spring.as_ref().unwrap().v;
        max_rel = max_rel.max(((p - p0) / p0).abs());
        swing = swing.max((t.u()[j] - 0.1).abs());
    }
    assert!(max_rel < 1e-10, "momentum drift {:e}", max_rel);
    // The exchange really happens: the block velocity swings by up to
    // 2 m_s/(m_s + m_b) · 0.1 m/s ≈ 5.6 mm/s.
    assert!(swing > 4e-3, "block velocity swing {}", swing);
}
