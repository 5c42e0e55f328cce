//! The exact split of the LMI into uncoupled groups (lmi::groups, with
//! its proof): on a model made of two uncoupled copies of the seed's
//! two-mass oscillator, the split solve and the undivided one agree on
//! the verdict, the phase-1 margin t* and the phase-2 optimum, and both
//! gain sets pass the independent certificate.

use impactobs_core::model::Constraint;
use impactobs_core::observer::ObserverKind;
use impactobs_core::{DiscreteLcs, Model};
use impactobs_design::{self as design, DesignOptions, Diagnostics, Objective, Outcome};
use nalgebra::{DMatrix, DVector};

/// Block-diagonal model of `a` and `b` (no coupling of any kind).
fn uncoupled(a: &Model, b: &Model) -> Model {
    let (na, nb) = (a.mass.nrows(), b.mass.nrows());
    let n = na + nb;
    let diag = |x: &DMatrix<f64>, y: &DMatrix<f64>| {
        let mut m = DMatrix::zeros(x.nrows() + y.nrows(), x.ncols() + y.ncols());
        m.view_mut((0, 0), x.shape()).copy_from(x);
        m.view_mut(x.shape(), y.shape()).copy_from(y);
        m
    };
    let mut out = a.clone();
    out.name = "two uncoupled two-mass oscillators".into();
    out.mass = diag(&a.mass, &b.mass);
    out.damping = diag(&a.damping, &b.damping);
    out.stiffness = diag(&a.stiffness, &b.stiffness);
    out.force_input = diag(&a.force_input, &b.force_input);
    let lift = |c: &Constraint, off: usize, len: usize| Constraint {
        w: DVector::from_fn(n, |i, _| if i >= off && i < off + len { c.w[i - off] } else { 0.0 }),
        ..c.clone()
    };
    out.constraints = a.constraints.iter().map(|c| lift(c, 0, na)).chain(b.constraints.iter().map(|c| lift(c, na, nb))).collect();
    out.friction = Vec::new();
    // y = (q_a, q_b): output columns (q, u) of the combined state.
    let (pa, pb) = (a.output.nrows(), b.output.nrows());
    let mut y = DMatrix::zeros(pa + pb, 2 * n);
    for r in 0..pa {
        for c in 0..na {
            y[(r, c)] = a.output[(r, c)];
            y[(r, n + c)] = a.output[(r, na + c)];
        }
    }
    for r in 0..pb {
        for c in 0..nb {
            y[(pa + r, na + c)] = b.output[(r, c)];
            y[(pa + r, n + na + c)] = b.output[(r, nb + c)];
        }
    }
    out.output = y;
    out.validate().expect("combined model is valid");
    out
}

fn two_copies() -> Model {
    let a = Model::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../core/models/two-mass.toml")).expect("two-mass.toml");
    // The second copy twice as stiff and heavier, so the two groups differ.
    let mut b = a.clone();
    b.stiffness *= 2.0;
    b.mass *= 1.5;
    uncoupled(&a, &b)
}

/// States (q, u) = indices 0..4, 4..8: copy A holds q0, q1, u0, u1;
/// outputs 0, 1 and constraint 0 are A's. Every gain entry between the
/// copies is exactly zero.
fn assert_uncoupled(g: &impactobs_core::observer::Gains, kind: ObserverKind) {
    let state_copy = |i: usize| (i % 4) / 2;
    for (l, row_copy) in [(&g.l1, true), (&g.l3, true), (&g.l5, true), (&g.l2, false), (&g.l4, false), (&g.l6, false)] {
        for i in 0..l.nrows() {
            for j in 0..l.ncols() {
                let copy = if row_copy { state_copy(i) } else { i };
                if copy != j / 2 {
                    assert_eq!(l[(i, j)], 0.0, "{kind:?}: gain ({i}, {j}) couples the copies");
                }
            }
        }
    }
}

#[test]
fn split_design_matches_undivided() {
    let lcs = DiscreteLcs::new(&two_copies(), 1e-3);
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
        let opts = DesignOptions::default();
        assert_eq!(opts.objective, Objective::SmallGains);
        let (mut da, mut db) = (Diagnostics::default(), Diagnostics::default());
        let a = design::design_passivity(&lcs, kind, &opts, None, true, &mut da).unwrap();
        let b = design::design_passivity(&lcs, kind, &opts, None, false, &mut db).unwrap();
        assert_eq!((da.blocks, db.blocks), (2, 1), "{kind:?}: the two copies are two groups");
        assert_eq!(a.outcome, Outcome::Feasible, "{kind:?} split: {:?}", a.note);
        assert_eq!(b.outcome, Outcome::Feasible, "{kind:?} undivided: {:?}", b.note);
        // Here t* is at the cap −PHASE1_CAP in both, so this only checks
        // that neither run stopped short; the phase-2 optimum below is the
        // real comparison. (Below the cap, with μ → 1, the solves are only
        // AlmostSolved: at μ = 0.9997 t* is −0.00630 split / −0.00642
        // undivided, agreeing to the solver's reduced accuracy.)
        assert!((a.margin_t - b.margin_t).abs() <= 1e-6 * b.margin_t.abs().max(1e-3), "{kind:?}: t* {} vs {}", a.margin_t, b.margin_t);
        let (ga, gb) = (da.phase2_objective, db.phase2_objective);
        assert!(gb > 0.0 && (ga - gb).abs() <= 1e-4 * gb, "{kind:?}: phase-2 optimum {ga} vs {gb}");
        assert!(a.certificate.as_ref().unwrap().holds && b.certificate.as_ref().unwrap().holds);
        // The split gains are block diagonal: no gain from one copy's
        // outputs to the other copy's states.
        assert_uncoupled(&a.gains.unwrap(), kind);
        // The public entry point takes the split: its gains are exactly
        // block diagonal too (the undivided solve's are not, to rounding).
        let c = design::design(&lcs, kind, &opts).unwrap();
        assert_eq!(c.outcome, Outcome::Feasible);
        assert_uncoupled(&c.gains.unwrap(), kind);
        assert_eq!(c.margin_t, a.margin_t);
    }
}

/// The robust objective runs undivided on the same model (its LMI is
/// well within the size limit) and certifies, with the independent ℓ2
/// check.
#[test]
fn robust_certifies_the_uncoupled_model_undivided() {
    let lcs = DiscreteLcs::new(&two_copies(), 1e-3);
    let opts = DesignOptions { objective: Objective::Robust, ..DesignOptions::default() };
    let d = design::design(&lcs, ObserverKind::Passivity, &opts).unwrap();
    assert!(d.certified(), "{:?}", d.note);
    assert!(d.l2_certificate.as_ref().is_some_and(|c| c.holds) && d.gamma.is_some());
}
