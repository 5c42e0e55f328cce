//! Shared by the design tests: the §6.5 cases and a re-implementation of
//! the (6.40) / (6.44) matrices straight from the seed's formulas,
//! independent of `analysis::passivity_matrix` and of the solver.
#![allow(dead_code)]

use impactobs_core::observer::{Gains, ObserverKind};
use impactobs_core::DiscreteLcs;
use nalgebra::DMatrix;

pub const DTS: [f64; 5] = [2e-3, 1e-3, 5e-4, 2e-4, 1e-4];

/// Output matrices of §6.5: case I y = q, II y = q1, III y = q2 − q1.
pub fn case_output(case: usize) -> DMatrix<f64> {
    match case {
        1 => DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
        2 => DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0]),
        3 => DMatrix::from_row_slice(1, 4, &[-1.0, 1.0, 0.0, 0.0]),
        _ => unreachable!(),
    }
}

/// H of (6.40) (basic) or of its analogue for (6.44) (extended), built
/// here from A, B, C, D, G and the gains only.
pub fn independent_h(lcs: &DiscreteLcs, kind: ObserverKind, g: &Gains) -> DMatrix<f64> {
    let (a, b, c, d, gm) = (&lcs.a, &lcs.b, &lcs.c, &lcs.d, &lcs.g);
    let nx = a.nrows();
    let n = nx / 2;
    let (ac, bc, cc, dc) = if kind == ObserverKind::ExtendedPassivity {
        // Ã = [[I, −Δt I], [0, 0]]: q_{k−1} = q_k − Δt u_k.
        let mut at = DMatrix::<f64>::zeros(nx, nx);
        for i in 0..n {
            at[(i, i)] = 1.0;
            at[(i, i + n)] = -lcs.dt;
        }
        let gbar_rows = [gm.clone(), gm * a, gm * &at];
        let l1bar = [&g.l1, &g.l3, &g.l5];
        let l2bar = [&g.l2, &g.l4, &g.l6];
        let mut ac = a.clone();
        let mut cc = c.clone();
        for k in 0..3 {
            ac -= l1bar[k] * &gbar_rows[k];
            cc -= l2bar[k] * &gbar_rows[k];
        }
        (ac, b - &g.l3 * gm * b, cc, d - &g.l4 * gm * b)
    } else {
        (a - &g.l1 * gm, b.clone(), c - &g.l2 * gm, d.clone())
    };
    let p = &g.p;
    let top_left = ac.transpose() * p * &ac - p + p * g.mu;
    let top_right = ac.transpose() * p * &bc - cc.transpose();
    let bottom_right = bc.transpose() * p * &bc - (&dc + dc.transpose());
    let m = bc.ncols();
    let mut h = DMatrix::zeros(nx + m, nx + m);
    h.view_mut((0, 0), (nx, nx)).copy_from(&top_left);
    h.view_mut((0, nx), (nx, m)).copy_from(&top_right);
    h.view_mut((nx, 0), (m, nx)).copy_from(&top_right.transpose());
    h.view_mut((nx, nx), (m, m)).copy_from(&bottom_right);
    h
}

/// Asserts H ⪯ 0 and P ≻ 0 by eigenvalues: the largest eigenvalue of H
/// after scaling to unit diagonal is ≤ 1e-12, and the unscaled one is
/// ≤ 1e-12·‖H‖.
pub fn assert_certified(lcs: &DiscreteLcs, kind: ObserverKind, g: &Gains, what: &str) {
    let h = independent_h(lcs, kind, g);
    let asym = (&h - h.transpose()).amax();
    let hs = (&h + h.transpose()) * 0.5;
    let norm = hs.clone().symmetric_eigenvalues().iter().fold(0.0f64, |a, x| a.max(x.abs()));
    assert!(asym <= 1e-9 * norm, "{what}: H not symmetric");
    let max_unscaled = hs.clone().symmetric_eigenvalues().max();
    assert!(max_unscaled <= 1e-12 * norm, "{what}: λmax(H) = {max_unscaled:e}, ‖H‖ = {norm:e}");
    let k = hs.nrows();
    let dsc: Vec<f64> = (0..k).map(|i| if hs[(i, i)] != 0.0 { 1.0 / hs[(i, i)].abs().sqrt() } else { 1.0 }).collect();
    let scaled = DMatrix::from_fn(k, k, |i, j| hs[(i, j)] * dsc[i] * dsc[j]);
    let max_scaled = scaled.symmetric_eigenvalues().max();
    assert!(max_scaled <= 1e-12, "{what}: λmax of unit-diagonal H = {max_scaled:e}");
    let p = &g.p;
    assert!((p - p.transpose()).amax() <= 1e-12 * p.amax(), "{what}: P not symmetric");
    assert!(p.clone().symmetric_eigenvalues().min() > 0.0, "{what}: P not positive definite");
    assert!(g.mu > 0.0 && g.mu < 1.0, "{what}: mu = {}", g.mu);
}
