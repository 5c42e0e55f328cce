//! ns per step of the discrete observers of chapter 6 — passivity (6.34),
//! extended (6.42) and moving-window deadbeat (6.24)–(6.27) — on the §6.5
//! two-mass example (case I, Δt = 1e-4 as in Figs. 6.2/6.4; plant by the
//! same scheme) and on the seed's chapter-7 oscillator (Δt = 1 ms, plant
//! recorded by the virtual experiment without noise). Each step solves the
//! observer's LCP; impacts occur in their natural proportion.
//! The seed reports 2.5e-5 s per step for its extended observer (§6.5).
//!
//! With friction (docs/discrete-friction.md): the two-mass example with a
//! Coulomb contact on mass 1's guide, gains designed on
//! `DiscreteLcs::with_friction`, Δt = 1 ms and 1e-4 (stick, slip and
//! impacts), and the chapter-7 oscillator's extended observer with its
//! two friction contacts (Δt = 1 ms); each step then solves the plant's
//! contact/friction problem. The deadbeat rows of the friction set-ups use
//! the frictionless window (docs/discrete-friction.md §5).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use impactobs_design::{design, DesignOptions};
use impactobs_core::experiment::{run_plant, PlantConfig};
use impactobs_core::observer::{build, ObserverConfig, ObserverKind, Sample};
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::{DiscreteLcs, Model};

/// Recorded samples (y_k, f_k, contact_k).
#[derive(Clone)]
struct Stream {
    y: Vec<Vec<f64>>,
    f: Vec<Vec<f64>>,
    contact: Vec<Vec<bool>>,
}

fn two_mass_stream(dt: f64, seconds: f64) -> (Model, Stream) {
    let model = Model::two_mass(None);
    let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
    ps.set_state(&[0.0, -1e-4], &[1.0, 2.0]).unwrap();
    let mut s = Stream { y: vec![], f: vec![], contact: vec![] };
    for k in 0..(seconds / dt) as usize {
        let f = 10.0 * (5.25 * 2.0 * std::f64::consts::PI * k as f64 * dt).sin();
        s.y.push(ps.q().to_vec());
        s.f.push(vec![f]);
        s.contact.push(vec![false]);
        ps.step(&[f]).unwrap();
    }
    (model, s)
}

const TWO_MASS_FRICTION: &str = include_str!("../../core/models/two-mass-friction.toml");

fn two_mass_friction_stream(dt: f64, seconds: f64) -> (Model, Stream) {
    let model = Model::from_toml_str(TWO_MASS_FRICTION).unwrap();
    let mut ps = PaoliSchatzman::new(&model, dt).unwrap();
    ps.set_state(&[0.0, -1e-4], &[0.2, 0.4]).unwrap();
    let mut s = Stream { y: vec![], f: vec![], contact: vec![] };
    for k in 0..(seconds / dt) as usize {
        let t = k as f64 * dt;
        let f = if (t % 1.0) < 0.6 { 8.0 * (5.25 * 2.0 * std::f64::consts::PI * t).sin() } else { 0.0 };
        s.y.push(ps.q().to_vec());
        s.f.push(vec![f]);
        s.contact.push(vec![false]);
        ps.step(&[f]).unwrap();
    }
    (model, s)
}

fn thesis_stream(dt: f64, seconds: f64) -> (Model, Stream) {
    let model = Model::thesis_oscillator();
    let rec = run_plant(&model, &PlantConfig::noise_free(seconds, dt)).expect("plant runs");
    let s = Stream {
        y: (0..rec.len()).map(|k| rec.y(k).to_vec()).collect(),
        f: (0..rec.len()).map(|k| rec.f(k).to_vec()).collect(),
        contact: (0..rec.len()).map(|k| rec.contact(k).to_vec()).collect(),
    };
    (model, s)
}

fn bench_discrete(c: &mut Criterion) {
    let setups = [
        ("two_mass_dt1e-4", two_mass_stream(1e-4, 1.0), 1e-4, false),
        ("thesis_dt1e-3", thesis_stream(1e-3, 2.0), 1e-3, false),
        ("two_mass_friction_dt1e-3", two_mass_friction_stream(1e-3, 3.0), 1e-3, true),
        ("two_mass_friction_dt1e-4", two_mass_friction_stream(1e-4, 1.0), 1e-4, true),
        ("thesis_friction_dt1e-3", thesis_stream(1e-3, 2.0), 1e-3, true),
    ];
    let mut group = c.benchmark_group("discrete_observer_step");
    for (name, (model, stream), dt, friction) in setups {
        for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity, ObserverKind::Deadbeat] {
            let mut cfg = ObserverConfig::new(&model, kind, dt);
            if kind.is_passivity_type() {
                let lcs = if friction { DiscreteLcs::with_friction(&model, dt) } else { DiscreteLcs::new(&model, dt) };
                let d = design(&lcs, kind, &DesignOptions::default()).expect("design runs");
                match d.gains {
                    Some(g) => cfg.gains = g,
                    // The oscillator's basic observer has no friction
                    // certificate (docs/discrete-friction.md §4).
                    None if friction => {
                        eprintln!("{} {}: no certified friction gains ({:?}), skipped", name, kind, d.outcome);
                        continue;
                    }
                    None => panic!("{} {}: LMI {:?} for y = q", name, kind, d.outcome),
                }
            }
            // The window LCP of (6.24) is not a P-matrix for the oscillator
            // with y = q; with y = q1 it is, so the deadbeat runs on that.
            let (model, stream, label) = match build(&model, &cfg) {
                Ok(_) => (model.clone(), stream.clone(), name.to_string()),
                Err(e) if kind == ObserverKind::Deadbeat => {
                    eprintln!("{} {} with y = q: {}; using y = q1", name, kind, e);
                    let mut m1 = model.clone();
                    m1.output = model.output.rows(0, 1).into_owned();
                    let s1 = Stream { y: stream.y.iter().map(|y| vec![y[0]]).collect(), ..stream.clone() };
                    (m1, s1, format!("{}_y=q1", name))
                }
                Err(e) => panic!("{} {}: {}", name, kind, e),
            };
            let mut obs = build(&model, &cfg).expect("observer builds");
            let n = stream.y.len();
            let mut k = 0usize;
            group.bench_function(format!("{}/{}", label, kind.name()), |b| {
                b.iter(|| {
                    if k == n {
                        obs.reset(&cfg.q0_hat, &cfg.u0_hat);
                        k = 0;
                    }
                    let s = Sample { y: &stream.y[k], f: &stream.f[k], contact: &stream.contact[k] };
                    obs.step(black_box(&s)).expect("step");
                    k += 1;
                    black_box(obs.u_hat()[0])
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_discrete);
criterion_main!(benches);
