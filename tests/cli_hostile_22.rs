//! Issue 22 at the CLI: a device as the FMU library (item 13), deadbeat
//! FMUs on models beyond the doubles (item 11), a step that cannot be
//! resolved (item 6), the robust objective with σ ≥ 1e155 (item 8). Each
//! is a prompt refusal (exit 2) naming the cause; each hung, or answered
//! silently wrong, before.

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_hostile_22").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs impactobs, killed after `limit` (a hang fails the test).
fn impactobs_within(args: &[&str], limit: Duration) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_impactobs")).args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("impactobs {args:?} did not end within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

fn refused(o: &Output, needles: &[&str]) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "expected a refusal (exit 2) mentioning {needles:?}; stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr should mention {n:?}: {err}");
    }
    assert!(!err.contains("00000000000") && !err.contains("NaN"), "{err}");
    err
}

fn thesis_with_stiffness(k: &str) -> String {
    impactobs_core::model::THESIS_OSCILLATOR_TOML.replace("[[6148.0, -953.0], [-953.0, 1957.0]]", &format!("[[{k}, 0.0], [0.0, {k}]]"))
}

#[test]
fn a_device_as_the_fmu_library_is_refused_before_reading() {
    let d = dir("so");
    let o = impactobs_within(&["fmu", "--so", "/dev/zero", "--out", d.to_str().unwrap()], Duration::from_secs(30));
    refused(&o, &["/dev/zero", "not a regular file"]);
}

#[test]
fn deadbeat_fmus_beyond_the_doubles_are_refused_promptly() {
    let d = dir("deadbeat");
    let model = d.join("k160.toml");
    let text = thesis_with_stiffness("1e160");
    assert!(text.contains("1e160"));
    std::fs::write(&model, text).unwrap();
    let out = d.join("out");
    let o = impactobs_within(&["fmu", "--model", model.to_str().unwrap(), "--observer", "deadbeat", "--out", out.to_str().unwrap()], Duration::from_secs(60));
    refused(&o, &["deadbeat", "overflows"]);
    let o = impactobs_within(&["fmu", "--observer", "deadbeat", "--dt", "1e300", "--out", out.to_str().unwrap()], Duration::from_secs(60));
    // Refused with the range every front end accepts, before any model is discretised.
    refused(&o, &["--dt 1e300 s is outside the observer step range 1e-7 s to 100 s"]);
    assert!(!out.join("impactobs_observer.fmu").exists());
}

#[test]
fn a_step_that_cancels_every_digit_is_refused_naming_stiffness_and_dt() {
    let d = dir("stiff");
    for k in ["1e40", "1e160"] {
        let model = d.join(format!("k{k}.toml"));
        std::fs::write(&model, thesis_with_stiffness(k)).unwrap();
        let out = d.join("k.csv");
        let o = impactobs_within(
            &["simulate", "--model", model.to_str().unwrap(), "--dt", "1e-3", "--steps", "10", "--x0", "0,-1e-3,0,0", "--out", out.to_str().unwrap()],
            Duration::from_secs(30),
        );
        refused(&o, &["system.stiffness", "dt = 0.001 s", "take dt <"]);
        assert!(!out.exists());
    }
}

#[test]
fn noise_levels_whose_square_overflows_are_refused_alike_by_kalman_and_robust() {
    let d = dir("sigma");
    let model = d.join("two-mass.toml");
    std::fs::copy(concat!(env!("CARGO_MANIFEST_DIR"), "/core/models/two-mass.toml"), &model).unwrap();
    let mut messages = Vec::new();
    for objective in ["robust", "kalman"] {
        for (flag, v) in [("--sigma-y", "1e155"), ("--model-error", "1e200")] {
            let o = impactobs_within(
                &["design", "--model", model.to_str().unwrap(), "--observer", "passivity", "--dt", "1e-3", "--objective", objective, flag, v, "--json"],
                Duration::from_secs(120),
            );
            messages.push(refused(&o, &[flag, v]));
        }
    }
    assert_eq!(messages[..2], messages[2..], "robust and kalman say the same");
}
