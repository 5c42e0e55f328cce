//! The output-file policy (src/output.rs) of every command that writes
//! files — `simulate` (issue 22, items 3, 4, 5, 15, 17, 18), `fmu`,
//! `identify` and `compare`: no output replaces an input or an existing
//! file before the run has succeeded, nothing non-finite is written,
//! signals remove temporaries, devices get no side files, long runs report
//! progress.

use std::io::Read as _;
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_output_policy").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn impactobs(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_impactobs")).args(args).output().expect("run impactobs")
}

fn refused(o: &Output, needles: &[&str]) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "expected a refusal (exit 2) mentioning {needles:?}; stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr should mention {n:?}: {err}");
    }
    err
}

/// Every file in `d` (names), sorted.
fn listing(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

const FREE_MASS: &str = "name = \"free\"\n[system]\nmass = [[1.0]]\ndamping = [[0.0]]\nstiffness = [[0.0]]\nforce_input = [[1.0]]\n\
                         [measurement]\noutput = [[1.0, 0.0]]\n";

#[test]
fn a_figure_that_cannot_be_written_leaves_the_existing_output_alone() {
    let d = dir("plot");
    let keep = d.join("keep.csv");
    std::fs::write(&keep, "precious\n").unwrap();
    std::fs::create_dir(d.join("figs")).unwrap();
    let o = impactobs(&["simulate", "--dt", "1e-3", "--steps", "10", "--out", keep.to_str().unwrap(), "--plot", d.join("figs").to_str().unwrap()]);
    refused(&o, &["--plot", "is a directory"]);
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "precious\n");
    assert_eq!(listing(&d), ["figs", "keep.csv"]);
    // --plot onto --out: one file cannot be both.
    let o = impactobs(&["simulate", "--dt", "1e-3", "--steps", "10", "--out", keep.to_str().unwrap(), "--plot", keep.to_str().unwrap()]);
    refused(&o, &["--plot", "another output"]);
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "precious\n");
}

#[test]
fn an_output_that_is_an_input_is_refused_whatever_its_name() {
    let d = dir("input");
    let model = d.join("m.toml");
    std::fs::write(&model, FREE_MASS).unwrap();
    std::fs::hard_link(&model, d.join("hard.csv")).unwrap();
    std::os::unix::fs::symlink(&model, d.join("soft.csv")).unwrap();
    for out in ["m.toml", "./m.toml", "hard.csv", "soft.csv"] {
        let p = d.join(out);
        let o = impactobs(&["simulate", "--model", model.to_str().unwrap(), "--dt", "1e-3", "--steps", "3", "--out", p.to_str().unwrap()]);
        refused(&o, &["--out", "--model", "refusing to overwrite an input"]);
        assert_eq!(std::fs::read_to_string(&model).unwrap(), FREE_MASS, "--out {out} replaced the model");
    }
    assert_eq!(listing(&d), ["hard.csv", "m.toml", "soft.csv"]);
}

#[test]
fn a_time_column_beyond_the_doubles_is_refused() {
    let d = dir("time");
    let model = d.join("free.toml");
    std::fs::write(&model, FREE_MASS).unwrap();
    let out = d.join("t.csv");
    let o = impactobs(&["simulate", "--model", model.to_str().unwrap(), "--dt", "1e306", "--steps", "1000", "--out", out.to_str().unwrap()]);
    refused(&o, &["--dt 1e306", "--steps 1000", "overflows"]);
    assert!(!out.exists());
    // Right at the edge every t is finite, and written so.
    let o = impactobs(&["simulate", "--model", model.to_str().unwrap(), "--dt", "1e305", "--steps", "1000", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(text.lines().count(), 1002);
    for line in text.lines().skip(1) {
        assert!(line.split(',').all(|x| x.parse::<f64>().unwrap().is_finite()), "{line}");
    }
}

#[test]
fn out_naming_a_directory_or_a_path_through_a_file_gets_a_clear_message() {
    let d = dir("paths");
    std::fs::write(d.join("file"), "x").unwrap();
    let o = impactobs(&["simulate", "--dt", "1e-3", "--steps", "3", "--out", d.to_str().unwrap()]);
    refused(&o, &["--out", "is a directory"]);
    let o = impactobs(&["simulate", "--dt", "1e-3", "--steps", "3", "--out", d.join("file/x.csv").to_str().unwrap()]);
    let err = refused(&o, &["is a file, not a directory"]);
    assert!(!err.contains("File exists"), "{err}");
}

#[test]
fn a_link_to_a_device_gets_the_data_and_no_side_file_beside_the_device() {
    let d = dir("device");
    let link = d.join("link.npy");
    std::os::unix::fs::symlink("/dev/null", &link).unwrap();
    let before = Path::new("/dev/null.columns").exists();
    let o = impactobs(&["simulate", "--dt", "1e-3", "--steps", "10", "--out", link.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(before || !Path::new("/dev/null.columns").exists(), "/dev/null.columns was created");
    assert_eq!(listing(&d), ["link.npy"]);
}

/// A long run prints progress on stderr (not a terminal here); SIGTERM and
/// SIGINT stop it with exit status 2, the temporaries removed.
#[test]
fn long_runs_report_progress_and_signals_remove_their_temporaries() {
    for (sig, name) in [("-TERM", "SIGTERM"), ("-INT", "SIGINT")] {
        for out in ["run.npy", "run.csv"] {
            let d = dir(&format!("signal-{}-{}", &sig[1..], out));
            std::fs::write(d.join(out), "precious\n").unwrap();
            let mut child = Command::new(env!("CARGO_BIN_EXE_impactobs"))
                .args(["simulate", "--dt", "1e-5", "--steps", "1000000000", "--every", "10", "--out", d.join(out).to_str().unwrap()])
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            let mut stderr = child.stderr.take().unwrap();
            // The first progress line comes after 1 s.
            let mut seen = Vec::new();
            let t0 = Instant::now();
            let mut buf = [0u8; 256];
            let line_seen = |b: &[u8]| {
                let t = String::from_utf8_lossy(b);
                t.find("simulate: step ").is_some_and(|i| t[i..].contains('\n'))
            };
            while !line_seen(&seen) && t0.elapsed() < Duration::from_secs(30) {
                let k = stderr.read(&mut buf).unwrap();
                assert!(k > 0, "stderr closed: {}", String::from_utf8_lossy(&seen));
                seen.extend_from_slice(&buf[..k]);
            }
            let text = String::from_utf8_lossy(&seen).into_owned();
            assert!(text.contains("simulate: step ") && text.contains(" of 1000000000"), "{text}");
            assert!(listing(&d).iter().any(|n| n.contains(".tmp-")), "the run writes a temporary: {:?}", listing(&d));
            Command::new("kill").args([sig, &child.id().to_string()]).status().unwrap();
            let mut rest = String::new();
            stderr.read_to_string(&mut rest).unwrap();
            let status = child.wait().unwrap();
            assert_eq!(status.code(), Some(2), "{name}: {text}{rest}");
            assert!(rest.contains(&format!("interrupted by {name}")), "{rest}");
            assert_eq!(listing(&d), [out], "{name} left temporaries");
            assert_eq!(std::fs::read_to_string(d.join(out)).unwrap(), "precious\n");
        }
    }
}

const THESIS: &str = include_str!("../core/models/thesis-oscillator.toml");

/// `impactobs ARGS` with files limited to `max_bytes` (RLIMIT_FSIZE, SIGXFSZ
/// ignored): writes beyond it fail with EFBIG, as on a full disk, but
/// deterministically at that size.
fn impactobs_file_limit(args: &[&str], max_bytes: u64) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_impactobs"));
    cmd.args(args);
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            let lim = libc::rlimit { rlim_cur: max_bytes as libc::rlim_t, rlim_max: max_bytes as libc::rlim_t };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    cmd.output().expect("run impactobs")
}

#[test]
fn fmu_never_replaces_its_inputs_nor_an_existing_fmu_before_all_are_written() {
    let d = dir("fmu");
    let model = d.join("m.toml");
    std::fs::write(&model, THESIS).unwrap();
    let out = d.join("out");
    std::fs::create_dir(&out).unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    // An FMU name that is (a link to) the model.
    std::os::unix::fs::symlink("../m.toml", out.join("impactobs_plant.fmu")).unwrap();
    let o = impactobs(&["fmu", "--model", &s(&model), "--out", &s(&out)]);
    refused(&o, &["--out", "impactobs_plant.fmu", "--model", "refusing to overwrite an input"]);
    assert_eq!(std::fs::read_to_string(&model).unwrap(), THESIS);
    std::fs::remove_file(out.join("impactobs_plant.fmu")).unwrap();
    // The library bundled, at the place of an FMU to write.
    let so = PathBuf::from(env!("CARGO_BIN_EXE_impactobs")).with_file_name("libimpactobs_fmu.so");
    let lib = out.join("impactobs_observer_fmi3.fmu");
    std::fs::copy(&so, &lib).unwrap();
    let o = impactobs(&["fmu", "--model", &s(&model), "--out", &s(&out), "--fmi-version", "both", "--so", &s(&lib)]);
    refused(&o, &["--out", "impactobs_observer_fmi3.fmu", "--so", "refusing to overwrite an input"]);
    assert_eq!(std::fs::read(&lib).unwrap(), std::fs::read(&so).unwrap());
    std::fs::remove_file(&lib).unwrap();
    // --out a file: named as such, not "File exists".
    let err = refused(&impactobs(&["fmu", "--out", &s(&model)]), &["is a file, not a directory"]);
    assert!(!err.contains("File exists"), "{err}");

    // A write that fails part-way (files limited below an FMU's size, as a
    // full disk): the existing FMU is untouched, no partial archive or
    // temporary is left.
    std::fs::write(out.join("impactobs_observer.fmu"), "old").unwrap();
    let o = impactobs_file_limit(&["fmu", "--model", &s(&model), "--out", &s(&out)], 200_000);
    refused(&o, &["impactobs_observer.fmu", "File too large"]);
    assert_eq!(std::fs::read_to_string(out.join("impactobs_observer.fmu")).unwrap(), "old");
    assert_eq!(listing(&out), ["impactobs_observer.fmu"]);
    // A run that succeeds replaces it.
    let o = impactobs(&["fmu", "--model", &s(&model), "--out", &s(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(listing(&out), ["impactobs_observer.fmu", "impactobs_plant.fmu"]);
    assert!(std::fs::read(out.join("impactobs_observer.fmu")).unwrap().starts_with(b"PK"), "not a zip archive");
}

#[test]
fn identify_never_replaces_its_inputs_and_keeps_the_model_when_it_writes_none() {
    let d = dir("identify");
    let model = d.join("m.toml");
    std::fs::write(&model, THESIS).unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    // A free oscillation without force or impact: most parameters undetermined.
    let run = d.join("run.csv");
    let o = impactobs(&["simulate", "--model", &s(&model), "--dt", "5e-5", "--steps", "4000", "--x0", "0.001,0,0,0", "--out", &s(&run)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run_text = std::fs::read_to_string(&run).unwrap();
    let base = ["identify", "--template", &s(&model), "--data", &s(&run), "--force-const", "0"].map(String::from);
    let with = |extra: &[&str]| -> Output {
        let mut a: Vec<String> = base.to_vec();
        a.extend(extra.iter().map(|x| x.to_string()));
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        impactobs(&a)
    };
    refused(&with(&["--out", &s(&model)]), &["--out", "--template", "refusing to overwrite an input"]);
    refused(&with(&["--out", &s(&d.join("new.toml")), "--json", &s(&run)]), &["--json", "--data", "refusing to overwrite an input"]);
    std::os::unix::fs::symlink("../run.csv", d.join("figs-link")).unwrap();
    std::fs::create_dir(d.join("figs")).unwrap();
    std::os::unix::fs::symlink("../run.csv", d.join("figs/fit.png")).unwrap();
    refused(&with(&["--out", &s(&d.join("new.toml")), "--figures", &s(&d.join("figs"))]), &["--figures", "--data"]);
    std::fs::remove_file(d.join("figs/fit.png")).unwrap();
    assert_eq!(std::fs::read_to_string(&model).unwrap(), THESIS);
    assert_eq!(std::fs::read_to_string(&run).unwrap(), run_text);

    // Undetermined parameters: the report (with the reasons) is written,
    // an existing model file is left as it was, no temporary remains.
    let out = d.join("out.toml");
    std::fs::write(&out, "keep\n").unwrap();
    let o = with(&["--out", &s(&out), "--json", &s(&d.join("r.json")), "--figures", &s(&d.join("figs"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no model was written"), "{err}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep\n");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("r.json")).unwrap()).unwrap();
    assert!(report["parameters"].as_array().unwrap().iter().any(|p| p["determined"] == false), "{report}");
    assert_eq!(listing(&d), ["figs", "figs-link", "m.toml", "out.toml", "r.json", "run.csv"]);
    assert!(listing(&d.join("figs")).iter().all(|n| !n.contains(".tmp-")), "{:?}", listing(&d.join("figs")));
}

#[test]
fn compare_never_replaces_its_inputs_and_a_failed_run_leaves_existing_results() {
    let d = dir("compare");
    let model = d.join("m.toml");
    std::fs::write(&model, THESIS).unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (out, dump) = (d.join("out"), d.join("dump"));
    std::fs::create_dir_all(&out).unwrap();
    std::fs::create_dir_all(&dump).unwrap();
    // table.json or a dump file that is the model: refused before any work.
    std::os::unix::fs::symlink("../m.toml", out.join("table.json")).unwrap();
    refused(&impactobs(&["compare", "--model", &s(&model), "--out", &s(&out), "--duration", "2"]), &["--out", "table.json", "--model"]);
    std::fs::remove_file(out.join("table.json")).unwrap();
    std::os::unix::fs::symlink("../m.toml", dump.join("truth_dt1e-3.csv")).unwrap();
    let o = impactobs(&["compare", "--truth-model", &s(&model), "--out", &s(&out), "--dump", &s(&dump), "--duration", "2"]);
    refused(&o, &["--dump", "truth_dt1e-3.csv", "--truth-model"]);
    std::fs::remove_file(dump.join("truth_dt1e-3.csv")).unwrap();
    assert_eq!(std::fs::read_to_string(&model).unwrap(), THESIS);
    // --out a file: named as such, not "File exists".
    let err = refused(&impactobs(&["compare", "--out", &s(&model), "--duration", "2"]), &["is a file, not a directory"]);
    assert!(!err.contains("File exists"), "{err}");

    // A run that fails part-way (a dump file reaches the file size limit):
    // the earlier results are untouched, no temporary remains.
    std::fs::write(out.join("table.json"), "old table").unwrap();
    std::fs::write(dump.join("truth_dt1e-3.csv"), "old truth").unwrap();
    let o = impactobs_file_limit(&["compare", "--model", &s(&model), "--out", &s(&out), "--dump", &s(&dump), "--duration", "2"], 50_000);
    refused(&o, &["File too large"]);
    assert_eq!(std::fs::read_to_string(out.join("table.json")).unwrap(), "old table");
    assert_eq!(std::fs::read_to_string(dump.join("truth_dt1e-3.csv")).unwrap(), "old truth");
    assert_eq!(listing(&out), ["table.json"]);
    assert_eq!(listing(&dump), ["truth_dt1e-3.csv"]);
}
