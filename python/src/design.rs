//! `impactobs.design`: observability of the discrete LCS (rank of O and the
//! P-matrix test of (6.24)) and the gain design of impactobs-design: the
//! LMI (6.41) or its extended counterpart (6.42)–(6.45), Kalman or robust
//! gains. The result carries the report `impactobs design --json` prints
//! (same keys, same numbers: the tests compare them) and the gains ready
//! for `Observer`.

use crate::arrays::{matrix, to_matrix};
use crate::model::PyModel;
use impactobs_core::observer::{Gains, ObserverKind};
use impactobs_core::{DiscreteLcs, Model};
use impactobs_design::report::{gain_names, named_gains};
use impactobs_design::{self as synthesis, DesignOptions, NoiseLevels, Objective};
use nalgebra::DMatrix;
use pyo3::exceptions::{PyKeyError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use serde_json::Value;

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
            for (n, m) in named_gains(self.kind, g) {
                d.set_item(n, matrix(py, m))?;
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
    let noise = NoiseLevels { sigma_y: sigma_y.unwrap_or(d.sigma_y), sigma_f: sigma_f.unwrap_or(d.sigma_f), model_error: model_error.unwrap_or_else(|| synthesis::defaults::default_model_error(model)) };
    noise.validate().map_err(|e| PyValueError::new_err(format!("noise levels: {}", e)))?;
    let opts = DesignOptions { objective, noise, ..DesignOptions::default() };
    // The SDP may take seconds: other Python threads run meanwhile.
    let doc = py.detach(|| report(model, kind, dt, &opts)).map_err(PyRuntimeError::new_err)?;
    let json = py.import("json")?.getattr("loads")?.call1((doc.to_string(),))?;
    PyDesign::from_report_dict(json.cast::<PyDict>()?)
}

/// The design and its report, the one `impactobs design --json` prints
/// (without the notes it writes to stderr).
fn report(model: &Model, kind: ObserverKind, dt: f64, opts: &DesignOptions) -> Result<Value, String> {
    let (d, lcs) = synthesis::design_for_model(model, dt, kind, opts).map_err(|e| e.to_string())?;
    let obs = synthesis::report::observability_if_small(&DiscreteLcs::new(model, dt)).ok();
    // Levels tuned from a recorded run (`design --tune-from`) are not offered here.
    Ok(synthesis::report::DesignReport { design: &d, opts, lcs: &lcs, observability: obs.as_ref(), tuning: None }.to_json())
}
