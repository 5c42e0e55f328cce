//! The node logic over the memq provider (in one process): for every
//! observer kind, the published estimates equal the in-process observer
//! built with the same configuration on the same samples.

mod common;

use impactobs_design::{design, DesignOptions};
use impactobs_core::model::Model;
use impactobs_core::observer::{self, ObserverConfig, ObserverKind, Sample};
use impactobs_core::DiscreteLcs;
use impactobs_lcm::lcm::Lcm;
use impactobs_lcm::node::{self, DropReason, Node};
use impactobs_lcm::{Measurement, StateEstimate};
use std::sync::{Arc, Mutex};

fn config(model: &Model, kind: ObserverKind, dt: f64) -> ObserverConfig {
    let mut cfg = ObserverConfig::new(model, kind, dt);
    if kind.is_passivity_type() {
        let lcs = DiscreteLcs::new(model, dt);
        let d = design(&lcs, kind, &DesignOptions::default()).unwrap();
        assert!(d.feasible(), "{} design for {} at dt {} is not feasible: {:?} {:?} {:?}", kind, model.name, dt, d.outcome, d.solver_status, d.note);
        cfg.gains = d.gains.unwrap();
    }
    cfg
}

/// Run `msgs` through a node on memq; returns the decoded estimates.
fn through_node(model: &Model, cfg: &ObserverConfig, msgs: &[Measurement]) -> (Vec<StateEstimate>, node::Stats) {
    let mut lcm = Lcm::new("memq://").unwrap();
    let mut n = Node::new(model, cfg).unwrap();
    n.set_quiet(true);
    let n = Arc::new(Mutex::new(n));
    node::attach(&mut lcm, &n, "MEAS", "EST", None).unwrap();
    let got: Arc<Mutex<Vec<StateEstimate>>> = Arc::default();
    let g = Arc::clone(&got);
    lcm.subscribe("EST", move |m, _| g.lock().unwrap().push(StateEstimate::decode(m.data).unwrap())).unwrap();
    for m in msgs {
        lcm.publish_str("MEAS", &m.encode().unwrap()).unwrap();
        // the measurement, then the estimate it caused
        lcm.handle().unwrap();
        lcm.handle().unwrap();
    }
    let stats = n.lock().unwrap().stats().clone();
    let v = got.lock().unwrap().clone();
    (v, stats)
}

fn check_kind(model: &Model, kind: ObserverKind, dt: f64, msgs: &[Measurement]) {
    let cfg = config(model, kind, dt);
    let reference = common::reference(model, &cfg, msgs);
    let (est, stats) = through_node(model, &cfg, msgs);
    let recs: Vec<common::Rec> = est.iter().map(common::Rec::from_estimate).collect();
    common::assert_matches_reference(&format!("{} on {}", kind, model.name), &recs, &reference);
    let offset = observer::build(model, &cfg).unwrap().estimate_offset();
    for e in &est {
        assert_eq!(e.observer, kind as i8);
        assert_eq!(e.estimate_offset as i32, offset);
        assert_eq!((e.missed, e.dropped), (0, 0));
        assert!(e.step_time_ns > 0);
    }
    assert_eq!((stats.received, stats.published, stats.dropped_total()), (msgs.len() as u64, msgs.len() as u64, 0));
    assert_eq!(stats.step_ns.len(), msgs.len() as u64);
}

#[test]
fn every_observer_kind_through_the_node_equals_the_in_process_observer() {
    // Chapter-7 oscillator at the DAQ's 20 kHz (observers of chapter 5 and
    // the open-loop simulation; its G measures q).
    let osc = Model::thesis_oscillator();
    let dt = 5e-5;
    let msgs = common::oscillator_stream(&osc, dt, 4000);
    assert!(msgs.iter().any(|m| m.contact[0]), "the stream should contain impacts");
    for kind in [
        ObserverKind::Simulation,
        ObserverKind::BaumannLeine,
        ObserverKind::TanwaniReduced,
        ObserverKind::TanwaniFull,
    ] {
        check_kind(&osc, kind, dt, &msgs);
    }
    // The discrete observers of chapter 6 on the §6.5 two-mass example
    // (case I, where the LMIs are feasible), Δt = 2 ms (the first of §6.5).
    let tm = Model::two_mass(None);
    let dt = 2e-3;
    let msgs = common::oscillator_stream(&tm, dt, 1500);
    for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity, ObserverKind::Deadbeat] {
        check_kind(&tm, kind, dt, &msgs);
    }
}

#[test]
fn utime_gaps_are_reported_and_the_observer_steps_on() {
    let model = Model::thesis_oscillator();
    let dt = 5e-5;
    let mut msgs = common::oscillator_stream(&model, dt, 100);
    // Lose samples 40..43 (3 missing) and 70 (1 missing).
    let kept: Vec<Measurement> =
        msgs.drain(..).enumerate().filter(|(k, _)| !(40..43).contains(k) && *k != 70).map(|(_, m)| m).collect();
    let cfg = config(&model, ObserverKind::Simulation, dt);
    let (est, stats) = through_node(&model, &cfg, &kept);
    assert_eq!(est.len(), kept.len());
    let missed: Vec<(i64, i32)> = est.iter().filter(|e| e.missed > 0).map(|e| (e.utime, e.missed)).collect();
    assert_eq!(missed, vec![(43 * 50, 3), (71 * 50, 1)]);
    assert_eq!((stats.gaps, stats.missed), (2, 4));
    // The observer still steps once per arriving sample.
    let reference = common::reference(&model, &cfg, &kept);
    let recs: Vec<common::Rec> = est.iter().map(common::Rec::from_estimate).collect();
    common::assert_matches_reference("gappy stream", &recs, &reference);
}

#[test]
fn a_stream_restart_resets_the_observer() {
    let model = Model::thesis_oscillator();
    let dt = 5e-5;
    let msgs = common::oscillator_stream(&model, dt, 200);
    let cfg = config(&model, ObserverKind::TanwaniFull, dt);
    // 200 samples, then the same stream again from utime 0 (e.g. a restarted DAQ)
    // once the first run has passed 1 s.
    let mut first = msgs.clone();
    for m in first.iter_mut() {
        m.utime += 2_000_000;
    }
    let all: Vec<Measurement> = first.iter().chain(&msgs).cloned().collect();
    let (est, stats) = through_node(&model, &cfg, &all);
    assert_eq!(stats.restarts, 1);
    assert_eq!(est.len(), 400);
    // After the restart the node's estimates are those of a fresh observer.
    let fresh = common::reference(&model, &cfg, &msgs);
    for (k, (e, (t, q, u))) in est[200..].iter().zip(&fresh).enumerate() {
        assert_eq!((e.utime, &e.q, &e.u), (*t, q, u), "sample {} after the restart", k);
    }
    // and before it, the same as without any restart
    let before = common::reference(&model, &cfg, &first);
    assert_eq!(est[199].q, before[199].1);
}

#[test]
fn every_kind_of_bad_message_is_counted_by_its_reason() {
    let model = Model::thesis_oscillator();
    let dt = 5e-5;
    let good = common::oscillator_stream(&model, dt, 10);
    let mut n = Node::new(&model, &config(&model, ObserverKind::TanwaniReduced, dt)).unwrap();
    n.set_quiet(true);
    let enc = |m: &Measurement| m.encode().unwrap();
    let mut expect = [0u64; 7];
    let mut answered = 0;
    let mut feed = |n: &mut Node, bytes: &[u8], reason: Option<DropReason>| {
        let out = n.on_message(bytes).is_some();
        match reason {
            Some(r) => {
                assert!(!out, "a bad message ({}) produced an estimate", r.name());
                expect[r as usize] += 1;
            }
            None => {
                assert!(out, "a good message produced no estimate");
                answered += 1;
            }
        }
        assert_eq!(n.stats().dropped, expect);
    };
    feed(&mut n, &enc(&good[0]), None);
    feed(&mut n, &StateEstimate::default().encode().unwrap(), Some(DropReason::Fingerprint));
    feed(&mut n, &enc(&good[1])[..30], Some(DropReason::Truncated));
    feed(&mut n, &[], Some(DropReason::Truncated));
    let mut b = enc(&good[1]);
    b.extend_from_slice(&[1, 2, 3]);
    feed(&mut n, &b, Some(DropReason::Malformed));
    let mut m = good[1].clone();
    m.num_outputs = 3;
    m.y.push(0.0);
    feed(&mut n, &enc(&m), Some(DropReason::SizeMismatch));
    let mut m = good[1].clone();
    m.num_contacts = 0;
    m.contact.clear();
    feed(&mut n, &enc(&m), Some(DropReason::SizeMismatch));
    let mut m = good[1].clone();
    m.y[1] = f64::NAN;
    feed(&mut n, &enc(&m), Some(DropReason::NonFinite));
    let mut m = good[1].clone();
    m.f[0] = f64::NEG_INFINITY;
    feed(&mut n, &enc(&m), Some(DropReason::NonFinite));
    feed(&mut n, &enc(&good[0]), Some(DropReason::OutOfOrder));
    feed(&mut n, &enc(&good[1]), None);
    assert_eq!(answered, 2);
    assert_eq!(n.stats().received, 11);
    let j = n.stats().to_json();
    assert_eq!(j["dropped"]["size_mismatch"], 2);
    assert_eq!(j["dropped_total"], 9);
    // Good samples after bad ones give the same estimate as if the bad ones never came.
    let mut obs = observer::build(&model, &config(&model, ObserverKind::TanwaniReduced, dt)).unwrap();
    for g in &good[..2] {
        obs.step(&Sample { y: &g.y, f: &g.f, contact: &g.contact }).unwrap();
    }
    assert_eq!(n.estimate().0, obs.q_hat());
    assert_eq!(n.estimate().1, obs.u_hat());
}
