//! Every step of both schemes, on random models with several coupled
//! constraints and friction contacts (some sharing a constraint's
//! direction), satisfies the step's optimality conditions, recomputed here
//! from the model and the stepper's outputs rather than trusted:
//! M (u_{k+1} − u_free) = W P + W_T P_T, normal complementarity (6.5) /
//! (3.61), and the friction law −P_T ∈ μNΔt Sign(w_Tᵀ u_{k+1}).

use impactobs_core::moreau::Moreau;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::{Constraint, FrictionContact, Model};
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn random_model(rng: &mut StdRng) -> Model {
    let n = rng.gen_range(2..=4);
    let m = rng.gen_range(1..=n.min(3));
    let nf = rng.gen_range(1..=n.min(3));
    let spd = |rng: &mut StdRng, scale: f64, shift: f64| {
        let a = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
        (&a * a.transpose() + DMatrix::identity(n, n) * shift) * scale
    };
    let mass = spd(rng, 1.0, 0.5);
    let stiffness = spd(rng, 300.0, 0.3);
    let damping = spd(rng, 0.3, 0.0);
    let constraints: Vec<Constraint> = (0..m)
        .map(|_| Constraint { w: DVector::from_fn(n, |_, _| rng.gen_range(-1.0..1.0)), offset: -rng.gen_range(0.0..0.01), restitution: rng.gen_range(0.0..1.0) })
        .collect();
    let friction = (0..nf)
        .map(|i| FrictionContact {
            w: if i < m && rng.gen_bool(0.4) { constraints[i].w.clone() } else { DVector::from_fn(n, |_, _| rng.gen_range(-1.0..1.0)) },
            mu: rng.gen_range(0.05..0.5),
            normal_force: rng.gen_range(0.5..10.0),
        })
        .collect();
    let mut output = DMatrix::zeros(n, 2 * n);
    output.view_mut((0, 0), (n, n)).fill_with_identity();
    let model = Model { name: "random".into(), mass, damping, stiffness, force_input: DMatrix::identity(n, n), constraints, friction, output };
    model.validate().unwrap();
    model
}

struct Check {
    steps_with_contact: usize,
    steps_sticking: usize,
    steps_sliding: usize,
}

/// Verifies one step's conditions; `xi` is the normal kinematic variable
/// per constraint (ζ/Δt for PS, ξ for Moreau) and `active` its index set.
#[allow(clippy::too_many_arguments)]
fn verify(model: &Model, dt: f64, u_free: &DVector<f64>, u: &[f64], p: &[f64], pt: &[f64], xi: &[f64], active: &[bool], chk: &mut Check, what: &str) {
    let u = DVector::from_column_slice(u);
    let lhs = &model.mass * (&u - u_free);
    let rhs = model.w_matrix() * DVector::from_column_slice(p) + model.w_friction() * DVector::from_column_slice(pt);
    let scale = lhs.amax().max(rhs.amax()).max(1e-12);
    assert!((&lhs - &rhs).amax() <= 1e-10 * scale.max(u_free.amax()), "{}: momentum balance off by {:e}", what, (&lhs - &rhs).amax());
    let vscale = u.amax().max(u_free.amax()).max(1e-9);
    for j in 0..p.len() {
        assert!(p[j] >= 0.0, "{}: P_{} = {}", what, j, p[j]);
        if !active[j] {
            assert_eq!(p[j], 0.0, "{}: percussion on an inactive contact", what);
            continue;
        }
        assert!(xi[j] >= -1e-9 * vscale, "{}: constraint {} violated: {:e}", what, j, xi[j]);
        if p[j] > 0.0 {
            chk.steps_with_contact += 1;
            assert!(xi[j].abs() <= 1e-9 * vscale, "{}: P_{} = {:e} with kinematic variable {:e}", what, j, p[j], xi[j]);
        }
    }
    for (i, fc) in model.friction.iter().enumerate() {
        let c = fc.max_force() * dt;
        let gamma = fc.w.dot(&u);
        assert!(pt[i].abs() <= c * (1.0 + 1e-12), "{}: |P_T| = {} > μNΔt = {}", what, pt[i].abs(), c);
        if gamma > 1e-9 * vscale {
            assert!((pt[i] + c).abs() <= 1e-12 * c, "{}: sliding with γ = {:e} but P_T = {} (bound {})", what, gamma, pt[i], c);
            chk.steps_sliding += 1;
        } else if gamma < -1e-9 * vscale {
            assert!((pt[i] - c).abs() <= 1e-12 * c, "{}: sliding with γ = {:e} but P_T = {} (bound {})", what, gamma, pt[i], c);
            chk.steps_sliding += 1;
        } else {
            chk.steps_sticking += 1;
        }
    }
}

#[test]
fn every_step_satisfies_its_optimality_conditions() {
    let mut rng = StdRng::seed_from_u64(3062);
    let mut chk = Check { steps_with_contact: 0, steps_sticking: 0, steps_sliding: 0 };
    let mut lemke = 0;
    for trial in 0..12 {
        let model = random_model(&mut rng);
        let (n, m) = (model.dof(), model.num_constraints());
        let dt = 1e-3;
        let minv = model.mass.clone().try_inverse().unwrap();
        let w = model.w_matrix();
        let eps = model.restitutions();
        let amp = DVector::from_fn(n, |_, _| rng.gen_range(0.0..15.0));
        let force = |k: usize, shift: f64| DVector::from_fn(n, |i, _| amp[i] * (2.0 * std::f64::consts::PI * (3.0 + i as f64) * (k as f64 * dt + shift)).sin());
        let q0 = DVector::from_fn(n, |_, _| 0.0);
        let u0 = DVector::from_fn(n, |_, _| rng.gen_range(-0.3..0.3));
        // Start admissibly.
        let mut model = model;
        for c in model.constraints.iter_mut() {
            c.offset = c.offset.abs();
        }
        let offs = model.offsets();

        let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
        ps.set_state(q0.as_slice(), u0.as_slice()).unwrap();
        let mut mo = Moreau::new(&model, dt).unwrap();
        mo.set_state(q0.as_slice(), u0.as_slice()).unwrap();
        for k in 0..3000 {
            // Paoli–Schatzman: u_free = u + Δt M⁻¹(f − Kq − Du); ζ/Δt = Wᵀu_{k+1} + (g_k + ε g_{k−1})/Δt.
            let (q, u, qp) = (DVector::from_column_slice(ps.q()), DVector::from_column_slice(ps.u()), DVector::from_column_slice(ps.q_prev()));
            let f = force(k, 0.0);
            let u_free = &u + &minv * (&f - &model.stiffness * &q - &model.damping * &u) * dt;
            ps.step(f.as_slice()).unwrap();
            let g_k = w.transpose() * &q + &offs;
            let g_km1 = w.transpose() * &qp + &offs;
            let un = DVector::from_column_slice(ps.u());
            let xi: Vec<f64> = (0..m).map(|j| w.column(j).dot(&un) + (g_k[j] + eps[j] * g_km1[j]) / dt).collect();
            verify(&model, dt, &u_free, ps.u(), ps.percussion(), ps.friction_percussion(), &xi, &vec![true; m], &mut chk, &format!("PS trial {} step {}", trial, k));

            // Moreau: q_M = q + Δt/2 u, active iff g(q_M) <= 0, ξ = γ_{k+1} + ε γ_k.
            let (q, u) = (DVector::from_column_slice(mo.q()), DVector::from_column_slice(mo.u()));
            let qm = &q + &u * (0.5 * dt);
            let f = force(k, 0.5 * dt);
            let u_free = &u + &minv * (&f - &model.stiffness * &qm - &model.damping * &u) * dt;
            mo.step(f.as_slice()).unwrap();
            let gm = w.transpose() * &qm + &offs;
            let active: Vec<bool> = (0..m).map(|j| gm[j] <= 0.0).collect();
            let un = DVector::from_column_slice(mo.u());
            let xi: Vec<f64> = (0..m).map(|j| w.column(j).dot(&un) + eps[j] * w.column(j).dot(&u)).collect();
            verify(&model, dt, &u_free, mo.u(), mo.percussion(), mo.friction_percussion(), &xi, &active, &mut chk, &format!("Moreau trial {} step {}", trial, k));
        }
        lemke += ps.lemke_calls() + mo.lemke_calls();
    }
    eprintln!("contact {} stick {} slide {} lemke {}", chk.steps_with_contact, chk.steps_sticking, chk.steps_sliding, lemke);
    assert!(chk.steps_with_contact > 1000 && chk.steps_sticking > 1000 && chk.steps_sliding > 1000, "not every regime exercised");
}

#[test]
fn saved_state_restores_bit_identically() {
    let model = Model::thesis_oscillator();
    let dt = 1e-3;
    let ex = impactobs_core::excitation::Chapter7Excitation::default();
    let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
    ps.set_state(&[1.88e-3, -4.19e-3], &[0.26, 0.87]).unwrap();
    assert_eq!(ps.q_prev(), &[1.88e-3 - dt * 0.26, -4.19e-3 - dt * 0.87]);
    let mut mo = Moreau::new(&model, dt).unwrap();
    mo.set_state(&[1.88e-3, -4.19e-3], &[0.26, 0.87]).unwrap();
    for k in 0..700 {
        ps.step(&[ex.force(k as f64 * dt)]).unwrap();
        mo.step(&[ex.force((k as f64 + 0.5) * dt)]).unwrap();
    }
    let (mut sp, mut sm) = (vec![0.0; ps.state_len()], vec![0.0; mo.state_len()]);
    ps.save_state(&mut sp).unwrap();
    mo.save_state(&mut sm).unwrap();
    let run = |ps: &mut PaoliSchatzman, mo: &mut Moreau| -> Vec<f64> {
        let mut out = vec![];
        for k in 700..1400 {
            ps.step(&[ex.force(k as f64 * dt)]).unwrap();
            mo.step(&[ex.force((k as f64 + 0.5) * dt)]).unwrap();
            out.extend_from_slice(ps.q());
            out.extend_from_slice(ps.u());
            out.extend_from_slice(ps.percussion());
            out.extend_from_slice(mo.q());
            out.extend_from_slice(mo.u());
            out.extend_from_slice(mo.friction_percussion());
        }
        out
    };
    let first = run(&mut ps, &mut mo);
    // Into the same steppers and into fresh ones.
    ps.load_state(&sp).unwrap();
    mo.load_state(&sm).unwrap();
    assert_eq!(ps.step_index(), 700);
    let again = run(&mut ps, &mut mo);
    let mut ps2 = PaoliSchatzman::new(&model, dt).unwrap();
    let mut mo2 = Moreau::new(&model, dt).unwrap();
    ps2.load_state(&sp).unwrap();
    mo2.load_state(&sm).unwrap();
    let fresh = run(&mut ps2, &mut mo2);
    assert!(first.iter().zip(&again).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(first.iter().zip(&fresh).all(|(a, b)| a.to_bits() == b.to_bits()));
    // Bad states are refused and leave the stepper unchanged.
    let before = ps.q().to_vec();
    let mut bad = sp.clone();
    bad[1] = f64::NAN;
    assert!(ps.load_state(&bad).is_err());
    assert!(ps.load_state(&sp[1..]).is_err());
    let mut bad = sp.clone();
    bad[0] = -1.0;
    assert!(ps.load_state(&bad).is_err());
    let mut bad = sp.clone();
    *bad.last_mut().unwrap() = 7.0;
    assert!(ps.load_state(&bad).is_err());
    assert_eq!(ps.q(), &before[..]);
    assert!(ps.step(&[f64::NAN]).is_err());
    assert!(ps.step(&[1.0, 2.0]).is_err());
    assert_eq!(ps.q(), &before[..]);
}
