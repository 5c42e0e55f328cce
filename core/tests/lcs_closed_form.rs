//! The discrete LCS (6.14) of lcs.rs against closed forms derived here
//! independently from the stepping equations (6.6)–(6.7) by explicit
//! inversion of the block matrix, and Paoli–Schatzman direct stepping
//! against stepping the LCS with the LCP solver, on random SPD models with
//! several coupled constraints.

use impactobs_core::lcp::LcpSolver;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::{Constraint, DiscreteLcs, Model};
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn random_spd(rng: &mut StdRng, n: usize, scale: f64, shift: f64) -> DMatrix<f64> {
    let a = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
    (&a * a.transpose() + DMatrix::identity(n, n) * shift) * scale
}

/// A random model: n DOF, m constraints with coupled directions (WᵀM⁻¹W
/// not diagonal), s inputs.
fn random_model(rng: &mut StdRng, n: usize, m: usize, s: usize) -> Model {
    let mass = random_spd(rng, n, 1.0, 0.5);
    let stiffness = random_spd(rng, n, 200.0, 0.2);
    let damping = random_spd(rng, n, 0.5, 0.0);
    let force_input = DMatrix::from_fn(n, s, |_, _| rng.gen_range(-1.0..1.0));
    let constraints = (0..m)
        .map(|_| Constraint {
            w: DVector::from_fn(n, |_, _| rng.gen_range(-1.0..1.0)),
            offset: rng.gen_range(0.0..0.05),
            restitution: rng.gen_range(0.0..1.0),
        })
        .collect();
    let mut output = DMatrix::zeros(n, 2 * n);
    output.view_mut((0, 0), (n, n)).fill_with_identity();
    let model = Model { name: "random".into(), mass, damping, stiffness, force_input, constraints, friction: vec![], output };
    model.validate().expect("random model is valid");
    model
}

fn max_diff(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    (a - b).amax() / a.amax().max(1e-300)
}

#[test]
fn lcs_matrices_equal_closed_forms_from_6_6() {
    let mut rng = StdRng::seed_from_u64(61);
    for trial in 0..40 {
        let n = rng.gen_range(1..=5);
        let m = rng.gen_range(1..=n.min(3));
        let s = rng.gen_range(1..=3);
        let dt = [1e-2, 1e-3, 1e-4][trial % 3];
        let model = random_model(&mut rng, n, m, s);
        let lcs = DiscreteLcs::new(&model, dt);

        // (6.6): L x_{k+1} = R x_k + [0; W] P + [0; Δt I] B f.
        let i_n = DMatrix::<f64>::identity(n, n);
        let mut l = DMatrix::zeros(2 * n, 2 * n);
        l.view_mut((0, 0), (n, n)).copy_from(&i_n);
        l.view_mut((0, n), (n, n)).copy_from(&(-dt * &i_n));
        l.view_mut((n, n), (n, n)).copy_from(&model.mass);
        let mut r = DMatrix::zeros(2 * n, 2 * n);
        r.view_mut((0, 0), (n, n)).copy_from(&i_n);
        r.view_mut((n, 0), (n, n)).copy_from(&(-dt * &model.stiffness));
        r.view_mut((n, n), (n, n)).copy_from(&(&model.mass - dt * &model.damping));
        let w = model.w_matrix();
        let mut bw = DMatrix::zeros(2 * n, m);
        bw.view_mut((n, 0), (n, m)).copy_from(&w);
        let mut bf = DMatrix::zeros(2 * n, s);
        bf.view_mut((n, 0), (n, s)).copy_from(&(dt * &model.force_input));
        // (6.7): explicit inverse of the block matrix (general LU).
        let linv = l.clone().try_inverse().expect("block matrix of (6.6) is invertible");
        let a = &linv * &r;
        let b = &linv * &bw;
        let e = &linv * &bf;
        // ζ = Wᵀ(q_{k+1} + ε q_{k−1}) + (I + ε) offset with q_{k−1} = q_k − Δt u_k.
        let eps = DMatrix::from_diagonal(&model.restitutions());
        let mut sel = DMatrix::zeros(m, 2 * n);
        sel.view_mut((0, 0), (m, n)).copy_from(&w.transpose());
        let mut back = DMatrix::zeros(m, 2 * n);
        back.view_mut((0, 0), (m, n)).copy_from(&w.transpose());
        back.view_mut((0, n), (m, n)).copy_from(&(-dt * w.transpose()));
        let c = &sel * &a + &eps * &back;
        let d = &sel * &b;
        let f = &sel * &e;
        let c0 = (DMatrix::identity(m, m) + &eps) * model.offsets();

        let tol = 1e-11;
        assert!(max_diff(&a, &lcs.a) < tol, "A (6.9), trial {}", trial);
        assert!(max_diff(&b, &lcs.b) < tol, "B (6.10), trial {}", trial);
        assert!(max_diff(&e, &lcs.e) < tol, "E (6.10), trial {}", trial);
        assert!(max_diff(&c, &lcs.c) < tol, "C (6.12), trial {}", trial);
        assert!(max_diff(&d, &lcs.d) < tol, "D (6.13), trial {}", trial);
        assert!(max_diff(&f, &lcs.f) < tol, "F (6.13), trial {}", trial);
        assert!((&c0 - &lcs.c0).amax() <= 1e-15, "c0, trial {}", trial);
        assert_eq!(lcs.g, model.output);
        // D is the scaled Delassus matrix: symmetric positive definite (Remark 6.1).
        assert!((&lcs.d - lcs.d.transpose()).amax() <= 1e-14 * lcs.d.amax());
        assert!(lcs.d.clone().symmetric_eigenvalues().min() > 0.0);
    }
}

/// Steps the LCS (6.14) with the LCP solver: returns the trajectory x_k and P_k.
fn lcs_trajectory(lcs: &DiscreteLcs, x0: &DVector<f64>, forces: &[DVector<f64>]) -> (Vec<DVector<f64>>, Vec<DVector<f64>>) {
    let m = lcs.d.nrows();
    let mut solver = LcpSolver::new(m);
    let (mut z, mut w) = (DVector::zeros(m), DVector::zeros(m));
    let mut x = x0.clone();
    let (mut xs, mut ps) = (vec![x.clone()], vec![DVector::zeros(m)]);
    for f in forces {
        let q = &lcs.c * &x + &lcs.f * f + &lcs.c0;
        solver.solve(&lcs.d, &q, &mut z, &mut w).expect("LCP with SPD D is solvable");
        x = &lcs.a * &x + &lcs.b * &z + &lcs.e * f;
        xs.push(x.clone());
        ps.push(z.clone());
    }
    (xs, ps)
}

const SAME_HORIZON: usize = 200;

#[test]
fn direct_stepping_equals_lcs_stepping() {
    // Springs pull towards q = 0, which violates every constraint
    // (negative offsets), so the motion ends up pressed against several
    // coupled constraints at once. Such rattling amplifies round-off from
    // impact to impact (any two implementations drift apart eventually), so
    // the maps are compared step by step from the same state over the whole
    // run, and the trajectories over the first SAME_HORIZON steps.
    let mut rng = StdRng::seed_from_u64(614);
    let mut multi_active = 0;
    for trial in 0..25 {
        let n = rng.gen_range(2..=5);
        let m = rng.gen_range(2..=n.min(4));
        let s = rng.gen_range(1..=2);
        let dt = [2e-3, 1e-3, 5e-4][trial % 3];
        let mut model = random_model(&mut rng, n, m, s);
        for c in model.constraints.iter_mut() {
            c.offset = -rng.gen_range(0.005..0.02);
        }
        let w = model.w_matrix();
        // q0 with g(q0) = 0.01 for every constraint.
        let target = DVector::from_fn(m, |j, _| 0.01 - model.constraints[j].offset);
        let wtw = w.transpose() * &w;
        let q0 = &w * wtw.cholesky().unwrap().solve(&target);
        let u0 = DVector::from_fn(n, |_, _| rng.gen_range(-0.5..0.5));
        let lcs = DiscreteLcs::new(&model, dt);
        let steps = 1500;
        let f0 = DVector::from_fn(s, |_, _| rng.gen_range(-10.0..10.0));
        let forces: Vec<DVector<f64>> = vec![f0; steps];
        let mut x0 = DVector::zeros(2 * n);
        x0.rows_mut(0, n).copy_from(&q0);
        x0.rows_mut(n, n).copy_from(&u0);
        let (xs, ps_ref) = lcs_trajectory(&lcs, &x0, &forces);

        let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
        ps.set_state(q0.as_slice(), u0.as_slice()).unwrap();
        let scale = xs.iter().map(|x| x.amax()).fold(0.0, f64::max);
        let pscale = ps_ref.iter().map(|p| p.amax()).fold(1e-300, f64::max);
        let (mut ex, mut ep, mut e1) = (0.0f64, 0.0f64, 0.0f64);
        let mut solver = LcpSolver::new(m);
        let (mut z, mut wv) = (DVector::zeros(m), DVector::zeros(m));
        for k in 0..steps {
            // One LCS step from the stepper's own state (q_k, u_k) ...
            let mut xk = DVector::zeros(2 * n);
            xk.rows_mut(0, n).copy_from_slice(ps.q());
            xk.rows_mut(n, n).copy_from_slice(ps.u());
            let q = &lcs.c * &xk + &lcs.f * &forces[k] + &lcs.c0;
            solver.solve(&lcs.d, &q, &mut z, &mut wv).unwrap();
            let x1 = &lcs.a * &xk + &lcs.b * &z + &lcs.e * &forces[k];
            ps.step(forces[k].as_slice()).unwrap();
            // ... equals the direct step to round-off,
            for i in 0..n {
                e1 = e1.max((ps.q()[i] - x1[i]).abs()).max((ps.u()[i] - x1[n + i]).abs());
            }
            // and the two trajectories agree while the rattling between the
            // constraints has not yet amplified round-off.
            if k < SAME_HORIZON {
                let x = &xs[k + 1];
                for i in 0..n {
                    ex = ex.max((ps.q()[i] - x[i]).abs()).max((ps.u()[i] - x[n + i]).abs());
                }
                for j in 0..m {
                    ep = ep.max((ps.percussion()[j] - ps_ref[k + 1][j]).abs());
                }
            }

            if ps.percussion().iter().filter(|&&p| p > 0.0).count() >= 2 {
                multi_active += 1;
            }
        }
        assert!(e1 <= 1e-12 * scale.max(1.0), "trial {}: one step differs by {:e} (scale {:e})", trial, e1, scale);
        assert!(ex <= 1e-7 * scale.max(1.0), "trial {}: trajectory differs by {:e} (scale {:e})", trial, ex, scale);
        assert!(ep <= 1e-7 * pscale, "trial {}: percussions differ by {:e} (scale {:e})", trial, ep, pscale);
    }
    assert!(multi_active > 1000, "only {} steps had two or more constraints active: coupling not exercised", multi_active);
}

#[test]
fn paoli_schatzman_satisfies_the_discrete_impact_law() {
    // 0 <= ζ_k ⟂ P_k >= 0 with ζ_k = g(q_{k+1}) + ε g(q_{k−1}) (6.5), computed
    // from the stepped positions, not from the solver.
    let mut rng = StdRng::seed_from_u64(65);
    for trial in 0..10 {
        let n = rng.gen_range(2..=4);
        let m = rng.gen_range(1..=n.min(3));
        let mut model = random_model(&mut rng, n, m, 1);
        for c in model.constraints.iter_mut() {
            c.offset = 0.01;
        }
        let dt = 1e-3;
        let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
        ps.set_state(&vec![0.0; n], &vec![0.3; n]).unwrap();
        let eps = model.restitutions();
        let (mut gm1, mut gk1) = (vec![0.0; m], vec![0.0; m]);
        let mut contacts = 0;
        for k in 0..3000 {
            model.gaps_into(ps.q_prev(), &mut gm1);
            let f = [80.0 * (0.02 * k as f64).sin()];
            ps.step(&f).unwrap();
            model.gaps_into(ps.q(), &mut gk1);
            for j in 0..m {
                let zeta = gk1[j] + eps[j] * gm1[j];
                let p = ps.percussion()[j];
                assert!(p >= 0.0);
                assert!(zeta >= -1e-13, "trial {} step {}: ζ = {:e}", trial, k, zeta);
                if p > 0.0 {
                    contacts += 1;
                    assert!(zeta.abs() <= 1e-13, "trial {} step {}: P = {:e} but ζ = {:e}", trial, k, p, zeta);
                }
            }
        }
        assert!(contacts > 0, "trial {}: no contact", trial);
    }
}
