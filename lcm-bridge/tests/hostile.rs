//! Issue 22's items for the LCM node and replay, one test each (every one
//! failed on main c97a6fa): outputs never replace inputs or an existing
//! output of a refused run (1, 2), a corrupt utime among the first
//! samples costs that sample and says so (7), near-miss channels count
//! as losses (10), devices as inputs are refused up front (12, 13), utime
//! jitter is tolerated (16), and no number in a message has hundreds of
//! digits (17).

mod common;

use impactobs_core::observer::{ObserverConfig, ObserverKind};
use impactobs_lcm::eventlog::EventLog;
use impactobs_lcm::logfile::LogWriter;
use impactobs_lcm::node::{Decimate, Node};
use impactobs_lcm::Measurement;
use rand::{Rng, SeedableRng};
use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const CH: &str = "IMPACTOBS_MEASUREMENT";

fn write_log(path: &Path, events: &[(&str, Vec<u8>)]) {
    // The project's writer: liblcm's refuses a NUL in a channel name.
    let mut log = LogWriter::new(std::fs::File::create(path).unwrap()).unwrap();
    for (k, (ch, data)) in events.iter().enumerate() {
        log.write_event(1_700_000_000_000_000 + 50 * k as i64, ch.as_bytes(), data).unwrap();
    }
    log.finish().unwrap();
}

fn stream_log(path: &Path, msgs: &[Measurement]) {
    let ev: Vec<(&str, Vec<u8>)> = msgs.iter().map(|m| (CH, m.encode().unwrap())).collect();
    write_log(path, &ev);
}

fn replay(model: &Path, dt: &str, input: &Path, output: &Path, extra: &[&str]) -> Output {
    let mut c = Command::new(common::node_bin());
    c.arg("replay").arg("--model").arg(model).args(["--observer", "simulation", "--dt", dt, "--quiet"]);
    c.arg("--input").arg(input).arg("--output").arg(output).args(extra);
    c.output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn item_1_summary_never_replaces_an_input_or_the_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model, m) = common::thesis_model_file(d);
    let input = d.join("in.lcmlog");
    stream_log(&input, &common::oscillator_stream(&m, 5e-5, 200));
    let out = d.join("out.lcmlog");
    std::fs::write(&out, b"old output").unwrap();
    std::fs::hard_link(&input, d.join("hard.lcmlog")).unwrap();
    let files = |p: &Path| std::fs::read(p).unwrap();
    let (before_in, before_model) = (files(&input), files(&model));
    for (summary, want) in [
        (input.clone(), "--summary"),
        (d.join("hard.lcmlog"), "is the same file as --input"),
        (out.clone(), "are the same file"),
        (model.clone(), "is the same file as --model"),
        (d.join("sub/../in.lcmlog"), "is the same file as --input"),
    ] {
        std::fs::create_dir_all(d.join("sub")).unwrap();
        let o = replay(&model, "5e-5", &input, &out, &["--summary", summary.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}: {}", summary.display(), stderr(&o));
        assert!(stderr(&o).contains(want), "{}: {}", summary.display(), stderr(&o));
        assert_eq!((files(&input), files(&model), files(&out)), (before_in.clone(), before_model.clone(), b"old output".to_vec()));
    }
}

#[test]
fn item_2_an_existing_output_survives_a_refused_replay() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model, m) = common::thesis_model_file(d);
    let out = d.join("out.lcmlog");
    let empty = d.join("empty.lcmlog");
    std::fs::write(&empty, b"").unwrap();
    let input = d.join("in.lcmlog");
    stream_log(&input, &common::oscillator_stream(&m, 5e-5, 200));
    for (inp, dt, want) in [(&empty, "1e-3", "not an LCM log"), (&input, "1.1e-4", "2.2000 periods")] {
        std::fs::write(&out, b"keep me").unwrap();
        let o = replay(&model, dt, inp, &out, &[]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(want), "{}", stderr(&o));
        assert_eq!(std::fs::read(&out).unwrap(), b"keep me");
        // and no temporary is left behind
        let names: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        assert!(names.iter().all(|n| !n.contains(".tmp-")), "{:?}", names);
    }
    // A replay that runs replaces it.
    let o = replay(&model, "1e-3", &input, &out, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(EventLog::read_all(&out).unwrap().len(), 10);
}

#[test]
fn item_7_a_corrupt_utime_among_the_first_samples_costs_that_sample() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model, m) = common::thesis_model_file(d);
    let msgs = common::oscillator_stream(&m, 5e-5, 300);
    for bad in [vec![0usize], vec![1], vec![4], vec![8], vec![3, 4], vec![50]] {
        let mut b = msgs.clone();
        for &k in &bad {
            b[k].utime += 1_000_000_000;
        }
        let input = d.join("in.lcmlog");
        stream_log(&input, &b);
        let (out, summary) = (d.join("out.lcmlog"), d.join("s.json"));
        let o = replay(&model, "5e-5", &input, &out, &["--summary", summary.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(1), "corrupt {:?}: {}", bad, stderr(&o));
        let s = common::summary_json(&summary);
        let lost = s["dropped"]["out_of_order"].as_u64().unwrap() + s["missed_samples"].as_u64().unwrap();
        assert!(lost <= 2 * bad.len() as u64, "corrupt {:?}: {}", bad, s);
        if bad.len() == 1 {
            // Exactly that sample (its slot then counts as missing too),
            // no million-sample gap, restart or reset.
            assert_eq!((s["dropped_total"].as_u64(), s["restarts"].as_u64(), s["resets"].as_u64()), (Some(1), Some(0), Some(0)), "{:?}: {}", bad, s);
            assert!(s["missed_samples"].as_u64().unwrap() <= 1, "{:?}: {}", bad, s);
            assert_eq!(s["published"], 299);
            assert!(stderr(&o).contains("1 measurement(s) dropped"), "{}", stderr(&o));
        }
    }
}

#[test]
fn item_10_events_on_near_miss_channels_are_losses() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model, m) = common::thesis_model_file(d);
    let msgs = common::oscillator_stream(&m, 5e-5, 200);
    for near in ["IMPACTOBS_MEASUREMENT\0", "IMPACTOBS_MEASUREMENT\n", "impactobs_measurement", "IMPACTOBS_MEASURMENT"] {
        let mut ev: Vec<(&str, Vec<u8>)> = msgs.iter().map(|m| (CH, m.encode().unwrap())).collect();
        ev[100].0 = near;
        ev.push(("SOMETHING_ELSE", b"x".to_vec()));
        let input = d.join("in.lcmlog");
        write_log(&input, &ev);
        let (out, summary) = (d.join("out.lcmlog"), d.join("s.json"));
        let o = replay(&model, "5e-5", &input, &out, &["--summary", summary.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(1), "{:?}: {}", near, stderr(&o));
        assert!(stderr(&o).contains("nearly match the measurement channel"), "{}", stderr(&o));
        let r = &common::summary_json(&summary)["replay"];
        assert_eq!((r["other_channels"].as_u64(), r["near_misses"].as_u64()), (Some(2), Some(1)), "{}", r);
    }
    // Other channels alone are counted, not losses.
    let mut ev: Vec<(&str, Vec<u8>)> = msgs.iter().map(|m| (CH, m.encode().unwrap())).collect();
    ev.push(("SOMETHING_ELSE", b"x".to_vec()));
    let input = d.join("in2.lcmlog");
    write_log(&input, &ev);
    let o = replay(&model, "5e-5", &input, &d.join("o2.lcmlog"), &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("events on other channels: 1"), "{}", stderr(&o));
}

#[test]
fn items_12_13_devices_as_inputs_are_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model, _) = common::thesis_model_file(d);
    let t0 = Instant::now();
    let o = replay(&model, "1e-3", Path::new("/dev/zero"), &d.join("o.lcmlog"), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a regular file"), "{}", stderr(&o));
    let mut c = Command::new(common::node_bin());
    c.arg("--model").arg(&model).args(["--observer", "passivity", "--dt", "1e-3", "--lcm-url", "memq://", "--gains", "/dev/zero"]);
    let o = c.output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("gains /dev/zero") && stderr(&o).contains("not a regular file"), "{}", stderr(&o));
    assert!(t0.elapsed() < Duration::from_secs(30));
}

/// A 20 kHz (or 1 kHz) stream with uniform utime jitter through a node at 1 ms.
fn jittered(period: f64, jitter: i64, seed: u64) -> (u64, bool, u64) {
    let model = impactobs_core::model::Model::thesis_oscillator();
    let mut msgs = common::oscillator_stream(&model, period, 2000);
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    for m in msgs.iter_mut() {
        m.utime += rng.gen_range(-jitter..=jitter);
    }
    let mut n = Node::new(&model, &ObserverConfig::new(&model, ObserverKind::Simulation, 1e-3), Decimate::Mean).unwrap();
    n.set_quiet(true);
    for m in &msgs {
        n.on_message(&m.encode().unwrap(), &mut |_| true);
    }
    n.finish(&mut |_| true);
    let s = n.stats();
    (s.published, n.fatal().is_some(), s.dropped_total() + s.missed)
}

#[test]
fn item_16_utime_jitter_is_tolerated() {
    for seed in 0..10 {
        let (published, refused, lost) = jittered(5e-5, 2, seed);
        assert_eq!((refused, lost, published), (false, 0, 100), "20 kHz ±2 µs, seed {}", seed);
        for j in [20, 50, 100] {
            let (published, refused, lost) = jittered(1e-3, j, seed);
            assert_eq!((refused, lost, published), (false, 0, 2000), "1 kHz ±{} µs, seed {}", j, seed);
        }
    }
    // What truly does not fit is still refused.
    let model = impactobs_core::model::Model::thesis_oscillator();
    let mut n = Node::new(&model, &ObserverConfig::new(&model, ObserverKind::Simulation, 3.3e-4), Decimate::Mean).unwrap();
    n.set_quiet(true);
    for m in &common::oscillator_stream(&model, 5e-5, 100) {
        n.on_message(&m.encode().unwrap(), &mut |_| true);
    }
    assert!(n.fatal().is_some_and(|e| e.contains("6.6000 periods")), "{:?}", n.fatal());
}

#[test]
fn item_17_no_number_in_a_message_has_hundreds_of_digits() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model, m) = common::thesis_model_file(d);
    let input = d.join("in.lcmlog");
    stream_log(&input, &common::oscillator_stream(&m, 5e-5, 100));
    let longest_number = |s: &str| s.split(|c: char| !c.is_ascii_digit()).map(str::len).max().unwrap_or(0);
    for dt in ["1e300", "-1e300", "1e-300"] {
        let o = replay(&model, dt, &input, &d.join("o.lcmlog"), &[]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(longest_number(&stderr(&o)) <= 20, "--dt {}: {}", dt, stderr(&o));
    }
}
