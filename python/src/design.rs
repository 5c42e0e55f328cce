//! `impactobs.design`: observability of the discrete LCS (rank of O and the
//! P-matrix test of (6.24)) and the gain design of impactobs-design: the
//! LMI (6.41) or its extended counterpart (6.42)–(6.45), Kalman or robust
//! gains. The result carries the report `impactobs design --json` prints
//! (same keys, same numbers: the tests compare them) and the gains ready
//! for `Observer`.

use crate::arrays::{matrix, to_matrix};
use crate::model::PyModel;
use impactobs_core::analysis::{self, PMatrixTest};
use impactobs_core::observer::{Gains, ObserverKind};
use impactobs_core::{DiscreteLcs, Model};
use impactobs_design::{self as synthesis, DesignOptions, NoiseLevels, Objective, Outcome};
use nalgebra::DMatrix;
use pyo3::exceptions::{PyKeyError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use serde_json::{json, Value};

/// Largest deadbeat window (rows × states) analysed for the report, as
/// the CLI: beyond it the matrices take GBs ("observability" is None).
const OBSERVABILITY_WINDOW_MAX: usize = 2000;

/// The gain names of a kind's report, in order.
fn gain_names(kind: ObserverKind) -> &'static [&'static str] {
    if kind == ObserverKind::ExtendedPassivity {
        &["L1", "L2", "L3", "L4", "L5", "L6"]
    } else {
        &["L1", "L2"]
    }
}

fn gain_field<'a>(g: &'a mut Gains, name: &str) -> &'a mut DMatrix<f64> {
    match name {
        "L1" => &mut g.l1,
        "L2" => &mut g.l2,
        "L3" => &mut g.l3,
        "L4" => &mut g.l4,
        "L5" => &mut g.l5,
        "L6" => &mut g.l6,
        _ => &mut g.p,
    }
}

fn rows(m: &DMatrix<f64>) -> Value {
    Value::Array((0..m.nrows()).map(|i| json!(m.row(i).iter().copied().collect::<Vec<f64>>())).collect())
}

/// A gain design: `report` is what `impactobs design --json` prints
/// (observer, dt, objective, feasible, certified, certificate, noise,
/// observability (rank of O, P-matrix test of (6.24)), gains, mu,
/// friction_channels). Picklable (as its report).
#[pyclass(name = "Design", module = "impactobs", frozen)]
pub struct PyDesign {
    pub kind: ObserverKind,
    /// None when the design gave no gains (infeasible or undetermined).
    pub gains: Option<Gains>,
    report: Py<PyDict>,
}

impl PyDesign {
    /// Rebuilds the design from its report: the gains are the report's
    /// numbers (Python's json parses serde_json's shortest round-trip text
    /// exactly).
    fn from_report_dict(report: &Bound<'_, PyDict>) -> PyResult<PyDesign> {
        let get = |k: &str| report.get_item(k)?.ok_or_else(|| PyKeyError::new_err(format!("design report without {:?}", k)));
        let name: String = get("observer")?.extract()?;
        let kind = ObserverKind::from_name(&name)
            .filter(|k| k.is_passivity_type())
            .ok_or_else(|| PyValueError::new_err(format!("design report for {:?}, not a passivity-type observer", name)))?;
        let g = get("gains")?;
        let gains = if g.is_none() {
            None
        } else {
            let g = g.cast::<PyDict>()?;
            let mut gains = Gains { mu: get("mu")?.extract()?, ..Gains::default() };
            for &n in gain_names(kind).iter().chain(&["P"]) {
                if let Some(v) = g.get_item(n)?.filter(|v| !v.is_none()) {
                    *gain_field(&mut gains, n) = to_matrix(&v, n)?;
                }
            }
            Some(gains)
        };
        Ok(PyDesign { kind, gains, report: report.clone().unbind() })
    }
}

#[pymethods]
impl PyDesign {
    /// The report of `impactobs design --json` as a dict.
    #[getter]
    fn report(&self, py: Python<'_>) -> Py<PyDict> {
        self.report.clone_ref(py)
    }
    /// "passivity" or "extended-passivity".
    #[getter]
    fn observer(&self) -> &'static str {
        self.kind.name()
    }
    /// Whether the LMI was found feasible (gains returned).
    #[getter]
    fn feasible(&self, py: Python<'_>) -> PyResult<bool> {
        self.report.bind(py).get_item("feasible")?.map_or(Ok(false), |v| v.extract())
    }
    /// Whether the gains carry a certificate P of (6.40) (or its extended
    /// analogue), checked independently of the solver.
    #[getter]
    fn certified(&self, py: Python<'_>) -> PyResult<bool> {
        self.report.bind(py).get_item("certified")?.map_or(Ok(false), |v| v.extract())
    }
    /// The gains as arrays: L1, L2 (and L3..L6 for the extended observer),
    /// in the physical coordinates of (6.34)/(6.45); empty when none.
    #[getter]
    fn gains<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        if let Some(g) = &self.gains {
            let mut g = g.clone();
            for &n in gain_names(self.kind) {
                d.set_item(n, matrix(py, gain_field(&mut g, n)))?;
            }
        }
        Ok(d)
    }
    /// Certificate P (2n × 2n) of (6.40), or None when uncertified.
    #[getter(P)]
    fn p<'py>(&self, py: Python<'py>) -> Option<Bound<'py, numpy::PyArray2<f64>>> {
        self.gains.as_ref().filter(|g| !g.p.is_empty()).map(|g| matrix(py, &g.p))
    }
    /// Decay rate μ of (6.40).
    #[getter]
    fn mu(&self, py: Python<'_>) -> PyResult<f64> {
        self.report.bind(py).get_item("mu")?.map_or(Ok(f64::NAN), |v| v.extract())
    }

    /// A design from its report (the inverse of `report`; used by pickle).
    #[staticmethod]
    fn from_report(report: &Bound<'_, PyDict>) -> PyResult<PyDesign> {
        PyDesign::from_report_dict(report)
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let ctor = slf.get_type().getattr("from_report")?;
        let args = PyTuple::new(slf.py(), [slf.get().report.clone_ref(slf.py())])?;
        Ok((ctor, args))
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        Ok(format!(
            "Design({}, dt = {}, objective {}, feasible = {}, certified = {})",
            self.kind,
            self.report.bind(py).get_item("dt")?.map(|v| v.to_string()).unwrap_or_default(),
            self.report.bind(py).get_item("objective")?.map(|v| v.to_string()).unwrap_or_default(),
            self.feasible(py)?,
            self.certified(py)?
        ))
    }
}

/// Gains for the passivity-based observer (6.34) (observer="passivity")
/// or the extended one (6.42)–(6.45) ("extended-passivity") at step dt, as
/// `impactobs design --json`: objective "feasibility" or "small-gains" (the
/// LMI (6.41), §6.5 scaling), "kalman" (steady-state Kalman gains for the
/// noise levels, certified only if a P of (6.40) is found) or "robust"
/// (certified ℓ2 bound γ). Noise defaults: σ_y = 2 µm, σ_f = 0.05 N, model
/// error 0.3 N (the virtual chapter-7 experiment). Infeasible is a result
/// (feasible False), not an error. The SDP runs with the GIL released.
#[pyfunction]
#[pyo3(signature = (model, observer, dt, objective="small-gains", sigma_y=None, sigma_f=None, model_error=None))]
#[allow(clippy::too_many_arguments)]
pub fn design(
    py: Python<'_>,
    model: &PyModel,
    observer: &str,
    dt: f64,
    objective: &str,
    sigma_y: Option<f64>,
    sigma_f: Option<f64>,
    model_error: Option<f64>,
) -> PyResult<PyDesign> {
    let model = &model.inner;
    let kind = ObserverKind::from_name(observer)
        .filter(|k| k.is_passivity_type())
        .ok_or_else(|| PyValueError::new_err(format!("observer must be passivity or extended-passivity, not {:?}", observer)))?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(PyValueError::new_err(format!("dt must be a positive number, not {}", dt)));
    }
    if kind == ObserverKind::ExtendedPassivity && !model.output_is_position_only() {
        return Err(PyValueError::new_err(
            "the extended observer needs a position-only output: measurement.output must have zero velocity columns",
        ));
    }
    synthesis::check_model_dt(model, kind, dt).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let objective = Objective::from_name(objective).ok_or_else(|| {
        let names: Vec<&str> = Objective::ALL.iter().map(|o| o.name()).collect();
        PyValueError::new_err(format!("objective must be one of {}, not {:?}", names.join(", "), objective))
    })?;
    let d = NoiseLevels::default();
    let noise = NoiseLevels { sigma_y: sigma_y.unwrap_or(d.sigma_y), sigma_f: sigma_f.unwrap_or(d.sigma_f), model_error: model_error.unwrap_or(d.model_error) };
    noise.validate().map_err(|e| PyValueError::new_err(format!("noise levels: {}", e)))?;
    let opts = DesignOptions { objective, noise, ..DesignOptions::default() };
    // The SDP may take seconds: other Python threads run meanwhile.
    let doc = py.detach(|| report(model, kind, dt, &opts)).map_err(PyRuntimeError::new_err)?;
    let json = py.import("json")?.getattr("loads")?.call1((doc.to_string(),))?;
    PyDesign::from_report_dict(json.cast::<PyDict>()?)
}

/// The design and its report, keyed as `impactobs design --json`.
fn report(model: &Model, kind: ObserverKind, dt: f64, opts: &DesignOptions) -> Result<Value, String> {
    let (d, lcs) = synthesis::design_for_model(model, dt, kind, opts).map_err(|e| e.to_string())?;
    let plain = DiscreteLcs::new(model, dt);
    let window = plain.g.nrows().max(plain.b.ncols()) * plain.states();
    let obs = (window <= OBSERVABILITY_WINDOW_MAX).then(|| analysis::observability(&plain).ok()).flatten();
    let feasible = d.outcome == Outcome::Feasible;
    let certified = d.certified();
    let gains = match (&d.gains, feasible) {
        (Some(g), true) => {
            let mut g = g.clone();
            let mut m = serde_json::Map::new();
            for &n in gain_names(kind) {
                m.insert(n.into(), rows(gain_field(&mut g, n)));
            }
            m.insert("P".into(), if certified { rows(&g.p) } else { Value::Null });
            Value::Object(m)
        }
        _ => Value::Null,
    };
    let mut certificate = json!({
        "holds": certified,
        "margin_t": if d.margin_t.is_finite() { json!(d.margin_t) } else { Value::Null },
        "max_eig": d.certificate.as_ref().filter(|c| c.max_eig.is_finite()).map(|c| c.max_eig),
        "p_min_eig": d.certificate.as_ref().filter(|c| c.p_min_eig.is_finite()).map(|c| c.p_min_eig),
        "lcp_p_matrix": d.certificate.as_ref().map(|c| c.lcp_p_matrix),
        "reason": if certified { None } else { d.note.clone().or_else(|| d.certificate.as_ref().and_then(|c| c.reason.clone())) },
    });
    if let Some(gamma) = d.gamma {
        certificate["gamma"] = json!(gamma);
    }
    Ok(json!({
        "observer": kind.name(),
        "dt": dt,
        "objective": opts.objective.name(),
        "feasible": feasible,
        "certified": certified,
        "certificate": certificate,
        "noise": {"sigma_y": opts.noise.sigma_y, "sigma_f": opts.noise.sigma_f, "model_error": opts.noise.model_error},
        "observability": obs.as_ref().map(|obs| json!({
            "rank": obs.rank,
            "states": obs.states,
            "p_matrix": obs.p_matrix == PMatrixTest::Yes,
        })),
        "gains": gains,
        "mu": d.gains.as_ref().map(|g| g.mu).unwrap_or(opts.mu),
        "friction_channels": lcs.friction(),
        "stability": stability_json(&d),
        // Levels tuned from a recorded run (`design --tune-from`): not offered here.
        "tuning": serde_json::Value::Null,
    }))
}

/// As `impactobs design --json` says it: the (6.40) certificate, the
/// mode-wise test of `impactobs_design::stability`, or neither.
fn stability_json(d: &impactobs_design::Design) -> serde_json::Value {
    if d.certified() {
        return json!({"test": "certificate (6.40)", "stable": true});
    }
    match &d.stability {
        Some(st) => json!({
            "test": "mode-wise spectral radius of the error maps (docs/divergence.md)",
            "stable": st.stable,
            "max_spectral_radius": st.max_spectral_radius,
            "worst_mode_active_channels": impactobs_design::stability::mode_channels(st.worst_mode, 32),
            "modes": st.spectral_radius.iter().map(|(m, r)| json!({"active": impactobs_design::stability::mode_channels(*m, 32), "spectral_radius": r})).collect::<Vec<_>>(),
            "common_lyapunov": st.common_lyapunov,
            "reason": st.reason,
        }),
        None => serde_json::Value::Null,
    }
}
