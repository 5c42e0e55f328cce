//! Unit tests of reading, validating and writing models.

use super::*;

#[test]
fn thesis_oscillator_matches_eq_7_1() {
    let m = Model::thesis_oscillator();
    assert_eq!(m.dof(), 2);
    assert_eq!(m.stiffness[(0, 0)], 5195.0 + 953.0);
    assert_eq!(m.stiffness[(1, 1)], 1004.0 + 953.0);
    assert_eq!(m.stiffness[(0, 1)], -953.0);
    assert_eq!(m.constraints[0].restitution, 0.056);
    assert_eq!(m.friction.len(), 2);
    assert!((m.friction[0].max_force() - 0.04 * 0.760 * 9.81).abs() < 1e-12);
}

#[test]
fn round_trip_through_toml() {
    let m = Model::thesis_oscillator();
    let again = Model::from_toml_str(&m.to_toml_string()).unwrap();
    assert_eq!(m, again);
}

fn with(replace: &str, by: &str) -> Result<Model, ModelError> {
    let text = THESIS_OSCILLATOR_TOML.replace(replace, by);
    assert_ne!(text, THESIS_OSCILLATOR_TOML, "test replacement did not apply");
    Model::from_toml_str(&text)
}

#[test]
fn bad_files_name_the_field() {
    let e = with("restitution = 0.056", "restitution = 1.5").unwrap_err();
    assert_eq!(e.field, "constraint[1].restitution");
    assert!(e.line.is_some());
    let e = with("mass        = [[0.760, 0.0], [0.0, 0.696]]", "mass = [[0.760, 1.0], [0.0, 0.696]]").unwrap_err();
    assert_eq!(e.field, "system.mass");
    assert!(e.message.contains("symmetric"));
    let e = with("mass        = [[0.760, 0.0], [0.0, 0.696]]", "mass = [[-0.760, 0.0], [0.0, 0.696]]").unwrap_err();
    assert!(e.message.contains("positive definite"), "{}", e);
    let e = with("mass        = [[0.760, 0.0], [0.0, 0.696]]", "mass = [[0.760, 0.0], [0.0, nan]]").unwrap_err();
    assert!(e.message.contains("finite"), "{}", e);
    let e = with("damping     = [[1.00, 0.0], [0.0, 1.15]]", "damping = [[1.00, 0.0, 0.0], [0.0, 1.15, 0.0]]").unwrap_err();
    assert_eq!(e.field, "system.damping");
    let e = with("w = [0.0, -1.0]\n", "w = [0.0, -1.0, 3.0]\n").unwrap_err();
    assert_eq!(e.field, "constraint[1].w");
    let e = with("[measurement]", "[[constraint]]\nw = [0.0, -2.0]\nrestitution = 0.5\n\n[measurement]").unwrap_err();
    assert!(e.message.contains("linearly dependent"), "{}", e);
    let e = Model::from_toml_str("[system]\nmass = [[1.0]]\n").unwrap_err();
    assert!(e.message.contains("damping"), "{}", e);
    assert!(e.line.is_some());
}
