//! `impactobs design` on hostile input (issue 10, items 1, 3, 4, 5): a
//! clear refusal (the CLI's error exit 2, not a panic's 101) naming the usable range, or
//! a certified answer — at once.

use impactobs_design as design;
use impactobs_core::observer::ObserverKind;
use impactobs_core::model::MassLine;
use impactobs_core::Model;
use std::path::PathBuf;
use std::process::{Command, Output};

fn model_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("core/models").join(name)
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_impactobs")).arg("design").args(args).output().expect("run impactobs")
}

fn scratch(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("impactobs-design-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn extreme_dt_is_refused_with_the_models_range() {
    let path = model_path("two-mass.toml");
    let model = Model::from_file(&path).unwrap();
    for (kind, name) in [(ObserverKind::Passivity, "passivity"), (ObserverKind::ExtendedPassivity, "extended-passivity")] {
        let (lo, hi) = design::model_dt_range(&model, kind);
        for dt in ["1e-310", "1e-320", "5e-324", "1e300"] {
            let out = run(&["--model", path.to_str().unwrap(), "--observer", name, "--dt", dt, "--json"]);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{name} --dt {dt}: an error exit, not a panic's 101: {err}");
            assert!(err.contains(&format!("{:.3e} s <= dt <= {:.3e} s", lo, hi)), "{name} --dt {dt}: {err}");
            assert!(out.stdout.is_empty());
        }
    }
}

#[test]
fn badly_scaled_models_are_refused() {
    let base = std::fs::read_to_string(model_path("two-mass.toml")).unwrap();
    let cases = [
        ("stiffness.toml", base.replace("stiffness   = [[3000.0, -1500.0], [-1500.0, 1500.0]]", "stiffness = [[1e300, 0.0], [0.0, 1e300]]")),
        ("mass.toml", base.replace("mass        = [[1.0, 0.0], [0.0, 1.0]]", "mass = [[1e-300, 0.0], [0.0, 1e-300]]")),
        ("k308.toml", base.replace("stiffness   = [[3000.0, -1500.0], [-1500.0, 1500.0]]", "stiffness = [[1e308, -1500.0], [-1500.0, 1500.0]]")),
        ("d308.toml", base.replace("damping     = [[1.0, -0.5], [-0.5, 0.5]]", "damping = [[1.0, -0.5], [-0.5, 1e308]]")),
    ];
    for (file, text) in cases {
        assert_ne!(text, base, "{file}: replacement did not apply");
        let p = scratch(file, &text);
        let out = run(&["--model", p.to_str().unwrap(), "--observer", "passivity", "--dt", "1e-3"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{file}: an error exit, not a panic's 101: {err}");
        assert!(err.contains("badly scaled") || err.contains("outside the range"), "{file}: {err}");
    }
}


/// Issue 10 item 3: a 50-DOF diagonal model with y = q (main: 1.7 GB and
/// more, abort) is designed and certified through the exact split.
#[test]
fn fifty_dof_diagonal_model_is_designed() {
    let p = scratch("diag50.toml", &Model::uncoupled(50).to_toml_string());
    let out = run(&["--model", p.to_str().unwrap(), "--observer", "passivity", "--dt", "1e-3", "--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["feasible"], true, "{doc}");
    assert_eq!(doc["certified"], true);
    assert_eq!(doc["gains"]["L1"].as_array().unwrap().len(), 100);
}

/// Issue 10 item 3: 200 DOF with 200 constraints. Uncoupled: designed
/// (the observability window, 80000 rows, is skipped with a note and
/// null); coupled: refused up front with the size limit, exit 2.
#[test]
fn two_hundred_dof_is_answered_or_refused_up_front() {
    let p = scratch("diag200.toml", &Model::uncoupled(200).to_toml_string());
    let out = run(&["--model", p.to_str().unwrap(), "--observer", "passivity", "--dt", "1e-3", "--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["certified"], true, "{doc}");
    assert!(doc["observability"].is_null() && err.contains("observability analysis skipped"), "{err}");

    let p = scratch("chain200.toml", &MassLine { link_stiffness: 100.0, ..MassLine::uncoupled(200) }.model("coupled-200").to_toml_string());
    let out = run(&["--model", p.to_str().unwrap(), "--observer", "passivity", "--dt", "1e-3", "--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("too large") && err.contains(&design::MAX_LMI_DIM.to_string()), "{err}");
    assert!(out.stdout.is_empty());
}

fn progress_lines(err: &str) -> Vec<&str> {
    err.lines().filter(|l| l.starts_with("impactobs design: ") && l.contains(" s: phase ")).collect()
}

/// A design that runs longer than the progress interval (a second; here
/// 5 ms through `IMPACTOBS_PROGRESS_INTERVAL_MS`, so that a small model
/// shows it) reports its progress on stderr (stage, block, iteration), at
/// most one line an interval, and still answers: a coupled 5-DOF chain
/// with one stop (LMI order 21, a few dozen interior-point iterations).
#[test]
fn long_designs_report_progress_on_stderr() {
    let p = scratch("chain5.toml", &Model::chain(5).to_toml_string());
    let args = ["design", "--model", p.to_str().unwrap(), "--observer", "passivity", "--dt", "1e-3", "--json"];
    let t0 = std::time::Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_impactobs")).args(args).env("IMPACTOBS_PROGRESS_INTERVAL_MS", "5").output().unwrap();
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["certified"], true, "{doc}");
    let lines = progress_lines(&err);
    assert!(ms < 10.0 || !lines.is_empty(), "{ms:.0} ms without progress: {err}");
    assert!(lines.iter().all(|l| l.contains("block 1/1 (LMI order 21") && l.contains("iteration")), "{err}");
    assert!(lines.len() as f64 <= ms / 5.0 + 1.0, "{} lines in {ms:.0} ms", lines.len());
    // With the default interval a design of a few milliseconds says nothing.
    let quick = scratch("chain2.toml", &Model::chain(2).to_toml_string());
    let out = run(&["--model", quick.to_str().unwrap(), "--observer", "passivity", "--dt", "1e-3", "--json"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(progress_lines(&String::from_utf8_lossy(&out.stderr)).is_empty());
}
