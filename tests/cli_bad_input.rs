//! What bad input gets from `simulate`, `lcp`, `design` and `fmu` (issue
//! 10, items 2, 8, 12, 13, 18–22 and the output bounds): a prompt refusal
//! that names the problem, or an honest answer, never a hang, an abort, a
//! silent inf, or a half-written file in place of a good one.

use impactobs_core::model::THESIS_OSCILLATOR_TOML;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_bad_input");
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(name: &str, text: &str) -> PathBuf {
    let p = dir().join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn impactobs(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_impactobs")).args(args).output().expect("run impactobs")
}

fn refused(o: &Output, needles: &[&str]) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "expected a clean refusal (exit 2) mentioning {needles:?}; stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr should mention {n:?}: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    err
}

fn fifo(name: &str) -> Option<PathBuf> {
    let p = dir().join(name);
    let _ = std::fs::remove_file(&p);
    Command::new("mkfifo").arg(&p).status().ok().filter(|s| s.success()).map(|_| p)
}

#[test]
fn model_and_lcp_files_that_are_devices_or_fifos_are_refused_at_once() {
    let t0 = Instant::now();
    let out = dir().join("never.csv");
    let o = out.to_str().unwrap();
    let mut paths = vec![PathBuf::from("/dev/zero")];
    paths.extend(fifo("model.fifo"));
    for p in &paths {
        let m = p.to_str().unwrap();
        refused(&impactobs(&["simulate", "--model", m, "--dt", "1e-3", "--steps", "5", "--out", o]), &["not a regular file"]);
        refused(&impactobs(&["design", "--model", m, "--observer", "passivity", "--dt", "1e-3"]), &["not a regular file"]);
        refused(&impactobs(&["lcp", m]), &["not a regular file"]);
    }
    assert!(t0.elapsed() < Duration::from_secs(30), "took {:?}", t0.elapsed());
}

#[test]
fn lcp_headers_larger_than_the_file_are_refused_before_allocating() {
    let huge = write("huge.dat", "100000\n0\n100000\n100000\n100000 100000\n1 2 3 4 5 6\n");
    refused(&impactobs(&["lcp", huge.to_str().unwrap(), "--json"]), &["n = 100000", "exceeds"]);
    let short = write("short.dat", "3000\n0\n3000\n3000\n3000 3000\n1 2 3 4 5 6\n");
    refused(&impactobs(&["lcp", short.to_str().unwrap()]), &["n = 3000", "only"]);
}

fn lcp_json(name: &str, text: &str) -> serde_json::Value {
    let p = write(name, text);
    let o = impactobs(&["lcp", p.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn lcp_at_the_ends_of_the_double_range() {
    // z = 1e10 / 1e-300 is beyond f64: not solved, and says why.
    let doc = lcp_json("tiny.dat", "2\n0\n2\n2\n2 2\n1e-300 0\n0 1e-300\n-1e10 -1e10\n");
    assert_eq!(doc["solved"], false, "{doc}");
    assert!(doc["z"].is_null());
    assert!(doc["reason"].as_str().unwrap().contains("range"), "{doc}");
    let p = write("tiny2.dat", "2\n0\n2\n2\n2 2\n1e-300 0\n0 1e-300\n-1e10 -1e10\n");
    let text = String::from_utf8(impactobs(&["lcp", p.to_str().unwrap()]).stdout).unwrap();
    assert!(text.contains("no solution found") && !text.contains("solved"), "{text}");
    // M = 1e308 everywhere, q = -1e308: z1 + z2 = 1 solves it exactly.
    let doc = lcp_json("big.dat", "2\n0\n2\n2\n2 2\n1e308 1e308\n1e308 1e308\n-1e308 -1e308\n");
    assert_eq!(doc["solved"], true, "{doc}");
    let z: Vec<f64> = doc["z"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let w: Vec<f64> = doc["w"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(z.iter().all(|&v| v >= 0.0) && (z[0] + z[1] - 1.0).abs() < 1e-12, "{doc}");
    assert!(w.iter().all(|&v| (0.0..=1e296).contains(&v)), "{doc}");
}

fn model_with(from: &str, to: &str) -> String {
    let t = THESIS_OSCILLATOR_TOML.replacen(from, to, 1);
    assert_ne!(t, THESIS_OSCILLATOR_TOML, "{from:?} not found");
    t
}

#[test]
fn control_characters_in_the_name_are_refused_alike_by_every_command() {
    let p = write("bell.toml", &model_with("name = \"", "name = \"\\u0007"));
    let m = p.to_str().unwrap();
    let out = dir().join("bell.csv");
    let fmu_dir = dir().join("bell-fmu");
    for args in [
        vec!["simulate", "--model", m, "--dt", "1e-3", "--steps", "5", "--out", out.to_str().unwrap()],
        vec!["design", "--model", m, "--observer", "passivity", "--dt", "1e-3"],
        vec!["fmu", "--model", m, "--out", fmu_dir.to_str().unwrap()],
    ] {
        refused(&impactobs(&args), &["`name`", "control character U+0007"]);
    }
}

#[test]
fn model_messages_name_the_field_and_print_extremes_readably() {
    let out = dir().join("msg.csv");
    let cases = [
        (model_with("mass        = [[0.760, 0.0], [0.0, 0.696]]", "mass = [[1e308, 0.0], [0.0, 0.696]]"), vec!["system.mass", "ill-conditioned"]),
        (model_with("w = [0.0, -1.0]\n", "w = [1e308, -1.0]\n"), vec!["constraint[1].w", "badly scaled"]),
        (model_with("restitution = 0.056", "restitution = \"high\""), vec!["constraint[1].restitution", "line"]),
        (model_with("restitution = 0.056", "restitution = 1e300"), vec!["constraint[1].restitution", "1e300"]),
    ];
    for (i, (text, needles)) in cases.iter().enumerate() {
        let p = write(&format!("msg{i}.toml"), text);
        let err = refused(
            &impactobs(&["simulate", "--model", p.to_str().unwrap(), "--dt", "1e-3", "--steps", "5", "--out", out.to_str().unwrap()]),
            needles,
        );
        assert!(!err.contains("(file)") && !err.contains("0000000000000000000"), "{err}");
        assert!(!err.contains("linearly dependent") && !err.contains("must be positive definite"), "{err}");
    }
}

#[test]
fn a_step_beyond_the_stability_limit_is_reported() {
    let out = dir().join("dt.csv");
    let o = impactobs(&["simulate", "--dt", "1e10", "--steps", "3", "--x0", "0.01,0,0,0", "--out", out.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    // Either a warning with the limit (and the values are written), or a
    // refusal naming dt and the limit (issue 22 item 6: dt²|M⁻¹K| beyond
    // 1/ε leaves no digit of the state); never silence.
    assert!(err.contains("stability limit") && (err.contains("--dt <") || err.contains("system.stiffness with dt = ")), "{err}");
    // A fine step is silent.
    let o = impactobs(&["simulate", "--dt", "1e-3", "--steps", "3", "--out", out.to_str().unwrap()]);
    assert!(o.status.success() && o.stderr.is_empty(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn leftovers(d: &Path) -> Vec<String> {
    std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).filter(|n| n.contains(".tmp")).collect()
}

#[test]
fn a_failing_run_never_replaces_an_existing_output() {
    let d = dir().join("keep");
    std::fs::create_dir_all(&d).unwrap();
    for name in ["run.csv", "run.npy"] {
        let out = d.join(name);
        std::fs::write(&out, "precious\n").unwrap();
        // Diverges after a few thousand steps (Δt·ω ≈ 900).
        let o = impactobs(&["simulate", "--dt", "10", "--steps", "100000", "--x0", "0.01,0,0,0", "--out", out.to_str().unwrap()]);
        refused(&o, &["diverged", "was not written"]);
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "precious\n", "{name} was overwritten");
    }
    assert!(leftovers(&d).is_empty(), "temporary files left: {:?}", leftovers(&d));
    assert!(!d.join("run.npy.columns").exists());
}

#[test]
fn outputs_beyond_the_limits_are_refused_up_front() {
    let out = dir().join("limits.csv");
    let _ = std::fs::remove_file(&out);
    let o = out.to_str().unwrap();
    let t0 = Instant::now();
    refused(&impactobs(&["simulate", "--dt", "1e-3", "--steps", "100000000000", "--out", o]), &["--steps", "limit"]);
    refused(&impactobs(&["simulate", "--dt", "1e-3", "--steps", "10000000000", "--out", o]), &["values", "limit", "--every"]);
    refused(&impactobs(&["simulate", "--dt", "1e-3", "--steps", "10", "--every", "0", "--out", o]), &["--every"]);
    assert!(t0.elapsed() < Duration::from_secs(10));
    assert!(!out.exists());
}

#[test]
fn devices_as_output_are_written_not_replaced() {
    use std::os::unix::fs::FileTypeExt;
    let o = impactobs(&["simulate", "--dt", "1e-3", "--steps", "100", "--out", "/dev/null"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::metadata("/dev/null").unwrap().file_type().is_char_device(), "/dev/null was replaced");
    // A full device: the write error is reported, exit non-zero, device intact.
    if Path::new("/dev/full").exists() {
        let o = impactobs(&["simulate", "--dt", "1e-3", "--steps", "100000", "--out", "/dev/full"]);
        refused(&o, &["cannot write /dev/full"]);
        assert!(std::fs::metadata("/dev/full").unwrap().file_type().is_char_device());
    }
    // A symlink to a file: the file gets the data, the link stays a link.
    let d = dir().join("link");
    std::fs::create_dir_all(&d).unwrap();
    let (real, link) = (d.join("real.csv"), d.join("link.csv"));
    std::fs::write(&real, "old\n").unwrap();
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(&real, &link).unwrap();
    let o = impactobs(&["simulate", "--dt", "1e-3", "--steps", "3", "--out", link.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert_eq!(std::fs::read_to_string(&real).unwrap().lines().count(), 5);
}
