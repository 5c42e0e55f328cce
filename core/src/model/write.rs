//! Writing a model back as a TOML model file.

use super::types::Model;
use nalgebra::{DMatrix, DVector};

impl Model {
    /// The model as a TOML model file (round-trips through `from_toml_str`).
    pub fn to_toml_string(&self) -> String {
        use std::fmt::Write;
        let mat = |m: &DMatrix<f64>| {
            let rows: Vec<String> = (0..m.nrows())
                .map(|i| format!("[{}]", (0..m.ncols()).map(|j| fmt_f64(m[(i, j)])).collect::<Vec<_>>().join(", ")))
                .collect();
            format!("[{}]", rows.join(", "))
        };
        let vec = |v: &DVector<f64>| format!("[{}]", v.iter().map(|&x| fmt_f64(x)).collect::<Vec<_>>().join(", "));
        let mut s = String::new();
        // The toml crate's own string encoding: valid TOML for any name.
        let _ = writeln!(s, "name = {}", toml::Value::String(self.name.clone()));
        let _ = writeln!(s, "[system]");
        let _ = writeln!(s, "mass = {}", mat(&self.mass));
        let _ = writeln!(s, "damping = {}", mat(&self.damping));
        let _ = writeln!(s, "stiffness = {}", mat(&self.stiffness));
        let _ = writeln!(s, "force_input = {}", mat(&self.force_input));
        for c in &self.constraints {
            let _ = writeln!(s, "\n[[constraint]]\nw = {}\noffset = {}\nrestitution = {}", vec(&c.w), fmt_f64(c.offset), fmt_f64(c.restitution));
        }
        for c in &self.friction {
            let _ = writeln!(s, "\n[[friction]]\nw = {}\nmu = {}\nnormal_force = {}", vec(&c.w), fmt_f64(c.mu), fmt_f64(c.normal_force));
        }
        let _ = writeln!(s, "\n[measurement]\noutput = {}", mat(&self.output));
        s
    }
}

/// Shortest text that parses back to the same f64, always with a decimal
/// point or exponent so TOML reads it as a float.
fn fmt_f64(x: f64) -> String {
    let s = format!("{:?}", x);
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{}.0", s)
    }
}
