//! `impactobs.Model`: the linear mechanical model of (5.3)/(6.1) with its
//! unilateral constraints, friction contacts and output matrix G (6.14d),
//! read and validated by the core (the CLI's messages, as ValueError).

use crate::arrays::{matrix, to_1d};
use impactobs_core::Model;
use nalgebra::DMatrix;
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

/// Linear mechanical model (5.3)/(6.1): M u' + D u + K q = force_input f,
/// unilateral constraints g = Wᵀq + offset ≥ 0 with Newton restitution,
/// optional non-opening Coulomb contacts (5.3)–(5.5), (7.2), output
/// y = G x, x = (q, u) (6.14d). Validated as the CLI validates model files.
/// Picklable (as its TOML text, exact).
#[pyclass(name = "Model", module = "impactobs", frozen)]
pub struct PyModel {
    pub inner: Model,
}

fn model_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Columns of a list of vectors as a (n × count) matrix.
fn columns(n: usize, vs: impl Iterator<Item = Vec<f64>>) -> DMatrix<f64> {
    let cols: Vec<Vec<f64>> = vs.collect();
    DMatrix::from_fn(n, cols.len(), |i, j| cols[j][i])
}

#[pymethods]
impl PyModel {
    /// Read, parse and validate a TOML model file (a regular file; a
    /// directory, device or FIFO is refused before it is opened).
    #[staticmethod]
    fn from_file(path: std::path::PathBuf) -> PyResult<PyModel> {
        Model::from_file(&path).map(|inner| PyModel { inner }).map_err(model_err)
    }

    /// Parse and validate a model from TOML text.
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<PyModel> {
        Model::from_toml_str(text).map(|inner| PyModel { inner }).map_err(model_err)
    }

    /// The seed's chapter-7 impact oscillator (7.1)–(7.2), the CLI's default model.
    #[staticmethod]
    fn thesis_oscillator() -> PyModel {
        PyModel { inner: Model::thesis_oscillator() }
    }

    /// The model as TOML model-file text (round-trips exactly).
    fn to_toml(&self) -> String {
        self.inner.to_toml_string()
    }

    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }
    /// Degrees of freedom n.
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }
    /// Unilateral constraints m.
    #[getter]
    fn num_constraints(&self) -> usize {
        self.inner.num_constraints()
    }
    /// Force inputs s.
    #[getter]
    fn num_inputs(&self) -> usize {
        self.inner.num_inputs()
    }
    /// Outputs p (rows of G).
    #[getter]
    fn num_outputs(&self) -> usize {
        self.inner.num_outputs()
    }
    /// Coulomb friction contacts.
    #[getter]
    fn num_friction(&self) -> usize {
        self.inner.num_friction()
    }
    /// M (n × n).
    #[getter]
    fn mass<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.inner.mass)
    }
    /// D (n × n).
    #[getter]
    fn damping<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.inner.damping)
    }
    /// K (n × n).
    #[getter]
    fn stiffness<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.inner.stiffness)
    }
    /// Force input matrix (n × s): generalised force = force_input · f.
    #[getter]
    fn force_input<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.inner.force_input)
    }
    /// G (p × 2n): y = G x, x = (q, u).
    #[getter]
    fn output<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.inner.output)
    }
    /// W (n × m): the constraint directions, g = Wᵀq + offsets.
    #[getter]
    fn w<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.inner.w_matrix())
    }
    /// Constraint offsets (m,).
    #[getter]
    fn offsets<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_1d(py, self.inner.offsets().as_slice().to_vec())
    }
    /// Restitution coefficients (m,).
    #[getter]
    fn restitution<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        to_1d(py, self.inner.restitutions().as_slice().to_vec())
    }
    /// Friction directions (n × number of friction contacts).
    #[getter]
    fn friction_w<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let n = self.inner.dof();
        matrix(py, &columns(n, self.inner.friction.iter().map(|c| c.w.as_slice().to_vec())))
    }
    /// Friction coefficients μ and normal forces (2 × number of friction contacts).
    #[getter]
    fn friction_mu_normal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &columns(2, self.inner.friction.iter().map(|c| vec![c.mu, c.normal_force])))
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.cast::<PyModel>().is_ok_and(|o| o.get().inner == self.inner)
    }

    fn __repr__(&self) -> String {
        let m = &self.inner;
        format!(
            "Model({:?}: {} DOF, {} constraints, {} friction contacts, {} inputs, {} outputs)",
            m.name,
            m.dof(),
            m.num_constraints(),
            m.num_friction(),
            m.num_inputs(),
            m.num_outputs()
        )
    }

    /// Pickled as `Model.from_toml(model.to_toml())`.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyTuple>)> {
        let ctor = slf.get_type().getattr("from_toml")?;
        let args = PyTuple::new(slf.py(), [slf.get().inner.to_toml_string()])?;
        Ok((ctor, args))
    }
}
