//! Wall time of one LMI gain design: §6.5 case II (y = q1), extended
//! observer, Δt = 1e-3, default options (phase 1 + small-gain phase 2).

use criterion::{criterion_group, criterion_main, Criterion};
use impactobs_design::{self as design, DesignOptions};
use impactobs_core::observer::ObserverKind;
use impactobs_core::{DiscreteLcs, Model};
use nalgebra::DMatrix;

fn bench_design(c: &mut Criterion) {
    let model = Model::two_mass(Some(DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0])));
    let lcs = DiscreteLcs::new(&model, 1e-3);
    let opts = DesignOptions::default();
    let mut group = c.benchmark_group("design");
    group.sample_size(20);
    group.bench_function("extended_case2_dt1e-3", |b| {
        b.iter(|| {
            let d = design::design(&lcs, ObserverKind::ExtendedPassivity, &opts).unwrap();
            assert!(d.feasible());
            d
        })
    });
    group.finish();
}

criterion_group!(benches, bench_design);
criterion_main!(benches);
