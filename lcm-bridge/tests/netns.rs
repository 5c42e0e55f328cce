//! The `impactobs-lcm` binary on udpm, inside a private network namespace
//! with multicast routed over its loopback (built outside, run inside):
//! C publisher → node → C++ and Python subscribers at 20 kHz, compared
//! with the in-process observer; the live stream logged and replayed
//! offline; lcm-logplayer and Python's lcm.EventLog on the
//! replay's output; a second node at dt = 1 ms decimating the same 20 kHz
//! stream, live and replayed, against an explicit decimation; bad messages
//! of every kind against the running node; a stream whose period does not
//! fit --dt refused live.

mod common;

use common::{Netns, Peers, Proc, Rec};
use impactobs_core::observer::ObserverKind;
use impactobs_lcm::config::ObserverArgs;
use impactobs_lcm::eventlog::EventLog;
use impactobs_lcm::lcm::Lcm;
use impactobs_lcm::{Measurement, StateEstimate};
use std::io::BufReader;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A 4 MiB receive buffer (the namespace's rmem_max) for every peer.
const URL: &str = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304";
const MEAS: &str = "IMPACTOBS_MEASUREMENT";
const EST: &str = "IMPACTOBS_ESTIMATE";
const EST_1MS: &str = "IMPACTOBS_ESTIMATE_1MS";

/// The tests share one multicast group and a 2-core machine: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());


fn node_flags(model: &Path, kind: ObserverKind, dt: f64, summary: &Path) -> Vec<String> {
    vec![
        "--model".into(),
        model.display().to_string(),
        "--observer".into(),
        kind.name().into(),
        "--dt".into(),
        dt.to_string(),
        "--summary".into(),
        summary.display().to_string(),
    ]
}

/// Start the node in the namespace and wait until it has subscribed.
fn start_node(ns: &Netns, flags: &[String]) -> Proc {
    let mut cmd = ns.command(common::node_bin());
    cmd.args(flags).args(["--lcm-url", URL]).stderr(Stdio::piped());
    let mut p = Proc::spawn("impactobs-lcm", &mut cmd);
    let mut err = BufReader::new(p.child.stderr.take().unwrap());
    Proc::wait_for_line("impactobs-lcm", &mut err, "listening on", Duration::from_secs(20));
    // Keep draining its log so it never blocks on a full pipe.
    std::thread::spawn(move || {
        let mut sink = String::new();
        while std::io::BufRead::read_line(&mut err, &mut sink).unwrap_or(0) > 0 {
            eprint!("  [node] {}", sink);
            sink.clear();
        }
    });
    p
}

/// Start a recording subscriber (C++ binary or Python script) and wait for "ready".
fn start_subscriber(name: &str, mut cmd: Command) -> (Proc, BufReader<std::process::ChildStdout>) {
    cmd.stdout(Stdio::piped());
    let mut p = Proc::spawn(name, &mut cmd);
    let mut out = BufReader::new(p.child.stdout.take().unwrap());
    Proc::wait_for_line(name, &mut out, "ready", Duration::from_secs(20));
    (p, out)
}

fn sub_args(cmd: &mut Command, channel: &str, out: &Path, expected: usize, idle_ms: u32) {
    cmd.arg(URL).arg(channel).arg(out).arg(expected.to_string()).arg(idle_ms.to_string());
}

fn stop(p: &mut Proc, sig: i32) {
    p.signal(sig);
    let st = p.wait(Duration::from_secs(20));
    assert!(st.success(), "{} exited with {} after signal {}", p.name, st, sig);
}

fn estimates_in(path: &Path) -> Vec<(i64, StateEstimate)> {
    estimates_on(path, EST)
}

fn estimates_on(path: &Path, channel: &str) -> Vec<(i64, StateEstimate)> {
    EventLog::read_all(path)
        .unwrap()
        .into_iter()
        .filter(|e| e.channel == channel)
        .map(|e| (e.timestamp, StateEstimate::decode(&e.data).unwrap()))
        .collect()
}

fn same_estimates(who: &str, a: &[Rec], b: &[Rec]) {
    assert_eq!(a.len(), b.len(), "{}: {} vs {} estimates", who, a.len(), b.len());
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x, y, "{}: estimate {} differs", who, k);
    }
}

#[test]
fn udpm_interop_at_20_khz_live_then_replayed() {
    let _one = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let Some(ns) = Netns::new() else { return };
    let peers = Peers::generate();
    let publisher = peers.build_peer("publisher.c");
    let cpp_sub = peers.build_peer("subscriber.cpp");
    let python = common::python();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model_path, model) = common::thesis_model_file(d);

    // 2 s of the virtual experiment at the DAQ's 20 kHz.
    let dt = 5e-5;
    let n = 40_000;
    let kind = ObserverKind::TanwaniFull;
    let msgs = common::oscillator_stream(&model, dt, n);
    assert!(msgs.iter().filter(|m| m.contact[0]).count() > 10, "the stream should contain impacts");
    let stream = d.join("meas.bin");
    common::write_stream_file(&stream, &msgs);
    let (_, cfg) = ObserverArgs::new(&model_path, kind.name(), dt).build().unwrap();
    let reference = common::reference(&model, &cfg, &msgs);

    // A recorder with a large subscription queue logs both channels of the
    // live run (lcm-logger 1.3.1 lost samples here when the loaded 2-core
    // machine stalled it).
    let live_log = d.join("live.lcmlog");
    let stop_rec = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let recorder = {
        let (path, stop) = (live_log.clone(), Arc::clone(&stop_rec));
        ns.spawn(move || {
            let mut lcm = Lcm::new(URL).unwrap();
            let log = Arc::new(Mutex::new(EventLog::create(&path).unwrap()));
            let l = Arc::clone(&log);
            let sub = lcm
                .subscribe("IMPACTOBS_.*", move |m, _| l.lock().unwrap().write(m.recv_utime, m.channel, m.data).unwrap())
                .unwrap();
            lcm.set_queue_capacity(sub, 1_000_000).unwrap();
            ready_tx.send(()).unwrap();
            while !stop.load(Ordering::SeqCst) {
                lcm.handle_timeout(50).unwrap();
            }
        })
    };
    ready_rx.recv_timeout(Duration::from_secs(20)).unwrap();
    let summary = d.join("live-summary.json");
    let mut node = start_node(&ns, &node_flags(&model_path, kind, dt, &summary));
    // The seed's observer step on the same stream: 20 samples per step.
    let summary_1ms = d.join("live-1ms-summary.json");
    let mut flags_1ms = node_flags(&model_path, kind, 1e-3, &summary_1ms);
    flags_1ms.extend(["--out".to_string(), EST_1MS.to_string()]);
    let mut node_1ms = start_node(&ns, &flags_1ms);
    let cpp_out = d.join("cpp.txt");
    let mut c = ns.command(&cpp_sub);
    sub_args(&mut c, EST, &cpp_out, n, 5000);
    let (mut cpp, mut cpp_stdout) = start_subscriber("C++ subscriber", c);
    let py_out = d.join("py.txt");
    let mut c = ns.command(&python);
    c.arg(common::peers_src().join("subscriber.py")).env("PYTHONPATH", peers.path());
    sub_args(&mut c, EST, &py_out, n, 5000);
    let (mut py, mut py_stdout) = start_subscriber("Python subscriber", c);

    let t0 = Instant::now();
    let out = ns.command(&publisher).arg(URL).arg(MEAS).arg(&stream).arg("20000").output().unwrap();
    let pub_report = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "C publisher: {} {}", pub_report, String::from_utf8_lossy(&out.stderr));
    let elapsed = t0.elapsed().as_secs_f64();
    eprintln!("C publisher: {} ({:.2} s for {} samples)", pub_report.trim(), elapsed, n);
    assert!(pub_report.contains(&format!("published {} failed 0", n)), "{}", pub_report);
    // Paced at 20 kHz: 2 s of samples take (at least) 2 s to publish.
    assert!(elapsed >= 1.99, "the publisher was not paced: {:.3} s", elapsed);

    for (p, out) in [(&mut cpp, &mut cpp_stdout), (&mut py, &mut py_stdout)] {
        let st = p.wait(Duration::from_secs(60));
        assert!(st.success(), "{} failed", p.name);
        let mut rest = String::new();
        let _ = std::io::Read::read_to_string(out, &mut rest);
        eprintln!("{}: {}", p.name, rest.trim());
    }
    stop(&mut node, libc::SIGTERM);
    stop(&mut node_1ms, libc::SIGTERM);
    stop_rec.store(true, Ordering::SeqCst);
    recorder.join().unwrap();

    // The node's own account: everything received and answered.
    let s = common::summary_json(&summary);
    assert_eq!(s["received"], n as u64, "{}", s);
    assert_eq!(s["published"], n as u64, "{}", s);
    assert_eq!(s["dropped_total"], 0, "{}", s);
    assert_eq!(s["gaps"], 0, "{}", s);
    assert_eq!(s["step_time_ns"]["count"], n as u64, "{}", s);

    // Both subscribers got every estimate, equal to the in-process observer's.
    let cpp_recs = common::read_recs(&cpp_out, model.dof());
    let py_recs = common::read_recs(&py_out, model.dof());
    common::assert_matches_reference("C++ subscriber (lcm-gen C++)", &cpp_recs, &reference);
    common::assert_matches_reference("Python subscriber (PyPI lcm)", &py_recs, &reference);
    assert!(cpp_recs.iter().all(|r| r.observer == kind as i32 && r.offset == 0 && r.missed == 0 && r.dropped == 0));

    // ---- replay of the live log
    let logged = EventLog::read_all(&live_log).unwrap();
    let logged_meas = logged.iter().filter(|e| e.channel == MEAS).count();
    assert_eq!(logged_meas, n, "the recorder logged {} of {} measurements", logged_meas, n);
    let replay_out = d.join("replay.lcmlog");
    let replay_summary = d.join("replay-summary.json");
    let st = Command::new(common::node_bin())
        .arg("replay")
        .args(node_flags(&model_path, kind, dt, &replay_summary))
        .arg("--input")
        .arg(&live_log)
        .arg("--output")
        .arg(&replay_out)
        .status()
        .unwrap();
    assert!(st.success());
    let rs = common::summary_json(&replay_summary);
    assert_eq!((rs["received"].as_u64(), rs["published"].as_u64()), (Some(n as u64), Some(n as u64)), "{}", rs);
    let replayed = estimates_in(&replay_out);
    let replay_recs: Vec<Rec> = replayed.iter().map(|(_, e)| Rec::from_estimate(e)).collect();
    same_estimates("replay vs live (C++ subscriber)", &replay_recs, &cpp_recs);
    let live_logged: Vec<Rec> = estimates_in(&live_log).iter().map(|(_, e)| Rec::from_estimate(e)).collect();
    same_estimates("replay vs live (recorded log)", &replay_recs, &live_logged);

    // Python's lcm.EventLog reads the replay's log.
    let py_log = d.join("py-log.txt");
    let script = format!(
        "import lcm\nfrom impactobs import state_estimate_t\nlog = lcm.EventLog({:?}, 'r')\n\
         with open({:?}, 'w') as f:\n    for ev in log:\n        assert ev.channel == {:?}\n        \
         m = state_estimate_t.decode(ev.data)\n        \
         f.write(' '.join(str(x) for x in [m.utime, m.seq, m.observer, m.estimate_offset, m.missed, m.dropped]))\n        \
         f.write(''.join(' ' + repr(float(x)) for x in list(m.q) + list(m.u)) + '\\n')\n",
        replay_out.display().to_string(),
        py_log.display().to_string(),
        EST
    );
    let st = Command::new(&python).arg("-c").arg(script).env("PYTHONPATH", peers.path()).status().unwrap();
    assert!(st.success(), "Python lcm.EventLog could not read the replay log");
    same_estimates("Python lcm.EventLog of the replay log", &common::read_recs(&py_log, model.dof()), &cpp_recs);

    // lcm-logplayer plays the replay's log to the C++ subscriber, paced
    // to about 20 kHz (the log's timestamps are those of the fast replay).
    let span_s = (replayed.last().unwrap().0 - replayed[0].0) as f64 * 1e-6;
    let speed = (span_s / (n as f64 / 20_000.0)).clamp(1e-3, 1.0);
    let played_out = d.join("played.txt");
    let mut c = ns.command(&cpp_sub);
    sub_args(&mut c, EST, &played_out, n, 5000);
    let (mut player_sub, _player_stdout) = start_subscriber("C++ subscriber (logplayer)", c);
    let st = ns
        .command("lcm-logplayer")
        .args(["-s", &format!("{}", speed), "-l", URL])
        .arg(&replay_out)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success(), "lcm-logplayer failed on the replay log");
    let st = player_sub.wait(Duration::from_secs(60));
    assert!(st.success(), "C++ subscriber of lcm-logplayer: {}", st);
    same_estimates("lcm-logplayer of the replay log", &common::read_recs(&played_out, model.dof()), &cpp_recs);

    // ---- the decimating node (dt = 1 ms), live and replayed
    let s = common::summary_json(&summary_1ms);
    assert_eq!((s["received"].as_u64(), s["published"].as_u64()), (Some(n as u64), Some(n as u64 / 20)), "{}", s);
    assert_eq!((s["period_us"].as_f64(), s["decimation"].as_u64(), s["gaps"].as_u64()), (Some(50.0), Some(20), Some(0)), "{}", s);
    let (_, cfg_1ms) = ObserverArgs::new(&model_path, kind.name(), 1e-3).build().unwrap();
    let dec = common::decimate_explicitly(&msgs, 50, 20, impactobs_lcm::node::Decimate::Mean);
    let reference_1ms = common::reference(&model, &cfg_1ms, &dec);
    let live_1ms: Vec<Rec> = estimates_on(&live_log, EST_1MS).iter().map(|(_, e)| Rec::from_estimate(e)).collect();
    common::assert_close_to_reference("live node at dt = 1 ms (recorded)", &live_1ms, &reference_1ms, 1e-9);
    let replay_1ms = d.join("replay-1ms.lcmlog");
    let st = Command::new(common::node_bin())
        .arg("replay")
        .args(&flags_1ms)
        .arg("--input")
        .arg(&live_log)
        .arg("--output")
        .arg(&replay_1ms)
        .status()
        .unwrap();
    assert!(st.success());
    let replayed_1ms: Vec<Rec> = estimates_on(&replay_1ms, EST_1MS).iter().map(|(_, e)| Rec::from_estimate(e)).collect();
    same_estimates("replay vs live at dt = 1 ms", &replayed_1ms, &live_1ms);
}

/// Publish raw messages from a thread inside the namespace, each followed
/// by a good measurement whose estimate must come back.
#[test]
fn bad_messages_are_dropped_counted_and_survived() {
    let _one = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let Some(ns) = Netns::new() else { return };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model_path, model) = common::thesis_model_file(d);
    let dt = 5e-5;
    let kind = ObserverKind::Simulation;
    let good = common::oscillator_stream(&model, dt, 200);
    let summary = d.join("summary.json");
    let mut node = start_node(&ns, &node_flags(&model_path, kind, dt, &summary));

    let mut bad: Vec<(&str, Vec<u8>)> = Vec::new();
    let base = good[0].encode().unwrap();
    bad.push(("fingerprint", StateEstimate { num_dof: 2, q: vec![0.0; 2], u: vec![0.0; 2], ..Default::default() }.encode().unwrap()));
    let mut b = base.clone();
    b[0] ^= 0x80;
    bad.push(("fingerprint", b));
    bad.push(("truncated", Vec::new()));
    bad.push(("truncated", base[..5].to_vec()));
    bad.push(("truncated", base[..base.len() - 1].to_vec()));
    let mut b = base.clone();
    b[16..20].copy_from_slice(&i32::MAX.to_be_bytes());
    bad.push(("truncated", b));
    let mut b = base.clone();
    b[16..20].copy_from_slice(&(-2i32).to_be_bytes());
    bad.push(("malformed", b));
    let mut b = base.clone();
    b.extend_from_slice(&[0; 9]);
    bad.push(("malformed", b));
    let sized = |p: usize, s: usize, m: usize| {
        Measurement {
            utime: 0,
            num_outputs: p as i32,
            y: vec![0.1; p],
            num_inputs: s as i32,
            f: vec![0.2; s],
            num_contacts: m as i32,
            contact: vec![false; m],
        }
        .encode()
        .unwrap()
    };
    bad.push(("size_mismatch", sized(1, 1, 1)));
    bad.push(("size_mismatch", sized(2, 0, 1)));
    bad.push(("size_mismatch", sized(2, 1, 3)));
    // 80 kB: liblcm fragments it; still just a wrong size to the node.
    bad.push(("size_mismatch", sized(10_000, 1, 1)));
    for (i, v) in [(0usize, f64::NAN), (1, f64::INFINITY), (2, f64::NEG_INFINITY)] {
        let mut m = good[0].clone();
        if i < 2 {
            m.y[i] = v;
        } else {
            m.f[0] = v;
        }
        bad.push(("non_finite", m.encode().unwrap()));
    }

    // Drive it: the first good samples, then (bad, next good) pairs, with
    // one gap and one repeated utime on the way.
    let mut sent_good: Vec<Measurement> = Vec::new();
    let mut expect_drop: std::collections::BTreeMap<&str, u64> = Default::default();
    let answers: Vec<StateEstimate> = ns.run(|| {
        let mut lcm = Lcm::new(URL).unwrap();
        let got: Arc<Mutex<Vec<StateEstimate>>> = Arc::default();
        let g = Arc::clone(&got);
        let sub = lcm.subscribe(EST, move |m, _| g.lock().unwrap().push(StateEstimate::decode(m.data).unwrap())).unwrap();
        // The first PERIOD_SAMPLES estimates come at once: more than liblcm's default queue of 30.
        lcm.set_queue_capacity(sub, 1000).unwrap();
        let mut k = impactobs_lcm::node::PERIOD_SAMPLES - 1;
        let send_good = |lcm: &mut Lcm, m: &Measurement, sent: &mut Vec<Measurement>| {
            lcm.publish_str(MEAS, &m.encode().unwrap()).unwrap();
            sent.push(m.clone());
            let t0 = Instant::now();
            while got.lock().unwrap().len() < sent.len() {
                assert!(t0.elapsed() < Duration::from_secs(10), "the node stopped answering after {} good samples", sent.len() - 1);
                lcm.handle_timeout(100).unwrap();
            }
        };
        // The node holds the first samples until it has the stream's period.
        let k0 = impactobs_lcm::node::PERIOD_SAMPLES;
        for m in &good[..k0 - 1] {
            lcm.publish_str(MEAS, &m.encode().unwrap()).unwrap();
            sent_good.push(m.clone());
            // Paced: a burst of 63 datagrams can overrun the socket.
            std::thread::sleep(Duration::from_micros(200));
        }
        send_good(&mut lcm, &good[k], &mut sent_good);
        for (reason, bytes) in &bad {
            lcm.publish_str(MEAS, bytes).unwrap();
            *expect_drop.entry(*reason).or_default() += 1;
            k += 1;
            send_good(&mut lcm, &good[k], &mut sent_good);
        }
        // A repeated utime is out of order.
        lcm.publish_str(MEAS, &good[k].encode().unwrap()).unwrap();
        *expect_drop.entry("out_of_order").or_default() += 1;
        // Skip 5 samples: a gap.
        k += 6;
        // The node holds the sample after a gap until the next one
        // confirms the gap; both estimates come then.
        lcm.publish_str(MEAS, &good[k].encode().unwrap()).unwrap();
        sent_good.push(good[k].clone());
        k += 1;
        send_good(&mut lcm, &good[k], &mut sent_good);
        // Nothing more arrives (no estimate for any bad message).
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(300) {
            lcm.handle_timeout(50).unwrap();
        }
        let v = got.lock().unwrap().clone();
        v
    });
    // It lost messages (dropped, and samples missing in a gap): exit status 1, as a replay's.
    node.signal(libc::SIGINT);
    let st = node.wait(Duration::from_secs(20));
    assert_eq!(st.code(), Some(1), "the node exited with {} after dropping messages", st);

    assert_eq!(answers.len(), sent_good.len(), "one estimate per good measurement, none for bad ones");
    let (_, cfg) = ObserverArgs::new(&model_path, kind.name(), dt).build().unwrap();
    let reference = common::reference(&model, &cfg, &sent_good);
    for (k, (e, (t, q, u))) in answers.iter().zip(&reference).enumerate() {
        assert_eq!((e.utime, &e.q, &e.u), (*t, q, u), "good sample {}", k);
        assert_eq!(e.seq, k as i64);
    }
    // The estimate after the gap says 5 samples were missing; the dropped
    // counter it carries counts every bad message before it.
    let gap = answers.iter().find(|e| e.missed > 0).unwrap();
    assert_eq!(gap.missed, 5);
    assert_eq!(answers.last().unwrap().dropped as usize, bad.len() + 1);

    let s = common::summary_json(&summary);
    for (reason, count) in &expect_drop {
        assert_eq!(s["dropped"][reason], *count, "dropped as {}: {}", reason, s);
    }
    assert_eq!(s["dropped_total"], (bad.len() + 1) as u64);
    assert_eq!(s["received"], (sent_good.len() + bad.len() + 1) as u64);
    assert_eq!(s["published"], sent_good.len() as u64);
    assert_eq!((s["gaps"].as_u64(), s["missed_samples"].as_u64()), (Some(1), Some(5)));
}

/// A live stream whose period does not fit --dt: the node says so, naming
/// both, and exits with status 2 (after its summary).
#[test]
fn live_node_refuses_a_stream_whose_period_does_not_fit_dt() {
    let _one = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let Some(ns) = Netns::new() else { return };
    let dir = tempfile::tempdir().unwrap();
    let (model_path, model) = common::thesis_model_file(dir.path());
    let summary = dir.path().join("summary.json");
    let mut cmd = ns.command(common::node_bin());
    cmd.args(node_flags(&model_path, ObserverKind::Simulation, 3.3e-4, &summary)).args(["--lcm-url", URL]);
    cmd.stderr(Stdio::piped());
    let mut p = Proc::spawn("impactobs-lcm", &mut cmd);
    let mut err = BufReader::new(p.child.stderr.take().unwrap());
    Proc::wait_for_line("impactobs-lcm", &mut err, "listening on", Duration::from_secs(20));
    // More than the PERIOD_SAMPLES (64) the node holds to measure the period.
    let msgs = common::oscillator_stream(&model, 5e-5, 100);
    ns.run(|| {
        let lcm = Lcm::new(URL).unwrap();
        for m in &msgs {
            lcm.publish_str(MEAS, &m.encode().unwrap()).unwrap();
            std::thread::sleep(Duration::from_micros(50));
        }
    });
    let st = p.wait(Duration::from_secs(20));
    let mut rest = String::new();
    let _ = std::io::Read::read_to_string(&mut err, &mut rest);
    assert_eq!(st.code(), Some(2), "{}", rest);
    assert!(rest.contains("the measurement period (from utime) is 50 µs = 5e-5 s, and --dt 3.3e-4 s is 6.6000 periods"), "{}", rest);
    assert_eq!(common::summary_json(&summary)["published"], 0);
}
