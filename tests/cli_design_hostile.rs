//! `impactobs design` on hostile input (issue 10, items 1, 4, 5): a
//! clear refusal (the CLI's error exit 2, not a panic's 101) naming the usable range, or
//! a certified answer — at once.

use impactobs_design as design;
use impactobs_core::observer::ObserverKind;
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
