//! [`Model::validate`]: every invariant the numerics rely on.

use super::types::{err, num, Model, ModelError, DIRECTION_RANGE, MASS_MAX_CONDITION};
use nalgebra::{DMatrix, DVector};

impl Model {
    /// Checks every invariant the numerics rely on (also after edits made
    /// in code, e.g. FMU parameter changes).
    pub fn validate(&self) -> Result<(), ModelError> {
        let n = self.mass.nrows();
        if n == 0 || self.mass.ncols() != n {
            return Err(err("system.mass", None, "must be a non-empty square matrix"));
        }
        let check_finite = |field: &str, m: &DMatrix<f64>| {
            if m.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(err(field, None, "contains a non-finite number"))
            }
        };
        check_finite("system.mass", &self.mass)?;
        check_finite("system.damping", &self.damping)?;
        check_finite("system.stiffness", &self.stiffness)?;
        check_finite("system.force_input", &self.force_input)?;
        check_finite("measurement.output", &self.output)?;
        for (field, m) in [("system.damping", &self.damping), ("system.stiffness", &self.stiffness)] {
            if m.nrows() != n || m.ncols() != n {
                return Err(err(field, None, format!("must be {}×{} like the mass matrix", n, n)));
            }
        }
        if self.force_input.nrows() != n || self.force_input.ncols() == 0 {
            return Err(err("system.force_input", None, format!("must have {} rows and at least one column", n)));
        }
        if self.output.ncols() != 2 * n || self.output.nrows() == 0 {
            return Err(err("measurement.output", None, format!("must have {} columns (x = (q, u))", 2 * n)));
        }
        if let Some((i, c)) = self.name.char_indices().find(|(_, c)| c.is_control()) {
            return Err(err(
                "name",
                None,
                format!("contains the control character U+{:04X} at byte {}; use printable characters only", c as u32, i),
            ));
        }
        if self.mass.amax() == 0.0 {
            return Err(err("system.mass", None, "must be positive definite (it is zero)"));
        }
        // Scaled by a power of two (exact), so that entries near f64::MAX
        // cannot overflow the eigenvalue computation.
        let s = pow2_at_least(self.mass.amax());
        let ms = &self.mass / s;
        let asym = (&ms - ms.transpose()).amax();
        if asym > 1e-12 {
            return Err(err("system.mass", None, "must be symmetric"));
        }
        let eig = crate::linalg::bounded_symmetric_eigenvalues(&ms)
            .map_err(|why| err("system.mass", None, format!("its eigenvalues could not be computed ({}); is it badly scaled?", why)))?;
        let (lo, hi) = (eig.min(), eig.max());
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(err("system.mass", None, "its eigenvalues could not be computed (badly scaled?)"));
        }
        // Eigenvalues are accurate to about n·eps·max|λ|; below that the
        // sign says nothing, so "singular" rather than "indefinite".
        let noise = 64.0 * f64::EPSILON * n as f64 * hi.abs().max(lo.abs());
        if lo < -noise {
            return Err(err(
                "system.mass",
                None,
                format!("must be positive definite; its smallest eigenvalue is {}", num(lo * s)),
            ));
        }
        // Between: positive definite or singular, but too badly scaled to
        // tell or to compute with (e.g. diag(1e308, 0.696)).
        let cond = if lo > 0.0 { hi / lo } else { f64::INFINITY };
        if lo <= noise || cond > MASS_MAX_CONDITION {
            let singular = if lo <= noise { " (singular to working precision)" } else { "" };
            return Err(err(
                "system.mass",
                None,
                format!(
                    "is badly scaled / ill-conditioned{}: eigenvalues from {} to {}, condition number {} (at most {} \
                     is accepted); choose units in which the masses are of comparable size",
                    singular,
                    num(lo * s),
                    num(hi * s),
                    num(cond),
                    num(MASS_MAX_CONDITION)
                ),
            ));
        }
        if nalgebra::Cholesky::new(ms.clone()).is_none() {
            return Err(err("system.mass", None, "must be positive definite (Cholesky factorisation failed)"));
        }
        for (i, c) in self.constraints.iter().enumerate() {
            if c.w.len() != n {
                return Err(err(format!("constraint[{}].w", i + 1), None, format!("expected {} entries", n)));
            }
            if !(0.0..=1.0).contains(&c.restitution) {
                return Err(err(format!("constraint[{}].restitution", i + 1), None, format!("{} is outside [0, 1]", num(c.restitution))));
            }
            if !c.offset.is_finite() || c.w.iter().any(|x| !x.is_finite()) {
                return Err(err(format!("constraint[{}]", i + 1), None, "contains a non-finite number"));
            }
        }
        for (i, c) in self.friction.iter().enumerate() {
            if c.w.len() != n {
                return Err(err(format!("friction[{}].w", i + 1), None, format!("expected {} entries", n)));
            }
            if !(c.mu >= 0.0 && c.mu.is_finite() && c.normal_force >= 0.0 && c.normal_force.is_finite()) {
                return Err(err(format!("friction[{}]", i + 1), None, "mu and normal_force must be finite and >= 0"));
            }
        }
        // Each direction must be of a size whose Delassus entry wᵀM⁻¹w
        // (the scale of every contact LCP) is a normal f64; scaling w (and
        // the offset) by a positive factor does not change the constraint.
        let chol = nalgebra::Cholesky::new(ms).expect("checked above");
        let check_scale = |field: String, w: &DVector<f64>| -> Result<(), ModelError> {
            let a = w.amax();
            if a == 0.0 {
                return Err(err(field, None, "the direction w is zero"));
            }
            let aw = pow2_at_least(a);
            let unit = w / aw;
            let norm = unit.norm() * aw;
            let delassus = unit.dot(&chol.solve(&unit)) * (aw / s) * aw;
            if !(DIRECTION_RANGE.0..=DIRECTION_RANGE.1).contains(&norm) || !(delassus.is_normal()) {
                return Err(err(
                    field,
                    None,
                    format!(
                        "is badly scaled: |w| = {} and wᵀM⁻¹w = {} (|w| must lie in [{}, {}] and wᵀM⁻¹w be a normal number); \
                         divide w and offset by a common factor, which leaves the constraint unchanged",
                        num(norm),
                        num(delassus),
                        num(DIRECTION_RANGE.0),
                        num(DIRECTION_RANGE.1)
                    ),
                ));
            }
            Ok(())
        };
        for (i, c) in self.constraints.iter().enumerate() {
            check_scale(format!("constraint[{}].w", i + 1), &c.w)?;
        }
        for (i, c) in self.friction.iter().enumerate() {
            check_scale(format!("friction[{}].w", i + 1), &c.w)?;
        }
        // Constraint directions (and friction directions) must be linearly independent (§5.1, §6.1).
        let check_rank = |field: &str, dirs: Vec<&DVector<f64>>| -> Result<(), ModelError> {
            if dirs.is_empty() {
                return Ok(());
            }
            if dirs.len() > n {
                return Err(err(field, None, format!("{} directions cannot be independent in {} degrees of freedom", dirs.len(), n)));
            }
            // Divided by the largest entry first, so normalising cannot overflow.
            let cols: Vec<DVector<f64>> = dirs.iter().map(|w| (*w / w.amax()).normalize()).collect();
            let w = DMatrix::from_columns(&cols);
            let sv = crate::linalg::bounded_singular_values(&w)
                .map_err(|why| err(field, None, format!("the rank of the directions w could not be computed ({})", why)))?;
            let ratio = sv.min() / sv.max();
            if ratio.is_nan() || ratio <= 1e-10 {
                return Err(err(
                    field,
                    None,
                    format!(
                        "directions w are linearly dependent or nearly so (smallest/largest singular value of the \
                         normalised directions {}, at least 1e-10 is needed)",
                        num(ratio)
                    ),
                ));
            }
            Ok(())
        };
        check_rank("constraint[].w", self.constraints.iter().map(|c| &c.w).collect())?;
        check_rank("friction[].w", self.friction.iter().map(|c| &c.w).collect())?;
        Ok(())
    }
}

/// The smallest power of two >= x (x > 0, finite); dividing by it is exact.
fn pow2_at_least(x: f64) -> f64 {
    let e = x.log2().ceil().clamp(-1022.0, 1023.0) as i32;
    let p = 2f64.powi(e);
    // log2 may round down across a power of two; 2^1024 is not a double
    // (dividing by 2^1023 leaves entries below 2, which is as good).
    if p < x && e < 1023 {
        p * 2.0
    } else {
        p
    }
}
