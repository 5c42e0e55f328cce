//! One step of either scheme allocates nothing (counting global allocator,
//! armed only on the measuring thread): the chapter-7 oscillator with its
//! friction contacts and stop, a frictionless model, and a model with more
//! contacts than the active-set table holds, so that every contact step
//! goes through Lemke.

use impactobs_core::excitation::Chapter7Excitation;
use impactobs_core::moreau::Moreau;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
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
        let forces: Vec<Vec<f64>> = (0..5000).map(|k| (0..s).map(|i| ex.force(k as f64 * dt + i as f64)).collect()).collect();
        let mut contact_steps = 0;
        let allocs = count(|| {
            for f in &forces {
                ps.step(f).unwrap();
                mo.step(f).unwrap();
                if ps.contact(0) || mo.contact(0) {
                    contact_steps += 1;
                }
            }
        });
        assert_eq!(allocs, 0, "{}: {} allocations in {} steps", model.name, allocs, forces.len());
        assert!(contact_steps > 100, "{}: contact not exercised", model.name);
        if lemke_expected {
            assert!(ps.lemke_calls() > 100 && mo.lemke_calls() > 100, "{}: Lemke path not exercised", model.name);
        }
    }
}
