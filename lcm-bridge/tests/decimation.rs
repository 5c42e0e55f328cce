//! Decimation without hidden delay (issue 17, deliverable 4): a 20 kHz
//! stream of the core's virtual chapter-7 experiment through the node at
//! Δt = 1 ms, against the core's observer on the 1 kHz recording of the
//! same truth (e_u^rel (7.7) as `compare` computes it: every sample,
//! aligned by `estimate_offset`). `--decimate last` (the sample at t_k, as
//! compare's recording) gives the same error within 2 %; the default
//! `mean` (centred on t_k) is no worse, and better where sensor noise
//! matters (it averages 20 samples); every estimate's utime is the
//! instant t_k = t_0 + k·Δt of its step.

mod common;

use impactobs_core::experiment::{run_observer, run_plant, PlantConfig, Recording};
use impactobs_core::metrics::ErrorSummary;
use impactobs_core::model::Model;
use impactobs_core::observer::{ObserverConfig, ObserverKind};
use impactobs_lcm::config::ObserverArgs;
use impactobs_lcm::node::{Decimate, Node};
use impactobs_lcm::{Measurement, StateEstimate};

/// The 1 kHz recording `compare` uses and the 20 kHz stream of the same
/// truth (its own sensor-noise draws, same σ) as measurement_t messages.
fn experiment(duration: f64, seed: u64) -> (Model, Recording, Vec<Measurement>) {
    let model = Model::thesis_oscillator();
    let plant = PlantConfig::chapter7(duration, seed);
    let rec = run_plant(&model, &plant).unwrap();
    let fine = run_plant(&model, &plant.resampled(5e-5).unwrap()).unwrap();
    let (p, s, m) = (model.num_outputs(), model.num_inputs(), model.num_constraints());
    let msgs = (0..fine.len())
        .map(|k| Measurement {
            utime: (k as f64 * 50.0).round() as i64,
            num_outputs: p as i32,
            y: fine.y(k).to_vec(),
            num_inputs: s as i32,
            f: fine.f(k).to_vec(),
            num_contacts: m as i32,
            contact: fine.contact(k).to_vec(),
        })
        .collect();
    (model, rec, msgs)
}

fn through_node(model: &Model, cfg: &ObserverConfig, msgs: &[Measurement], d: Decimate) -> Vec<StateEstimate> {
    let mut node = Node::new(model, cfg, d).unwrap();
    node.set_quiet(true);
    let mut out = Vec::new();
    for m in msgs {
        node.on_message(&m.encode().unwrap(), &mut |b| {
            out.push(StateEstimate::decode(b).unwrap());
            true
        });
    }
    node.finish(&mut |b| {
        out.push(StateEstimate::decode(b).unwrap());
        true
    });
    assert_eq!(node.stats().dropped_total(), 0);
    out
}

/// (7.7) of the node's estimates against the truth at the instant each
/// one states (utime + estimate_offset·Δt), on the 1 kHz grid.
fn node_error(rec: &Recording, est: &[StateEstimate], dt: f64) -> ErrorSummary {
    let (mut q, mut qh, mut u, mut uh) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for e in est {
        let t = e.utime as f64 + e.estimate_offset as f64 * dt * 1e6;
        let k = (t / (dt * 1e6)).round() as usize;
        assert!((t - k as f64 * dt * 1e6).abs() < 1e-6, "estimate at utime {} is not on the 1 ms grid", e.utime);
        if k < rec.len() {
            q.push(rec.q(k).to_vec());
            u.push(rec.u(k).to_vec());
            qh.push(e.q.clone());
            uh.push(e.u.clone());
        }
    }
    ErrorSummary::new(&q, &qh, &u, &uh)
}

/// The core observer stepped on samples 0, 20, 40, … of the stream, as
/// estimates stamped like the node's (utime of the sample, the offset).
fn core_on_every_20th(model: &Model, cfg: &ObserverConfig, msgs: &[Measurement]) -> Vec<StateEstimate> {
    let mut obs = impactobs_core::observer::build(model, cfg).unwrap();
    msgs.iter()
        .step_by(20)
        .map(|m| {
            obs.step(&impactobs_core::observer::Sample { y: &m.y, f: &m.f, contact: &contact_of(msgs, m.utime) }).unwrap();
            StateEstimate {
                utime: m.utime,
                q: obs.q_hat().to_vec(),
                u: obs.u_hat().to_vec(),
                estimate_offset: obs.estimate_offset() as i8,
                ..Default::default()
            }
        })
        .collect()
}

/// The OR of the contact flags over (t − 1 ms, t] (slot t alone at t = 0).
fn contact_of(msgs: &[Measurement], utime: i64) -> Vec<bool> {
    let k = (utime / 50) as usize;
    let from = k.saturating_sub(19);
    let mut c = msgs[k].contact.clone();
    for m in &msgs[from..k] {
        c.iter_mut().zip(&m.contact).for_each(|(a, b)| *a |= *b);
    }
    c
}

fn node_config(dir: &std::path::Path, kind: ObserverKind, dt: f64) -> Option<(Model, ObserverConfig)> {
    let (path, _) = common::thesis_model_file(dir);
    match ObserverArgs::new(&path, kind.name(), dt).build() {
        Ok(x) => Some(x),
        Err(e) => {
            eprintln!("{}: the node refuses this observer at dt {} ({}), so does compare", kind, dt, e);
            None
        }
    }
}

#[test]
fn a_20_khz_stream_at_1_ms_with_the_defaults_gives_the_error_of_compare() {
    let dt = 1e-3;
    // IMPACTOBS_DECIMATION_SECONDS=100 for the table of docs/lcm_decimation.md.
    let secs = std::env::var("IMPACTOBS_DECIMATION_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(10.0);
    let (model, rec, msgs) = experiment(secs, 1);
    let dir = tempfile::tempdir().unwrap();
    let mut ran = 0;
    let mut results = Vec::new();
    for kind in ObserverKind::ALL {
        let Some((_, cfg)) = node_config(dir.path(), kind, dt) else { continue };
        let core = match run_observer(&model, &cfg, &rec) {
            Ok(run) => run.summary(&rec, 0, rec.len()),
            Err(e) => {
                // e.g. deadbeat: (6.24) fails for this output; compare skips it too.
                eprintln!("{}: not run ({})", kind, e);
                assert!(Node::new(&model, &cfg, Decimate::default()).is_err(), "{}: the node runs what the core refuses", kind);
                continue;
            }
        };
        // The core's observer on every 20th sample of the node's own stream
        // (the same sensor-noise draws), aligned as compare aligns.
        let same = core_on_every_20th(&model, &cfg, &msgs);
        let est_same = node_error(&rec, &same, dt);
        let mut line = format!(
            "{:>20}: compare e_u_rel {:.4} %, core on the stream's t_k samples {:.4} %",
            kind.name(),
            100.0 * core.e_u_rel,
            100.0 * est_same.e_u_rel
        );
        for d in [Decimate::Mean, Decimate::Last] {
            let est = through_node(&model, &cfg, &msgs, d);
            // One estimate per 1 ms step, each stamped with its step's instant.
            assert_eq!(est.len(), rec.len(), "{} {}", kind, d.name());
            for (k, e) in est.iter().enumerate() {
                assert_eq!(e.utime, 1000 * k as i64, "{} {}: estimate {}", kind, d.name(), k);
            }
            let got = node_error(&rec, &est, dt);
            line += &format!(", node {} {:.4} %", d.name(), 100.0 * got.e_u_rel);
            let rel = (got.e_u_rel - core.e_u_rel) / core.e_u_rel;
            let rel_same = (got.e_u_rel - est_same.e_u_rel) / est_same.e_u_rel;
            results.push((kind, d, rel, rel_same));
        }
        eprintln!("{}", line);
        ran += 1;
    }
    for (kind, d, rel, rel_same) in &results {
        match d {
            // The sample at t_k, as compare's recording: the same error as
            // the core on those samples (and compare's, up to noise draws).
            Decimate::Last => assert!(rel_same.abs() <= 1e-9, "{} last: {:+e} from the core on the same samples", kind, rel_same),
            // The default: centred on t_k, averaging the sensor noise: no worse.
            Decimate::Mean => {
                assert!(*rel <= 0.02 && *rel_same <= 0.02, "{} mean (default): {:+.2} % / {:+.2} % worse", kind, 100.0 * rel, 100.0 * rel_same)
            }
        }
    }
    assert_eq!(Decimate::default(), Decimate::Mean);
    assert!(ran >= 6, "only {} observers ran", ran);
}
