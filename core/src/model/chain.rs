//! n-degree-of-freedom spring–mass lines: the models that the design
//! scaling tests, benchmarks and the README's n-DOF table are run on.

use super::types::{Constraint, Model};
use nalgebra::{DMatrix, DVector};

/// n masses on a line. Mass i is tied to the wall by a spring and a
/// damper, neighbours by springs and dampers of one stiffness and one
/// damping; stops (gap −q_i, offset 0, restitution 0.8) on the listed
/// masses; the force input acts on mass 1; all positions are measured.
#[derive(Clone, Debug, PartialEq)]
pub struct MassLine {
    /// Masses m_i (kg); their number is n.
    pub masses: Vec<f64>,
    /// Spring from mass i to the wall (N/m), n entries.
    pub wall_stiffness: Vec<f64>,
    /// Damper from mass i to the wall (N s/m), n entries.
    pub wall_damping: Vec<f64>,
    /// Spring between masses i and i + 1 (N/m).
    pub link_stiffness: f64,
    /// Damper between masses i and i + 1 (N s/m).
    pub link_damping: f64,
    /// Indices (from 0) of the masses that carry a stop.
    pub stops: Vec<usize>,
}

impl MassLine {
    /// The model, validated.
    ///
    /// # Panics
    /// If the lengths disagree or the parameters make an invalid model.
    pub fn model(&self, name: &str) -> Model {
        let n = self.masses.len();
        assert!(n > 0 && self.wall_stiffness.len() == n && self.wall_damping.len() == n, "one mass, wall spring and damper each");
        // Wall elements on the diagonal, each link adding its value to both
        // ends and its negative off the diagonal.
        let assemble = |wall: &[f64], link: f64| {
            DMatrix::from_fn(n, n, |i, j| {
                if i == j {
                    wall[i] + link * (usize::from(i > 0) + usize::from(i + 1 < n)) as f64
                } else if i.abs_diff(j) == 1 {
                    -link
                } else {
                    0.0
                }
            })
        };
        let unit = |i: usize| DVector::from_fn(n, |k, _| if k == i { 1.0 } else { 0.0 });
        let model = Model {
            name: name.to_string(),
            mass: DMatrix::from_diagonal(&DVector::from_column_slice(&self.masses)),
            damping: assemble(&self.wall_damping, self.link_damping),
            stiffness: assemble(&self.wall_stiffness, self.link_stiffness),
            force_input: DMatrix::from_fn(n, 1, |i, _| if i == 0 { 1.0 } else { 0.0 }),
            constraints: self.stops.iter().map(|&i| Constraint { w: -unit(i), offset: 0.0, restitution: 0.8 }).collect(),
            friction: Vec::new(),
            output: DMatrix::from_fn(n, 2 * n, |i, j| if i == j { 1.0 } else { 0.0 }),
        };
        model.validate().expect("a valid mass line");
        model
    }
}

impl MassLine {
    /// The line of [`Model::chain`].
    pub fn chain(n: usize) -> MassLine {
        let wall = |x: f64| (0..n).map(|i| if i == 0 { x } else { 0.0 }).collect();
        MassLine {
            masses: vec![1.0; n],
            wall_stiffness: wall(1500.0),
            wall_damping: wall(0.5),
            link_stiffness: 1500.0,
            link_damping: 0.5,
            stops: vec![n - 1],
        }
    }

    /// The line of [`Model::uncoupled`].
    pub fn uncoupled(n: usize) -> MassLine {
        MassLine {
            masses: (0..n).map(|i| 1.0 + 0.1 * i as f64).collect(),
            wall_stiffness: (0..n).map(|i| 1000.0 + 250.0 * i as f64).collect(),
            wall_damping: vec![0.5; n],
            link_stiffness: 0.0,
            link_damping: 0.0,
            stops: (0..n).collect(),
        }
    }
}

impl Model {
    /// The §6.5 two-mass oscillator continued to n unit masses: springs
    /// 1500 N/m and dampers 0.5 N s/m from the wall to mass 1 and between
    /// neighbours, a stop on mass n, y = q (n = 2 is [`Model::two_mass`]).
    /// One coupled block for the LMI design.
    pub fn chain(n: usize) -> Model {
        MassLine::chain(n).model(&format!("chain-{n}"))
    }

    /// n uncoupled masses m_i = 1 + 0.1 i kg on wall springs 1000 + 250 i
    /// N/m and dampers 0.5 N s/m, a stop on each, y = q (i from 0): the
    /// LMI design splits it into n exact blocks.
    pub fn uncoupled(n: usize) -> Model {
        MassLine::uncoupled(n).model(&format!("uncoupled-{n}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_of_two_is_the_section_6_5_model() {
        let (c, t) = (Model::chain(2), Model::two_mass(None));
        assert_eq!((&c.mass, &c.damping, &c.stiffness, &c.force_input, &c.output), (&t.mass, &t.damping, &t.stiffness, &t.force_input, &t.output));
        assert_eq!(c.constraints, t.constraints);
        assert_eq!(c.friction, t.friction);
    }

    /// Against the matrices written out by hand for n = 3.
    #[test]
    fn matrices_of_three_masses() {
        let c = Model::chain(3);
        let k = DMatrix::from_row_slice(3, 3, &[3000.0, -1500.0, 0.0, -1500.0, 3000.0, -1500.0, 0.0, -1500.0, 1500.0]);
        assert_eq!(c.stiffness, k);
        assert_eq!(c.damping, k / 3000.0);
        assert_eq!(c.constraints.len(), 1);
        assert_eq!(c.constraints[0].w.as_slice(), &[0.0, 0.0, -1.0]);
        let u = Model::uncoupled(3);
        assert_eq!(u.stiffness, DMatrix::from_diagonal(&DVector::from_vec(vec![1000.0, 1250.0, 1500.0])));
        assert_eq!(u.mass, DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 1.1, 1.2])));
        assert_eq!(u.constraints.iter().map(|c| c.w.clone()).collect::<Vec<_>>(), (0..3).map(|i| -DVector::from_fn(3, |k, _| if k == i { 1.0 } else { 0.0 })).collect::<Vec<_>>());
    }
}
