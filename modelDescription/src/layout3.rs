//! The FMI 3.0 variable layout: the FMI 2.0 [`Layout`]'s scalars grouped
//! into arrays (DESIGN.md: the FMI 2.0 names without indices), with one
//! `UInt64` structural parameter per size the arrays use. Every array
//! element is one FMI 2.0 scalar, so the FMU binary runs the FMI 3.0
//! variables through the same instance code as the FMI 2.0 ones.

use crate::gain_fields::{gain_prefix, GainField};
use crate::layout::{Causality, FmuKind, Layout, Param, Role, VarType};
use impactobs_core::observer::ObserverKind;

/// FMI 3.0 variable type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Type3 {
    /// `Float64` (FMI 2.0 Real).
    Float64,
    /// `Int32` (FMI 2.0 Integer: the `observer` parameter).
    Int32,
    /// `Boolean`.
    Boolean,
    /// `UInt64`: the structural parameters (sizes).
    UInt64,
}

impl Type3 {
    /// The element name in modelDescription.xml.
    pub fn tag(self) -> &'static str {
        match self {
            Type3::Float64 => "Float64",
            Type3::Int32 => "Int32",
            Type3::Boolean => "Boolean",
            Type3::UInt64 => "UInt64",
        }
    }
    /// The FMI 2.0 type of the scalars (none for UInt64).
    pub fn scalar(self) -> Option<VarType> {
        match self {
            Type3::Float64 => Some(VarType::Real),
            Type3::Int32 => Some(VarType::Integer),
            Type3::Boolean => Some(VarType::Boolean),
            Type3::UInt64 => None,
        }
    }
}

/// A size an array dimension refers to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Size {
    /// Degrees of freedom n.
    Dof,
    /// Force inputs s.
    Inputs,
    /// Measured outputs p.
    Outputs,
    /// Unilateral constraints m.
    Constraints,
    /// Friction contacts.
    Friction,
    /// State dimension 2n (x = (q, u)).
    States,
    /// LCS channels of a passivity-type observer's gains (m, or m + friction).
    Channels(ObserverKind),
}

impl Size {
    /// Name of its structural parameter.
    pub fn name(self) -> String {
        match self {
            Size::Dof => "n_dof".into(),
            Size::Inputs => "n_inputs".into(),
            Size::Outputs => "n_outputs".into(),
            Size::Constraints => "n_constraints".into(),
            Size::Friction => "n_friction".into(),
            Size::States => "n_states".into(),
            Size::Channels(k) => format!("{}.n_channels", gain_prefix(k)),
        }
    }
    fn description(self) -> String {
        match self {
            Size::Dof => "degrees of freedom n (from the model)".into(),
            Size::Inputs => "force inputs (from the model)".into(),
            Size::Outputs => "measured outputs (from the model)".into(),
            Size::Constraints => "unilateral constraints m (from the model)".into(),
            Size::Friction => "friction contacts (from the model)".into(),
            Size::States => "state dimension 2n, x = (q, u)".into(),
            Size::Channels(k) => format!("LCS channels of the {} gains L2, L4, L6 (m, or m + friction contacts)", k),
        }
    }
}

/// What an FMI 3.0 variable is made of.
#[derive(Clone, Debug, PartialEq)]
pub enum Content {
    /// The independent variable `time`.
    Time,
    /// A structural parameter with this value.
    Structural(u64),
    /// FMI 2.0 scalars (value references of the [`Layout`]), row-major.
    Scalars(Vec<u32>),
}

/// One variable of the FMI 3.0 modelDescription.xml.
#[derive(Clone, Debug)]
pub struct Variable3 {
    /// Name: the FMI 2.0 name without indices.
    pub name: String,
    /// Value reference (position in the list).
    pub vr: u32,
    /// Type.
    pub ty: Type3,
    /// `causality` attribute.
    pub causality: &'static str,
    /// `variability` attribute.
    pub variability: &'static str,
    /// Description.
    pub description: String,
    /// Unit (defined in UnitDefinitions), if it has one.
    pub unit: Option<&'static str>,
    /// Value references of the structural parameters of its dimensions (empty: a scalar).
    pub dims: Vec<u32>,
    /// Its elements.
    pub content: Content,
    /// Start values (row-major), for inputs and parameters.
    pub start: Vec<f64>,
}

impl Variable3 {
    /// Number of values it holds.
    pub fn len(&self) -> usize {
        match &self.content {
            Content::Scalars(v) => v.len(),
            _ => 1,
        }
    }
    /// Whether it holds no value (never: empty arrays are left out).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The FMI 3.0 variable list of one FMU.
#[derive(Clone, Debug)]
pub struct Layout3 {
    /// Which FMU.
    pub kind: FmuKind,
    /// In value-reference order: `time`, the structural parameters, then the arrays.
    pub variables: Vec<Variable3>,
}

/// Array name, its sizes and the element's index for one FMI 2.0 role.
fn array_of(role: &Role) -> (String, Vec<(Size, usize)>) {
    use Size::*;
    let one = |name: &str| (name.to_string(), vec![]);
    let vec1 = |name: &str, s: Size, i: usize| (name.to_string(), vec![(s, i)]);
    let mat = |name: &str, a: Size, i: usize, b: Size, j: usize| (name.to_string(), vec![(a, i), (b, j)]);
    match *role {
        Role::Force(k) => vec1("f", Inputs, k),
        Role::Y(k) => vec1("y", Outputs, k),
        Role::Contact(j) => vec1("contact", Constraints, j),
        Role::Q(i) => vec1("q", Dof, i),
        Role::U(i) => vec1("u", Dof, i),
        Role::Gap(j) => vec1("gap", Constraints, j),
        Role::Percussion(j) => vec1("percussion", Constraints, j),
        Role::QHat(i) => vec1("q_hat", Dof, i),
        Role::UHat(i) => vec1("u_hat", Dof, i),
        Role::EstimateTime => one("estimate_time"),
        Role::Param(p) => match p {
            Param::H => one("h"),
            Param::Q0(i) => vec1("q0", Dof, i),
            Param::U0(i) => vec1("u0", Dof, i),
            Param::Mass(i, j) => mat("system.mass", Dof, i, Dof, j),
            Param::Damping(i, j) => mat("system.damping", Dof, i, Dof, j),
            Param::Stiffness(i, j) => mat("system.stiffness", Dof, i, Dof, j),
            Param::ForceInput(i, k) => mat("system.force_input", Dof, i, Inputs, k),
            Param::ConstraintW(j, i) => mat("constraint.w", Constraints, j, Dof, i),
            Param::ConstraintOffset(j) => vec1("constraint.offset", Constraints, j),
            Param::Restitution(j) => vec1("constraint.restitution", Constraints, j),
            Param::FrictionW(c, i) => mat("friction.w", Friction, c, Dof, i),
            Param::FrictionMu(c) => vec1("friction.mu", Friction, c),
            Param::FrictionNormalForce(c) => vec1("friction.normal_force", Friction, c),
            Param::Output(k, c) => mat("measurement.output", Outputs, k, States, c),
            Param::Observer => one("observer"),
            Param::Dt => one("dt"),
            Param::ContactThreshold => one("contact_threshold"),
            Param::Q0Hat(i) => vec1("q0_hat", Dof, i),
            Param::U0Hat(i) => vec1("u0_hat", Dof, i),
            Param::Gain(kind, field, i, j) => {
                let name = format!("{}.{}", gain_prefix(kind), field.name());
                let dims = match (kind, field) {
                    (_, GainField::L | GainField::Mu) => vec![],
                    // Tanwani's full-state gains L1, L2 act on q and u: n × n.
                    (ObserverKind::TanwaniFull, _) => vec![(Dof, i), (Dof, j)],
                    (_, GainField::L1 | GainField::L3 | GainField::L5) => vec![(States, i), (Outputs, j)],
                    (_, GainField::L2 | GainField::L4 | GainField::L6) => vec![(Channels(kind), i), (Outputs, j)],
                    (_, GainField::P) => vec![(States, i), (States, j)],
                };
                (name, dims)
            }
        },
    }
}

/// Unit of an array (UnitDefinitions in xml3.rs define each).
fn unit_of(name: &str) -> Option<&'static str> {
    Some(match name {
        "q" | "gap" | "q_hat" | "q0" | "q0_hat" | "constraint.offset" | "contact_threshold" => "m",
        "u" | "u_hat" | "u0" | "u0_hat" => "m/s",
        "f" | "friction.normal_force" => "N",
        "percussion" => "N.s",
        "h" | "dt" | "estimate_time" => "s",
        "system.mass" => "kg",
        "system.damping" => "N.s/m",
        "system.stiffness" => "N/m",
        _ => return None,
    })
}

/// Description of an array: the FMI 2.0 description of a scalar without its index.
fn array_description(name: &str, first: &str) -> String {
    match name {
        "f" => "force inputs, held over each step".into(),
        "y" => "measured outputs y = G x".into(),
        "contact" => "per constraint: positive percussion during the last communication step (plant output, observer input)".into(),
        "q" => "positions".into(),
        "u" => "velocities".into(),
        "gap" => "gaps g = w·q + offset of the constraints".into(),
        "percussion" => "per constraint: sum of the percussions over the last communication step".into(),
        "q_hat" => "estimated positions".into(),
        "u_hat" => "estimated velocities".into(),
        "q0" => "initial positions".into(),
        "u0" => "initial velocities".into(),
        "q0_hat" => "initial position estimate".into(),
        "u0_hat" => "initial velocity estimate".into(),
        "system.mass" => "mass matrix M".into(),
        "system.damping" => "damping matrix D".into(),
        "system.stiffness" => "stiffness matrix K".into(),
        "system.force_input" => "force input matrix: generalised force = force_input · f".into(),
        "constraint.w" => "constraint directions, one row per constraint: g = w·q + offset".into(),
        "constraint.offset" => "constraint gap offsets".into(),
        "constraint.restitution" => "Newton restitution coefficients in [0, 1]".into(),
        "friction.w" => "friction directions, one row per contact: tangential velocity w·u".into(),
        "friction.mu" => "Coulomb coefficients".into(),
        "friction.normal_force" => "known normal forces".into(),
        "measurement.output" => "output matrix G, y = G (q, u)".into(),
        _ => first.to_string(),
    }
}

impl Layout3 {
    /// The FMI 3.0 layout of an FMI 2.0 layout (same FMU, same parameters).
    pub fn new(layout: &Layout) -> Layout3 {
        // Arrays in order of first appearance; elements collected by index.
        struct Acc {
            name: String,
            sizes: Vec<Size>,
            first: usize,
            elems: Vec<(Vec<usize>, u32)>,
        }
        let mut arrays: Vec<Acc> = Vec::new();
        for (pos, v) in layout.variables.iter().enumerate() {
            let (name, idx) = array_of(&v.role);
            let at = match arrays.iter().position(|a| a.name == name) {
                Some(a) => a,
                None => {
                    arrays.push(Acc { name, sizes: idx.iter().map(|d| d.0).collect(), first: pos, elems: Vec::new() });
                    arrays.len() - 1
                }
            };
            arrays[at].elems.push((idx.iter().map(|d| d.1).collect(), v.vr));
        }
        // Size values: the largest index + 1 of any array along that size.
        let mut sizes: Vec<(Size, u64)> = Vec::new();
        for a in &arrays {
            for (d, &s) in a.sizes.iter().enumerate() {
                let n = a.elems.iter().map(|e| e.0[d] as u64 + 1).max().unwrap_or(0);
                match sizes.iter_mut().find(|x| x.0 == s) {
                    Some(x) => x.1 = x.1.max(n),
                    None => sizes.push((s, n)),
                }
            }
        }
        let mut vars = vec![Variable3 {
            name: "time".into(),
            vr: 0,
            ty: Type3::Float64,
            causality: "independent",
            variability: "continuous",
            description: "simulation time".into(),
            unit: Some("s"),
            dims: vec![],
            content: Content::Time,
            start: vec![],
        }];
        for &(s, n) in &sizes {
            let vr = vars.len() as u32;
            vars.push(Variable3 {
                name: s.name(),
                vr,
                ty: Type3::UInt64,
                causality: "structuralParameter",
                variability: "fixed",
                description: format!("{}; fixed by resources/model.toml", s.description()),
                unit: None,
                dims: vec![],
                content: Content::Structural(n),
                start: vec![n as f64],
            });
        }
        for mut a in arrays {
            a.elems.sort_by(|x, y| x.0.cmp(&y.0));
            let v2 = &layout.variables[a.first];
            let ty = match v2.ty {
                VarType::Real => Type3::Float64,
                VarType::Integer => Type3::Int32,
                VarType::Boolean => Type3::Boolean,
            };
            let dims = a.sizes.iter().map(|s| sizes.iter().position(|x| x.0 == *s).expect("size collected") as u32 + 1).collect();
            let elems: Vec<u32> = a.elems.iter().map(|e| e.1).collect();
            let start = if v2.causality == Causality::Output {
                vec![]
            } else {
                elems.iter().map(|&vr| layout.variables[vr as usize].start.unwrap_or(0.0)).collect()
            };
            let vr = vars.len() as u32;
            vars.push(Variable3 {
                description: array_description(&a.name, &v2.description),
                unit: unit_of(&a.name),
                name: a.name,
                vr,
                ty,
                causality: v2.causality.name(),
                variability: v2.variability.name(),
                dims,
                content: Content::Scalars(elems),
                start,
            });
        }
        Layout3 { kind: layout.kind, variables: vars }
    }

    /// The variable with value reference `vr`.
    pub fn get(&self, vr: u32) -> Option<&Variable3> {
        self.variables.get(vr as usize)
    }

    /// The variable named `name`.
    pub fn by_name(&self, name: &str) -> Option<&Variable3> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// Number of FMI 2.0 scalars of all arrays (sizes the FMU's buffers).
    pub fn scalars(&self) -> usize {
        self.variables.iter().map(|v| if let Content::Scalars(s) = &v.content { s.len() } else { 0 }).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gain_fields::gain_shape;
    use crate::layout::Parameters;
    use crate::gains::GainsFile;
    use impactobs_core::Model;

    /// The FMI 2.0 name of element `idx` (1-based) of array `name`.
    fn fmi2_name(name: &str, idx: &[u64]) -> String {
        let i: Vec<String> = idx.iter().map(|x| x.to_string()).collect();
        match name.split_once('.') {
            Some((g @ ("constraint" | "friction"), field)) if idx.len() == 2 => format!("{}[{}].{}[{}]", g, i[0], field, i[1]),
            Some((g @ ("constraint" | "friction"), field)) => format!("{}[{}].{}", g, i[0], field),
            _ if idx.is_empty() => name.to_string(),
            _ => format!("{}[{}]", name, i.join(",")),
        }
    }

    /// Every FMI 2.0 scalar is in exactly one array, at the position its
    /// indices give, and each array's dimensions multiply to its length.
    #[test]
    fn arrays_partition_the_fmi2_scalars_row_major() {
        let model = Model::from_toml_str(include_str!("../../core/models/three-dof-two-stops.toml")).unwrap();
        let p = Parameters::new(&model, &GainsFile::empty(1e-3, ObserverKind::Simulation, 0.0)).unwrap();
        for kind in FmuKind::ALL {
            let l2 = Layout::new(kind, &p);
            let l3 = Layout3::new(&l2);
            let mut seen = vec![0; l2.variables.len()];
            for v in &l3.variables {
                let Content::Scalars(el) = &v.content else { continue };
                let prod: u64 = v
                    .dims
                    .iter()
                    .map(|&d| match l3.get(d).unwrap().content {
                        Content::Structural(n) => n,
                        _ => panic!("dimension of {} is not structural", v.name),
                    })
                    .product();
                assert_eq!(prod as usize, el.len(), "{}", v.name);
                let shape: Vec<u64> = v.dims.iter().map(|&d| match l3.get(d).unwrap().content {
                    Content::Structural(n) => n,
                    _ => unreachable!(),
                }).collect();
                for (k, &vr) in el.iter().enumerate() {
                    seen[vr as usize] += 1;
                    // Row-major position k -> 1-based indices.
                    let mut idx = vec![0u64; shape.len()];
                    let mut r = k as u64;
                    for d in (0..shape.len()).rev() {
                        idx[d] = r % shape[d] + 1;
                        r /= shape[d];
                    }
                    assert_eq!(l2.variables[vr as usize].name, fmi2_name(&v.name, &idx));
                }
            }
            assert!(seen.iter().all(|&c| c == 1), "{:?}", seen);
        }
        let obs = Layout3::new(&Layout::new(FmuKind::Observer, &p));
        let n = |name: &str| match obs.by_name(name).unwrap().content {
            Content::Structural(n) => n,
            _ => unreachable!(),
        };
        assert_eq!((n("n_dof"), n("n_outputs"), n("n_constraints"), n("n_states")), (3, model.num_outputs() as u64, 2, 6));
        // The gains' sizes follow gain_shape.
        for kind in [ObserverKind::Passivity, ObserverKind::ExtendedPassivity, ObserverKind::TanwaniFull] {
            for (field, r, c) in gain_shape(kind, &model, p.channels(kind)) {
                if field.matrix(&p.gains[kind as usize]).is_none() {
                    continue;
                }
                let v = obs.by_name(&format!("{}.{}", gain_prefix(kind), field.name())).unwrap();
                assert_eq!(v.len(), r * c, "{}", v.name);
                let d0 = obs.get(v.dims[0]).unwrap();
                assert_eq!(d0.content, Content::Structural(r as u64), "{}", v.name);
            }
        }
    }
}
