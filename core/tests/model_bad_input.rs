//! Hostile model files (issue 10, items 8, 18–21): every one is refused
//! with the field it is about, at once, with numbers in readable form.

use impactobs_core::model::{read_text_file, MODEL_FILE_MAX_BYTES, THESIS_OSCILLATOR_TOML};
use impactobs_core::{Model, ModelError};
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn with(replace: &str, by: &str) -> Result<Model, ModelError> {
    let text = THESIS_OSCILLATOR_TOML.replacen(replace, by, 1);
    assert_ne!(text, THESIS_OSCILLATOR_TOML, "test replacement {replace:?} did not apply");
    Model::from_toml_str(&text)
}

const MASS: &str = "mass        = [[0.760, 0.0], [0.0, 0.696]]";

fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("model_bad_input");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// The longest run of decimal digits in a message.
fn longest_digit_run(s: &str) -> usize {
    s.split(|c: char| !c.is_ascii_digit()).map(str::len).max().unwrap_or(0)
}

#[test]
fn devices_fifos_directories_and_huge_files_are_refused_without_reading() {
    let t0 = Instant::now();
    let e = Model::from_file("/dev/zero").unwrap_err();
    assert!(e.message.contains("not a regular file"), "{e}");
    let e = Model::from_file(env!("CARGO_MANIFEST_DIR")).unwrap_err();
    assert!(e.message.contains("directory"), "{e}");
    // A FIFO with no writer: opening it would block for ever.
    let fifo = tmp("model.fifo");
    let _ = std::fs::remove_file(&fifo);
    let made = std::process::Command::new("mkfifo").arg(&fifo).status().map(|s| s.success()).unwrap_or(false);
    if made {
        let e = Model::from_file(&fifo).unwrap_err();
        assert!(e.message.contains("not a regular file"), "{e}");
    }
    assert!(t0.elapsed() < Duration::from_secs(5), "refusals took {:?}", t0.elapsed());
    // Over the size limit: refused by its size, whatever its content.
    let big = tmp("big.toml");
    let mut text = THESIS_OSCILLATOR_TOML.to_string();
    text.push_str(&"# padding\n".repeat((MODEL_FILE_MAX_BYTES as usize) / 10 + 1));
    std::fs::write(&big, &text).unwrap();
    let e = Model::from_file(&big).unwrap_err();
    assert!(e.message.contains("limit"), "{e}");
    // Just under it, the same model reads (the limit is not an off-by-one).
    text.truncate(MODEL_FILE_MAX_BYTES as usize);
    let cut = text.rfind('\n').unwrap() + 1;
    text.truncate(cut);
    std::fs::write(&big, &text).unwrap();
    assert_eq!(Model::from_file(&big).unwrap(), Model::thesis_oscillator());
    assert!(read_text_file(&big, 10, "x").unwrap_err().contains("limit"));
}

#[test]
fn names_with_control_characters_are_refused_and_every_name_round_trips() {
    for bad in ["\\u0007", "\\u0000", "a\\nb", "\\t", "\\u001b[31m"] {
        let text = THESIS_OSCILLATOR_TOML.replacen("name = \"", &format!("name = \"{bad}"), 1);
        assert_ne!(text, THESIS_OSCILLATOR_TOML);
        let e = Model::from_toml_str(&text).unwrap_err();
        assert_eq!(e.field, "name", "{bad}: {e}");
        assert!(e.message.contains("control character U+"), "{e}");
    }
    // Printable names of every kind survive to_toml_string exactly,
    // including characters Rust's Debug would escape as \u{..} (invalid TOML).
    let mut m = Model::thesis_oscillator();
    for name in ["plain", "quote \" and backslash \\", "e\u{301}t\u{e9} \u{200b} ünï 日本", "'single' ''' \"\"\"", "#not a comment", ""] {
        m.name = name.to_string();
        m.validate().unwrap();
        let again = Model::from_toml_str(&m.to_toml_string()).unwrap_or_else(|e| panic!("{name:?}: {e}"));
        assert_eq!(again.name, name);
    }
    // A control character set in code: validation refuses it, and the TOML
    // written for it is still valid TOML holding the same string.
    m.name = "bell\u{7}nul\u{0}".into();
    assert_eq!(m.validate().unwrap_err().field, "name");
    let table: toml::Table = m.to_toml_string().parse().unwrap();
    assert_eq!(table["name"].as_str(), Some("bell\u{7}nul\u{0}"));
}

#[test]
fn badly_scaled_data_is_called_badly_scaled_not_indefinite_or_dependent() {
    let e = with(MASS, "mass = [[1e308, 0.0], [0.0, 0.696]]").unwrap_err();
    assert_eq!(e.field, "system.mass");
    assert!(e.message.contains("ill-conditioned") && !e.message.contains("must be positive definite"), "{e}");
    let e = with("w = [0.0, -1.0]\n", "w = [1e308, -1.0]\n").unwrap_err();
    assert_eq!(e.field, "constraint[1].w");
    assert!(e.message.contains("badly scaled") && !e.message.contains("dependent"), "{e}");
    let e = with("w = [0.0, -1.0]\n", "w = [0.0, -1e-200]\n").unwrap_err();
    assert_eq!(e.field, "constraint[1].w");
    assert!(e.message.contains("badly scaled"), "{e}");
    // The same directions scaled to order one are accepted: only the scale was wrong.
    with("w = [0.0, -1.0]\n", "w = [1.0, -1e-308]\n").unwrap();
    // Genuinely indefinite, singular and dependent data keep their names.
    let e = with(MASS, "mass = [[0.760, 0.0], [0.0, -0.696]]").unwrap_err();
    assert!(e.message.contains("must be positive definite") && e.message.contains("-0.696"), "{e}");
    let e = with(MASS, "mass = [[1.0, 1.0], [1.0, 1.0]]").unwrap_err();
    assert!(e.message.contains("singular"), "{e}");
    let e = with("[measurement]", "[[constraint]]\nw = [0.0, -2.0]\nrestitution = 0.5\n\n[measurement]").unwrap_err();
    assert!(e.message.contains("linearly dependent"), "{e}");
    // A mass matrix with condition number just under the limit is fine.
    with(MASS, "mass = [[1e11, 0.0], [0.0, 0.696]]").unwrap();
}

#[test]
fn type_errors_name_the_field_and_line() {
    let cases = [
        ("restitution = 0.056", "restitution = \"high\"", "constraint[1].restitution"),
        (MASS, "mass = [[0.760, \"x\"], [0.0, 0.696]]", "system.mass"),
        (MASS, "mass = [[0.760, 0.0],\n   [0.0, true]]", "system.mass"),
        ("name = \"", "name = 5\nxname = \"", "name"),
        ("[system]", "[system]\nmodes = 3", "system.modes"),
    ];
    for (from, to, field) in cases {
        let text = THESIS_OSCILLATOR_TOML.replacen(from, to, 1);
        assert_ne!(text, THESIS_OSCILLATOR_TOML);
        let e = Model::from_toml_str(&text).unwrap_err();
        assert_eq!(e.field, field, "{to:?}: {e}");
        let line = e.line.expect("line");
        let key = field.rsplit('.').next().unwrap().split('[').next().unwrap();
        let key_line = text.lines().position(|l| l.trim_start().starts_with(key)).unwrap() + 1;
        assert!(line >= key_line && line <= key_line + 1, "{to:?}: line {line}, key on line {key_line}");
    }
    // The second friction contact's mu.
    let second = THESIS_OSCILLATOR_TOML.rfind("mu").unwrap();
    let mut text = THESIS_OSCILLATOR_TOML.to_string();
    let end = second + text[second..].find('\n').unwrap();
    text.replace_range(second..end, "mu = [0.04]");
    let e = Model::from_toml_str(&text).unwrap_err();
    let nf = Model::thesis_oscillator().num_friction();
    assert_eq!(e.field, format!("friction[{nf}].mu"), "{e}");
    // Missing fields name themselves.
    let e = Model::from_toml_str("[system]\nmass = [[1.0]]\nstiffness = [[1.0]]\n").unwrap_err();
    assert_eq!(e.field, "system.damping", "{e}");
    // Syntax errors are syntax errors, with a line.
    let e = Model::from_toml_str("name = \"x\"\n[system\n").unwrap_err();
    assert_eq!(e.field, "(TOML syntax)");
    assert_eq!(e.line, Some(2));
}

#[test]
fn extreme_numbers_are_printed_in_exponent_form() {
    let cases = [
        with("restitution = 0.056", "restitution = 1e300").unwrap_err(),
        with("restitution = 0.056", "restitution = -1e-300").unwrap_err(),
        with(MASS, "mass = [[1e300, 0.0], [0.0, 1e-300]]").unwrap_err(),
        with(MASS, "mass = [[1e200, 0.0], [0.0, -1e200]]").unwrap_err(),
        with("w = [0.0, -1.0]\n", "w = [1e250, 1e250]\n").unwrap_err(),
    ];
    for e in cases {
        let text = e.to_string();
        assert!(longest_digit_run(&text) <= 17, "{text}");
        assert!(text.contains("e3") || text.contains("e-3") || text.contains("e2"), "{text}");
    }
}
