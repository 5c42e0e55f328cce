//! `impactobs design`: the JSON contract, every returned gain set re-checked
//! here against (6.40) / its extended analogue (matrix built in this file
//! from the model's discrete LCS, eigenvalues by nalgebra), and errors.

use impactobs_core::{DiscreteLcs, Model};
use nalgebra::DMatrix;
use std::path::PathBuf;
use std::process::{Command, Output};

fn model_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("core/models").join(name)
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_impactobs")).arg("design").args(args).output().expect("run impactobs")
}

fn matrix(v: &serde_json::Value) -> DMatrix<f64> {
    let rows = v.as_array().expect("array of rows");
    let r = rows.len();
    let c = rows[0].as_array().expect("row").len();
    DMatrix::from_fn(r, c, |i, j| rows[i][j].as_f64().expect("number"))
}

/// Largest eigenvalue of (6.40) (or the extended analogue) after scaling
/// to unit diagonal; smallest eigenvalue of P.
fn check_certificate(lcs: &DiscreteLcs, extended: bool, gains: &serde_json::Value, mu: f64) -> (f64, f64) {
    let get = |k: &str| matrix(&gains[k]);
    let (a, b, c, d, g) = (&lcs.a, &lcs.b, &lcs.c, &lcs.d, &lcs.g);
    let p = get("P");
    let nx = a.nrows();
    let (ac, bc, cc, dc) = if extended {
        let n = nx / 2;
        let mut at = DMatrix::<f64>::zeros(nx, nx);
        for i in 0..n {
            at[(i, i)] = 1.0;
            at[(i, n + i)] = -lcs.dt;
        }
        let (l1, l2, l3, l4, l5, l6) = (get("L1"), get("L2"), get("L3"), get("L4"), get("L5"), get("L6"));
        (
            a - &l1 * g - &l3 * g * a - &l5 * g * &at,
            b - &l3 * g * b,
            c - &l2 * g - &l4 * g * a - &l6 * g * &at,
            d - &l4 * g * b,
        )
    } else {
        (a - get("L1") * g, b.clone(), c - get("L2") * g, d.clone())
    };
    let m = b.ncols();
    let mut h = DMatrix::zeros(nx + m, nx + m);
    h.view_mut((0, 0), (nx, nx)).copy_from(&(ac.transpose() * &p * &ac - &p * (1.0 - mu)));
    let off = ac.transpose() * &p * &bc - cc.transpose();
    h.view_mut((0, nx), (nx, m)).copy_from(&off);
    h.view_mut((nx, 0), (m, nx)).copy_from(&off.transpose());
    h.view_mut((nx, nx), (m, m)).copy_from(&(bc.transpose() * &p * &bc - (&dc + dc.transpose())));
    let h = (&h + h.transpose()) * 0.5;
    let k = h.nrows();
    let s: Vec<f64> = (0..k).map(|i| 1.0 / h[(i, i)].abs().sqrt()).collect();
    let hs = DMatrix::from_fn(k, k, |i, j| h[(i, j)] * s[i] * s[j]);
    (hs.symmetric_eigenvalues().max(), p.symmetric_eigenvalues().min())
}

#[test]
fn json_answers_for_section_6_5_are_certified() {
    // (file, observer, feasible as the seed reports; case III: see below)
    let cases = [
        ("two-mass.toml", "passivity", Some(true), 2, true),
        ("two-mass.toml", "extended-passivity", Some(true), 2, true),
        ("two-mass-case2.toml", "passivity", Some(false), 1, true),
        ("two-mass-case2.toml", "extended-passivity", Some(true), 1, true),
        // The seed reports case III infeasible; at this Δt both LMIs have
        // certified solutions (design/tests/section_6_5.rs).
        ("two-mass-case3.toml", "passivity", None, 1, false),
        ("two-mass-case3.toml", "extended-passivity", None, 1, false),
    ];
    let dt = 1e-3;
    for (file, observer, expect, p, p_matrix) in cases {
        let path = model_path(file);
        let out = run(&["--model", path.to_str().unwrap(), "--observer", observer, "--dt", "1e-3", "--json"]);
        assert!(out.status.success(), "{file} {observer}: {}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(|s| s.as_str()).collect();
        let mut sorted = keys.clone();
        sorted.sort();
        assert_eq!(
            sorted,
            ["certificate", "certified", "dt", "feasible", "friction_channels", "gains", "mu", "noise", "objective", "observability", "observer", "stability", "tuning"]
        );
        // Certified LMI gains need no mode test; no run was tuned from.
        assert!(v["tuning"].is_null());
        // The §6.5 models have no friction contacts.
        assert_eq!(v["friction_channels"], 0, "{file}");
        assert_eq!(v["objective"], "small-gains");
        // For the LMI objectives every answer with gains is certified.
        assert_eq!(v["certified"], v["feasible"]);
        assert_eq!(v["certificate"]["holds"], v["certified"]);
        assert_eq!(v["observer"], observer);
        assert_eq!(v["dt"].as_f64(), Some(dt));
        assert_eq!(v["observability"]["rank"], 4);
        assert_eq!(v["observability"]["states"], 4);
        assert_eq!(v["observability"]["p_matrix"], p_matrix, "{file}");
        let feasible = v["feasible"].as_bool().unwrap();
        if let Some(e) = expect {
            assert_eq!(feasible, e, "{file} {observer}");
        }
        if !feasible {
            assert!(v["gains"].is_null());
            continue;
        }
        let extended = observer == "extended-passivity";
        let gains = &v["gains"];
        let mut names: Vec<&str> = gains.as_object().unwrap().keys().map(|s| s.as_str()).collect();
        names.sort();
        let want: &[&str] = if extended { &["L1", "L2", "L3", "L4", "L5", "L6", "P"] } else { &["L1", "L2", "P"] };
        assert_eq!(names, want);
        assert_eq!(matrix(&gains["L1"]).shape(), (4, p));
        assert_eq!(matrix(&gains["L2"]).shape(), (1, p));
        let mu = v["mu"].as_f64().unwrap();
        assert!(mu > 0.0 && mu <= 1e-4);
        let model = Model::from_file(&path).unwrap();
        let lcs = DiscreteLcs::new(&model, dt);
        let (max_eig, p_min) = check_certificate(&lcs, extended, gains, mu);
        assert!(max_eig <= 1e-12, "{file} {observer}: largest scaled eigenvalue {max_eig:e}");
        assert!(p_min > 0.0, "{file} {observer}: P not positive definite");
    }
}

#[test]
fn text_output_and_errors() {
    let case2 = model_path("two-mass-case2.toml");
    let m = case2.to_str().unwrap();
    let out = run(&["--model", m, "--observer", "extended-passivity", "--dt", "1e-3"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("feasible") && text.contains("L6 =") && text.contains("rank O = 4"), "{text}");
    let out = run(&["--model", m, "--observer", "passivity", "--dt", "1e-3"]);
    assert!(out.status.success(), "infeasible is not an error");
    assert!(String::from_utf8_lossy(&out.stdout).contains("infeasible"));

    let dir = std::env::temp_dir().join(format!("impactobs-cli-design-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let vel = dir.join("velocity-output.toml");
    let text = std::fs::read_to_string(&case2).unwrap().replace("output = [[1.0, 0.0, 0.0, 0.0]]", "output = [[1.0, 0.0, 0.5, 0.0]]");
    std::fs::write(&vel, text).unwrap();
    let bad_model = dir.join("bad.toml");
    std::fs::write(&bad_model, "name = \"x\"\n[system]\nmass = [[-1.0]]\n").unwrap();
    let bad: Vec<Vec<&str>> = vec![
        vec!["--model", m, "--observer", "passivity", "--dt", "0"],
        vec!["--model", m, "--observer", "passivity", "--dt", "-1e-3"],
        vec!["--model", m, "--observer", "passivity", "--dt", "nan"],
        vec!["--model", m, "--observer", "deadbeat", "--dt", "1e-3"],
        vec!["--model", "/nonexistent/model.toml", "--observer", "passivity", "--dt", "1e-3"],
        vec!["--model", bad_model.to_str().unwrap(), "--observer", "passivity", "--dt", "1e-3"],
        vec!["--model", vel.to_str().unwrap(), "--observer", "extended-passivity", "--dt", "1e-3", "--json"],
        vec!["--observer", "passivity", "--dt", "1e-3"],
        vec!["--model", m, "--observer", "passivity", "--dt", "1e-3", "--objective", "fastest"],
        vec!["--model", m, "--observer", "passivity", "--dt", "1e-3", "--objective", "kalman", "--sigma-y", "0"],
        vec!["--model", m, "--observer", "passivity", "--dt", "1e-3", "--objective", "kalman", "--model-error", "-1"],
    ];
    for args in bad {
        let out = run(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} must fail");
        assert!(!err.is_empty() && !err.contains("panicked"), "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?}: no JSON on error");
    }
    // The velocity output is fine for the basic observer.
    let out = run(&["--model", vel.to_str().unwrap(), "--observer", "passivity", "--dt", "1e-3", "--json"]);
    assert!(out.status.success());
    std::fs::remove_dir_all(&dir).ok();
}

/// `--objective kalman`: the gains come with `"certified"` exactly when the
/// returned P passes the (6.40) check built in this file; uncertified gains
/// carry no P. More output noise gives smaller gains (the filter trusts the
/// sensor less), and the text output says which it is.
#[test]
fn kalman_objective_reports_certified_consistently() {
    let dt = 1e-3;
    let mut seen = [0usize; 2];
    for file in ["two-mass.toml", "two-mass-case2.toml", "thesis-oscillator.toml", "thesis-oscillator-q1.toml"] {
        let path = model_path(file);
        let model = Model::from_file(&path).unwrap();
        let lcs = DiscreteLcs::new(&model, dt);
        for observer in ["passivity", "extended-passivity"] {
            let out = run(&["--model", path.to_str().unwrap(), "--observer", observer, "--dt", "1e-3", "--objective", "kalman", "--json"]);
            assert!(out.status.success(), "{file} {observer}: {}", String::from_utf8_lossy(&out.stderr));
            let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
            assert_eq!(v["objective"], "kalman");
            assert_eq!(v["feasible"], true, "Kalman gains always exist here");
            assert_eq!(v["noise"]["sigma_y"].as_f64(), Some(2e-6));
            let certified = v["certified"].as_bool().unwrap();
            assert_eq!(v["certificate"]["holds"], certified);
            let extended = observer == "extended-passivity";
            let gains = &v["gains"];
            let key = if extended { "L3" } else { "L1" };
            assert!(matrix(&gains[key]).amax() > 0.0, "{file} {observer}: {key} is zero");
            if certified {
                let (max_eig, p_min) = check_certificate(&lcs, extended, gains, v["mu"].as_f64().unwrap());
                assert!(max_eig <= 1e-12 && p_min > 0.0, "{file} {observer}: claimed certified, check gives {max_eig:e}, {p_min:e}");
                seen[0] += 1;
            } else {
                assert!(gains["P"].is_null(), "{file} {observer}: uncertified gains with a P");
                assert!(v["certificate"]["reason"].as_str().is_some_and(|r| !r.is_empty()));
                seen[1] += 1;
            }
            let text = run(&["--model", path.to_str().unwrap(), "--observer", observer, "--dt", "1e-3", "--objective", "kalman"]);
            let text = String::from_utf8_lossy(&text.stdout);
            assert!(text.contains(if certified { "gains: certified" } else { "gains: uncertified" }), "{text}");
            // Ten times the output noise: the filter leans less on y.
            let noisy = run(&["--model", path.to_str().unwrap(), "--observer", observer, "--dt", "1e-3", "--objective", "kalman", "--sigma-y", "2e-5", "--json"]);
            let w: serde_json::Value = serde_json::from_slice(&noisy.stdout).expect("JSON");
            assert!(matrix(&w["gains"][key]).norm() < matrix(&gains[key]).norm(), "{file} {observer}");
        }
    }
    println!("certified {}, uncertified {}", seen[0], seen[1]);
}

/// The chapter-7 oscillator has two Coulomb contacts: the extended design
/// is made on the LCS with them as channels (docs/discrete-friction.md), so
/// L2, L4, L6 get a row per constraint and friction contact, and the gains
/// are certified on that LCS by the core's independent check.
#[test]
fn designs_on_a_friction_model_use_the_friction_channels() {
    let path = model_path("thesis-oscillator.toml");
    let out = run(&["--model", path.to_str().unwrap(), "--observer", "extended-passivity", "--dt", "1e-3", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["friction_channels"], 2);
    assert_eq!(v["certified"], true);
    let model = impactobs_core::Model::from_file(&path).unwrap();
    let lcs = DiscreteLcs::with_friction(&model, 1e-3);
    let g = &v["gains"];
    for name in ["L2", "L4", "L6"] {
        assert_eq!(matrix(&g[name]).nrows(), 3, "{name}");
    }
    let gains = impactobs_core::observer::Gains {
        l1: matrix(&g["L1"]),
        l2: matrix(&g["L2"]),
        l3: matrix(&g["L3"]),
        l4: matrix(&g["L4"]),
        l5: matrix(&g["L5"]),
        l6: matrix(&g["L6"]),
        p: matrix(&g["P"]),
        mu: v["mu"].as_f64().unwrap(),
        ..Default::default()
    };
    let cert = impactobs_core::analysis::certify(&lcs, impactobs_core::observer::ObserverKind::ExtendedPassivity, &gains);
    assert!(cert.holds, "{:?}", cert.reason);
}

fn with_output(row: &[f64]) -> (Model, tempfile_path::Path) {
    let mut text = std::fs::read_to_string(model_path("thesis-oscillator.toml")).unwrap();
    let start = text.find("output =").unwrap();
    let end = start + text[start..].find('\n').unwrap();
    text.replace_range(start..end, &format!("output = [[{}]]", row.iter().map(|x| format!("{:?}", x)).collect::<Vec<_>>().join(", ")));
    let path = tempfile_path::Path::new("design-output", "toml", &text);
    (Model::from_file(&path.0).unwrap(), path)
}

/// A file under the target directory, removed on drop.
mod tempfile_path {
    pub struct Path(pub std::path::PathBuf);
    impl Path {
        pub fn new(stem: &str, ext: &str, text: &str) -> Path {
            let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
            let p = dir.join(format!("{}-{}-{:?}.{}", stem, std::process::id(), std::thread::current().id(), ext).replace(['(', ')'], ""));
            std::fs::write(&p, text).unwrap();
            Path(p)
        }
    }
    impl Drop for Path {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }
}

/// ρ of each contact-mode error map A_α = A_cl − B E_α D_αα⁻¹ E_αᵀ C_cl
/// (docs/divergence.md) of basic-observer gains, computed here from the LCS.
fn mode_radii(lcs: &DiscreteLcs, l1: &DMatrix<f64>, l2: &DMatrix<f64>) -> Vec<f64> {
    let (ac, cc) = (&lcs.a - l1 * &lcs.g, &lcs.c - l2 * &lcs.g);
    let m = lcs.d.nrows();
    let mut out = Vec::new();
    for mask in 0..(1usize << m) {
        let act: Vec<usize> = (0..m).filter(|i| mask >> i & 1 == 1).collect();
        let k = act.len();
        let daa = DMatrix::from_fn(k, k, |i, j| lcs.d[(act[i], act[j])]);
        if k > 0 && daa.clone().singular_values().min() <= 1e-12 * daa.singular_values().max() {
            continue;
        }
        let map = if k == 0 {
            ac.clone()
        } else {
            let ca = DMatrix::from_fn(k, ac.ncols(), |i, j| cc[(act[i], j)]);
            let ba = DMatrix::from_fn(ac.nrows(), k, |i, j| lcs.b[(i, act[j])]);
            &ac - ba * daa.try_inverse().unwrap() * ca
        };
        out.push(map.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max));
    }
    out
}

/// y = q1 + q2 at 0.1 ms: σ_w = 0.3 N (the default where every position
/// is measured; here the default is 1e-4 N) gives Kalman gains whose
/// contact-mode error map expands (the rows issue 17 saw go non-finite):
/// refused, with every mode's radius in "stability". At 0.01 N the gains
/// are offered, and the radii recomputed here from the returned gains are
/// all ≤ 1 and match the JSON.
#[test]
fn kalman_gains_whose_contact_mode_expands_are_refused() {
    let (model, path) = with_output(&[1.0, 1.0, 0.0, 0.0]);
    let p = path.0.to_str().unwrap();
    let out = run(&["--model", p, "--observer", "passivity", "--dt", "1e-4", "--objective", "kalman", "--model-error", "0.3", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["feasible"], false, "{v}");
    assert!(v["gains"].is_null());
    assert_eq!(v["stability"]["stable"], false);
    assert!(v["stability"]["max_spectral_radius"].as_f64().unwrap() > 1.05, "{}", v["stability"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("spectral radius"));

    let out = run(&["--model", p, "--observer", "passivity", "--dt", "1e-4", "--objective", "kalman", "--model-error", "0.01", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["feasible"], true, "{v}");
    assert_eq!(v["stability"]["stable"], true, "{}", v["stability"]);
    let lcs = if v["friction_channels"].as_u64().unwrap() > 0 { DiscreteLcs::with_friction(&model, 1e-4) } else { DiscreteLcs::new(&model, 1e-4) };
    let radii = mode_radii(&lcs, &matrix(&v["gains"]["L1"]), &matrix(&v["gains"]["L2"]));
    let json: Vec<f64> = v["stability"]["modes"].as_array().unwrap().iter().map(|m| m["spectral_radius"].as_f64().unwrap()).collect();
    assert_eq!(radii.len(), json.len());
    for (a, b) in radii.iter().zip(&json) {
        assert!(*a <= 1.0 + 1e-9 && (a - b).abs() <= 1e-9, "{radii:?} vs {json:?}");
    }
}

/// `--tune-from`: a virtual-experiment run written as CSV (t, y1, f1, c1)
/// gives a σ_w stored with the gains ("noise", "tuning"), a consistent
/// filter on that run (NIS near 1) and gains that pass the mode test.
#[test]
fn tune_from_a_recorded_run_stores_the_chosen_levels() {
    use impactobs_core::experiment::{run_plant, PlantConfig};
    let (model, path) = with_output(&[1.0, 0.0, 0.0, 0.0]);
    let rec = run_plant(&model, &PlantConfig::chapter7(3.0, 7).resampled(1e-4).unwrap()).unwrap();
    let mut csv = String::from("t,y1,f1,c1\n");
    for k in 0..rec.len() {
        csv += &format!("{:?},{:?},{:?},{}\n", rec.t(k), rec.y(k)[0], rec.f(k)[0], rec.contact(k)[0] as u8);
    }
    let run_csv = tempfile_path::Path::new("design-run", "csv", &csv);
    let out = run(&["--model", path.0.to_str().unwrap(), "--observer", "passivity", "--dt", "1e-4", "--tune-from", run_csv.0.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["objective"], "kalman");
    let me = v["tuning"]["model_error"].as_f64().unwrap();
    assert_eq!(v["noise"]["model_error"].as_f64().unwrap(), me);
    assert!(me > 0.0 && me < 0.3, "σ_w = {me}");
    let nis = v["tuning"]["nis"].as_f64().unwrap();
    assert!((0.8..1.25).contains(&nis), "NIS {nis}");
    assert_eq!(v["feasible"], true);
    assert!(v["certified"] == true || v["stability"]["stable"] == true, "{}", v["stability"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("tuned on"));
}
