//! Identification time on 100 s of 20 kHz data (issue 20): the chapter-7
//! oscillator stepped by Paoli–Schatzman under 25 N at 8.5 Hz, with the
//! rig's noise (2 µm on positions, 0.05 N on force); the timed part is
//! `identify` alone (the equation-error fit and every impact's fit), not
//! reading the file.

use criterion::{criterion_group, criterion_main, Criterion};
use impactobs_core::identify::{identify, FreeGroups, IdentifyOptions, Recording};
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::Model;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn recording(seconds: f64, dt: f64) -> Recording {
    let model = Model::thesis_oscillator();
    let steps = (seconds / dt).round() as usize;
    let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let (nq, nf) = (Normal::new(0.0, 2e-6).unwrap(), Normal::new(0.0, 0.05).unwrap());
    let mut cols = vec![Vec::with_capacity(steps + 1); 4];
    for k in 0..=steps {
        let t = k as f64 * dt;
        let f = 25.0 * (2.0 * std::f64::consts::PI * 8.5 * t).sin();
        cols[0].push(t);
        cols[1].push(ps.q()[0] + nq.sample(&mut rng));
        cols[2].push(ps.q()[1] + nq.sample(&mut rng));
        cols[3].push(f + nf.sample(&mut rng));
        ps.step(&[f]).unwrap();
    }
    let header: Vec<String> = ["t", "q1", "q2", "f1"].iter().map(|s| s.to_string()).collect();
    Recording::from_columns("bench", &header, cols, &Model::thesis_oscillator()).unwrap()
}

fn bench(c: &mut Criterion) {
    let run = recording(100.0, 5e-5);
    let model = Model::thesis_oscillator();
    let mut g = c.benchmark_group("identify");
    g.sample_size(10);
    g.bench_function("chapter7_100s_20kHz", |b| {
        b.iter(|| identify(&model, &FreeGroups::default(), std::slice::from_ref(&run), &IdentifyOptions::default()).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
