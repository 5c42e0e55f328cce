//! Wall time of one LMI gain design: §6.5 case II (y = q1), extended
//! observer, Δt = 1e-3, default options (phase 1 + small-gain phase 2);
//! and of the robust (ℓ2) objective on the two-mass model and the
//! chapter-7 oscillator (frictionless LCS), y = q.

use criterion::{criterion_group, criterion_main, Criterion};
use impactobs_design::{self as design, DesignOptions, Objective};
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
    let robust = DesignOptions { objective: Objective::Robust, ..DesignOptions::default() };
    let two_mass = DiscreteLcs::new(&Model::two_mass(None), 1e-3);
    let osc = DiscreteLcs::new(&Model::thesis_oscillator(), 1e-3);
    for (name, lcs) in [("robust_two_mass_basic_dt1e-3", &two_mass), ("robust_oscillator_extended_dt1e-3", &osc)] {
        let kind = if name.contains("extended") { ObserverKind::ExtendedPassivity } else { ObserverKind::Passivity };
        group.bench_function(name, |b| {
            b.iter(|| {
                let d = design::design(lcs, kind, &robust).unwrap();
                assert!(d.gamma.is_some(), "{name}: {:?}", d.note);
                d
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_design);
criterion_main!(benches);
