//! `impactobs.Observer`: one observer of the core's API
//! (`impactobs_core::observer`, built by `impactobs_design::build_observer`
//! so passivity-type observers without gains get designed ones), stepped
//! over whole arrays in Rust with the GIL released, or one sample at a time.
//!
//! Estimate times follow the observer FMU's `estimate_time`: after j samples
//! the estimate refers to t0 + max(j − 1 + offset, 0)·dt, with the offset
//! the core reports (+1 for the predictor (6.34), else 0).

use crate::arrays::{bool_2d, f64_1d, f64_2d, to_1d, to_2d, to_matrix};
use crate::design::PyDesign;
use crate::model::PyModel;
use impactobs_core::observer::{Gains, Observer, ObserverConfig, ObserverError, ObserverKind, Sample};
use impactobs_core::Model;
use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::sync::Mutex;

/// Python exception for a core observer error: bad input is a ValueError,
/// a numerical failure a RuntimeError; both carry the core's message.
fn observer_err(e: ObserverError) -> PyErr {
    match e {
        ObserverError::Numerics(_) => PyRuntimeError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

struct State {
    obs: Box<dyn Observer>,
    /// Samples stepped since construction or reset.
    samples: u64,
    q0: Vec<f64>,
    u0: Vec<f64>,
}

impl State {
    fn time(&self, t0: f64, dt: f64) -> f64 {
        let index = if self.samples == 0 { 0 } else { (self.samples as i64 - 1 + self.obs.estimate_offset() as i64).max(0) };
        t0 + index as f64 * dt
    }

    /// One step with the FMU's rule that a non-finite estimate is a failure
    /// (finite but huge inputs can overflow the observer).
    fn step(&mut self, s: &Sample) -> Result<(), ObserverError> {
        self.obs.step(s)?;
        self.samples += 1;
        if self.obs.q_hat().iter().chain(self.obs.u_hat()).any(|x| !x.is_finite()) {
            return Err(ObserverError::Numerics(format!(
                "the {} estimate became non-finite (measurements or inputs far too large for the model?)",
                self.obs.kind()
            )));
        }
        Ok(())
    }
}

/// An observer of chapters 5–6, driven by the measurement stream y_k =
/// G x_k (+ noise), forces f_k and contact flags χ of (t_{k−1}, t_k]:
///
/// kind: "simulation" (open loop), "baumann-leine" (5.8)–(5.9), (5.13),
/// (5.19), "tanwani-reduced" (5.22)–(5.23), (7.4), "tanwani-full"
/// (5.26)–(5.27), (7.5), "passivity" (6.34), "extended-passivity"
/// (6.42)–(6.45), "deadbeat" (6.24)–(6.27).
///
/// gains: None (the seed's Tanwani gains of §7.3; passivity types get gains
/// designed with the default objective), a Design, or a dict with keys
/// "L", "L1".."L6", "P", "mu". q0, u0: initial estimate (default zeros);
/// t0: time of the first sample.
#[pyclass(name = "Observer", module = "impactobs", frozen)]
pub struct PyObserver {
    model: Model,
    kind: ObserverKind,
    dt: f64,
    t0: f64,
    state: Mutex<State>,
}

/// The gains argument: None (defaults, designed for passivity types), a
/// Design, or a dict of arrays ("L", "L1".."L6", "P", "mu").
fn gains_from(model: &Model, kind: ObserverKind, dt: f64, g: Option<&Bound<'_, PyAny>>) -> PyResult<Gains> {
    let defaults = ObserverConfig::new(model, kind, dt).gains;
    let Some(g) = g.filter(|g| !g.is_none()) else { return Ok(defaults) };
    if let Ok(d) = g.cast::<PyDesign>() {
        let d = d.get();
        if d.kind != kind {
            return Err(PyValueError::new_err(format!("the design is for the {} observer, not {}", d.kind, kind)));
        }
        return d.gains.clone().ok_or_else(|| PyValueError::new_err(format!("the design found no {} gains (infeasible or undetermined)", kind)));
    }
    let dict = g.cast::<PyDict>().map_err(|_| PyValueError::new_err("gains must be None, a Design or a dict of arrays"))?;
    let mut out = defaults;
    for (k, v) in dict.iter() {
        let k: String = k.extract()?;
        match k.as_str() {
            "L" => out.l = v.extract()?,
            "mu" => out.mu = v.extract()?,
            "L1" => out.l1 = to_matrix(&v, "gains[\"L1\"]")?,
            "L2" => out.l2 = to_matrix(&v, "gains[\"L2\"]")?,
            "L3" => out.l3 = to_matrix(&v, "gains[\"L3\"]")?,
            "L4" => out.l4 = to_matrix(&v, "gains[\"L4\"]")?,
            "L5" => out.l5 = to_matrix(&v, "gains[\"L5\"]")?,
            "L6" => out.l6 = to_matrix(&v, "gains[\"L6\"]")?,
            "P" if v.is_none() => out.p = nalgebra::DMatrix::zeros(0, 0),
            "P" => out.p = to_matrix(&v, "gains[\"P\"]")?,
            other => return Err(PyValueError::new_err(format!("unknown gain {:?} (known: L, L1..L6, P, mu)", other))),
        }
    }
    Ok(out)
}

impl PyObserver {
    /// The state, or RuntimeError while another thread is inside `run`
    /// (waiting here with the GIL held could deadlock with that thread,
    /// which needs the GIL to return).
    fn lock(&self) -> PyResult<std::sync::MutexGuard<'_, State>> {
        match self.state.try_lock() {
            Ok(g) => Ok(g),
            // No code holding the lock panics, but a poisoned state is still whole.
            Err(std::sync::TryLockError::Poisoned(p)) => Ok(p.into_inner()),
            Err(std::sync::TryLockError::WouldBlock) => Err(PyRuntimeError::new_err("the observer is busy: another thread is inside its run()")),
        }
    }

    fn dims(&self) -> (usize, usize, usize, usize) {
        let m = &self.model;
        (m.dof(), m.num_outputs(), m.num_inputs(), m.num_constraints())
    }
}

#[pymethods]
impl PyObserver {
    #[new]
    #[pyo3(signature = (model, kind, dt, gains=None, q0=None, u0=None, t0=0.0, contact_threshold=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: &PyModel,
        kind: &str,
        dt: f64,
        gains: Option<&Bound<'_, PyAny>>,
        q0: Option<&Bound<'_, PyAny>>,
        u0: Option<&Bound<'_, PyAny>>,
        t0: f64,
        contact_threshold: Option<f64>,
    ) -> PyResult<PyObserver> {
        let model = model.inner.clone();
        let kind = ObserverKind::from_name(kind).ok_or_else(|| {
            let names: Vec<&str> = ObserverKind::ALL.iter().map(|k| k.name()).collect();
            PyValueError::new_err(format!("kind must be one of {}, not {:?}", names.join(", "), kind))
        })?;
        if !t0.is_finite() {
            return Err(PyValueError::new_err(format!("t0 must be finite, not {}", t0)));
        }
        let n = model.dof();
        let mut cfg = ObserverConfig::new(&model, kind, dt);
        cfg.gains = gains_from(&model, kind, dt, gains)?;
        let vec_or_zero = |o: Option<&Bound<'_, PyAny>>, what: &str| match o {
            Some(o) if !o.is_none() => f64_1d(o, what, n),
            _ => Ok(vec![0.0; n]),
        };
        cfg.q0_hat = vec_or_zero(q0, "q0")?;
        cfg.u0_hat = vec_or_zero(u0, "u0")?;
        if let Some(c) = contact_threshold {
            cfg.contact_threshold = c;
        }
        let (q0, u0) = (cfg.q0_hat.clone(), cfg.u0_hat.clone());
        // Designing missing passivity-type gains may take seconds.
        let obs = py.detach(|| impactobs_design::build_observer(&model, &cfg)).map_err(observer_err)?;
        Ok(PyObserver { model, kind, dt, t0, state: Mutex::new(State { obs, samples: 0, q0, u0 }) })
    }

    /// Runs the observer over N samples (rows); see the stub.
    #[pyo3(signature = (y, f=None, contact=None))]
    fn run<'py>(
        &self,
        py: Python<'py>,
        y: &Bound<'py, PyAny>,
        f: Option<&Bound<'py, PyAny>>,
        contact: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (n, p, s, m) = self.dims();
        let y = f64_2d(y, "y", None, p, &format!("(N, p) = (N, {})", p))?;
        let rows = y.shape()[0];
        let y = y.readonly();
        let f_arr = match f.filter(|f| !f.is_none()) {
            Some(f) => Some(f64_2d(f, "f", Some(rows), s, &format!("(N, s) = ({}, {})", rows, s))?),
            None => None,
        };
        let c_arr = match contact.filter(|c| !c.is_none()) {
            Some(c) => Some(bool_2d(c, "contact", rows, m, &format!("(N, m) = ({}, {})", rows, m))?),
            None => None,
        };
        let f_ro = f_arr.as_ref().map(|a| a.readonly());
        let c_ro = c_arr.as_ref().map(|a| a.readonly());
        let (ys, fs, cs) = (y.as_slice()?, f_ro.as_ref().map(|a| a.as_slice()).transpose()?, c_ro.as_ref().map(|a| a.as_slice()).transpose()?);
        let zeros_f = vec![0.0; s];
        let no_contact = vec![false; m];
        let mut x = vec![0.0; rows * 2 * n];
        let mut t = vec![0.0; rows];
        let (t0, dt) = (self.t0, self.dt);
        let mut guard = self.lock()?;
        let st: &mut State = &mut guard;
        let done = py.detach(|| {
            for k in 0..rows {
                let sample = Sample {
                    y: &ys[k * p..(k + 1) * p],
                    f: fs.map_or(&zeros_f[..], |a| &a[k * s..(k + 1) * s]),
                    contact: cs.map_or(&no_contact[..], |a| &a[k * m..(k + 1) * m]),
                };
                st.step(&sample).map_err(|e| (k, e))?;
                let row = &mut x[k * 2 * n..(k + 1) * 2 * n];
                row[..n].copy_from_slice(st.obs.q_hat());
                row[n..].copy_from_slice(st.obs.u_hat());
                t[k] = st.time(t0, dt);
            }
            Ok::<(), (usize, ObserverError)>(())
        });
        drop(guard);
        if let Err((k, e)) = done {
            let msg = format!("row {} of y: {} (the rows before it were taken)", k, e);
            return Err(match e {
                ObserverError::Numerics(_) => PyRuntimeError::new_err(msg),
                _ => PyValueError::new_err(msg),
            });
        }
        let d = PyDict::new(py);
        d.set_item("t", to_1d(py, t))?;
        d.set_item("x_hat", to_2d(py, x, rows, 2 * n))?;
        Ok(d)
    }

    /// One sample; returns the new estimate x̂ = (q̂, û) (2n,).
    #[pyo3(signature = (y, f=None, contact=None))]
    fn step<'py>(
        &self,
        py: Python<'py>,
        y: &Bound<'py, PyAny>,
        f: Option<&Bound<'py, PyAny>>,
        contact: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (n, p, s, m) = self.dims();
        let y = f64_1d(y, "y", p)?;
        let f = match f.filter(|f| !f.is_none()) {
            Some(f) => f64_1d(f, "f", s)?,
            None => vec![0.0; s],
        };
        let contact: Vec<bool> = match contact.filter(|c| !c.is_none()) {
            Some(c) => {
                let v: Vec<bool> = c.extract().map_err(|_| PyValueError::new_err(format!("contact must be {} bools", m)))?;
                if v.len() != m {
                    return Err(PyValueError::new_err(format!("contact must have shape ({},), got {} values", m, v.len())));
                }
                v
            }
            None => vec![false; m],
        };
        let mut st = self.lock()?;
        st.step(&Sample { y: &y, f: &f, contact: &contact }).map_err(observer_err)?;
        let mut x = Vec::with_capacity(2 * n);
        x.extend_from_slice(st.obs.q_hat());
        x.extend_from_slice(st.obs.u_hat());
        Ok(to_1d(py, x))
    }

    /// Restarts from the initial estimate (the constructor's, or q0, u0).
    #[pyo3(signature = (q0=None, u0=None))]
    fn reset(&self, q0: Option<&Bound<'_, PyAny>>, u0: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let n = self.model.dof();
        let mut st = self.lock()?;
        if let Some(q) = q0.filter(|o| !o.is_none()) {
            st.q0 = f64_1d(q, "q0", n)?;
        }
        if let Some(u) = u0.filter(|o| !o.is_none()) {
            st.u0 = f64_1d(u, "u0", n)?;
        }
        let State { obs, q0, u0, samples } = &mut *st;
        obs.reset(q0, u0);
        *samples = 0;
        Ok(())
    }

    /// The complete internal state as bytes (the core's saved-state format).
    fn get_state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let mut out = Vec::new();
        self.lock()?.obs.save_state(&mut out);
        Ok(PyBytes::new(py, &out))
    }

    /// Restores a state from `get_state` of an observer of the same kind and
    /// model; `samples` sets the sample count the estimate times follow.
    #[pyo3(signature = (state, samples=None))]
    fn set_state(&self, state: &[u8], samples: Option<u64>) -> PyResult<()> {
        let mut st = self.lock()?;
        st.obs.load_state(state).map_err(observer_err)?;
        if let Some(k) = samples {
            st.samples = k;
        }
        Ok(())
    }

    /// Current estimate x̂ = (q̂, û) (2n,).
    #[getter]
    fn x_hat<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let st = self.lock()?;
        Ok(to_1d(py, st.obs.q_hat().iter().chain(st.obs.u_hat()).copied().collect()))
    }
    /// Time the current estimate refers to (s).
    #[getter]
    fn t(&self) -> PyResult<f64> {
        Ok(self.lock()?.time(self.t0, self.dt))
    }
    /// Samples taken since construction or reset.
    #[getter]
    fn samples(&self) -> PyResult<u64> {
        Ok(self.lock()?.samples)
    }
    /// Estimate time relative to the last sample, in steps (+1: predictor (6.34)).
    #[getter]
    fn estimate_offset(&self) -> PyResult<i32> {
        Ok(self.lock()?.obs.estimate_offset())
    }
    /// Whether the gains carry a certificate (None for observers without one).
    #[getter]
    fn certified(&self) -> PyResult<Option<bool>> {
        Ok(self.lock()?.obs.certified())
    }
    #[getter]
    fn kind(&self) -> &'static str {
        self.kind.name()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.dt
    }
    fn __repr__(&self) -> String {
        let samples = self.lock().map(|s| s.samples.to_string()).unwrap_or_else(|_| "busy,".into());
        format!("Observer({}, dt = {}, {} samples)", self.kind, self.dt, samples)
    }
}

