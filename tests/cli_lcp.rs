//! `impactobs lcp` over the whole Siconos LCP test set: the JSON answers
//! are checked here from the problem data (w recomputed, signs,
//! complementarity), and bad files must fail cleanly.

use impactobs_core::lcp::parse_siconos_lcp;
use nalgebra::{DMatrix, DVector};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn lcp_dir() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/reference/siconos/lcp");
    if p.exists() {
        p
    } else {
        PathBuf::from("/work/shared/reference/siconos/lcp")
    }
}

fn run(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_impactobs")).arg("lcp").args(args).output().expect("run impactobs")
}

fn numbers(v: &serde_json::Value) -> DVector<f64> {
    let a = v.as_array().expect("array of numbers");
    DVector::from_iterator(a.len(), a.iter().map(|x| x.as_f64().expect("number")))
}

fn check(m: &DMatrix<f64>, q: &DVector<f64>, z: &DVector<f64>, w: &DVector<f64>) -> Result<(), String> {
    let w_true = m * z + q;
    let tol = 1e-8 * (q.amax() + m.amax() * z.iter().map(|v| v.abs()).sum::<f64>());
    if !z.iter().all(|&v| v >= 0.0) {
        return Err(format!("negative z: {}", z));
    }
    if !w_true.iter().all(|&v| v >= -tol) {
        return Err(format!("M z + q has an entry below -{:e}: {}", tol, w_true));
    }
    if (w - &w_true).amax() > tol {
        return Err("reported w differs from M z + q".into());
    }
    let zmax = z.amax();
    if !(0..z.len()).all(|i| (z[i] * w_true[i]).abs() <= tol * zmax.max(1e-300)) {
        return Err("z and w are not complementary".into());
    }
    Ok(())
}

#[test]
fn json_over_the_siconos_set() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(lcp_dir()).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    assert_eq!(files.len(), 20);
    let mut unsolved = Vec::new();
    for path in &files {
        let out = run(&[path.as_os_str(), "--json".as_ref()]);
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        assert!(out.status.success(), "{}: {}", name, String::from_utf8_lossy(&out.stderr));
        let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{}: bad JSON: {}", name, e));
        let (m, q) = parse_siconos_lcp(&std::fs::read_to_string(path).unwrap()).unwrap();
        assert_eq!(doc["n"].as_u64(), Some(q.len() as u64));
        match doc["solved"].as_bool() {
            Some(true) => {
                let (z, w) = (numbers(&doc["z"]), numbers(&doc["w"]));
                assert_eq!((z.len(), w.len()), (q.len(), q.len()), "{}", name);
                check(&m, &q, &z, &w).unwrap_or_else(|e| panic!("{}: {}", name, e));
            }
            Some(false) => {
                assert!(doc["z"].is_null() && doc["w"].is_null(), "{}", name);
                assert!(!doc["reason"].as_str().unwrap_or("").is_empty(), "{}: no reason", name);
                unsolved.push(name);
            }
            None => panic!("{}: no boolean \"solved\"", name),
        }
    }
    // Only Pang's perturbed example has no solution: its first row is
    // w1 = -z2 - z3 - 1e-4 < 0 (core/tests/lcp_siconos.rs proves the
    // rest solvable by complete enumeration).
    assert_eq!(unsolved, vec!["lcp_Pang_isolated_sol_perturbed.dat"]);
}

#[test]
fn human_readable_output() {
    let out = run(&[lcp_dir().join("lcp_deudeu.dat").as_os_str()]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    // M = [[2, 1], [1, 2]], q = (-5, -6): z = (4/3, 7/3), w = 0.
    let rows: Vec<Vec<f64>> = text
        .lines()
        .filter_map(|l| {
            let v: Vec<f64> = l.split_whitespace().filter_map(|t| t.parse().ok()).collect();
            (v.len() == 3).then_some(v)
        })
        .collect();
    assert!(text.contains("solved"), "{}", text);
    assert_eq!(rows.len(), 2, "{}", text);
    assert!((rows[0][1] - 4.0 / 3.0).abs() < 1e-14 && (rows[1][1] - 7.0 / 3.0).abs() < 1e-14, "{}", text);
    assert!(rows[0][2].abs() < 1e-14 && rows[1][2].abs() < 1e-14, "{}", text);

    let out = run(&[lcp_dir().join("lcp_Pang_isolated_sol_perturbed.dat").as_os_str()]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("no solution found"));
}

fn assert_clean_failure(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure, got {:?}", out);
    assert!(err.contains(needle), "stderr {:?} lacks {:?}", err, needle);
    assert!(!err.contains("panicked"), "panic: {}", err);
}

#[test]
fn bad_files_fail_cleanly() {
    let dir = std::env::temp_dir().join(format!("impactobs-cli-lcp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, text: &str| -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let truncated = write("truncated.dat", "3\n0\n3\n3\n3\t3\n1 2 3\n4 5\n");
    assert_clean_failure(&run(&[truncated.as_os_str(), "--json".as_ref()]), "unexpected end of file");
    let garbage = write("garbage.dat", "two\n0\n");
    assert_clean_failure(&run(&[garbage.as_os_str()]), "problem size");
    let binary = dir.join("binary.dat");
    std::fs::write(&binary, [0xffu8, 0xfe, 0x00, 0x01]).unwrap();
    assert_clean_failure(&run(&[binary.as_os_str()]), "cannot read");
    assert_clean_failure(&run(&[Path::new("/nonexistent/lcp.dat").as_os_str()]), "cannot read");
    let _ = std::fs::remove_dir_all(&dir);
}
