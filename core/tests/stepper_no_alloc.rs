//! One step of either scheme allocates nothing (counting global allocator,
//! armed only on the measuring thread): the chapter-7 oscillator with its
//! friction contacts and stop, a frictionless model, and a model with more
//! contacts than the active-set table holds, so that every contact step
//! goes through Lemke. The run-time [`Stepper`] of either scheme
//! allocates nothing either, and steps bit for bit as the scheme itself.

use impactobs_core::excitation::Chapter7Excitation;
use impactobs_core::moreau::Moreau;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::stepper::{Scheme, StepFailure, Stepper, STATE_LIMIT};
use impactobs_core::{Constraint, FrictionContact, Model};
use nalgebra::{DMatrix, DVector};

mod common_alloc;
use common_alloc::count;

/// 6 DOF, 5 stops and 6 friction contacts: 11 > the active-set table size.
fn many_contacts() -> Model {
    let n = 6;
    let e = |i: usize| DVector::from_fn(n, |k, _| if k == i { 1.0 } else { 0.0 });
    let mut k = DMatrix::<f64>::identity(n, n) * 2000.0;
    for i in 0..n - 1 {
        k[(i, i + 1)] = -500.0;
        k[(i + 1, i)] = -500.0;
    }
    let model = Model {
        name: "many".into(),
        mass: DMatrix::identity(n, n),
        damping: DMatrix::identity(n, n) * 0.5,
        stiffness: k,
        force_input: DMatrix::identity(n, n),
        constraints: (0..5).map(|i| Constraint { w: -e(i), offset: 0.0, restitution: 0.3 }).collect(),
        friction: (0..6).map(|i| FrictionContact { w: e(i), mu: 0.1, normal_force: 5.0 }).collect(),
        output: DMatrix::identity(n, 2 * n),
    };
    model.validate().unwrap();
    model
}


#[test]
fn steps_do_not_allocate() {
    // The counter sees allocations at all.
    assert_eq!(count(|| drop(std::hint::black_box(vec![1.0f64; 10]))), 1);
    let ex = Chapter7Excitation::default();
    for (model, lemke_expected) in [(Model::thesis_oscillator(), false), (Model::two_mass(None), false), (many_contacts(), true)] {
        let (n, s) = (model.dof(), model.num_inputs());
        let dt = 1e-3;
        let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
        let mut mo = Moreau::new(&model, dt).unwrap();
        let q0 = vec![-1e-3; n];
        let mut u0 = vec![0.0; n];
        u0[n - 1] = 0.8;
        ps.set_state(&q0, &u0).unwrap();
        mo.set_state(&q0, &u0).unwrap();
        let mut either = Scheme::ALL.map(|sc| Stepper::new(&model, sc, dt).unwrap());
        for st in &mut either {
            st.set_state(&q0, &u0).unwrap();
        }
        let forces: Vec<Vec<f64>> = (0..5000).map(|k| (0..s).map(|i| ex.force(k as f64 * dt + i as f64)).collect()).collect();
        let mut contact_steps = 0;
        let allocs = count(|| {
            for f in &forces {
                ps.step(f).unwrap();
                mo.step(f).unwrap();
                for st in &mut either {
                    st.advance(f).unwrap();
                }
                if ps.contact(0) || mo.contact(0) {
                    contact_steps += 1;
                }
            }
        });
        assert_eq!(allocs, 0, "{}: {} allocations in {} steps", model.name, allocs, forces.len());
        for (st, (q, u, g, p)) in either.iter().zip([(ps.q(), ps.u(), ps.gaps(), ps.percussion()), (mo.q(), mo.u(), mo.gaps(), mo.percussion())]) {
            assert!(st.q() == q && st.u() == u && st.gaps() == g && st.percussion() == p, "{}: {:?} differs from its scheme", model.name, st.scheme());
            assert_eq!(st.step_index(), forces.len() as u64);
        }
        assert!(contact_steps > 100, "{}: contact not exercised", model.name);
        if lemke_expected {
            assert!(ps.lemke_calls() > 100 && mo.lemke_calls() > 100, "{}: Lemke path not exercised", model.name);
        }
    }
}

/// `Stepper::advance` stops a run at the first step whose state leaves
/// ±STATE_LIMIT, naming that step and its end time: the undamped two-mass
/// model beyond the stability limit (Δt·ω > 2) grows geometrically, and
/// stepping the scheme directly finds the same step.
#[test]
fn advance_reports_the_step_that_diverged() {
    let mut model = Model::two_mass(None);
    model.damping.fill(0.0);
    model.constraints.clear();
    model.friction.clear();
    let dt = 0.5;
    let zero = vec![0.0; model.num_inputs()];
    let (q0, u0) = ([1e-3, 0.0], [0.1, -0.2]);
    let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
    ps.set_state(&q0, &u0).unwrap();
    let first = (1..10_000u64)
        .find(|_| {
            ps.step(&zero).unwrap();
            ps.q().iter().chain(ps.u()).any(|x| x.abs() > STATE_LIMIT)
        })
        .unwrap();
    assert!(first > 5, "diverged at once (step {first}): the test does not see the growth");
    let mut st = Stepper::new(&model, Scheme::PaoliSchatzman, dt).unwrap();
    st.set_state(&q0, &u0).unwrap();
    let err = (0..).find_map(|_| st.advance(&zero).err()).unwrap();
    match err {
        StepFailure::Diverged { step, t, value } => {
            assert_eq!((step, t), (first, first as f64 * dt));
            assert!(value.abs() > STATE_LIMIT);
        }
        other => panic!("expected divergence, got {other}"),
    }
    assert!(err.to_string().starts_with(&format!("the simulation diverged at step {first} (t = ")), "{err}");
    // A refused step names the step it would have made and leaves the state.
    let mut st = Stepper::new(&model, Scheme::Moreau, dt).unwrap();
    st.advance(&zero).unwrap();
    match st.advance(&vec![f64::NAN; zero.len()]) {
        Err(StepFailure::Step { step: 2, t, .. }) => assert_eq!(t, dt),
        other => panic!("{other:?}"),
    }
    assert_eq!(st.step_index(), 1);
}
