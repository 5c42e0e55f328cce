//! ns per step of the two time-stepping schemes on the default (chapter-7)
//! oscillator — two friction contacts and one stop — under the (7.9)
//! excitation at Δt = 1 ms, and on the frictionless §6.5 two-mass model.
//! Each iteration is one step of a long, continuing trajectory (forces
//! precomputed), so contact changes occur at their natural rate.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use impactobs_core::excitation::Chapter7Excitation;
use impactobs_core::moreau::Moreau;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::Model;

const DT: f64 = 1e-3;
const STEPS: usize = 100_000;
const Q0: [f64; 2] = [1.88e-3, -4.19e-3];
const U0: [f64; 2] = [0.26, 0.87];

fn forces(offset: f64) -> Vec<f64> {
    let ex = Chapter7Excitation::default();
    (0..STEPS).map(|k| ex.force(k as f64 * DT + offset)).collect()
}

fn bench_steppers(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    for (label, model) in [("thesis_oscillator", Model::thesis_oscillator()), ("two_mass", Model::two_mass(None))] {
        let f_ps = forces(0.0);
        let f_mo = forces(0.5 * DT);

        let mut ps = PaoliSchatzman::new(&model, DT).unwrap();
        ps.set_state(&Q0, &U0).unwrap();
        let mut k = 0usize;
        group.bench_function(format!("paoli_schatzman/{}", label), |b| {
            b.iter(|| {
                ps.step(black_box(&f_ps[k..k + 1])).unwrap();
                k = if k + 1 == STEPS { 0 } else { k + 1 };
            })
        });
        eprintln!("{} PS: {} of {} steps needed Lemke", label, ps.lemke_calls(), ps.step_index());

        let mut mo = Moreau::new(&model, DT).unwrap();
        mo.set_state(&Q0, &U0).unwrap();
        let mut k = 0usize;
        group.bench_function(format!("moreau/{}", label), |b| {
            b.iter(|| {
                mo.step(black_box(&f_mo[k..k + 1])).unwrap();
                k = if k + 1 == STEPS { 0 } else { k + 1 };
            })
        });
        eprintln!("{} Moreau: {} of {} steps needed Lemke", label, mo.lemke_calls(), mo.step_index());
    }
    group.finish();
}

criterion_group!(benches, bench_steppers);
criterion_main!(benches);
