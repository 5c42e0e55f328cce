//! Variables by value reference: get and set (all-or-nothing), and the
//! outputs before the first step and after each.

use super::Instance;
use crate::boundary::{Failure, Mode, R};
use crate::engine::Engine;
use crate::ffi::fmi2ValueReference;
use impactobs_core::num;
use impactobs_model_description::layout::{Causality, FmuKind, Parameters, Role, VarType};

impl Instance {
    /// Outputs before the first step: the initial state / initial estimate.
    pub(super) fn initial_outputs(&mut self) {
        let p = &self.params;
        let b = &self.blocks;
        match self.kind {
            FmuKind::Plant => {
                self.io[b.q.clone()].copy_from_slice(&p.q0);
                self.io[b.u.clone()].copy_from_slice(&p.u0);
                let mut g = vec![0.0; b.gap.len()];
                p.model.gaps_into(&p.q0, &mut g);
                self.io[b.gap.clone()].copy_from_slice(&g);
                self.io[b.perc.clone()].fill(0.0);
                self.io[b.contact.clone()].fill(0.0);
            }
            FmuKind::Observer => {
                self.io[b.q_hat.clone()].copy_from_slice(&p.q0_hat);
                self.io[b.u_hat.clone()].copy_from_slice(&p.u0_hat);
                self.io[b.est_time] = self.start_time;
            }
        }
    }

    /// Outputs from the engine after initialisation or a step.
    pub(super) fn engine_outputs(&mut self) {
        let b = &self.blocks;
        match &self.engine {
            Some(Engine::Plant(e)) => {
                self.io[b.q.clone()].copy_from_slice(e.q());
                self.io[b.u.clone()].copy_from_slice(e.u());
                self.io[b.gap.clone()].copy_from_slice(e.gaps());
                self.io[b.perc.clone()].copy_from_slice(&self.perc);
                for (x, &c) in self.io[b.contact.clone()].iter_mut().zip(&self.contact) {
                    *x = c as u8 as f64;
                }
            }
            Some(Engine::Observer(e)) => {
                self.io[b.q_hat.clone()].copy_from_slice(e.q_hat());
                self.io[b.u_hat.clone()].copy_from_slice(e.u_hat());
                let index = if self.samples == 0 { 0 } else { (self.samples as i64 - 1 + e.offset() as i64).max(0) };
                self.io[b.est_time] = self.start_time + index as f64 * self.params.dt;
            }
            None => {}
        }
    }

    fn variable(&self, vr: fmi2ValueReference, ty: VarType) -> R<&impactobs_model_description::Variable> {
        let v = self.layout.get(vr).ok_or_else(|| {
            Failure::Refused(format!("unknown value reference {} ({} has value references 0..{})", vr, self.kind.model_identifier(), self.layout.variables.len()))
        })?;
        if v.ty != ty {
            return Err(Failure::Refused(format!("value reference {} (`{}`) is of type {:?}, not {:?}", vr, v.name, v.ty, ty)));
        }
        Ok(v)
    }

    fn value(&self, vr: fmi2ValueReference, ty: VarType) -> R<f64> {
        let v = self.variable(vr, ty)?;
        Ok(match v.role {
            Role::Param(p) => self.params.get(p),
            _ => self.io[vr as usize],
        })
    }

    pub fn get(&mut self, vrs: &[fmi2ValueReference], ty: VarType, out: &mut dyn FnMut(usize, f64)) -> R {
        if self.mode == Mode::InitializationMode {
            self.initial_outputs();
        }
        // Check all first so a failing call writes nothing.
        for &vr in vrs {
            self.variable(vr, ty)?;
        }
        for (i, &vr) in vrs.iter().enumerate() {
            out(i, self.value(vr, ty)?);
        }
        Ok(())
    }

    /// Set values of type `ty`; all are checked before any is applied.
    pub fn set(&mut self, vrs: &[fmi2ValueReference], ty: VarType, vals: &dyn Fn(usize) -> f64) -> R {
        let before_init = matches!(self.mode, Mode::Instantiated | Mode::InitializationMode);
        for (i, &vr) in vrs.iter().enumerate() {
            let v = self.variable(vr, ty)?;
            let x = vals(i);
            match (v.causality, v.role) {
                (Causality::Output, _) => {
                    return Err(Failure::Refused(format!("`{}` (value reference {}) is an output and cannot be set", v.name, vr)))
                }
                (Causality::Parameter, Role::Param(p)) => {
                    if !before_init {
                        return Err(Failure::Refused(format!(
                            "`{}` is a fixed parameter: set it before fmi2ExitInitializationMode (or fmi2Reset first)",
                            v.name
                        )));
                    }
                    Parameters::check(p, x).map_err(|e| Failure::Refused(format!("`{}` = {} rejected: {}", v.name, num(x), e)))?;
                }
                _ => {
                    if !x.is_finite() {
                        return Err(Failure::Refused(format!("input `{}` = {} rejected: inputs must be finite numbers", v.name, num(x))));
                    }
                }
            }
        }
        for (i, &vr) in vrs.iter().enumerate() {
            let x = vals(i);
            match self.layout.variables[vr as usize].role {
                Role::Param(p) => self.params.set(p, x).map_err(Failure::Refused)?,
                _ => self.io[vr as usize] = x,
            }
        }
        Ok(())
    }

    pub(super) fn param_bits(&self) -> Vec<u64> {
        self.layout
            .variables
            .iter()
            .filter_map(|v| match v.role {
                Role::Param(p) => Some(self.params.get(p).to_bits()),
                _ => None,
            })
            .collect()
    }
}
