//! Tuning time (docs/tuning.md): `tune::tune_noise` (σ_w by the innovation
//! likelihood of the Kalman-gained passivity observer) on 100 s of 20 kHz
//! data of the virtual chapter-7 experiment (y = q, the seed's 2 µm and
//! 0.05 N sensor noise), tuned at the data's own 50 µs step and, decimated,
//! at Δt = 1 ms. What `design --tune-from RUN.csv` spends before designing.

use criterion::{criterion_group, criterion_main, Criterion};
use impactobs_core::experiment::{run_plant, PlantConfig};
use impactobs_core::Model;
use impactobs_design::tune::{tune_noise, RunData, TuneOptions};
use impactobs_design::NoiseLevels;

fn bench_tuning(c: &mut Criterion) {
    let model = Model::thesis_oscillator();
    let mut group = c.benchmark_group("tune_noise_100s");
    group.sample_size(10);
    for dt in [1e-3, 5e-5] {
        let cfg = PlantConfig::chapter7(100.0, 1).resampled(dt).expect("dt divides the truth step");
        let rec = run_plant(&model, &cfg).expect("plant runs");
        let data = RunData::from_recording(&rec, 0, rec.len());
        let start = NoiseLevels { sigma_y: cfg.sigma_y, sigma_f: cfg.sigma_f, ..NoiseLevels::default() };
        group.bench_function(format!("dt{:e}", dt), |b| {
            b.iter(|| tune_noise(&model, &data, &start, &TuneOptions::default()).expect("tunes"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_tuning);
criterion_main!(benches);
