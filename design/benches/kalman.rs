//! Wall time of the Kalman objective on the chapter-7 oscillator with
//! y = q1 at Δt = 1e-3: the DARE alone (doubling), and the whole
//! `design --objective kalman` (gains plus the LMI in P for their certificate).

use criterion::{criterion_group, criterion_main, Criterion};
use impactobs_design::{self as design, DesignOptions, NoiseLevels, Objective};
use impactobs_core::kalman;
use impactobs_core::observer::ObserverKind;
use impactobs_core::{DiscreteLcs, Model};
use nalgebra::DMatrix;

fn bench_kalman(c: &mut Criterion) {
    let mut model = Model::thesis_oscillator();
    model.output = DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0]);
    let lcs = DiscreteLcs::new(&model, 1e-3);
    let noise = NoiseLevels::default();
    let mut group = c.benchmark_group("kalman");
    group.sample_size(20);
    group.bench_function("dare_oscillator_q1_dt1e-3", |b| {
        b.iter(|| kalman::kalman_gains(&lcs, ObserverKind::Passivity, &noise, 1e-5).unwrap())
    });
    let opts = DesignOptions { objective: Objective::Kalman, ..DesignOptions::default() };
    group.bench_function("design_kalman_extended_oscillator_q1_dt1e-3", |b| {
        b.iter(|| {
            let d = design::design(&lcs, ObserverKind::ExtendedPassivity, &opts).unwrap();
            assert!(d.feasible());
            d
        })
    });
    group.finish();
}

criterion_group!(benches, bench_kalman);
criterion_main!(benches);
