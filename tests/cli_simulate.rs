//! `impactobs simulate` end to end: the CSV contract of DESIGN.md checked
//! against the library (row 0 = x0, every row recomputed by stepping the
//! core directly), and bad flags / bad model files failing with a clear
//! message and a non-zero exit, never a panic.

use impactobs_core::excitation::Chapter7Excitation;
use impactobs_core::moreau::Moreau;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::Model;
use std::path::PathBuf;
use std::process::{Command, Output};

fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_simulate");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn simulate(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_impactobs")).arg("simulate").args(args).output().expect("run impactobs")
}

fn read_csv(path: &PathBuf) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines.map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect()).collect();
    (header, rows)
}

fn assert_clean_failure(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure ({}), stderr: {}", needle, err);
    assert!(err.to_lowercase().contains(&needle.to_lowercase()), "stderr should mention {:?}: {}", needle, err);
    assert!(!err.contains("panicked") && !err.contains("RUST_BACKTRACE"), "panic: {}", err);
}

#[test]
fn paoli_schatzman_csv_matches_the_library() {
    let out = tmp("ps.csv");
    let x0 = [1.88e-3, -4.19e-3, 0.26, 0.87];
    let x0s = "1.88e-3,-4.19e-3,0.26,0.87";
    let o = simulate(&["--dt", "1e-3", "--steps", "800", "--x0", x0s, "--force-sine", "20,8.5", "--force-const", "0.5", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header, rows) = read_csv(&out);
    assert_eq!(header.join(","), "t,q1,q2,u1,u2,g1,p1");
    assert_eq!(rows.len(), 801);
    // Row 0: the initial state, its gap, no percussion.
    assert_eq!(&rows[0][..], &[0.0, x0[0], x0[1], x0[2], x0[3], -x0[1], 0.0]);
    // Every row equals the library stepped with the same inputs at t_k.
    let model = Model::thesis_oscillator();
    let mut ps = PaoliSchatzman::new(&model, 1e-3).unwrap();
    ps.set_state(&x0[..2], &x0[2..]).unwrap();
    let mut contacts = 0;
    for (k, row) in rows.iter().enumerate().skip(1) {
        let t = (k - 1) as f64 * 1e-3;
        ps.step(&[0.5 + 20.0 * (2.0 * std::f64::consts::PI * 8.5 * t).sin()]).unwrap();
        let lib: Vec<f64> = [&[k as f64 * 1e-3][..], ps.q(), ps.u(), ps.gaps(), ps.percussion()].concat();
        for (c, (a, b)) in row.iter().zip(&lib).enumerate() {
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1e-3), "row {} column {}: csv {} vs library {}", k, header[c], a, b);
        }
        if row[6] > 0.0 {
            contacts += 1;
        }
    }
    assert!(contacts > 0, "the run should hit the stop");
}

#[test]
fn moreau_csv_with_a_model_file_and_the_chapter7_excitation() {
    let model_path = tmp("two-mass.toml");
    let model = Model::two_mass(None);
    std::fs::write(&model_path, model.to_toml_string()).unwrap();
    let out = tmp("mo.csv");
    let png = tmp("mo.png");
    let _ = std::fs::remove_file(&png);
    let o = simulate(&[
        "--model", model_path.to_str().unwrap(), "--scheme", "moreau", "--dt", "5e-4", "--steps", "400",
        "--x0", "0.0,-0.01,0.0,0.5", "--excitation", "chapter7", "--out", out.to_str().unwrap(), "--plot", png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header, rows) = read_csv(&out);
    assert_eq!(header.len(), 1 + 2 + 2 + 1 + 1);
    assert_eq!(&rows[0][1..5], &[0.0, -0.01, 0.0, 0.5]);
    let ex = Chapter7Excitation::default();
    let mut mo = Moreau::new(&model, 5e-4).unwrap();
    mo.set_state(&[0.0, -0.01], &[0.0, 0.5]).unwrap();
    for (k, row) in rows.iter().enumerate().skip(1) {
        // Moreau evaluates forces at the midpoint t_k + H/2.
        mo.step(&[ex.force((k - 1) as f64 * 5e-4 + 2.5e-4)]).unwrap();
        assert!((row[1] - mo.q()[0]).abs() <= 1e-15 && (row[4] - mo.u()[1]).abs() <= 1e-13, "row {}", k);
        assert_eq!(row[6], mo.percussion()[0]);
    }
    assert!(std::fs::metadata(&png).map(|m| m.len() > 10_000).unwrap_or(false), "figure not written");
}

#[test]
fn output_folders_are_created() {
    let out = tmp("new-folder").join("deeper").join("run.csv");
    let st = Command::new(env!("CARGO_BIN_EXE_impactobs"))
        .args(["simulate", "--dt", "1e-3", "--steps", "3", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(text.lines().count(), 1 + 4, "header and rows 0..=3");
}

#[test]
fn bad_arguments_fail_cleanly() {
    let out = tmp("bad.csv");
    let o = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--dt", "1e-3", "--steps", "10", "--x0", "1,2,3", "--out", o], "--x0 needs 4"),
        (vec!["--dt", "1e-3", "--steps", "10", "--x0", "1,2,nan,4", "--out", o], "finite"),
        (vec!["--dt", "1e-3", "--steps", "10", "--force-const", "1,2", "--out", o], "--force-const needs 1"),
        (vec!["--dt", "1e-3", "--steps", "10", "--force-sine", "1", "--out", o], "--force-sine needs 2"),
        (vec!["--dt", "1e-3", "--steps", "10", "--force-sine", "1,abc", "--out", o], "not a number"),
        (vec!["--dt", "0", "--steps", "10", "--out", o], "--dt must be positive"),
        (vec!["--dt", "-1e-3", "--steps", "10", "--out", o], "--dt must be positive"),
        (vec!["--dt", "NaN", "--steps", "10", "--out", o], "finite"),
        (vec!["--dt", "inf", "--steps", "10", "--out", o], "finite"),
        (vec!["--dt", "1e-3", "--steps", "0", "--out", o], "--steps must be at least 1"),
        (vec!["--dt", "1e-3", "--steps", "-3", "--out", o], "--steps"),
        (vec!["--dt", "1e-3", "--steps", "ten", "--out", o], "--steps"),
        (vec!["--dt", "1e-3", "--steps", "10", "--scheme", "euler", "--out", o], "euler"),
        (vec!["--dt", "1e-3", "--steps", "10", "--excitation", "chapter8", "--out", o], "chapter8"),
        (vec!["--dt", "1e-3", "--steps", "10"], "--out"),
        (vec!["--steps", "10", "--out", o], "--dt"),
        // The parent "folder" is a regular file, so it can be neither used nor created.
        (vec!["--dt", "1e-3", "--steps", "10", "--out", concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml/x.csv")], "is a file, not a directory"),
        (vec!["--dt", "1e-3", "--steps", "10", "--model", "/nonexistent/model.toml", "--out", o], "cannot read"),
        (vec!["--dt", "10", "--steps", "100000", "--x0", "0.01,0,0,0", "--out", o], "diverged"),
    ];
    for (args, needle) in cases {
        let r = simulate(&args);
        assert_clean_failure(&r, needle);
    }
}

#[test]
fn bad_model_files_fail_cleanly() {
    let base = impactobs_core::model::THESIS_OSCILLATOR_TOML;
    let cases = [
        (base.replace("restitution = 0.056", "restitution = 1.5"), "restitution"),
        (base.replace("mass        = [[0.760, 0.0], [0.0, 0.696]]", "mass = [[0.760, 0.0], [0.0, -0.696]]"), "positive definite"),
        (base.replace("mass        = [[0.760, 0.0], [0.0, 0.696]]", "mass = [[0.760, 0.1], [0.0, 0.696]]"), "symmetric"),
        (base.replace("w = [0.0, -1.0]\noffset", "w = [0.0, -1.0, 2.0]\noffset"), "constraint[1].w"),
        (base.replace("[system]", "[sistem]"), "line"),
        ("this is = not toml [".to_string(), "invalid model"),
        (String::new(), "system"),
    ];
    let out = tmp("badmodel.csv");
    for (i, (text, needle)) in cases.iter().enumerate() {
        assert_ne!(text, base);
        let path = tmp(&format!("bad{}.toml", i));
        std::fs::write(&path, text).unwrap();
        let r = simulate(&["--model", path.to_str().unwrap(), "--dt", "1e-3", "--steps", "5", "--out", out.to_str().unwrap()]);
        assert_clean_failure(&r, needle);
    }
}

/// OpenBLAS (linked for `design`) starts a pool whose threads spin on
/// `sched_yield` for ~0.1 s at every process start; the CLI stops it first
/// thing. Seen from /proc while a run writes its file: the only thread
/// named like the process is the main thread (the CSV formatters are
/// named `csv-format`).
#[cfg(target_os = "linux")]
#[test]
fn no_blas_pool_thread_spins_beside_a_run() {
    let dir = tmp("threads");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("long.csv");
    let mut child = Command::new(env!("CARGO_BIN_EXE_impactobs"))
        .args(["simulate", "--dt", "1e-4", "--steps", "200000000", "--every", "100000", "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id();
    // src/output.rs: `.NAME.tmp-PID.EXT` (the extension kept for the figure writer).
    let tmp_file = dir.join(format!(".long.csv.tmp-{pid}.csv"));
    let started = std::time::Instant::now();
    // The temporary file exists from just after start-up to the end.
    while !tmp_file.exists() {
        assert!(started.elapsed().as_secs() < 60, "the run did not start writing");
        assert!(child.try_wait().unwrap().is_none(), "the run ended before it was seen");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // A formatter thread names itself just after it starts: poll until
    // the names settle (a pool thread would keep the process's name).
    let main_name = "impactobs";
    let settled = |names: &[String]| {
        names.iter().filter(|n| *n == main_name).count() == 1 && names.iter().all(|n| n == main_name || n == "csv-format")
    };
    let mut names = Vec::new();
    for _ in 0..100 {
        names = std::fs::read_dir(format!("/proc/{pid}/task"))
            .unwrap()
            .filter_map(|t| std::fs::read_to_string(t.unwrap().path().join("comm")).ok())
            .map(|n| n.trim().to_string())
            .collect();
        if settled(&names) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let _ = child.kill();
    let _ = child.wait();
    assert!(settled(&names), "threads of the run after 1 s: {names:?}");
}
