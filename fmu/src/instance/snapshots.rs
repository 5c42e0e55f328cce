//! FMU state (fmi2GetFMUstate / fmi2SetFMUstate): a complete,
//! pointer-free snapshot of an instance, and its all-or-nothing restore.

use super::Instance;
use crate::boundary::{Failure, Mode, R};
use crate::engine::Engine;
use crate::state::Snapshot;
use impactobs_model_description::layout::Role;

impl Instance {
    pub fn snapshot(&mut self) -> R<Snapshot> {
        let mut engine = None;
        match self.engine.as_mut() {
            Some(Engine::Plant(e)) => {
                let mut v = Vec::new();
                e.save(&mut v);
                engine = Some(v);
            }
            Some(Engine::Observer(e)) => {
                let mut v = Vec::new();
                e.save(&mut v);
                engine = Some(v);
            }
            None => {}
        }
        Ok(Snapshot {
            guid: self.guid.clone(),
            mode: self.mode,
            start_time: self.start_time,
            stop_time: self.stop_time,
            steps: self.steps,
            samples: self.samples,
            params: self.param_bits().into_iter().map(f64::from_bits).collect(),
            io: self.io.clone(),
            perc: self.perc.clone(),
            contact: self.contact.clone(),
            engine,
        })
    }

    /// Restores a snapshot; all-or-nothing.
    pub fn restore(&mut self, s: &Snapshot) -> R {
        s.check_fits(self).map_err(Failure::Refused)?;
        let mut params = self.params.clone();
        let mut pi = 0;
        for v in &self.layout.variables {
            if let Role::Param(p) = v.role {
                params.set(p, s.params[pi]).map_err(|e| Failure::Refused(format!("FMU state: parameter `{}`: {}", v.name, e)))?;
                pi += 1;
            }
        }
        let bits: Vec<u64> = s.params.iter().map(|x| x.to_bits()).collect();
        let old_params = std::mem::replace(&mut self.params, params);
        let mut engine = None;
        if let Some(bytes) = &s.engine {
            let reuse = self.engine.is_some() && self.engine_params == bits;
            let mut e = if reuse {
                self.engine.take().expect("checked")
            } else {
                match self.build_engine() {
                    Ok(e) => e,
                    Err(m) => {
                        self.params = old_params;
                        return Err(Failure::Refused(format!("FMU state: cannot rebuild the engine: {}", m)));
                    }
                }
            };
            let loaded = match &mut e {
                Engine::Plant(p) => p.load(bytes),
                Engine::Observer(o) => o.load(bytes),
            };
            if let Err(m) = loaded {
                if reuse {
                    // A failed load leaves the engine as it was (core guarantee).
                    self.engine = Some(e);
                }
                self.params = old_params;
                return Err(Failure::Refused(format!("FMU state: {}", m)));
            }
            engine = Some(e);
        }
        self.engine = engine;
        self.engine_params = if self.engine.is_some() { bits } else { Vec::new() };
        self.mode = s.mode;
        self.start_time = s.start_time;
        self.stop_time = s.stop_time;
        self.steps = s.steps;
        self.samples = s.samples;
        self.io.copy_from_slice(&s.io);
        self.perc.copy_from_slice(&s.perc);
        self.contact.copy_from_slice(&s.contact);
        Ok(())
    }
}

impl Snapshot {
    fn check_fits(&self, inst: &Instance) -> Result<(), String> {
        if self.guid != inst.guid {
            return Err(format!("the FMU state belongs to an FMU with GUID {}, this one is {}", self.guid, inst.guid));
        }
        if self.params.len() != inst.num_params() || self.io.len() != inst.io_len() || self.perc.len() != inst.constraints() || self.contact.len() != inst.constraints() {
            return Err("the FMU state does not fit this FMU's variables".into());
        }
        if self.engine.is_some() != matches!(self.mode, Mode::StepComplete | Mode::Terminated) {
            return Err("the FMU state is inconsistent (engine data does not match its mode)".into());
        }
        Ok(())
    }
}
