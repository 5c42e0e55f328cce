//! The node logic over the memq provider (in one process): for every
//! observer kind, the published estimates equal the in-process observer
//! built with the same configuration on the same samples; decimation of a
//! 20 kHz stream equals an explicit decimation; utime arithmetic never
//! wraps; observer errors reset the observer and say so.

mod common;

use impactobs_design::{design, DesignOptions};
use impactobs_core::model::Model;
use impactobs_core::observer::{self, ObserverConfig, ObserverKind, Sample};
use impactobs_core::DiscreteLcs;
use impactobs_lcm::lcm::Lcm;
use impactobs_lcm::node::{self, Decimate, DropReason, Node};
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
    through_node_with(model, cfg, msgs, Decimate::Mean)
}

fn through_node_with(model: &Model, cfg: &ObserverConfig, msgs: &[Measurement], d: Decimate) -> (Vec<StateEstimate>, node::Stats) {
    let mut lcm = Lcm::new("memq://").unwrap();
    let mut n = Node::new(model, cfg, d).unwrap();
    n.set_quiet(true);
    let n = Arc::new(Mutex::new(n));
    node::attach(&mut lcm, &n, "MEAS", "EST").unwrap();
    let got: Arc<Mutex<Vec<StateEstimate>>> = Arc::default();
    let g = Arc::clone(&got);
    lcm.subscribe("EST", move |m, _| g.lock().unwrap().push(StateEstimate::decode(m.data).unwrap())).unwrap();
    for m in msgs {
        lcm.publish_str("MEAS", &m.encode().unwrap()).unwrap();
        // the measurement, then the estimates it completed (none while the
        // node measures the period, then possibly several)
        lcm.handle().unwrap();
        while lcm.handle_timeout(0).unwrap() {}
    }
    node::finish_on(&lcm, &n, "EST").unwrap();
    while lcm.handle_timeout(0).unwrap() {}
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
    let good = common::oscillator_stream(&model, dt, node::PERIOD_SAMPLES + 10);
    let cfg = config(&model, ObserverKind::TanwaniReduced, dt);
    let mut n = Node::new(&model, &cfg, Decimate::Mean).unwrap();
    n.set_quiet(true);
    let enc = |m: &Measurement| m.encode().unwrap();
    let mut expect = [0u64; impactobs_lcm::node::DROP_REASONS];
    let mut answered = 0;
    // The first PERIOD_SAMPLES good samples give the period; their
    // estimates all come with the last of them.
    let k0 = node::PERIOD_SAMPLES;
    for (k, g) in good[..k0].iter().enumerate() {
        let mut out = 0;
        n.on_message(&enc(g), &mut |_| {
            out += 1;
            true
        });
        assert_eq!(out, if k + 1 == k0 { k0 } else { 0 }, "sample {}", k);
        answered += out;
    }
    assert_eq!((n.stats().period_us, n.stats().decimation), (50.0, 1));
    let mut feed = |n: &mut Node, bytes: &[u8], reason: Option<DropReason>| {
        let mut out = 0;
        n.on_message(bytes, &mut |_| {
            out += 1;
            true
        });
        match reason {
            Some(r) => {
                assert_eq!(out, 0, "a bad message ({}) produced an estimate", r.name());
                expect[r as usize] += 1;
            }
            None => {
                assert_eq!(out, 1, "a good message produced {} estimates", out);
                answered += 1;
            }
        }
        assert_eq!(n.stats().dropped, expect);
    };
    let next = &good[k0];
    feed(&mut n, &StateEstimate::default().encode().unwrap(), Some(DropReason::Fingerprint));
    feed(&mut n, &enc(next)[..30], Some(DropReason::Truncated));
    feed(&mut n, &[], Some(DropReason::Truncated));
    let mut b = enc(next);
    b.extend_from_slice(&[1, 2, 3]);
    feed(&mut n, &b, Some(DropReason::Malformed));
    let mut m = next.clone();
    m.num_outputs = 3;
    m.y.push(0.0);
    feed(&mut n, &enc(&m), Some(DropReason::SizeMismatch));
    let mut m = next.clone();
    m.num_contacts = 0;
    m.contact.clear();
    feed(&mut n, &enc(&m), Some(DropReason::SizeMismatch));
    let mut m = next.clone();
    m.y[1] = f64::NAN;
    feed(&mut n, &enc(&m), Some(DropReason::NonFinite));
    let mut m = next.clone();
    m.f[0] = f64::NEG_INFINITY;
    feed(&mut n, &enc(&m), Some(DropReason::NonFinite));
    feed(&mut n, &enc(&good[k0 - 1]), Some(DropReason::OutOfOrder));
    feed(&mut n, &enc(next), None);
    assert_eq!(answered, k0 + 1);
    assert_eq!(n.stats().received, k0 as u64 + 10);
    let j = n.stats().to_json();
    assert_eq!(j["dropped"]["size_mismatch"], 2);
    assert_eq!(j["dropped_total"], 9);
    // Good samples after bad ones give the same estimate as if the bad ones never came.
    let mut obs = observer::build(&model, &cfg).unwrap();
    for g in &good[..=k0] {
        obs.step(&Sample { y: &g.y, f: &g.f, contact: &g.contact }).unwrap();
    }
    assert_eq!(n.estimate().0, obs.q_hat());
    assert_eq!(n.estimate().1, obs.u_hat());
}

#[test]
fn a_20_khz_stream_at_dt_1_ms_is_decimated_like_the_explicit_decimation() {
    let model = Model::thesis_oscillator();
    // The seed's chapter-7 rig: 20 kHz sampling, observer step 1 ms.
    let msgs = common::oscillator_stream(&model, 5e-5, 4000);
    let dt = 1e-3;
    for (kind, d) in [
        (ObserverKind::TanwaniFull, Decimate::Mean),
        (ObserverKind::BaumannLeine, Decimate::Mean),
        (ObserverKind::Simulation, Decimate::Mean),
        (ObserverKind::TanwaniFull, Decimate::Last),
    ] {
        let cfg = config(&model, kind, dt);
        let dec = common::decimate_explicitly(&msgs, 50, 20, d);
        assert_eq!(dec.len(), 200);
        assert!(dec.iter().filter(|m| m.contact[0]).count() > msgs.iter().filter(|m| m.contact[0]).count() / 20);
        let (est, stats) = through_node_with(&model, &cfg, &msgs, d);
        let recs: Vec<common::Rec> = est.iter().map(common::Rec::from_estimate).collect();
        common::assert_close_to_reference(&format!("{} decimated ({})", kind, d.name()), &recs, &common::reference(&model, &cfg, &dec), 1e-9);
        // One estimate per observer step, at t_k = k ms (the first at the
        // first sample), whatever the decimation.
        assert!(est.iter().enumerate().all(|(k, e)| e.utime == 1000 * k as i64));
        // 19 samples after t_199 = 199 ms end the stream: not a step.
        assert_eq!((stats.received, stats.published, stats.step_ns.len()), (4000, 200, 200));
        assert_eq!((stats.used, stats.unstepped), (3981, 19));
        assert_eq!((stats.period_us, stats.decimation, stats.gaps), (50.0, 20, 0));
        let j = stats.to_json();
        assert_eq!((j["decimation"].as_u64(), j["decimate"].as_str()), (Some(20), Some(d.name())));
        assert!(stats.summary().contains("20 sample(s) per observer step"), "{}", stats.summary());
    }
    // With samples lost: inside a step (105..110), the sample at t_7 (140)
    // and a whole step's samples (161..=180, step 9 not taken) and more.
    for d in [Decimate::Mean, Decimate::Last] {
        let kept: Vec<Measurement> = msgs
            .iter()
            .enumerate()
            .filter(|(k, _)| !(105..110).contains(k) && *k != 140 && !(161..200).contains(k))
            .map(|(_, m)| m.clone())
            .collect();
        let cfg = config(&model, ObserverKind::TanwaniFull, dt);
        let dec = common::decimate_explicitly(&kept, 50, 20, d);
        assert_eq!(dec.len(), 199);
        assert!(!dec.iter().any(|m| m.utime == 9000), "step 9 has no sample");
        let (est, stats) = through_node_with(&model, &cfg, &kept, d);
        let recs: Vec<common::Rec> = est.iter().map(common::Rec::from_estimate).collect();
        common::assert_close_to_reference(&format!("gappy 20 kHz stream ({})", d.name()), &recs, &common::reference(&model, &cfg, &dec), 1e-9);
        assert_eq!((stats.gaps, stats.missed), (3, 5 + 1 + 39));
        assert_eq!(est.iter().map(|e| e.missed as u64).sum::<u64>(), 45);
        assert_eq!(stats.received, stats.used + stats.unstepped + stats.dropped_total());
    }
}

#[test]
fn a_period_that_does_not_fit_dt_is_refused_naming_both() {
    let model = Model::thesis_oscillator();
    let msgs = common::oscillator_stream(&model, 5e-5, 100);
    for (dt, want) in [(3.3e-4, "6.6000 periods"), (2e-5, "--dt must be at least the period (5e-5 s)")] {
        let mut n = Node::new(&model, &config(&model, ObserverKind::Simulation, dt), Decimate::Mean).unwrap();
        n.set_quiet(true);
        let mut out = 0;
        for m in &msgs {
            n.on_message(&m.encode().unwrap(), &mut |_| {
                out += 1;
                true
            });
        }
        let e = n.fatal().expect("the node should refuse").to_string();
        assert!(e.contains("50 µs") && e.contains(&format!("--dt {:e} s", dt)) && e.contains(want), "{}", e);
        assert_eq!(out, 0, "no estimate from a stream that does not fit");
    }
    // Fractional periods stamped in whole µs (3 kHz: 333/334 µs) and a gap
    // among the first intervals still give the period.
    let t: Vec<i64> = (0..9).map(|k| (k as f64 * 1e6 / 3000.0).round() as i64).collect();
    let p = node::measured_period(&t).unwrap();
    assert!((p - 1e6 / 3000.0).abs() < 0.2, "{}", p);
    assert_eq!(node::decimation_factor(p, 1e-3), Ok(3));
    let t = [0, 50, 100, 250, 300, 350, 400, 450, 500];
    assert_eq!(node::measured_period(&t), Some(50.0));
}

#[test]
fn utime_differences_never_wrap() {
    let model = Model::thesis_oscillator();
    let cfg = config(&model, ObserverKind::TanwaniFull, 5e-5);
    let base = common::oscillator_stream(&model, 5e-5, 12);
    let with_utimes = |t: &[i64]| -> Vec<Measurement> {
        t.iter().zip(base.iter().cycle()).map(|(t, m)| Measurement { utime: *t, ..m.clone() }).collect()
    };
    // 2^63 − 1 then −2^63: the wrapped difference would be +1 (the next
    // sample); it is a jump back by 2^64 − 1 µs, i.e. a restarted stream.
    let mut t: Vec<i64> = (0..9).map(|k| i64::MAX - 50 * (8 - k)).collect();
    t.extend([i64::MIN, i64::MIN + 50, i64::MIN + 100]);
    let msgs = with_utimes(&t);
    let (est, stats) = through_node(&model, &cfg, &msgs);
    assert_eq!((stats.restarts, stats.resets, stats.gaps, stats.dropped_total()), (1, 1, 0, 0));
    assert_eq!(est.len(), 12);
    assert_eq!(est[9].resets, 1);
    let fresh = common::reference(&model, &cfg, &msgs[9..]);
    for (e, (t, q, u)) in est[9..].iter().zip(&fresh) {
        assert_eq!((e.utime, &e.q, &e.u), (*t, q, u));
    }
    // Forward jumps across the whole i64 range are gaps whose sample
    // counts saturate instead of wrapping: period 1 µs, then i64::MAX.
    let mut t: Vec<i64> = (0..9).map(|k| i64::MIN + k).collect();
    t.push(i64::MAX);
    let (est, stats) = through_node(&model, &cfg, &with_utimes(&t));
    let exact = (i64::MAX as i128 - (i64::MIN as i128 + 8)) - 1;
    assert_eq!(stats.gaps, 1);
    assert!((stats.missed as f64 - exact as f64).abs() <= 1e-12 * exact as f64, "{} vs {}", stats.missed, exact);
    assert!(est.iter().any(|e| e.missed == i32::MAX), "the gap is carried by an estimate");
    // Twice that (after a restart) is more than u64 holds: it saturates.
    let mut t2 = t.clone();
    t2.extend((0..9).map(|k| i64::MIN + k));
    t2.push(i64::MAX);
    let (_, stats) = through_node(&model, &cfg, &with_utimes(&t2));
    assert_eq!((stats.gaps, stats.restarts, stats.missed), (2, 1, u64::MAX));
    assert_eq!(stats.to_json()["missed_samples"], u64::MAX);
}

#[test]
fn a_huge_finite_measurement_is_an_observer_error_that_resets_the_observer() {
    // Issue 10 item 10: y = 1e308 once. Whatever each observer does with it
    // (an error, or an estimate that overflows to NaN/∞), the node counts
    // observer_error, resets to the initial estimate, publishes that with
    // `resets` = 1, and then runs on like a fresh observer.
    let osc = Model::thesis_oscillator();
    let tm = Model::two_mass(None);
    let mut reset_kinds = Vec::new();
    for kind in ObserverKind::ALL {
        let (model, dt) = if kind.is_passivity_type() || kind == ObserverKind::Deadbeat { (&tm, 2e-3) } else { (&osc, 5e-5) };
        let cfg = config(model, kind, dt);
        let mut msgs = common::oscillator_stream(model, dt, 40);
        let bad = 20;
        msgs[bad].y.iter_mut().for_each(|v| *v = 1e308);
        msgs[bad].f.iter_mut().for_each(|v| *v = -1e308);
        // What the core observer makes of it (the reference).
        let mut obs = observer::build(model, &cfg).unwrap();
        let mut fails = false;
        for m in &msgs[..=bad] {
            let r = obs.step(&Sample { y: &m.y, f: &m.f, contact: &m.contact });
            fails = r.is_err() || !obs.q_hat().iter().chain(obs.u_hat()).all(|x| x.is_finite());
        }
        let (est, stats) = through_node(model, &cfg, &msgs);
        assert_eq!(est.len(), 40, "{}: one estimate per step, the failed one included", kind);
        for e in &est {
            assert!(e.q.iter().chain(&e.u).all(|x| x.is_finite()), "{}: non-finite estimate published at {}", kind, e.utime);
        }
        if !fails {
            assert_eq!((stats.resets, stats.dropped_total()), (0, 0), "{}", kind);
            continue;
        }
        reset_kinds.push(kind);
        assert_eq!((stats.dropped(DropReason::ObserverError), stats.resets), (1, 1), "{}", kind);
        let e = &est[bad];
        assert_eq!((e.utime, e.resets, e.dropped), (msgs[bad].utime, 1, 1), "{}", kind);
        assert_eq!((&e.q, &e.u), (&cfg.q0_hat, &cfg.u0_hat), "{}: the reset estimate", kind);
        assert!(est[..bad].iter().all(|e| e.resets == 0) && est[bad..].iter().all(|e| e.resets == 1));
        let fresh = common::reference(model, &cfg, &msgs[bad + 1..]);
        for (e, (t, q, u)) in est[bad + 1..].iter().zip(&fresh) {
            assert_eq!((e.utime, &e.q, &e.u), (*t, q, u), "{} after the reset", kind);
        }
        assert_eq!(stats.to_json()["resets"], 1);
        assert!(stats.summary().contains("observer resets 1"));
    }
    // The cases at least: Tanwani observers with y = 1e308.
    for k in [ObserverKind::TanwaniReduced, ObserverKind::TanwaniFull] {
        assert!(reset_kinds.contains(&k), "{} did not fail on 1e308: {:?}", k, reset_kinds);
    }
}

#[test]
fn a_corrupt_utime_costs_only_its_own_sample() {
    // One utime 300 µs ahead (< 1 s: the samples after it would look out
    // of order), one 2^40 µs ahead, one 5 s back (would look like a
    // restart): each is contradicted by the next sample and dropped alone.
    let model = Model::thesis_oscillator();
    let cfg = config(&model, ObserverKind::TanwaniFull, 5e-5);
    let msgs = common::oscillator_stream(&model, 5e-5, 300);
    let mut bad = msgs.clone();
    bad[50].utime += 300;
    bad[120].utime += 1 << 40;
    bad[200].utime -= 5_000_000;
    let (est, stats) = through_node(&model, &cfg, &bad);
    assert_eq!((stats.dropped(DropReason::OutOfOrder), stats.dropped_total()), (3, 3));
    assert_eq!((stats.restarts, stats.resets, stats.gaps, stats.missed), (0, 0, 3, 3));
    let kept: Vec<Measurement> = msgs.iter().enumerate().filter(|(k, _)| ![50, 120, 200].contains(k)).map(|(_, m)| m.clone()).collect();
    let recs: Vec<common::Rec> = est.iter().map(common::Rec::from_estimate).collect();
    common::assert_matches_reference("stream with corrupt utimes", &recs, &common::reference(&model, &cfg, &kept));
    // A real gap, and a real restart, still stand (the sample after each
    // confirms it).
    let mut real = msgs.clone();
    real.drain(100..110);
    for m in real[150..].iter_mut() {
        m.utime -= 5_000_000;
    }
    let (est, stats) = through_node(&model, &cfg, &real);
    assert_eq!((stats.gaps, stats.missed, stats.restarts, stats.dropped_total()), (1, 10, 1, 0));
    assert_eq!(est.len(), real.len());
}
