//! ns per step of each known-impact-time observer on the seed's 2-DOF
//! oscillator, fed with a recorded noise-free trajectory (so the steps
//! include impacts and sustained contact in their natural proportion).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use impactobs_core::experiment::{run_plant, PlantConfig};
use impactobs_core::observer::{build, ObserverConfig, ObserverKind, Sample};
use impactobs_core::Model;

fn bench_observers(c: &mut Criterion) {
    let model = Model::thesis_oscillator();
    let dt = 1e-3;
    let rec = run_plant(&model, &PlantConfig::noise_free(2.0, dt)).expect("plant runs");
    let kinds = [
        ObserverKind::Simulation,
        ObserverKind::BaumannLeine,
        ObserverKind::TanwaniReduced,
        ObserverKind::TanwaniFull,
    ];
    let mut group = c.benchmark_group("observer_step");
    for kind in kinds {
        let cfg = ObserverConfig::new(&model, kind, dt);
        let mut obs = build(&model, &cfg).expect("observer builds");
        let n = rec.len();
        let mut k = 0usize;
        group.bench_function(kind.name(), |b| {
            b.iter(|| {
                if k == n {
                    obs.reset(&cfg.q0_hat, &cfg.u0_hat);
                    k = 0;
                }
                let s = Sample { y: rec.y(k), f: rec.f(k), contact: rec.contact(k) };
                obs.step(black_box(&s)).expect("step");
                k += 1;
                black_box(obs.u_hat()[0])
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_observers);
criterion_main!(benches);
