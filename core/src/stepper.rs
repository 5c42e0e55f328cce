//! A time-stepping scheme chosen at run time: [`Stepper`] is the
//! Paoli–Schatzman scheme (3.63)–(3.67), (6.4)–(6.5) or Moreau's midpoint
//! scheme (3.59)–(3.62) behind one set of calls, and [`Stepper::advance`]
//! is one step of a simulation run with its divergence check (as
//! `impactobs simulate` and the Python `simulate` step). Nothing
//! allocates per step (an error allocates its message).

use crate::model::{num, Model};
use crate::moreau::Moreau;
use crate::paoli_schatzman::{PaoliSchatzman, StepError};
use std::fmt;

/// A state entry beyond this magnitude ends a run as diverged: no
/// mechanical quantity in SI units gets there, and squares of it
/// (energies, norms) would overflow.
pub const STATE_LIMIT: f64 = 1e100;

/// The two time-stepping schemes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scheme {
    /// Paoli–Schatzman (3.63)–(3.67), (6.4)–(6.5); forces at t_k.
    PaoliSchatzman,
    /// Moreau's midpoint scheme (3.59)–(3.62); forces at t_k + Δt/2.
    Moreau,
}

impl Scheme {
    /// Both schemes.
    pub const ALL: [Scheme; 2] = [Scheme::PaoliSchatzman, Scheme::Moreau];

    /// "paoli-schatzman" or "moreau".
    pub fn name(self) -> &'static str {
        match self {
            Scheme::PaoliSchatzman => "paoli-schatzman",
            Scheme::Moreau => "moreau",
        }
    }

    /// The scheme of [`Scheme::name`].
    pub fn from_name(name: &str) -> Option<Scheme> {
        Scheme::ALL.into_iter().find(|s| s.name() == name)
    }

    /// Where in the step t_k → t_k + Δt the scheme takes its inputs, after
    /// t_k: 0 for Paoli–Schatzman, Δt/2 (the midpoint) for Moreau.
    pub fn input_offset(self, dt: f64) -> f64 {
        match self {
            Scheme::PaoliSchatzman => 0.0,
            Scheme::Moreau => 0.5 * dt,
        }
    }
}

/// Either scheme's stepper.
#[derive(Clone, Debug)]
pub enum Stepper {
    /// See [`PaoliSchatzman`].
    PaoliSchatzman(PaoliSchatzman),
    /// See [`Moreau`].
    Moreau(Moreau),
}

/// Why [`Stepper::advance`] stopped a run.
#[derive(Clone, Debug, PartialEq)]
pub enum StepFailure {
    /// The step ending at t_`step` failed (the state is still that of t = `t`).
    Step {
        /// Index of the step's end.
        step: u64,
        /// Time of its start (s).
        t: f64,
        /// What failed.
        error: StepError,
    },
    /// After the step ending at t_`step` = `t`, a state entry is NaN or
    /// beyond ±[`STATE_LIMIT`].
    Diverged {
        /// Index of the step's end.
        step: u64,
        /// Time of its end (s).
        t: f64,
        /// The first such entry (q before u).
        value: f64,
    },
}

impl fmt::Display for StepFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepFailure::Step { step, t, error } => write!(f, "step {} (t = {} s): {}", step, num(*t), error),
            StepFailure::Diverged { step, t, value } => write!(
                f,
                "the simulation diverged at step {} (t = {} s): a state entry reached {} (limit ±{})",
                step,
                num(*t),
                num(*value),
                num(STATE_LIMIT)
            ),
        }
    }
}

impl std::error::Error for StepFailure {}

/// Calls the same method on either stepper.
macro_rules! either {
    ($self:expr, $s:ident => $e:expr) => {
        match $self {
            Stepper::PaoliSchatzman($s) => $e,
            Stepper::Moreau($s) => $e,
        }
    };
}

impl Stepper {
    /// The stepper of `scheme` for `model` at step `dt`, at rest (q = u = 0).
    pub fn new(model: &Model, scheme: Scheme, dt: f64) -> Result<Stepper, StepError> {
        Ok(match scheme {
            Scheme::PaoliSchatzman => Stepper::PaoliSchatzman(PaoliSchatzman::new(model, dt)?),
            Scheme::Moreau => Stepper::Moreau(Moreau::new(model, dt)?),
        })
    }

    /// Its scheme.
    pub fn scheme(&self) -> Scheme {
        match self {
            Stepper::PaoliSchatzman(_) => Scheme::PaoliSchatzman,
            Stepper::Moreau(_) => Scheme::Moreau,
        }
    }

    /// Initial state (q_0, u_0) at k = 0 (see the schemes' `set_state`).
    pub fn set_state(&mut self, q0: &[f64], u0: &[f64]) -> Result<(), StepError> {
        either!(self, s => s.set_state(q0, u0))
    }

    /// One step k → k+1 with the inputs f where the scheme takes them
    /// ([`Scheme::input_offset`]). On error nothing changes.
    pub fn step(&mut self, f: &[f64]) -> Result<(), StepError> {
        either!(self, s => s.step(f))
    }

    /// [`Stepper::step`], then the divergence check of a run: an error
    /// names the step and its time.
    pub fn advance(&mut self, f: &[f64]) -> Result<(), StepFailure> {
        let k = self.step_index();
        let dt = self.dt();
        self.step(f).map_err(|error| StepFailure::Step { step: k + 1, t: k as f64 * dt, error })?;
        match self.q().iter().chain(self.u()).find(|x| x.is_nan() || x.abs() > STATE_LIMIT) {
            Some(&value) => Err(StepFailure::Diverged { step: k + 1, t: (k + 1) as f64 * dt, value }),
            None => Ok(()),
        }
    }

    /// Step Δt (s).
    pub fn dt(&self) -> f64 {
        either!(self, s => s.dt())
    }
    /// Time index k (the state is at t = k·Δt).
    pub fn step_index(&self) -> u64 {
        either!(self, s => s.step_index())
    }
    /// q_k.
    pub fn q(&self) -> &[f64] {
        either!(self, s => s.q())
    }
    /// u_k.
    pub fn u(&self) -> &[f64] {
        either!(self, s => s.u())
    }
    /// Gaps g(q_k) (m).
    pub fn gaps(&self) -> &[f64] {
        either!(self, s => s.gaps())
    }
    /// Normal percussions of the step that ended at t_k (m).
    pub fn percussion(&self) -> &[f64] {
        either!(self, s => s.percussion())
    }
}
