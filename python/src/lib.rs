//! The Python module `impactobs` (PyO3, abi3): models, simulation, gain
//! design, observers and the chapter-7 comparison of impactobs, numpy
//! arrays in and out. A thin adapter: the mathematics is in impactobs-core
//! and impactobs-design; each function's Python contract (arguments,
//! shapes, the seed's equation numbers) is in `impactobs.pyi`.
//!
//! Modules: `arrays` (input checks, zero-copy outputs), `model`, `simulate`,
//! `design`, `observer`, `compare` (runs the CLI's `compare`).

#![deny(missing_docs)]

mod arrays;
mod compare;
mod design;
mod model;
mod observer;
mod simulate;

use pyo3::prelude::*;

/// The module's contents; the docstring comes from the stub.
#[pymodule]
#[pyo3(name = "impactobs")]
fn impactobs(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // The design's OpenBLAS pool would otherwise spin on every core.
    impactobs_design::blas::single_threaded_blas();
    m.add_class::<model::PyModel>()?;
    m.add_class::<design::PyDesign>()?;
    m.add_class::<observer::PyObserver>()?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(design::design, m)?)?;
    m.add_function(wrap_pyfunction!(compare::compare, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
