//! Hostile input to the LMI design (issue 10, items 1, 3, 4, 5): every
//! case is answered at once, with a refusal naming what is wrong and what
//! would work, or with a certified result — never a panic or a hang.

use impactobs_design::{self as design, DesignError, DesignOptions, Objective, Outcome};
use impactobs_core::model::MassLine;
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


/// Item 3: the 50-DOF diagonal model with y = q (main allocated 1.7 GB
/// and more, then aborted) splits into 50 exact blocks and is designed;
/// the certificate is the independent eigenvalue check of the whole
/// 100-state system.
#[test]
fn fifty_dof_diagonal_model_is_designed() {
    let lcs = DiscreteLcs::new(&Model::uncoupled(50), 1e-3);
    for kind in KINDS {
        let d = design::design(&lcs, kind, &DesignOptions::default()).unwrap();
        assert_eq!(d.outcome, Outcome::Feasible, "{kind:?}: {:?}", d.note);
        assert!(d.certified(), "{kind:?}");
    }
}

/// Item 3: 200 DOF with 200 constraints. Uncoupled it is designed (200
/// blocks of order 5); coupled (a chain) its single block of order 1000 is
/// refused before the SDP is built, naming the limit and the split.
#[test]
fn two_hundred_dof_two_hundred_constraints_answered_or_refused_up_front() {
    let model = Model::uncoupled(200);
    let lcs = DiscreteLcs::new(&model, 1e-3);
    let d = design::design(&lcs, ObserverKind::Passivity, &DesignOptions::default()).unwrap();
    assert_eq!(d.outcome, Outcome::Feasible, "{:?}", d.note);
    assert!(d.certified());

    let chain = MassLine { link_stiffness: 100.0, ..MassLine::uncoupled(200) }.model("coupled-200");
    let lcs = DiscreteLcs::new(&chain, 1e-3);
    for kind in KINDS {
        let msg = refusal(&lcs, kind);
        assert!(msg.contains("too large") && msg.contains("order 1000") && msg.contains(&design::MAX_LMI_DIM.to_string()), "{msg}");
        assert!(msg.contains("split"), "the refusal says what would work: {msg}");
    }
}

/// The size limit: a coupled model whose single block just exceeds
/// MAX_LMI_DIM is refused. On the 50-DOF diagonal model the split
/// designs, the robust objective (undivided) is refused, and the Kalman
/// objective returns its gains uncertified, saying why.
#[test]
fn size_limit_is_checked_before_the_sdp_is_built() {
    let chain = |n: usize| MassLine { link_stiffness: 100.0, stops: vec![0], ..MassLine::uncoupled(n) }.model("coupled");
    // Order 2·2n + 1: n = 32 gives 129 > 125.
    let n = design::MAX_LMI_DIM / 4 + 1;
    let over = DiscreteLcs::new(&chain(n), 1e-3);
    let msg = refusal(&over, ObserverKind::Passivity);
    assert!(msg.contains(&format!("order {} (1 block)", 4 * n + 1)), "{msg}");
    let lcs = DiscreteLcs::new(&Model::uncoupled(50), 1e-3);
    let robust = DesignOptions { objective: Objective::Robust, ..DesignOptions::default() };
    match design::design(&lcs, ObserverKind::Passivity, &robust) {
        Err(DesignError::Invalid(msg)) => assert!(msg.contains("too large") && msg.contains("undivided"), "{msg}"),
        other => panic!("robust: expected the size refusal, got {:?}", other.map(|d| d.outcome)),
    }
    let kalman = DesignOptions { objective: Objective::Kalman, ..DesignOptions::default() };
    let d = design::design(&lcs, ObserverKind::Passivity, &kalman).unwrap();
    assert!(d.feasible() && !d.certified(), "{:?}", d.note);
    assert_eq!(d.gains.as_ref().unwrap().l1.shape(), (100, 50));
    assert!(d.note.as_ref().unwrap().contains("too large"), "{:?}", d.note);
}

/// The channel-scale limit: masses (with stiffness and damping, so the
/// time scales and the Δt range stay those of §6.5) in units 1e±20 give
/// a constraint channel M⁻¹W(WᵀM⁻¹W)^(-1/2) of size 1e∓10, refused as
/// badly scaled before any SDP; the unit model and a constraint
/// direction 10 times longer (the channel is invariant to it) are designed.
#[test]
fn constraint_channel_scale_is_checked() {
    for units in [1e-20, 1e20] {
        let mut m = Model::two_mass(None);
        m.mass *= units;
        m.stiffness *= units;
        m.damping *= units;
        m.validate().unwrap();
        let lcs = DiscreteLcs::new(&m, 1e-3);
        for kind in KINDS {
            let msg = refusal(&lcs, kind);
            assert!(msg.contains("badly scaled") && msg.contains("constraint channel"), "units {units:e}, {kind:?}: {msg}");
        }
    }
    let mut ok = Model::two_mass(None);
    ok.constraints[0].w *= 10.0;
    for model in [Model::two_mass(None), ok] {
        let d = design::design(&DiscreteLcs::new(&model, 1e-3), ObserverKind::Passivity, &DesignOptions::default()).unwrap();
        assert_eq!(d.outcome, Outcome::Feasible, "{:?}", d.note);
    }
}

/// Progress: the callback sees every block of both phases, from
/// iteration 0 up to the iteration count the design reports.
#[test]
fn progress_reports_every_block_and_iteration() {
    use std::sync::{Arc, Mutex};
    let seen: Arc<Mutex<Vec<design::Progress>>> = Arc::default();
    let sink = seen.clone();
    let f: design::ProgressFn = Arc::new(move |p: &design::Progress| sink.lock().unwrap().push(p.clone()));
    let lcs = DiscreteLcs::new(&Model::uncoupled(3), 1e-3);
    let d = design::design_with_progress(&lcs, ObserverKind::Passivity, &DesignOptions::default(), Some(f)).unwrap();
    assert_eq!(d.outcome, Outcome::Feasible);
    let seen = seen.lock().unwrap();
    let stages: Vec<&str> = {
        let mut s: Vec<&str> = seen.iter().map(|p| p.stage).collect();
        s.dedup();
        s
    };
    assert_eq!(stages, ["phase 1 (margin)", "phase 2 (small gains)"]);
    let mut last_total = 0;
    for stage in ["phase 1 (margin)", "phase 2 (small gains)"] {
        for block in 0..3 {
            let its: Vec<u32> = seen.iter().filter(|p| p.stage == stage && p.block == block).map(|p| p.iteration).collect();
            assert_eq!(its.first(), Some(&0), "{stage} block {block}");
            assert!(its.windows(2).all(|w| w[1] >= w[0]));
            last_total += its.last().unwrap();
        }
    }
    assert!(seen.iter().all(|p| p.blocks == 3 && p.lmi_dim == 5));
    assert_eq!(last_total, d.iterations);
}

/// Gains beyond the doubles are never certified (issue 22, bounded
/// kernels): on main, L1 = 1e300 (e.g. from an `impactobs-lcm --gains`
/// file) made the (6.40) matrix NaN, and nalgebra's unbounded symmetric
/// eigen-solver answered a finite largest eigenvalue, so the node printed
/// "gains certified". Now every eigenvalue computation of the check is
/// bounded and refuses non-finite data, naming what overflowed.
#[test]
fn gains_that_overflow_the_certificate_are_refused_not_certified() {
    use impactobs_core::analysis;
    let lcs = DiscreteLcs::new(&Model::thesis_oscillator(), 1e-3);
    for kind in KINDS {
        let d = design::design(&lcs, kind, &DesignOptions::default()).unwrap();
        let g = d.gains.expect("small-gains gains exist at 1 ms");
        assert!(analysis::certify(&lcs, kind, &g).holds, "{kind:?}: the designed gains are certified");
        let mut big_l1 = g.clone();
        big_l1.l1[(0, 0)] = 1e300;
        let mut big_p = g.clone();
        big_p.p[(0, 0)] = 1e308;
        big_p.p[(1, 1)] = 1e308;
        for (what, gains, needle) in [("L1 = 1e300", &big_l1, "(6.40)"), ("P = 1e308", &big_p, "P")] {
            let c = analysis::certify(&lcs, kind, gains);
            let why = c.reason.clone().unwrap_or_default();
            assert!(!c.holds, "{kind:?} {what}: certified ({c:?})");
            assert!(why.contains(needle) && why.contains("overflow"), "{kind:?} {what}: {why}");
        }
    }
}
