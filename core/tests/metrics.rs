//! Performance measures (7.6)–(7.8) against values computed by hand.

use impactobs_core::metrics::*;

#[test]
fn mean_error_norms_7_6_and_relative_7_7() {
    // Errors (3,4), (0,−1), (0,0): norms 5, 1, 0 → mean 2.
    let truth = [[3.0, 4.0], [0.0, 0.0], [1.0, 0.0]];
    let est = [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]];
    assert_eq!(mean_error_norm(&truth, &est), 2.0);
    // max_k ‖x_k‖ = ‖(3, 4)‖ = 5 → 2/5.
    assert_eq!(max_norm(&truth), 5.0);
    assert!((relative_mean_error_norm(&truth, &est) - 0.4).abs() < 1e-15);
    // Three components: errors (1,2,2) → 3 and (0,0,0) → 0; truth max ‖(2,3,6)‖ = 7.
    let t3 = [vec![2.0, 3.0, 6.0], vec![1.0, 1.0, 1.0]];
    let e3 = [vec![1.0, 1.0, 4.0], vec![1.0, 1.0, 1.0]];
    assert_eq!(mean_error_norm(&t3, &e3), 1.5);
    assert!((relative_mean_error_norm(&t3, &e3) - 1.5 / 7.0).abs() < 1e-15);
    let s = ErrorSummary::new(&truth, &est, &t3[..], &e3[..]);
    assert_eq!((s.e_q, s.e_u), (2.0, 1.5));
    assert!((s.e_q_rel - 0.4).abs() < 1e-15 && (s.e_u_rel - 1.5 / 7.0).abs() < 1e-15);
}

#[test]
fn degenerate_inputs() {
    let empty: [[f64; 2]; 0] = [];
    assert_eq!(mean_error_norm(&empty, &empty), 0.0);
    let zero = [[0.0, 0.0]];
    assert!(relative_mean_error_norm(&zero, &[[1.0, 0.0]]).is_nan());
    assert_eq!(error_norms(&[[1.0, 1.0]], &[[0.0, 0.0]]), vec![2f64.sqrt()]);
}

#[test]
#[should_panic(expected = "same number of samples")]
fn trajectories_of_different_length_are_a_programming_error() {
    mean_error_norm(&[[1.0]], &[[1.0], [2.0]]);
}

#[test]
fn moving_window_7_8() {
    let e = [5.0, 1.0, 0.0, 4.0, 2.0];
    assert_eq!(moving_window_mean(&e, 1), e.to_vec());
    // Window 2: 5, (5+1)/2, (1+0)/2, (0+4)/2, (4+2)/2.
    assert_eq!(moving_window_mean(&e, 2), vec![5.0, 3.0, 0.5, 2.0, 3.0]);
    // Window 3: incomplete windows average what is there.
    let w3 = moving_window_mean(&e, 3);
    let expect = [5.0, 3.0, 2.0, 5.0 / 3.0, 2.0];
    for (a, b) in w3.iter().zip(expect) {
        assert!((a - b).abs() < 1e-15, "{} vs {}", a, b);
    }
    // A window longer than the data is the running mean.
    assert_eq!(moving_window_mean(&e, 10).last().copied(), Some(12.0 / 5.0));
    // Long runs do not drift: constant errors stay exactly constant.
    let c = vec![0.1; 1_000_000];
    let w = moving_window_mean(&c, 1000);
    assert!(w[999..].iter().all(|x| (x - 0.1).abs() < 1e-15));
}
