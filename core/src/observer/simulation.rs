//! Open-loop simulation: the nominal model driven by the measured force
//! only (the "Simulation" column of Table 7.2). It is Moreau's midpoint
//! scheme (3.59)–(3.62) of [`crate::moreau`], with the model's own gaps
//! deciding the contact set and no correction from measurements. The
//! force over the step (t_{k−1}, t_k] is taken at its midpoint as
//! ½(f_{k−1} + f_k).

use super::api::{check_sample_dims, midpoint_force, model_dims, Observer, ObserverConfig, ObserverError, Sample};
use super::state::{StateReader, StateWriter};
use crate::gains::ObserverKind;
use crate::model::Model;
use super::midpoint::check_finite_estimate;
use crate::moreau::Moreau;

/// Open-loop simulation of the nominal model with the measured force.
pub struct SimulationObserver {
    dt: f64,
    dims: [u32; 4],
    scheme: Moreau,
    f_prev: Vec<f64>,
    f_mid: Vec<f64>,
    started: bool,
    state_buf: Vec<f64>,
}

impl SimulationObserver {
    /// Builds the observer (allocating); fails on a configuration that cannot work.
    pub fn new(model: &Model, cfg: &ObserverConfig) -> Result<Self, ObserverError> {
        let mut scheme = Moreau::new(model, cfg.dt).map_err(|e| ObserverError::Config(e.to_string()))?;
        scheme.set_state(&cfg.q0_hat, &cfg.u0_hat).map_err(|e| ObserverError::Config(e.to_string()))?;
        let len = scheme.state_len();
        Ok(SimulationObserver {
            dt: cfg.dt,
            dims: model_dims(model),
            scheme,
            f_prev: vec![0.0; model.num_inputs()],
            f_mid: vec![0.0; model.num_inputs()],
            started: false,
            state_buf: vec![0.0; len],
        })
    }

    /// Normal percussions of the last step (length m).
    pub fn normal_percussions(&self) -> &[f64] {
        self.scheme.percussion()
    }
}

impl Observer for SimulationObserver {
    fn kind(&self) -> ObserverKind {
        ObserverKind::Simulation
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn reset(&mut self, q0_hat: &[f64], u0_hat: &[f64]) {
        // Lengths and finiteness are the caller's contract (as for `build`);
        // a bad initial estimate leaves the previous state.
        let _ = self.scheme.set_state(q0_hat, u0_hat);
        self.started = false;
    }
    fn step(&mut self, s: &Sample) -> Result<(), ObserverError> {
        check_sample_dims(self.dims, s)?;
        if self.started {
            midpoint_force(&self.f_prev, s.f, &mut self.f_mid);
            self.scheme.step(&self.f_mid).map_err(|e| ObserverError::Numerics(e.to_string()))?;
        }
        self.f_prev.copy_from_slice(s.f);
        self.started = true;
        check_finite_estimate(self.kind(), &[self.scheme.q(), self.scheme.u()])
    }
    fn q_hat(&self) -> &[f64] {
        self.scheme.q()
    }
    fn u_hat(&self) -> &[f64] {
        self.scheme.u()
    }
    fn estimate_offset(&self) -> i32 {
        0
    }
    fn save_state(&self, out: &mut Vec<u8>) {
        let mut buf = vec![0.0; self.scheme.state_len()];
        self.scheme.save_state(&mut buf).expect("buffer has the stepper's state length");
        StateWriter::new(out, self.kind(), self.dims).f64s(&buf).f64s(&self.f_prev).flag(self.started);
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), ObserverError> {
        let mut r = StateReader::new(bytes, self.kind(), self.dims)?;
        let mut f = self.f_prev.clone();
        r.f64s(&mut self.state_buf)?.f64s(&mut f)?;
        let started = r.flag()?;
        r.finish()?;
        self.scheme
            .load_state(&self.state_buf)
            .map_err(|e| ObserverError::Config(format!("cannot load observer state: {}", e)))?;
        self.f_prev = f;
        self.started = started;
        Ok(())
    }
}
