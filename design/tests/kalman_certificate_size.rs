//! The Kalman certificate's size limit: its LMI in P has order N + m, but
//! the gains couple every entry of P with every entry of the LMI, so its
//! memory is bounded separately (design/src/fixed.rs). Beyond the bound
//! the gains come back uncertified, saying why, before any SDP is built.

use impactobs_core::observer::ObserverKind;
use impactobs_core::{DiscreteLcs, Model};
use impactobs_design::{self as design, DesignOptions, Objective};
use std::time::Instant;


/// A 42-DOF chain: certificate order 85 is within MAX_LMI_DIM, but its
/// dense KKT system would need more than the design LMI's budget. The
/// gains are returned at once, uncertified, with the reason;
/// `certify_fixed_gains` refuses the same size with the same message.
#[test]
fn kalman_certificate_beyond_the_memory_budget_is_skipped_up_front() {
    let lcs = DiscreteLcs::new(&Model::chain(42), 1e-3);
    assert!(lcs.states() + lcs.b.ncols() <= design::MAX_LMI_DIM);
    let opts = DesignOptions { objective: Objective::Kalman, ..DesignOptions::default() };
    let t0 = Instant::now();
    let d = design::design(&lcs, ObserverKind::Passivity, &opts).unwrap();
    assert!(d.feasible() && !d.certified(), "{:?}", d.note);
    assert_eq!(d.iterations, 0, "no SDP may run");
    let note = d.note.clone().unwrap_or_default();
    assert!(note.contains("certificate LMI") && note.contains("too large") && note.contains("GB"), "{note}");
    let gains = d.gains.unwrap();
    assert_eq!(gains.l1.shape(), (84, 42));
    assert!(gains.p.is_empty());
    match design::certify_fixed_gains(&lcs, ObserverKind::Passivity, &gains, opts.mu) {
        Err(design::DesignError::Invalid(msg)) => assert!(note.contains(&msg), "{msg} vs {note}"),
        other => panic!("expected the size refusal, got {:?}", other.map(|c| c.outcome)),
    }
    println!("{note} ({:.2} s)", t0.elapsed().as_secs_f64());
}
