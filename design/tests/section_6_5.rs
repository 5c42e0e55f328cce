//! §6.5 of the seed: the two-mass oscillator (6.46)–(6.47) at
//! Δt ∈ {2e-3, 1e-3, 5e-4, 2e-4, 1e-4}, cases I (y = q), II (y = q1),
//! III (y = q2 − q1): observability tests of §6.3 and the LMIs of §6.4.

mod common_design;

use common_design::{assert_certified, case_output, DTS};
use impactobs_core::analysis::{self, DeadbeatWindow, PMatrixTest};
use impactobs_design::{self as design, DesignOptions, Outcome};
use impactobs_core::observer::ObserverKind;
use impactobs_core::{DiscreteLcs, Model};
use nalgebra::{DMatrix, DVector};

fn lcs(case: usize, dt: f64) -> DiscreteLcs {
    DiscreteLcs::new(&Model::two_mass(Some(case_output(case))), dt)
}

/// Seed: rank O = 4 in all cases; [M̄ − Ō O† M] is a P-matrix in cases I
/// and II but not in III.
#[test]
fn observability_conditions_of_section_6_5() {
    for &dt in &DTS {
        for case in 1..=3 {
            let w = DeadbeatWindow::new(&lcs(case, dt)).unwrap();
            assert_eq!(w.rank, 4, "case {case}, dt {dt}: rank O");
            let expect = if case == 3 { PMatrixTest::No } else { PMatrixTest::Yes };
            assert_eq!(w.p_matrix.result, expect, "case {case}, dt {dt}: P-matrix test {:?}", w.p_matrix);
            assert_eq!(w.is_observable(), case != 3);
            // The matrix files agree: cases II and III only change G.
            let file = format!("{}/../core/models/two-mass{}.toml", env!("CARGO_MANIFEST_DIR"), ["", "", "-case2", "-case3"][case]);
            let from_file = Model::from_file(&file).unwrap();
            assert_eq!(from_file.output, case_output(case), "{file}");
        }
    }
}

/// The window relations (6.17), (6.19), (6.21), (6.27) hold along a
/// simulated trajectory of the LCS (6.14) with impacts and inputs.
#[test]
fn window_matrices_match_a_simulated_lcs() {
    let dt = 1e-3;
    let sys = lcs(2, dt);
    let w = DeadbeatWindow::new(&sys).unwrap();
    let len = w.len;
    let mut x = DVector::from_vec(vec![0.0, -0.002, 0.5, 1.5]);
    let (mut xs, mut ps, mut fs) = (Vec::new(), Vec::new(), Vec::new());
    let mut impacts = 0;
    for k in 0..400 {
        let f = DVector::from_element(1, 10.0 * (5.25 * 2.0 * std::f64::consts::PI * k as f64 * dt).sin());
        // One constraint: the LCP 0 ≤ ζ ⟂ P ≥ 0 with ζ = q + D P, D > 0.
        let q = &sys.c * &x + &sys.f * &f + &sys.c0;
        let p = DVector::from_element(1, (-q[0] / sys.d[(0, 0)]).max(0.0));
        if p[0] > 0.0 {
            impacts += 1;
        }
        xs.push(x.clone());
        ps.push(p.clone());
        fs.push(f.clone());
        x = &sys.a * &x + &sys.b * &p + &sys.e * &f;
    }
    assert!(impacts > 5, "the trajectory must contain impacts ({impacts})");
    let mut checked_with_impact = 0;
    for start in (0..xs.len() - len).step_by(7) {
        let y = DVector::from_iterator(len, (0..len).map(|i| (&sys.g * &xs[start + i])[0]));
        let wv = DVector::from_iterator(len, (0..len).map(|i| ps[start + i][0]));
        let v = DVector::from_iterator(len, (0..len).map(|i| fs[start + i][0]));
        let y_model = &w.o * &xs[start] + &w.m * &wv + &w.n_in * &v;
        assert!((&y_model - &y).amax() <= 1e-12 * (1.0 + y.amax()), "(6.17) at {start}");
        let z = DVector::from_iterator(len, (0..len).map(|i| {
            (&sys.c * &xs[start + i] + &sys.d * &ps[start + i] + &sys.f * &fs[start + i] + &sys.c0)[0]
        }));
        let z_model = &w.o_bar * &xs[start] + &w.m_bar * &wv + &w.n_bar_in * &v + &w.lcp_c;
        assert!((&z_model - &z).amax() <= 1e-10 * (1.0 + z.amax()), "(6.19) at {start}");
        let x_end = &xs[start + len - 1];
        let x_model = sys.a.pow((len - 1) as u32) * &xs[start] + &w.q * &wv + &w.r * &v;
        assert!((&x_model - x_end).amax() <= 1e-10 * (1.0 + x_end.amax()), "(6.21) at {start}");
        // (6.26)/(6.27): the deadbeat reconstruction from outputs, percussions and inputs.
        let x_rec = &w.x_y * &y + &w.x_w * &wv + &w.x_v * &v;
        assert!((&x_rec - x_end).amax() <= 1e-6 * (1.0 + x_end.amax()), "(6.27) state at {start}: {x_rec} vs {x_end}");
        let z_rec = &w.lcp_matrix * &wv + &w.lcp_y * &y + &w.lcp_v * &v + &w.lcp_c;
        assert!((&z_rec - &z).amax() <= 1e-6 * (1.0 + z.amax()), "(6.27) LCP at {start}");
        if wv.amax() > 0.0 {
            checked_with_impact += 1;
        }
    }
    assert!(checked_with_impact > 0);
}

/// Seed: the basic LMI (6.41) is feasible only in case I, the extended
/// one in cases I and II. Every returned gain set is re-checked here.
///
/// Case III deviates from the seed, which reports both LMIs infeasible:
/// at Δt ≥ 5e-4 both are strictly feasible (asserted for Δt ≥ 1e-3), with
/// gains certified here and in exact rational arithmetic
/// (`case_iii_certificate_is_exact`); at Δt ≤ 2e-4 the solver does not
/// decide it reliably and the design says undetermined or feasible-with-
/// certificate, never a bare claim.
#[test]
fn lmi_feasibility_of_section_6_5() {
    let opts = DesignOptions::default();
    for &dt in &DTS {
        for case in 1..=3 {
            let sys = lcs(case, dt);
            for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity] {
                let d = design::design(&sys, kind, &opts).unwrap();
                let what = format!("case {case}, {kind}, dt {dt}: {:?} t*={:e} {:?}", d.outcome, d.margin_t, d.note);
                match (case, kind) {
                    (1, _) | (2, ObserverKind::ExtendedPassivity) => assert_eq!(d.outcome, Outcome::Feasible, "{what}"),
                    (2, ObserverKind::Passivity) => {
                        assert_eq!(d.outcome, Outcome::Infeasible, "{what}");
                        assert!(d.margin_t > design::INFEASIBLE_TOL, "{what}");
                    }
                    (3, _) if dt >= 1e-3 => assert_eq!(d.outcome, Outcome::Feasible, "{what}"),
                    _ => {}
                }
                if let Some(g) = &d.gains {
                    assert_eq!(d.outcome, Outcome::Feasible);
                    assert_certified(&sys, kind, g, &what);
                    assert!(analysis::certify(&sys, kind, g).holds, "{what}");
                } else {
                    assert_ne!(d.outcome, Outcome::Feasible, "{what}");
                }
            }
        }
    }
}

/// The case-III gains satisfy (6.40) exactly: −H is positive definite in
/// rational arithmetic (Gaussian elimination, all pivots > 0), with the
/// LCS matrices and gains taken as the exact rationals their doubles are.
#[test]
fn case_iii_certificate_is_exact() {
    use num_rational::BigRational;
    use num_traits::{One, Signed, Zero};
    let to_q = |m: &DMatrix<f64>| -> Vec<Vec<BigRational>> {
        (0..m.nrows()).map(|i| (0..m.ncols()).map(|j| BigRational::from_float(m[(i, j)]).unwrap()).collect()).collect()
    };
    let mul = |a: &Vec<Vec<BigRational>>, b: &Vec<Vec<BigRational>>| -> Vec<Vec<BigRational>> {
        (0..a.len())
            .map(|i| (0..b[0].len()).map(|j| (0..b.len()).fold(BigRational::zero(), |s, k| s + &a[i][k] * &b[k][j])).collect())
            .collect()
    };
    let sub = |a: &Vec<Vec<BigRational>>, b: &Vec<Vec<BigRational>>| -> Vec<Vec<BigRational>> {
        a.iter().zip(b).map(|(ra, rb)| ra.iter().zip(rb).map(|(x, y)| x - y).collect()).collect()
    };
    let tr = |a: &Vec<Vec<BigRational>>| -> Vec<Vec<BigRational>> { (0..a[0].len()).map(|j| a.iter().map(|r| r[j].clone()).collect()).collect() };
    let pos_def = |mut x: Vec<Vec<BigRational>>| -> bool {
        let n = x.len();
        for i in 0..n {
            if !x[i][i].is_positive() {
                return false;
            }
            for r in i + 1..n {
                let f = &x[r][i] / &x[i][i];
                for c in i..n {
                    let v = &f * &x[i][c];
                    x[r][c] -= v;
                }
            }
        }
        true
    };
    let sys = lcs(3, 1e-3);
    let d = design::design(&sys, ObserverKind::Passivity, &DesignOptions::default()).unwrap();
    let g = d.gains.expect("case III, basic observer, dt = 1e-3 is feasible");
    let (a, b, c, dd, gm) = (to_q(&sys.a), to_q(&sys.b), to_q(&sys.c), to_q(&sys.d), to_q(&sys.g));
    let p = to_q(&g.p);
    let mu = BigRational::from_float(g.mu).unwrap();
    let ac = sub(&a, &mul(&to_q(&g.l1), &gm));
    let cc = sub(&c, &mul(&to_q(&g.l2), &gm));
    let one = BigRational::one();
    let h11 = sub(&mul(&mul(&tr(&ac), &p), &ac), &p.iter().map(|r| r.iter().map(|x| x * (&one - &mu)).collect()).collect());
    let h12 = sub(&mul(&mul(&tr(&ac), &p), &b), &tr(&cc));
    let h22 = sub(&mul(&mul(&tr(&b), &p), &b), &dd.iter().map(|r| r.iter().map(|x| x + x).collect()).collect());
    let mut neg_h: Vec<Vec<BigRational>> = Vec::new();
    for i in 0..4 {
        neg_h.push(h11[i].iter().chain(&h12[i]).map(|x| -x).collect());
    }
    neg_h.push(tr(&h12)[0].iter().chain(&h22[0]).map(|x| -x).collect());
    assert!(pos_def(p.clone()), "P must be positive definite");
    assert!(pos_def(neg_h), "(6.40) must hold strictly");
}
