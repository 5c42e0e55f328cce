//! The solver-independent certificate check (analysis::certify) against a
//! second implementation of (6.40)/(6.44), its handling of bad input, and
//! designs for models other than §6.5's (nothing is hard-wired to 2 DOF).

mod common_design;

use common_design::{assert_certified, case_output, independent_h};
use impactobs_core::analysis::{self, certify};
use impactobs_design::{self as design, DesignError, DesignOptions, Outcome};
use impactobs_core::observer::{Gains, ObserverKind};
use impactobs_core::{DiscreteLcs, Model};
use nalgebra::DMatrix;

fn feasible(case: usize, dt: f64, kind: ObserverKind) -> (DiscreteLcs, Gains) {
    let lcs = DiscreteLcs::new(&Model::two_mass(Some(case_output(case))), dt);
    let d = design::design(&lcs, kind, &DesignOptions::default()).unwrap();
    (lcs, d.gains.expect("feasible"))
}

fn independent_holds(lcs: &DiscreteLcs, kind: ObserverKind, g: &Gains) -> bool {
    let h = independent_h(lcs, kind, g);
    let h = (&h + h.transpose()) * 0.5;
    let k = h.nrows();
    let d: Vec<f64> = (0..k).map(|i| if h[(i, i)] != 0.0 { 1.0 / h[(i, i)].abs().sqrt() } else { 1.0 }).collect();
    let hs = DMatrix::from_fn(k, k, |i, j| h[(i, j)] * d[i] * d[j]);
    hs.symmetric_eigenvalues().max() <= analysis::CERT_TOL && g.p.clone().symmetric_eigenvalues().min() > 0.0
}

#[test]
fn passivity_matrix_agrees_with_second_implementation() {
    for (case, kind) in [(1, ObserverKind::Passivity), (1, ObserverKind::ExtendedPassivity), (2, ObserverKind::ExtendedPassivity)] {
        let (lcs, g) = feasible(case, 1e-3, kind);
        let err = analysis::error_dynamics(&lcs, kind, &g).unwrap();
        let h1 = analysis::passivity_matrix(&err, &g.p, g.mu);
        let h2 = independent_h(&lcs, kind, &g);
        let h2 = (&h2 + h2.transpose()) * 0.5;
        assert!((&h1 - &h2).amax() <= 1e-9 * h2.amax(), "case {case} {kind}");
        assert!(certify(&lcs, kind, &g).holds);
    }
}

/// Perturbed gains: certify and the second implementation decide alike,
/// and large perturbations break the certificate.
#[test]
fn certify_decides_like_an_independent_eigenvalue_check() {
    let (lcs, g) = feasible(2, 1e-3, ObserverKind::ExtendedPassivity);
    let kind = ObserverKind::ExtendedPassivity;
    let mut broken = 0;
    for (which, factor) in [(1, 1.0 + 1e-9), (1, 3.0), (2, 1.5), (3, -1.0), (4, 0.0), (5, 2.0), (6, 10.0), (0, 1e3)] {
        let mut h = g.clone();
        match which {
            0 => h.mu *= factor,
            1 => h.l1 *= factor,
            2 => h.l2 *= factor,
            3 => h.l3 *= factor,
            4 => h.l4 *= factor,
            5 => h.l5 *= factor,
            _ => h.l6 *= factor,
        }
        if which == 0 {
            h.mu = h.mu.min(0.5);
        }
        let c = certify(&lcs, kind, &h);
        assert_eq!(c.holds, independent_holds(&lcs, kind, &h) && c.lcp_p_matrix, "L{which} × {factor}: {c:?}");
        if !c.holds {
            broken += 1;
            assert!(c.reason.is_some());
        }
    }
    assert!(broken >= 5, "large perturbations must break the certificate ({broken})");
    // P scaled far away also breaks it (the LMI is not homogeneous in P).
    let mut h = g.clone();
    h.p *= 1e4;
    assert!(!certify(&lcs, kind, &h).holds);
}

#[test]
fn certify_rejects_bad_input_without_panicking() {
    let (lcs, g) = feasible(1, 1e-3, ObserverKind::Passivity);
    let kind = ObserverKind::Passivity;
    let mut cases: Vec<(&str, Gains)> = Vec::new();
    let mut x = g.clone();
    x.l1 = DMatrix::zeros(3, 2);
    cases.push(("L1 size", x));
    let mut x = g.clone();
    x.l2[(0, 0)] = f64::NAN;
    cases.push(("NaN", x));
    let mut x = g.clone();
    x.p[(0, 1)] += 1.0;
    cases.push(("asymmetric P", x));
    let mut x = g.clone();
    x.p = -x.p.clone();
    cases.push(("negative P", x));
    let mut x = g.clone();
    x.mu = 0.0;
    cases.push(("mu = 0", x));
    let mut x = g.clone();
    x.p = DMatrix::zeros(0, 0);
    cases.push(("empty P", x));
    for (what, x) in cases {
        let c = certify(&lcs, kind, &x);
        assert!(!c.holds, "{what}");
        assert!(c.reason.is_some(), "{what}");
    }
    // The basic gains are not extended gains (L3..L6 missing).
    assert!(!certify(&lcs, ObserverKind::ExtendedPassivity, &g).holds);
    assert!(!certify(&lcs, ObserverKind::TanwaniFull, &g).holds);
    // Extended needs a position-only output.
    let mut m = Model::two_mass(None);
    m.output = DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 1.0]);
    let vel = DiscreteLcs::new(&m, 1e-3);
    assert!(matches!(
        design::design(&vel, ObserverKind::ExtendedPassivity, &DesignOptions::default()),
        Err(DesignError::Invalid(_))
    ));
    assert!(matches!(design::design(&lcs, ObserverKind::Deadbeat, &DesignOptions::default()), Err(DesignError::Invalid(_))));
    let bad_mu = DesignOptions { mu: 1.5, ..DesignOptions::default() };
    assert!(design::design(&lcs, ObserverKind::Passivity, &bad_mu).is_err());
}

/// Chapter 7's oscillator and a 3-DOF chain with two stops: the design
/// runs, every feasible answer is certified, and the oscillator with both
/// positions measured (like case I) is feasible.
#[test]
fn designs_for_other_models_are_certified() {
    let osc = Model::thesis_oscillator();
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        let lcs = DiscreteLcs::new(&osc, 1e-3);
        let d = design::design(&lcs, kind, &DesignOptions::default()).unwrap();
        assert_eq!(d.outcome, Outcome::Feasible, "oscillator {kind}: {:?}", d.note);
        assert_certified(&lcs, kind, d.gains.as_ref().unwrap(), "oscillator");
    }
    let toml = r#"
name = "chain3"
[system]
mass        = [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 0.5]]
damping     = [[0.6, -0.3, 0.0], [-0.3, 0.6, -0.3], [0.0, -0.3, 0.3]]
stiffness   = [[2000.0, -1000.0, 0.0], [-1000.0, 2000.0, -1000.0], [0.0, -1000.0, 1000.0]]
force_input = [[1.0], [0.0], [0.0]]
[[constraint]]
w = [0.0, 0.0, -1.0]
offset = 0.01
restitution = 0.7
[[constraint]]
w = [0.0, 1.0, 0.0]
offset = 0.02
restitution = 0.5
[measurement]
output = [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]]
"#;
    let chain = Model::from_toml_str(toml).unwrap();
    let lcs = DiscreteLcs::new(&chain, 1e-3);
    let w = analysis::DeadbeatWindow::new(&lcs).unwrap();
    assert_eq!(w.rank, 6);
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        let d = design::design(&lcs, kind, &DesignOptions::default()).unwrap();
        assert_eq!(d.outcome, Outcome::Feasible, "chain {kind}: {:?} {:?}", d.note, d.margin_t);
        let g = d.gains.as_ref().unwrap();
        assert_eq!(g.l1.shape(), (6, 3));
        assert_eq!(g.l2.shape(), (2, 3));
        assert_certified(&lcs, kind, g, "chain");
    }
}
