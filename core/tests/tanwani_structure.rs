//! How much the full Tanwani observer (5.26)–(5.28) can differ from the
//! reduced one (5.22)/(7.3) by structure: the frequency-domain gap
//! `full_vs_reduced_velocity_gap` against its closed form for a diagonal
//! model, and against the two time-stepped observers under a constant
//! unmodelled force, whose steady states are known exactly.

use impactobs_core::observer::tanwani::full_vs_reduced_velocity_gap;
use impactobs_core::observer::{build, ObserverConfig, ObserverKind, Sample};
use impactobs_core::Model;
use nalgebra::{DMatrix, DVector};

const L: f64 = 150.0;

#[test]
fn gap_matches_its_closed_form_for_the_chapter_7_oscillator() {
    // Diagonal M, D and L1 = L2 = l I: G = diag(l2 / ((s + l1)(s m_i + d_i + m_i L) + l2)),
    // whose modulus is largest at ω = 0 here (B² > 2Am, see the doc of the function).
    let model = Model::thesis_oscillator();
    let eye = DMatrix::<f64>::identity(2, 2);
    for (l1, l2) in [(150.0, 150.0), (40.0, 900.0), (300.0, 10.0)] {
        let gap = full_vs_reduced_velocity_gap(&model, L, &(&eye * l1), &(&eye * l2)).unwrap();
        let closed = (0..2)
            .map(|i| {
                let (m, d) = (model.mass[(i, i)], model.damping[(i, i)]);
                let (a, b) = (l1 * (d + m * L) + l2, l1 * m + d + m * L);
                assert!(b * b > 2.0 * a * m, "sup at ω = 0 assumed for l1 = {}, l2 = {}", l1, l2);
                l2 / a
            })
            .fold(0.0, f64::max);
        assert!((gap - closed).abs() <= 1e-12 * closed, "l1 = {} l2 = {}: gap {} vs closed form {}", l1, l2, gap, closed);
    }
    // The seed's gains: below 1 %, an order of magnitude under the
    // 1.8 % vs 2.0 % split of Table 7.2.
    let seed_gap = full_vs_reduced_velocity_gap(&model, L, &(&eye * L), &(&eye * L)).unwrap();
    assert!(seed_gap > 0.009 && seed_gap < 0.0095, "seed gains: gap {}", seed_gap);
    assert!(seed_gap < 0.1 * (2.0 / 1.8 - 1.0));
}

#[test]
fn gap_refuses_gains_that_violate_7_5() {
    let model = Model::thesis_oscillator();
    let eye = DMatrix::<f64>::identity(2, 2);
    assert!(full_vs_reduced_velocity_gap(&model, L, &(&eye * -1.0), &eye).is_err());
    assert!(full_vs_reduced_velocity_gap(&model, f64::NAN, &eye, &eye).is_err());
}

/// Truth at rest under a constant force w the observers do not know
/// (f = 0 to them): q = K⁻¹ w, u = 0. The steady velocity errors are
/// ũ_red = (D + M L)⁻¹ w and ũ_full = (D + M L + L2 L1⁻¹)⁻¹ w, i.e. R(0)⁻¹ w
/// and (R(0) + E(0))⁻¹ w of the gap's derivation.
#[test]
fn time_stepped_observers_settle_where_the_frequency_analysis_says() {
    let mut model = Model::thesis_oscillator();
    model.friction.clear(); // friction would stick the estimate at rest
    let eye = DMatrix::<f64>::identity(2, 2);
    let (l1, l2) = (&eye * L, &eye * L);
    let r0 = &model.damping + &model.mass * L;
    let e0 = &l2 * l1.clone().try_inverse().unwrap();
    for w in [DVector::from_column_slice(&[0.0, -1.0]), DVector::from_column_slice(&[0.7, -0.4])] {
        let q = model.stiffness.clone().try_inverse().unwrap() * &w;
        assert!(q[1] < -1e-4, "the stop (g = −q2) stays open");
        let mut settled = Vec::new();
        for kind in [ObserverKind::TanwaniReduced, ObserverKind::TanwaniFull] {
            let cfg = ObserverConfig::new(&model, kind, 1e-3);
            let mut obs = build(&model, &cfg).unwrap();
            for _ in 0..5000 {
                obs.step(&Sample { y: q.as_slice(), f: &[0.0], contact: &[false] }).unwrap();
            }
            settled.push(-DVector::from_column_slice(obs.u_hat()));
        }
        let expect_red = r0.clone().try_inverse().unwrap() * &w;
        let expect_full = (&r0 + &e0).try_inverse().unwrap() * &w;
        for (got, want, name) in [(&settled[0], &expect_red, "reduced"), (&settled[1], &expect_full, "full")] {
            assert!((got - want).norm() <= 1e-9 * want.norm(), "{}: ũ = {} vs {}", name, got, want);
        }
        let split = (&settled[1] - &settled[0]).norm() / settled[0].norm();
        let gap = full_vs_reduced_velocity_gap(&model, L, &l1, &l2).unwrap();
        assert!(split <= gap * (1.0 + 1e-9), "split {} above the gap {}", split, gap);
        if w[0] == 0.0 {
            // A force on mass 2 only is the worst direction: the bound is attained.
            assert!((split - gap).abs() <= 1e-6 * gap, "split {} vs gap {}", split, gap);
        }
    }
}
