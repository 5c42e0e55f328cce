//! The `impactobs-lcm` command line: offline replay on a log written with
//! liblcm's event-log API (also damaged, into its own input, into a full
//! device), and clear errors (exit status 2, no panic) for bad arguments.
//! Replay exits with 1 when it finished but lost something.

mod common;

use impactobs_core::observer::ObserverKind;
use impactobs_lcm::config::ObserverArgs;
use impactobs_lcm::eventlog::EventLog;
use impactobs_lcm::StateEstimate;
use std::path::Path;
use std::process::Command;

fn node() -> Command {
    Command::new(common::node_bin())
}

fn fails_with(cmd: &mut Command, want: &str) {
    exits_with(cmd, 2, want);
}

fn exits_with(cmd: &mut Command, code: i32, want: &str) -> String {
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(code), "{:?}: {}", cmd, err);
    assert!(err.contains(want), "{:?}: expected `{}` in: {}", cmd, want, err);
    assert!(!err.contains("panicked"), "{:?} panicked: {}", cmd, err);
    err
}

/// Write `msgs` as a liblcm log; returns each event's offset and length.
fn write_log(path: &Path, channel: &str, msgs: &[impactobs_lcm::Measurement]) -> Vec<(u64, u64)> {
    let mut log = EventLog::create(path).unwrap();
    let mut at = 0;
    msgs.iter()
        .map(|m| {
            let data = m.encode().unwrap();
            log.write(1_700_000_000_000_000 + m.utime, channel, &data).unwrap();
            let len = 28 + channel.len() as u64 + data.len() as u64;
            at += len;
            (at - len, len)
        })
        .collect()
}

fn replay_cmd(model: &Path, observer: &str, dt: &str, input: &Path, output: &Path, summary: &Path) -> Command {
    let mut c = node();
    c.arg("replay").arg("--model").arg(model).args(["--observer", observer, "--dt", dt]);
    c.arg("--input").arg(input).arg("--output").arg(output).arg("--summary").arg(summary);
    c
}

fn estimates(path: &Path) -> Vec<StateEstimate> {
    EventLog::read_all(path).unwrap().iter().map(|e| StateEstimate::decode(&e.data).unwrap()).collect()
}

#[test]
fn replay_of_a_log_with_other_channels_and_bad_messages() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model_path, model) = common::thesis_model_file(d);
    let dt = 5e-5;
    let msgs = common::oscillator_stream(&model, dt, 3000);
    let input = d.join("in.lcmlog");
    {
        let mut log = EventLog::create(&input).unwrap();
        for (k, m) in msgs.iter().enumerate() {
            let t = 1_700_000_000_000_000 + m.utime;
            log.write(t, "IMPACTOBS_MEASUREMENT", &m.encode().unwrap()).unwrap();
            if k % 100 == 0 {
                log.write(t, "OTHER_CHANNEL", b"ignored").unwrap();
                log.write(t, "IMPACTOBS_MEASUREMENT", b"\x00garbage").unwrap();
            }
        }
    }
    let output = d.join("out.lcmlog");
    let summary = d.join("summary.json");
    let kind = ObserverKind::BaumannLeine;
    // The garbage is dropped and reported with its offsets: exit status 1.
    let err = exits_with(
        replay_cmd(&model_path, kind.name(), &dt.to_string(), &input, &output, &summary).args(["--quiet", "--out", "EST"]),
        1,
        "replay incomplete: 30 measurement(s) dropped",
    );
    assert!(!err.contains("dropped a message"), "--quiet: {}", err);
    let s = common::summary_json(&summary);
    assert_eq!(s["received"], 3030);
    assert_eq!(s["published"], 3000);
    assert_eq!(s["dropped"]["fingerprint"], 30);
    assert_eq!((s["replay"]["events"].as_u64(), s["replay"]["measurements"].as_u64()), (Some(3060), Some(3030)));
    // Offsets of the garbage events in the layout liblcm wrote.
    let (mut at, mut eventnum) = (0u64, 0i64);
    let mut want = Vec::new();
    for (k, m) in msgs.iter().enumerate() {
        at += 28 + 21 + m.encode().unwrap().len() as u64;
        eventnum += 1;
        if k % 100 == 0 {
            at += 28 + 13 + 7;
            eventnum += 1;
            want.push(serde_json::json!({"offset": at, "eventnum": eventnum, "reason": "fingerprint"}));
            at += 28 + 21 + 8;
            eventnum += 1;
        }
    }
    assert_eq!(s["replay"]["dropped"], serde_json::Value::Array(want));
    assert_eq!(s["replay"]["complete"], false);
    let events = EventLog::read_all(&output).unwrap();
    assert!(events.iter().all(|e| e.channel == "EST"));
    let recs: Vec<common::Rec> =
        events.iter().map(|e| common::Rec::from_estimate(&StateEstimate::decode(&e.data).unwrap())).collect();
    let args = ObserverArgs::new(&model_path, kind.name(), dt);
    let (_, cfg) = args.build().unwrap();
    common::assert_matches_reference("replay", &recs, &common::reference(&model, &cfg, &msgs));
    // The dropped counter carried by the estimates grows with the garbage.
    // (The first estimates come together once the node has the period from
    // the first samples, so after the first piece of garbage.)
    assert_eq!((recs[0].dropped, recs[100].dropped, recs[101].dropped), (1, 1, 2));
    assert_eq!(recs.last().unwrap().dropped, 30);
}

fn base(model: &Path) -> Command {
    let mut c = node();
    c.arg("--model").arg(model).args(["--observer", "simulation", "--dt", "1e-3", "--lcm-url", "memq://"]);
    c
}

#[test]
fn bad_arguments_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model, _) = common::thesis_model_file(d);
    let bad_model = d.join("bad.toml");
    std::fs::write(&bad_model, "name = 'x'\n[system]\nmass = [[1.0, 2.0], [2.0, 1.0]]\ndamping = [[0.0]]\nstiffness = [[1.0]]\n").unwrap();

    let live = |model: &Path, observer: &str, dt: &str| {
        let mut c = node();
        c.arg("--model").arg(model).args(["--observer", observer, "--dt", dt, "--lcm-url", "memq://"]);
        c
    };
    fails_with(&mut live(Path::new("/nonexistent.toml"), "simulation", "1e-3"), "nonexistent.toml");
    fails_with(&mut live(&bad_model, "simulation", "1e-3"), "model field");
    fails_with(&mut live(&model, "kalman", "1e-3"), "unknown observer `kalman`");
    fails_with(&mut live(&model, "simulation", "-1"), "--dt must be a positive");
    // Issue 10 item 1 for the node: no gain design (nalgebra's SVD panicked) for a dt no stream can have.
    for dt in ["5e-324", "1e-310", "1e-7"] {
        fails_with(&mut live(&model, "passivity", dt), "shorter than 1 µs, the resolution of utime");
    }
    // Gains of the wrong size for this model: the observer refuses them.
    let gains = d.join("gains.json");
    std::fs::write(
        &gains,
        r#"{"observer": "passivity", "dt": 0.001, "feasible": true,
            "gains": {"L1": [[1.0]], "L2": [[1.0]], "P": [[1.0]]}, "mu": 1e-5}"#,
    )
    .unwrap();
    fails_with(live(&model, "passivity", "1e-3").arg("--gains").arg(&gains), "observer configuration");
    fails_with(live(&model, "extended-passivity", "1e-3").arg("--gains").arg(&gains), "designed for observer `passivity`");
    fails_with(
        node().arg("--model").arg(&model).args(["--observer", "simulation", "--dt", "1e-3", "--lcm-url", "nosuch://"]),
        "cannot create LCM instance",
    );
    fails_with(base(&model).args(["--out", &"X".repeat(80)]), "bad channel name");
    fails_with(base(&model).args(["--gains", "/nonexistent.json"]), "cannot read gains");

    let replay = |input: &Path, output: &Path| {
        let mut c = node();
        c.arg("replay").arg("--model").arg(&model).args(["--observer", "simulation", "--dt", "1e-3"]);
        c.arg("--input").arg(input).arg("--output").arg(output);
        c
    };
    fails_with(&mut replay(&d.join("missing.lcmlog"), &d.join("o.lcmlog")), "no such log file");
    let junk = d.join("junk.lcmlog");
    std::fs::write(&junk, b"this is not an LCM log").unwrap();
    fails_with(&mut replay(&junk, &d.join("o.lcmlog")), "not an LCM log");
    fails_with(&mut replay(&junk, &d.join("no/such/dir/o.lcmlog")), "cannot write");

    // Issue 10 item 23: the subscription queue holds at least one message.
    for q in ["0", "-1", "x"] {
        fails_with(base(&model).arg(format!("--queue-capacity={}", q)), "at least 1");
    }
    fails_with(base(&model).args(["--decimate", "median"]), "possible values: mean, last");
}

#[test]
fn replay_never_writes_to_its_own_input() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model, m) = common::thesis_model_file(d);
    let input = d.join("in.lcmlog");
    write_log(&input, "IMPACTOBS_MEASUREMENT", &common::oscillator_stream(&m, 5e-5, 200));
    let before = std::fs::read(&input).unwrap();
    std::os::unix::fs::symlink(&input, d.join("link.lcmlog")).unwrap();
    std::fs::hard_link(&input, d.join("hard.lcmlog")).unwrap();
    let sub = d.join("sub");
    std::fs::create_dir(&sub).unwrap();
    for out in [input.clone(), d.join("link.lcmlog"), d.join("hard.lcmlog"), sub.join("../in.lcmlog")] {
        fails_with(&mut replay_cmd(&model, "simulation", "5e-5", &input, &out, &d.join("s.json")), "is the same file as --input");
        assert_eq!(std::fs::read(&input).unwrap(), before, "the input changed (output {})", out.display());
    }
}

#[test]
fn replay_reports_every_failed_write() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model, m) = common::thesis_model_file(d);
    let input = d.join("in.lcmlog");
    write_log(&input, "IMPACTOBS_MEASUREMENT", &common::oscillator_stream(&m, 5e-5, 500));
    let summary = d.join("s.json");
    let full = Path::new("/dev/full");
    let err = exits_with(
        &mut replay_cmd(&model, "simulation", "5e-5", &input, full, &summary),
        1,
        "500 estimate(s) could not be written",
    );
    assert!(err.contains("No space left on device"), "{}", err);
    let s = common::summary_json(&summary);
    assert_eq!((s["replay"]["write_errors"].as_u64(), s["replay"]["written"].as_u64()), (Some(500), Some(0)));
    assert_eq!((s["publish_errors"].as_u64(), s["published"].as_u64()), (Some(500), Some(0)));
    assert_eq!(s["replay"]["first_write_error"]["offset"], 0);
}

#[test]
fn replay_resyncs_after_a_damaged_sync_word_and_bit_flips() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model_path, model) = common::thesis_model_file(d);
    let dt = 5e-5;
    let msgs = common::oscillator_stream(&model, dt, 2000);
    let input = d.join("in.lcmlog");
    let layout = write_log(&input, "IMPACTOBS_MEASUREMENT", &msgs);
    let kind = ObserverKind::TanwaniFull;
    let (_, cfg) = ObserverArgs::new(&model_path, kind.name(), dt).build().unwrap();

    // Issue 10 item 17: the sync word of event 1000 damaged; liblcm's
    // reader stopped there with exit status 0.
    let mut b = std::fs::read(&input).unwrap();
    let (off, len) = layout[1000];
    b[off as usize + 1] ^= 0x40;
    let damaged = d.join("damaged.lcmlog");
    std::fs::write(&damaged, &b).unwrap();
    let (out, summary) = (d.join("out.lcmlog"), d.join("s.json"));
    let err = exits_with(
        &mut replay_cmd(&model_path, kind.name(), &dt.to_string(), &damaged, &out, &summary),
        1,
        &format!("skipped {} byte(s) of {} at offset {}", len, damaged.display(), off),
    );
    assert!(err.contains("replay incomplete"), "{}", err);
    let s = common::summary_json(&summary);
    assert_eq!(s["replay"]["skipped"], serde_json::json!([{"offset": off, "bytes": len, "why": "no valid event header (damaged sync word or header)"}]));
    assert_eq!((s["replay"]["measurements"].as_u64(), s["published"].as_u64()), (Some(1999), Some(1999)));
    let kept: Vec<_> = msgs.iter().enumerate().filter(|(k, _)| *k != 1000).map(|(_, m)| m.clone()).collect();
    let recs: Vec<common::Rec> = estimates(&out).iter().map(common::Rec::from_estimate).collect();
    let mut recs_no_missed = recs.clone();
    recs_no_missed.iter_mut().for_each(|r| r.missed = 0);
    common::assert_matches_reference("replay past a damaged sync word", &recs_no_missed, &common::reference(&model, &cfg, &kept));
    assert_eq!(recs[1000].missed, 1, "the lost sample is a reported gap");

    // Random bit flips in 30 events: every event left intact is stepped
    // (its utime is among the estimates; a flipped utime costs only its
    // own sample), the rest is skipped or dropped, and all of it is
    // reported with a non-zero exit.
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(17);
    let mut b = std::fs::read(&input).unwrap();
    let mut hit = std::collections::BTreeSet::new();
    while hit.len() < 30 {
        let k = rand::Rng::gen_range(&mut rng, 100..2000);
        let (o, l) = layout[k];
        let at = o as usize + rand::Rng::gen_range(&mut rng, 0..l as usize);
        b[at] ^= 1 << rand::Rng::gen_range(&mut rng, 0..8);
        hit.insert(k);
    }
    let flipped = d.join("flipped.lcmlog");
    std::fs::write(&flipped, &b).unwrap();
    let out = d.join("out2.lcmlog");
    exits_with(replay_cmd(&model_path, kind.name(), &dt.to_string(), &flipped, &out, &summary).arg("--quiet"), 1, "replay incomplete");
    let s = common::summary_json(&summary);
    let got: std::collections::BTreeSet<i64> = estimates(&out).iter().map(|e| e.utime).collect();
    let r = &s["replay"];
    for (k, m) in msgs.iter().enumerate() {
        if !hit.contains(&k) {
            assert!(got.contains(&m.utime), "intact measurement {} (utime {}) lost: {}", k, m.utime, r);
        }
    }
    // Whatever was dropped is a damaged event, listed at its own offset.
    for e in r["dropped"].as_array().unwrap() {
        let k = layout.iter().position(|l| e["offset"] == l.0).unwrap_or_else(|| panic!("{} is no event offset", e));
        assert!(hit.contains(&k), "intact event {} listed as dropped: {}", k, e);
    }
    let lost = r["skipped_regions"].as_u64().unwrap() + r["dropped_events"].as_u64().unwrap();
    assert!(lost > 0, "{}", r);
    assert!(r["measurements"].as_u64().unwrap() >= 1970, "{}", r);
}

#[test]
fn replay_decimates_and_refuses_a_period_that_does_not_fit() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (model_path, model) = common::thesis_model_file(d);
    let msgs = common::oscillator_stream(&model, 5e-5, 2000);
    let input = d.join("in.lcmlog");
    write_log(&input, "IMPACTOBS_MEASUREMENT", &msgs);
    let (out, summary) = (d.join("out.lcmlog"), d.join("s.json"));
    for dec in [impactobs_lcm::node::Decimate::Mean, impactobs_lcm::node::Decimate::Last] {
        let st = replay_cmd(&model_path, "baumann-leine", "1e-3", &input, &out, &summary)
            .args(["--decimate", dec.name()])
            .status()
            .unwrap();
        assert!(st.success());
        let (_, cfg) = ObserverArgs::new(&model_path, "baumann-leine", 1e-3).build().unwrap();
        let dec_msgs = common::decimate_explicitly(&msgs, 50, 20, dec);
        let recs: Vec<common::Rec> = estimates(&out).iter().map(common::Rec::from_estimate).collect();
        common::assert_close_to_reference("replay at dt = 1 ms", &recs, &common::reference(&model, &cfg, &dec_msgs), 1e-9);
        let s = common::summary_json(&summary);
        assert_eq!((s["period_us"].as_f64(), s["decimation"].as_u64(), s["published"].as_u64()), (Some(50.0), Some(20), Some(100)));
    }
    fails_with(
        &mut replay_cmd(&model_path, "baumann-leine", "1.1e-4", &input, &out, &summary),
        "the measurement period (from utime) is 50 µs = 5e-5 s, and --dt 1.1e-4 s is 2.2000 periods",
    );
}

/// Issue 22: an absurd --dt (1e300, 1e9, above 100 s, below 1e-7 s) is
/// refused when the flags are parsed, naming the flag and the range every
/// front end accepts (impactobs_core::observer::DT_MIN, DT_MAX), in short
/// numbers; the live node never starts listening (it used to, and then
/// refused every stream by its period).
#[test]
fn absurd_dt_is_refused_when_parsing_the_flags() {
    let dir = tempfile::tempdir().unwrap();
    let (model, _) = common::thesis_model_file(dir.path());
    let longest_number = |s: &str| s.split(|c: char| !c.is_ascii_digit()).map(str::len).max().unwrap_or(0);
    for (dt, want) in [
        ("1e300", "--dt 1e300 s is outside the observer step range 1e-7 s to 100 s (DT_MIN, DT_MAX)"),
        ("1e9", "--dt 1e9 s is outside the observer step range 1e-7 s to 100 s"),
        ("100.5", "--dt 100.5 s is outside the observer step range"),
        ("0", "--dt must be a positive number of seconds, got 0; the range is 1e-7 s to 100 s"),
        ("5e-8", "--dt 5e-8 s is shorter than 1 µs, the resolution of utime"),
    ] {
        let mut c = node();
        c.arg("--model").arg(&model).args(["--observer", "simulation", "--dt", dt, "--lcm-url", "memq://"]);
        c.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped());
        let mut p = common::Proc::spawn("impactobs-lcm", &mut c);
        let st = p.wait(std::time::Duration::from_secs(20));
        let mut err = String::new();
        std::io::Read::read_to_string(p.child.stderr.as_mut().unwrap(), &mut err).unwrap();
        assert_eq!(st.code(), Some(2), "--dt {}: {}", dt, err);
        assert!(err.contains(want) && !err.contains("listening on"), "--dt {}: expected `{}` in: {}", dt, want, err);
        assert!(longest_number(&err) <= 6 && !err.contains("panicked"), "--dt {}: {}", dt, err);
        // Replay parses the same flags: refused before any file is opened.
        let o = node()
            .arg("replay")
            .arg("--model")
            .arg(&model)
            .args(["--observer", "simulation", "--dt", dt, "--input", "/nonexistent.lcmlog", "--output", "/nonexistent/o.lcmlog"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "replay --dt {}: {}", dt, err);
        assert!(err.contains(want) && !err.contains("no such log file"), "replay --dt {}: {}", dt, err);
    }
}
