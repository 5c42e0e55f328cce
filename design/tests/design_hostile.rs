//! Hostile input to the LMI design (issue 10, items 1, 4, 5): every
//! case is answered at once, with a refusal naming what is wrong and what
//! would work, or with a certified result — never a panic or a hang.

use impactobs_design::{self as design, DesignError, DesignOptions};
use impactobs_core::observer::ObserverKind;
use impactobs_core::{DiscreteLcs, Model};
use nalgebra::{DMatrix, DVector};

const KINDS: [ObserverKind; 2] = [ObserverKind::Passivity, ObserverKind::ExtendedPassivity];

fn refusal(lcs: &DiscreteLcs, kind: ObserverKind) -> String {
    match design::design(lcs, kind, &DesignOptions::default()) {
        Err(DesignError::Invalid(msg)) => msg,
        other => panic!("{:?} at dt = {:e}: expected a refusal, got {:?}", kind, lcs.dt, other.map(|d| d.outcome)),
    }
}

/// Items 1 and 5: subnormal and huge steps (1/Δt and Δt² overflow in the
/// scaled system of §6.5) are refused with the usable range, which is
/// derived from the model and contains the §6.5 steps.
#[test]
fn extreme_time_steps_are_refused_with_the_usable_range() {
    let model = Model::two_mass(None);
    for kind in KINDS {
        let (lo, hi) = design::model_dt_range(&model, kind);
        assert!(lo < 1e-4 && hi > 2e-3, "{kind:?}: usable range [{lo:e}, {hi:e}] must contain the §6.5 steps");
        for dt in [1e-310, 1e-320, 5e-324, 1e300, 1e10, 1e3] {
            let msg = refusal(&DiscreteLcs::new(&model, dt), kind);
            assert!(msg.contains(&format!("dt = {:e} s", dt)) && msg.contains(" s <= dt <= "), "{kind:?}: message must name dt and a range: {msg}");
            // From the model itself: the exact range.
            let Err(DesignError::Invalid(msg)) = design::check_model_dt(&model, kind, dt) else { panic!("{kind:?} dt = {dt:e} accepted") };
            assert!(msg.contains(&format!("{:.3e} s <= dt <= {:.3e} s", lo, hi)), "{kind:?} dt = {dt:e}: {msg}");
        }
        // dt = 1e3 s is inside the f64 window: design's own check names the model's range.
        let msg = refusal(&DiscreteLcs::new(&model, 1e3), kind);
        assert!(msg.contains(&format!("{:.3e} s <= dt <= {:.3e} s", lo, hi)), "{kind:?}: {msg}");
        // Just inside the range the design answers (no refusal).
        let inside = DiscreteLcs::new(&model, hi * 0.9);
        assert!(design::design(&inside, kind, &DesignOptions::default()).is_ok());
    }
    // The range depends on the model: ten times stiffer, √10 times shorter bound.
    let mut stiff = model.clone();
    stiff.stiffness *= 10.0;
    let (_, hi1) = design::model_dt_range(&model, ObserverKind::Passivity);
    let (_, hi10) = design::model_dt_range(&stiff, ObserverKind::Passivity);
    assert!((hi1 / hi10 - 10f64.sqrt()).abs() < 1e-9, "{hi1} / {hi10}");
}

/// Item 4: models whose scaled problem spans more than f64 or the
/// solver's tolerance can resolve are refused up front as badly scaled.
#[test]
fn badly_scaled_models_are_refused() {
    let base = Model::two_mass(None);
    let mut cases = Vec::new();
    let mut m = base.clone();
    m.stiffness = DMatrix::from_diagonal(&DVector::from_element(2, 1e300));
    cases.push(("stiffness diag(1e300)", m));
    let mut m = base.clone();
    m.mass = DMatrix::from_diagonal(&DVector::from_element(2, 1e-300));
    cases.push(("mass diag(1e-300)", m));
    let mut m = base.clone();
    m.stiffness[(0, 1)] = 1e308;
    cases.push(("K entry 1e308", m));
    let mut m = base.clone();
    m.damping[(1, 1)] = 1e308;
    cases.push(("D entry 1e308", m));
    for (what, model) in cases {
        model.validate().expect("the model file itself is valid");
        let lcs = DiscreteLcs::new(&model, 1e-3);
        for kind in KINDS {
            let msg = refusal(&lcs, kind);
            assert!(msg.contains("badly scaled") || msg.contains("outside the range") || msg.contains("overflows"), "{what}, {kind:?}: {msg}");
        }
    }
}
