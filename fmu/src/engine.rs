//! What runs inside doStep: the core's Paoli–Schatzman stepper (plant FMU)
//! or one observer of the core's observer API (observer FMU). Built at
//! fmi2ExitInitializationMode (allocating), stepped without allocation.

use crate::boundary::Failure;
use crate::log::{Category, Logger};
use impactobs_core::analysis;
use impactobs_core::lcs::DiscreteLcs;
use impactobs_core::num;
use impactobs_core::observer::{self, Observer, ObserverConfig, ObserverError, ObserverKind, Sample};
use impactobs_core::paoli_schatzman::{PaoliSchatzman, StepError};
use impactobs_model_description::gain_fields::{gain_prefix, gain_shape, GainField};
use impactobs_model_description::{GainsFile, Parameters};

pub struct PlantEngine {
    ps: PaoliSchatzman,
    state: Vec<f64>,
    /// Per constraint: positive percussion in the step before (impact onset test).
    active: Vec<bool>,
}

impl PlantEngine {
    pub fn new(p: &Parameters) -> Result<PlantEngine, String> {
        let mut ps = PaoliSchatzman::new(&p.model, p.h).map_err(|e| e.to_string())?;
        ps.set_state(&p.q0, &p.u0).map_err(|e| format!("initial state: {}", e))?;
        let state = vec![0.0; ps.state_len()];
        let active = vec![false; p.model.num_constraints()];
        Ok(PlantEngine { ps, state, active })
    }

    /// `substeps` Paoli–Schatzman steps with inputs `f` held; percussions
    /// summed into `perc`, `contact[j]` set if constraint j had a positive
    /// percussion in any of them. `t0` is the time at the start (for logs).
    /// With `stop_at_impact` (FMI 3.0 early return) it stops after the first
    /// step in which a constraint starts to have a positive percussion.
    /// Returns the steps taken.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        f: &[f64],
        substeps: u64,
        perc: &mut [f64],
        contact: &mut [bool],
        log: &Logger,
        t0: f64,
        stop_at_impact: bool,
    ) -> Result<u64, (u64, Failure)> {
        perc.fill(0.0);
        contact.fill(false);
        for k in 0..substeps {
            for (a, &p) in self.active.iter_mut().zip(self.ps.percussion()) {
                *a = p > 0.0;
            }
            if let Err(e) = self.ps.step(f) {
                let fail = match e {
                    StepError::BadInput(m) => Failure::Refused(m),
                    StepError::Contact(m) => Failure::Failed(format!("Paoli-Schatzman step failed: {}", m)),
                };
                return Err((k, fail));
            }
            if self.ps.u().iter().chain(self.ps.q()).chain(self.ps.gaps()).any(|x| !x.is_finite()) {
                return Err((k + 1, Failure::Failed("the plant state became non-finite (inputs far too large?)".into())));
            }
            for (j, &p) in self.ps.percussion().iter().enumerate() {
                perc[j] += p;
                if p > 0.0 {
                    if !contact[j] && log.enabled(Category::Events) {
                        let t = t0 + (k + 1) as f64 * self.ps.dt();
                        log.log(crate::ffi::fmi2OK, Category::Events, &format!("constraint {}: percussion {} N s in the step ending at t = {}", j + 1, num(p), num(t)));
                    }
                    contact[j] = true;
                }
            }
            let onset = self.ps.percussion().iter().zip(&self.active).any(|(&p, &a)| p > 0.0 && !a);
            if stop_at_impact && onset && k + 1 < substeps {
                return Ok(k + 1);
            }
        }
        Ok(substeps)
    }

    pub fn q(&self) -> &[f64] {
        self.ps.q()
    }
    pub fn u(&self) -> &[f64] {
        self.ps.u()
    }
    pub fn gaps(&self) -> &[f64] {
        self.ps.gaps()
    }

    pub fn save(&mut self, out: &mut Vec<u8>) {
        self.ps.save_state(&mut self.state).expect("state buffer has the stepper's length");
        for x in &self.state {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }

    pub fn load(&mut self, bytes: &[u8]) -> Result<(), String> {
        if bytes.len() != 8 * self.state.len() {
            return Err(format!("plant state has {} bytes, expected {}", bytes.len(), 8 * self.state.len()));
        }
        for (x, b) in self.state.iter_mut().zip(bytes.chunks_exact(8)) {
            *x = f64::from_le_bytes(b.try_into().expect("8 bytes"));
        }
        self.ps.load_state(&self.state).map_err(|e| e.to_string())
    }
}

pub struct ObserverEngine {
    obs: Box<dyn Observer>,
}

/// Advice when passivity-type gains are not certified.
fn certify_hint(kind: ObserverKind, p: &Parameters, gains_file: &GainsFile) -> String {
    let prefix = gain_prefix(kind);
    let names: Vec<String> = gain_shape(kind, &p.model, p.channels(kind))
        .iter()
        .map(|(f, _, _)| match f {
            GainField::Mu => format!("{}.mu", prefix),
            f => format!("{}.{}[..]", prefix, f.name()),
        })
        .collect();
    let bundled = match gains_file.entry(kind) {
        Some(e) if e.certified => format!("the gains embedded in this FMU were certified for dt = {} and the model in resources/model.toml; ", num(gains_file.dt)),
        Some(e) if e.L1.is_some() => format!(
            "the {} gains embedded in this FMU are uncertified ({}); ",
            e.objective.as_deref().unwrap_or("embedded"),
            e.note.as_deref().unwrap_or("no certificate P")
        ),
        Some(e) => format!(
            "this FMU was built without {} gains ({}); ",
            kind,
            e.note.as_deref().unwrap_or("the LMI was not feasible")
        ),
        None => format!("this FMU was built without {} gains; ", kind),
    };
    format!(
        "{}re-run `impactobs fmu --model FILE --dt {}` with the model and dt you simulate so it designs and embeds \
         certified gains, or set the parameters {} to gains certified for the current parameters \
         (e.g. from `impactobs design --model FILE --observer {} --dt {} --json`)",
        bundled,
        num(p.dt),
        names.join(", "),
        kind,
        num(p.dt)
    )
}

impl ObserverEngine {
    /// Builds the selected observer. Passivity-type observers only run with
    /// gains that pass the eigenvalue certificate for the current parameters.
    pub fn new(p: &Parameters, gains_file: &GainsFile) -> Result<ObserverEngine, String> {
        let kind = p.observer_kind();
        let mut gains = p.gains[kind as usize].clone();
        let nonzero = |m: &[f64]| m.iter().any(|&x| x != 0.0);
        let any_gain = [&gains.l1, &gains.l2, &gains.l3, &gains.l4, &gains.l5, &gains.l6].into_iter().any(|m| nonzero(m.as_slice()));
        if kind.is_passivity_type() && any_gain && !nonzero(gains.p.as_slice()) {
            // P = 0 marks gains without certificate (e.g. Kalman gains):
            // they run uncertified only if the contact-mode test
            // (docs/divergence.md) passes for the current parameters.
            gains.p.resize_mut(0, 0, 0.0);
            let lcs = DiscreteLcs::for_gains(&p.model, p.dt, &gains);
            let (radii, _) = analysis::mode_radii(&lcs, kind, &gains)
                .map_err(|e| format!("the {} observer's uncertified gains could not be checked (dt = {}): {}", kind, p.dt, e))?;
            if let Some(why) = radii.reason(lcs.channels()) {
                return Err(format!(
                    "the {} observer's gains are not certified and fail the contact-mode stability test for the current parameters (dt = {}): {}; {}",
                    kind,
                    p.dt,
                    why,
                    certify_hint(kind, p, gains_file)
                ));
            }
        } else if kind.is_passivity_type() {
            // The LCS the observer runs on (with the friction channels when
            // the gains were designed on them), as core's passivity observer.
            let lcs = DiscreteLcs::for_gains(&p.model, p.dt, &gains);
            let cert = analysis::certify(&lcs, kind, &gains);
            if !cert.holds {
                return Err(format!(
                    "the {} observer's gains are not certified for the current parameters (dt = {}): {}; {}",
                    kind,
                    num(p.dt),
                    cert.reason.as_deref().unwrap_or("certificate check failed"),
                    certify_hint(kind, p, gains_file)
                ));
            }
        }
        let cfg = ObserverConfig {
            kind,
            dt: p.dt,
            gains,
            q0_hat: p.q0_hat.clone(),
            u0_hat: p.u0_hat.clone(),
            contact_threshold: p.contact_threshold,
        };
        let obs = observer::build(&p.model, &cfg).map_err(|e| format!("{} observer: {}", kind, e))?;
        Ok(ObserverEngine { obs })
    }

    /// One observer step. A non-finite estimate is a failure of this step,
    /// whatever the core observer reports (finite but huge inputs overflow).
    pub fn step(&mut self, sample: &Sample) -> Result<(), Failure> {
        self.obs.step(sample).map_err(|e| match e {
            ObserverError::BadSample(m) => Failure::Refused(m),
            e => Failure::Failed(e.to_string()),
        })?;
        if self.obs.q_hat().iter().chain(self.obs.u_hat()).any(|x| !x.is_finite()) {
            return Err(Failure::Failed(format!(
                "the {} estimate became non-finite (measurements or inputs far too large for the model?)",
                self.obs.kind()
            )));
        }
        Ok(())
    }

    pub fn q_hat(&self) -> &[f64] {
        self.obs.q_hat()
    }
    pub fn u_hat(&self) -> &[f64] {
        self.obs.u_hat()
    }
    pub fn offset(&self) -> i32 {
        self.obs.estimate_offset()
    }
    /// Restarts by the core's divergence guard (logged by the caller).
    pub fn resets(&self) -> u64 {
        self.obs.resets()
    }
    /// One line for the log at initialisation: which observer, and for the
    /// passivity-type ones whether their gains are certified.
    pub fn status_line(&self) -> String {
        match self.obs.certified() {
            Some(true) => format!("{} observer, dt = {} s: gains certified (P of (6.40) checked)", self.obs.kind(), num(self.obs.dt())),
            Some(false) => format!(
                "{} observer, dt = {} s: gains UNCERTIFIED (no certificate P; they pass the contact-mode stability test, which is necessary, not sufficient, for convergence)",
                self.obs.kind(),
                num(self.obs.dt())
            ),
            None => format!("{} observer, dt = {} s", self.obs.kind(), num(self.obs.dt())),
        }
    }
    pub fn save(&self, out: &mut Vec<u8>) {
        self.obs.save_state(out);
    }
    pub fn load(&mut self, bytes: &[u8]) -> Result<(), String> {
        self.obs.load_state(bytes).map_err(|e| e.to_string())
    }
}

pub enum Engine {
    Plant(Box<PlantEngine>),
    Observer(ObserverEngine),
}
