//! The `impactobs-lcm` command line: offline replay on a log written with
//! liblcm's event-log API, and clear errors (exit status 2, no panic) for
//! bad arguments.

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
    let out = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{:?}: {}", cmd, err);
    assert!(err.contains(want), "{:?}: expected `{}` in: {}", cmd, want, err);
    assert!(!err.contains("panicked"), "{:?} panicked: {}", cmd, err);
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
    let st = node()
        .arg("replay")
        .arg("--model")
        .arg(&model_path)
        .args(["--observer", kind.name(), "--dt", &dt.to_string(), "--quiet", "--out", "EST"])
        .arg("--input")
        .arg(&input)
        .arg("--output")
        .arg(&output)
        .arg("--summary")
        .arg(&summary)
        .status()
        .unwrap();
    assert!(st.success());
    let s = common::summary_json(&summary);
    assert_eq!(s["received"], 3030);
    assert_eq!(s["published"], 3000);
    assert_eq!(s["dropped"]["fingerprint"], 30);
    let events = EventLog::read_all(&output).unwrap();
    assert!(events.iter().all(|e| e.channel == "EST"));
    let recs: Vec<common::Rec> =
        events.iter().map(|e| common::Rec::from_estimate(&StateEstimate::decode(&e.data).unwrap())).collect();
    let args = ObserverArgs {
        model: model_path.clone(),
        observer: kind.name().into(),
        dt,
        gains: None,
        gain: None,
        q0: None,
        u0: None,
        contact_threshold: None,
        design: Default::default(),
    };
    let (_, cfg) = args.build().unwrap();
    common::assert_matches_reference("replay", &recs, &common::reference(&model, &cfg, &msgs));
    // The dropped counter carried by the estimates grows with the garbage.
    assert_eq!((recs[0].dropped, recs[1].dropped), (0, 1));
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
    fails_with(&mut replay(&junk, &d.join("no/such/dir/o.lcmlog")), "cannot write log");
}
