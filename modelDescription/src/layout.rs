//! The variable layout of both FMUs for a model's dimensions (DESIGN.md,
//! "FMUs"). One list serves the modelDescription.xml writer and the FMU
//! binary, so value references, names and start values agree by
//! construction. Value reference = position in the list (0-based), unique
//! over all types.

use crate::gain_fields::{gain_prefix, gain_shape, lcs_channels, GainField};
use crate::gains::GainsFile;
use impactobs_core::observer::{Gains, ObserverKind};
use impactobs_core::{num, Model};
use nalgebra::DMatrix;

/// Internal Paoli–Schatzman step of the plant FMU unless set: the seed's
/// 20 kHz sampling rate (§7.1).
pub const DEFAULT_PLANT_H: f64 = 5e-5;
/// Observer step Δt when no gains file says otherwise (§7.5).
pub const DEFAULT_OBSERVER_DT: f64 = 1e-3;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
/// Which of the two FMUs.
pub enum FmuKind {
    /// The Paoli–Schatzman plant.
    Plant,
    /// The observer (any kind, by its `observer` parameter).
    Observer,
}

impl FmuKind {
    /// Both kinds.
    pub const ALL: [FmuKind; 2] = [FmuKind::Plant, FmuKind::Observer];

    /// modelIdentifier, also the shared library's file name without `.so`.
    pub fn model_identifier(self) -> &'static str {
        match self {
            FmuKind::Plant => "impactobs_plant",
            FmuKind::Observer => "impactobs_observer",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
/// FMI 2.0 variable type.
pub enum VarType {
    /// `Real`.
    Real,
    /// `Integer`.
    Integer,
    /// `Boolean`.
    Boolean,
}

impl VarType {
    /// The element name in modelDescription.xml.
    pub fn name(self) -> &'static str {
        match self {
            VarType::Real => "Real",
            VarType::Integer => "Integer",
            VarType::Boolean => "Boolean",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
/// FMI 2.0 causality.
pub enum Causality {
    /// `input`.
    Input,
    /// `output`.
    Output,
    /// `parameter`.
    Parameter,
}

impl Causality {
    /// The attribute value in modelDescription.xml (both versions).
    pub fn name(self) -> &'static str {
        match self {
            Causality::Input => "input",
            Causality::Output => "output",
            Causality::Parameter => "parameter",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
/// FMI 2.0 variability.
pub enum Variability {
    /// `fixed`: set before initialization only.
    Fixed,
    /// `discrete`: changes at communication points.
    Discrete,
    /// `continuous`.
    Continuous,
}

impl Variability {
    /// The attribute value in modelDescription.xml (both versions).
    pub fn name(self) -> &'static str {
        match self {
            Variability::Fixed => "fixed",
            Variability::Discrete => "discrete",
            Variability::Continuous => "continuous",
        }
    }
}

/// What a parameter stands for (indices 0-based).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Param {
    /// Plant: internal step h.
    H,
    /// Plant: initial position `q0[i]`.
    Q0(usize),
    /// Plant: initial velocity `u0[i]`.
    U0(usize),
    /// Mass matrix entry `M[i,j]`.
    Mass(usize, usize),
    /// Damping matrix entry `D[i,j]`.
    Damping(usize, usize),
    /// Stiffness matrix entry `K[i,j]`.
    Stiffness(usize, usize),
    /// Force input matrix entry `B[i,k]`.
    ForceInput(usize, usize),
    /// Constraint direction entry `w_j[i]` (constraint j, DOF i).
    ConstraintW(usize, usize),
    /// Constraint offset of constraint j.
    ConstraintOffset(usize),
    /// Restitution coefficient of constraint j.
    Restitution(usize),
    /// Friction direction entry (contact j, DOF i).
    FrictionW(usize, usize),
    /// Friction coefficient of contact j.
    FrictionMu(usize),
    /// Normal force of friction contact j.
    FrictionNormalForce(usize),
    /// Output matrix entry `C[k,i]`.
    Output(usize, usize),
    /// Observer: the selected kind (`ObserverKind` number).
    Observer,
    /// Observer: step Δt.
    Dt,
    /// Observer: Tanwani contact threshold.
    ContactThreshold,
    /// Observer: initial position estimate.
    Q0Hat(usize),
    /// Observer: initial velocity estimate.
    U0Hat(usize),
    /// Observer: entry (row, column) of a kind's gain field.
    Gain(ObserverKind, GainField, usize, usize),
}

/// What a variable stands for (indices 0-based).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Role {
    /// `f[k]`: input of both FMUs.
    Force(usize),
    /// `y[k]`: observer input.
    Y(usize),
    /// `contact[j]`: plant output, observer input.
    Contact(usize),
    /// `q[i]`: plant output.
    Q(usize),
    /// `u[i]`: plant output.
    U(usize),
    /// `gap[j]`: plant output.
    Gap(usize),
    /// `percussion[j]`: plant output.
    Percussion(usize),
    /// `q_hat[i]`: observer output.
    QHat(usize),
    /// `u_hat[i]`: observer output.
    UHat(usize),
    /// estimate_time: observer output.
    EstimateTime,
    /// A parameter.
    Param(Param),
}

#[derive(Clone, Debug)]
/// One scalar variable of modelDescription.xml.
pub struct Variable {
    /// Name (DESIGN.md, "FMUs").
    pub name: String,
    /// Value reference: its position in the list.
    pub vr: u32,
    /// Type.
    pub ty: VarType,
    /// Causality.
    pub causality: Causality,
    /// Variability.
    pub variability: Variability,
    /// What it stands for.
    pub role: Role,
    /// The description attribute.
    pub description: String,
    /// Start value for inputs and parameters (Booleans as 0/1); outputs
    /// have initial = "calculated" and no start value.
    pub start: Option<f64>,
}

/// Every parameter value of one FMU instance: the model plus the plant or
/// observer settings. Getting/setting by [`Param`] is the only way the FMU
/// and the XML writer touch them.
#[derive(Clone, Debug)]
pub struct Parameters {
    /// The model (its matrices are parameters).
    pub model: Model,
    /// Plant step h (s).
    pub h: f64,
    /// Plant initial positions.
    pub q0: Vec<f64>,
    /// Plant initial velocities.
    pub u0: Vec<f64>,
    /// Selected observer kind (`ObserverKind as i64`).
    pub observer: i64,
    /// Observer step Δt (s).
    pub dt: f64,
    /// Tanwani contact threshold (m).
    pub contact_threshold: f64,
    /// Initial position estimate.
    pub q0_hat: Vec<f64>,
    /// Initial velocity estimate.
    pub u0_hat: Vec<f64>,
    /// Indexed by `ObserverKind as usize`; matrices sized by [`gain_shape`]
    /// for [`Parameters::channels`].
    pub gains: Vec<Gains>,
}

impl Parameters {
    /// Defaults: state and estimate at rest, gains and Δt from `gains`
    /// (zeros for kinds it lacks), h = [`DEFAULT_PLANT_H`].
    pub fn new(model: &Model, gains: &GainsFile) -> Result<Parameters, String> {
        let n = model.dof();
        let mut all = Vec::with_capacity(ObserverKind::ALL.len());
        for kind in ObserverKind::ALL {
            let entry = gains.observers.get(kind.name());
            // The embedded gains fix the LCS channels (friction or not).
            let channels = entry.map_or(model.num_constraints(), |e| e.channels(model));
            let mut g = Gains::default();
            for (field, r, c) in gain_shape(kind, model, channels) {
                if let Some(mat) = field.matrix_mut(&mut g) {
                    *mat = DMatrix::zeros(r, c);
                }
            }
            if let Some(entry) = entry {
                entry.apply_to(kind, model, &mut g)?;
            }
            all.push(g);
        }
        let observer = ObserverKind::from_name(&gains.default_observer)
            .ok_or_else(|| format!("gains file: unknown default observer `{}`", gains.default_observer))?;
        Ok(Parameters {
            model: model.clone(),
            h: DEFAULT_PLANT_H,
            q0: vec![0.0; n],
            u0: vec![0.0; n],
            observer: observer as i64,
            dt: gains.dt,
            contact_threshold: gains.contact_threshold,
            q0_hat: vec![0.0; n],
            u0_hat: vec![0.0; n],
            gains: all,
        })
    }

    /// LCS channels of `kind`'s gains: m + nf when the embedded gains were
    /// designed with the friction contacts as channels, else m (fixed at
    /// construction, so the layout never changes).
    pub fn channels(&self, kind: ObserverKind) -> usize {
        lcs_channels(&self.model, self.gains[kind as usize].l2.nrows())
    }

    /// The value of parameter `p`.
    pub fn get(&self, p: Param) -> f64 {
        let m = &self.model;
        match p {
            Param::H => self.h,
            Param::Q0(i) => self.q0[i],
            Param::U0(i) => self.u0[i],
            Param::Mass(i, j) => m.mass[(i, j)],
            Param::Damping(i, j) => m.damping[(i, j)],
            Param::Stiffness(i, j) => m.stiffness[(i, j)],
            Param::ForceInput(i, k) => m.force_input[(i, k)],
            Param::ConstraintW(j, i) => m.constraints[j].w[i],
            Param::ConstraintOffset(j) => m.constraints[j].offset,
            Param::Restitution(j) => m.constraints[j].restitution,
            Param::FrictionW(c, i) => m.friction[c].w[i],
            Param::FrictionMu(c) => m.friction[c].mu,
            Param::FrictionNormalForce(c) => m.friction[c].normal_force,
            Param::Output(k, c) => m.output[(k, c)],
            Param::Observer => self.observer as f64,
            Param::Dt => self.dt,
            Param::ContactThreshold => self.contact_threshold,
            Param::Q0Hat(i) => self.q0_hat[i],
            Param::U0Hat(i) => self.u0_hat[i],
            Param::Gain(kind, field, i, j) => {
                let g = &self.gains[kind as usize];
                match field {
                    GainField::L => g.l,
                    GainField::Mu => g.mu,
                    f => f.matrix(g).expect("matrix gain")[(i, j)],
                }
            }
        }
    }

    /// Checks what one value alone can violate (finite, ranges); whole-model
    /// invariants (SPD mass, independent directions) are checked by
    /// `Model::validate` when the instance is initialised.
    pub fn check(p: Param, v: f64) -> Result<(), String> {
        if !v.is_finite() {
            return Err(format!("{} is not a finite number", num(v)));
        }
        let positive = |what: &str| if v > 0.0 { Ok(()) } else { Err(format!("{} must be positive, got {}", what, num(v))) };
        match p {
            Param::H => positive("the internal step h"),
            Param::Dt => positive("the observer step dt"),
            Param::Restitution(_) if !(0.0..=1.0).contains(&v) => {
                Err(format!("restitution {} is outside [0, 1]", num(v)))
            }
            Param::FrictionMu(_) | Param::FrictionNormalForce(_) if v < 0.0 => {
                Err(format!("friction coefficient and normal force must be >= 0, got {}", num(v)))
            }
            Param::ContactThreshold if v < 0.0 => Err(format!("contact threshold must be >= 0, got {}", num(v))),
            Param::Observer if ObserverKind::from_index(v as i64).is_none() || v.fract() != 0.0 => Err(format!(
                "observer must be one of 0 simulation, 1 baumann-leine, 2 tanwani-reduced, 3 tanwani-full, \
                 4 passivity, 5 extended-passivity, 6 deadbeat; got {}",
                num(v)
            )),
            Param::Gain(_, GainField::Mu, _, _) if !(0.0..1.0).contains(&v) => {
                Err(format!("decay rate mu must be in [0, 1), got {}", num(v)))
            }
            _ => Ok(()),
        }
    }

    /// Sets one parameter after [`Parameters::check`].
    pub fn set(&mut self, p: Param, v: f64) -> Result<(), String> {
        Parameters::check(p, v)?;
        let m = &mut self.model;
        match p {
            Param::H => self.h = v,
            Param::Q0(i) => self.q0[i] = v,
            Param::U0(i) => self.u0[i] = v,
            Param::Mass(i, j) => m.mass[(i, j)] = v,
            Param::Damping(i, j) => m.damping[(i, j)] = v,
            Param::Stiffness(i, j) => m.stiffness[(i, j)] = v,
            Param::ForceInput(i, k) => m.force_input[(i, k)] = v,
            Param::ConstraintW(j, i) => m.constraints[j].w[i] = v,
            Param::ConstraintOffset(j) => m.constraints[j].offset = v,
            Param::Restitution(j) => m.constraints[j].restitution = v,
            Param::FrictionW(c, i) => m.friction[c].w[i] = v,
            Param::FrictionMu(c) => m.friction[c].mu = v,
            Param::FrictionNormalForce(c) => m.friction[c].normal_force = v,
            Param::Output(k, c) => m.output[(k, c)] = v,
            Param::Observer => self.observer = v as i64,
            Param::Dt => self.dt = v,
            Param::ContactThreshold => self.contact_threshold = v,
            Param::Q0Hat(i) => self.q0_hat[i] = v,
            Param::U0Hat(i) => self.u0_hat[i] = v,
            Param::Gain(kind, field, i, j) => {
                let g = &mut self.gains[kind as usize];
                match field {
                    GainField::L => g.l = v,
                    GainField::Mu => g.mu = v,
                    f => f.matrix_mut(g).expect("matrix gain")[(i, j)] = v,
                }
            }
        }
        Ok(())
    }

    /// The selected observer kind (always valid: `set` checks it).
    pub fn observer_kind(&self) -> ObserverKind {
        ObserverKind::from_index(self.observer).unwrap_or(ObserverKind::Simulation)
    }
}

/// The complete variable list of one FMU.
#[derive(Clone, Debug)]
pub struct Layout {
    /// Which FMU.
    pub kind: FmuKind,
    /// The variables in value-reference order.
    pub variables: Vec<Variable>,
}

struct Builder<'a> {
    vars: Vec<Variable>,
    params: &'a Parameters,
}

impl Builder<'_> {
    fn push(&mut self, name: String, ty: VarType, causality: Causality, variability: Variability, role: Role, description: String) {
        let start = match (causality, role) {
            (Causality::Output, _) => None,
            (_, Role::Param(p)) => Some(self.params.get(p)),
            _ => Some(0.0),
        };
        let vr = self.vars.len() as u32;
        self.vars.push(Variable { name, vr, ty, causality, variability, role, description, start });
    }

    fn param(&mut self, name: String, p: Param, description: String) {
        let ty = if p == Param::Observer { VarType::Integer } else { VarType::Real };
        self.push(name, ty, Causality::Parameter, Variability::Fixed, Role::Param(p), description);
    }

    fn model_entries(&mut self, with_output: bool) {
        let m = &self.params.model;
        let (n, s) = (m.dof(), m.num_inputs());
        for (field, what, mk) in [
            ("system.mass", "mass matrix M", Param::Mass as fn(usize, usize) -> Param),
            ("system.damping", "damping matrix D", Param::Damping),
            ("system.stiffness", "stiffness matrix K", Param::Stiffness),
        ] {
            for i in 0..n {
                for j in 0..n {
                    self.param(format!("{}[{},{}]", field, i + 1, j + 1), mk(i, j), format!("{} entry ({}, {})", what, i + 1, j + 1));
                }
            }
        }
        for i in 0..n {
            for k in 0..s {
                self.param(
                    format!("system.force_input[{},{}]", i + 1, k + 1),
                    Param::ForceInput(i, k),
                    format!("generalised force {} per unit of input f[{}]", i + 1, k + 1),
                );
            }
        }
        for j in 0..m.num_constraints() {
            for i in 0..n {
                self.param(
                    format!("constraint[{}].w[{}]", j + 1, i + 1),
                    Param::ConstraintW(j, i),
                    format!("constraint {}: gap g = w·q + offset, entry {} of w", j + 1, i + 1),
                );
            }
            self.param(format!("constraint[{}].offset", j + 1), Param::ConstraintOffset(j), format!("constraint {}: gap offset (m)", j + 1));
            self.param(
                format!("constraint[{}].restitution", j + 1),
                Param::Restitution(j),
                format!("constraint {}: Newton restitution coefficient in [0, 1]", j + 1),
            );
        }
        for c in 0..m.num_friction() {
            for i in 0..n {
                self.param(
                    format!("friction[{}].w[{}]", c + 1, i + 1),
                    Param::FrictionW(c, i),
                    format!("friction contact {}: tangential velocity w·u, entry {} of w", c + 1, i + 1),
                );
            }
            self.param(format!("friction[{}].mu", c + 1), Param::FrictionMu(c), format!("friction contact {}: Coulomb coefficient", c + 1));
            self.param(
                format!("friction[{}].normal_force", c + 1),
                Param::FrictionNormalForce(c),
                format!("friction contact {}: known normal force (N)", c + 1),
            );
        }
        if with_output {
            for k in 0..m.num_outputs() {
                for c in 0..2 * n {
                    self.param(
                        format!("measurement.output[{},{}]", k + 1, c + 1),
                        Param::Output(k, c),
                        format!("output matrix G entry ({}, {}), y = G (q, u)", k + 1, c + 1),
                    );
                }
            }
        }
    }
}

impl Layout {
    /// The variable list of `kind` for the dimensions and start values of `params`.
    pub fn new(kind: FmuKind, params: &Parameters) -> Layout {
        let m = &params.model;
        let (n, mc, s, p) = (m.dof(), m.num_constraints(), m.num_inputs(), m.num_outputs());
        let mut b = Builder { vars: Vec::new(), params };
        use Causality::*;
        use Variability::*;
        match kind {
            FmuKind::Plant => {
                for k in 0..s {
                    b.push(format!("f[{}]", k + 1), VarType::Real, Input, Continuous, Role::Force(k), format!("force input {}, held over each step (N)", k + 1));
                }
                for i in 0..n {
                    b.push(format!("q[{}]", i + 1), VarType::Real, Output, Continuous, Role::Q(i), format!("position {} (m)", i + 1));
                }
                for i in 0..n {
                    b.push(format!("u[{}]", i + 1), VarType::Real, Output, Continuous, Role::U(i), format!("velocity {} (m/s)", i + 1));
                }
                for j in 0..mc {
                    b.push(format!("gap[{}]", j + 1), VarType::Real, Output, Continuous, Role::Gap(j), format!("gap of constraint {} (m)", j + 1));
                }
                for j in 0..mc {
                    b.push(
                        format!("percussion[{}]", j + 1),
                        VarType::Real,
                        Output,
                        Discrete,
                        Role::Percussion(j),
                        format!("sum of the percussions of constraint {} over the last communication step (N s)", j + 1),
                    );
                }
                for j in 0..mc {
                    b.push(
                        format!("contact[{}]", j + 1),
                        VarType::Boolean,
                        Output,
                        Discrete,
                        Role::Contact(j),
                        format!("constraint {} had a positive percussion during the last communication step", j + 1),
                    );
                }
                b.param("h".into(), Param::H, "internal Paoli-Schatzman step (s); doStep sizes must be multiples of it".into());
                for i in 0..n {
                    b.param(format!("q0[{}]", i + 1), Param::Q0(i), format!("initial position {} (m)", i + 1));
                }
                for i in 0..n {
                    b.param(format!("u0[{}]", i + 1), Param::U0(i), format!("initial velocity {} (m/s)", i + 1));
                }
                b.model_entries(false);
            }
            FmuKind::Observer => {
                for k in 0..p {
                    b.push(format!("y[{}]", k + 1), VarType::Real, Input, Continuous, Role::Y(k), format!("measured output {} (y = G x)", k + 1));
                }
                for k in 0..s {
                    b.push(format!("f[{}]", k + 1), VarType::Real, Input, Continuous, Role::Force(k), format!("measured force input {} (N)", k + 1));
                }
                for j in 0..mc {
                    b.push(
                        format!("contact[{}]", j + 1),
                        VarType::Boolean,
                        Input,
                        Discrete,
                        Role::Contact(j),
                        format!("constraint {} was in contact during the interval that ends at this communication point (the plant's contact output)", j + 1),
                    );
                }
                for i in 0..n {
                    b.push(format!("q_hat[{}]", i + 1), VarType::Real, Output, Discrete, Role::QHat(i), format!("estimated position {} (m)", i + 1));
                }
                for i in 0..n {
                    b.push(format!("u_hat[{}]", i + 1), VarType::Real, Output, Discrete, Role::UHat(i), format!("estimated velocity {} (m/s)", i + 1));
                }
                b.push(
                    "estimate_time".into(),
                    VarType::Real,
                    Output,
                    Discrete,
                    Role::EstimateTime,
                    "time (s) of the state that q_hat, u_hat estimate; lags the FMU time by the observer's latency".into(),
                );
                b.param(
                    "observer".into(),
                    Param::Observer,
                    "0 simulation, 1 baumann-leine, 2 tanwani-reduced, 3 tanwani-full, 4 passivity, 5 extended-passivity, 6 deadbeat".into(),
                );
                b.param("dt".into(), Param::Dt, "observer step (s); every doStep must have exactly this size".into());
                b.param(
                    "contact_threshold".into(),
                    Param::ContactThreshold,
                    "Tanwani observers: contact is closed when the gap from measured positions is below this (m)".into(),
                );
                for i in 0..n {
                    b.param(format!("q0_hat[{}]", i + 1), Param::Q0Hat(i), format!("initial position estimate {} (m)", i + 1));
                }
                for i in 0..n {
                    b.param(format!("u0_hat[{}]", i + 1), Param::U0Hat(i), format!("initial velocity estimate {} (m/s)", i + 1));
                }
                for kind in ObserverKind::ALL {
                    let prefix = gain_prefix(kind);
                    for (field, r, c) in gain_shape(kind, m, params.channels(kind)) {
                        if field.matrix(&params.gains[kind as usize]).is_none() {
                            let what = if field == GainField::Mu { "decay rate mu of the certificate (6.40)" } else { "scalar gain L" };
                            b.param(format!("{}.{}", prefix, field.name()), Param::Gain(kind, field, 0, 0), format!("{}: {}", kind, what));
                            continue;
                        }
                        for i in 0..r {
                            for j in 0..c {
                                b.param(
                                    format!("{}.{}[{},{}]", prefix, field.name(), i + 1, j + 1),
                                    Param::Gain(kind, field, i, j),
                                    format!("{}: {} entry ({}, {})", kind, field.name(), i + 1, j + 1),
                                );
                            }
                        }
                    }
                }
                b.model_entries(true);
            }
        }
        Layout { kind, variables: b.vars }
    }

    /// The variable with value reference `vr`.
    pub fn get(&self, vr: u32) -> Option<&Variable> {
        self.variables.get(vr as usize)
    }

    /// 1-based indices (ModelStructure) of the variables with `role` matching.
    pub fn index_of(&self, pred: impl Fn(&Role) -> bool) -> Vec<usize> {
        self.variables.iter().enumerate().filter(|(_, v)| pred(&v.role)).map(|(i, _)| i + 1).collect()
    }

    /// First value reference of a contiguous block of roles, e.g. `Role::Y`.
    pub fn first_vr(&self, pred: impl Fn(&Role) -> bool) -> Option<u32> {
        self.variables.iter().find(|v| pred(&v.role)).map(|v| v.vr)
    }
}
