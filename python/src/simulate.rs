//! `impactobs.simulate`: the Paoli–Schatzman scheme (3.63)–(3.67),
//! (6.4)–(6.5) or Moreau's midpoint scheme (3.59)–(3.62) of the core,
//! stepped in Rust with the GIL released, into numpy arrays with the
//! columns of `impactobs simulate` (row k: the state at t = k·dt, the gaps
//! and the percussions of the step that ended there).

use crate::arrays::{f64_1d, f64_2d, to_1d, to_2d};
use crate::model::PyModel;
use numpy::PyArrayMethods;
use impactobs_core::stepper::{Scheme, StepFailure, Stepper};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Largest number of values returned (rows × columns, 8 GB), as the CLI.
pub const MAX_VALUES: u64 = 1_000_000_000;
/// The force rows: one constant row, or one row per step.
enum Force<'a> {
    Const(Vec<f64>),
    Rows(&'a [f64]),
}

/// Output columns, filled row by row without reallocating.
struct Columns {
    t: Vec<f64>,
    parts: [Vec<f64>; 4],
}

/// Time-step `model` as `impactobs simulate` does: the Paoli–Schatzman
/// scheme (3.63)–(3.67), (6.4)–(6.5) (scheme="paoli-schatzman", forces at
/// t_k, q₋₁ = q₀ − dt u₀) or Moreau's midpoint scheme (3.59)–(3.62)
/// (scheme="moreau", forces at t_k + dt/2).
///
/// x0: (2n,) initial state (q, u), default zeros. force: None (zero), a
/// constant (s,) vector, or a (steps, s) array whose row k drives the step
/// from t_k to t_{k+1}. Keeps rows k = 0, every, 2·every, …
///
/// Returns {"t": (N,), "q": (N, n), "u": (N, n), "gaps": (N, m),
/// "impulses": (N, m)}: row k is the state at t = k·dt, its gaps and the
/// normal percussions of the step that ended there (0 in row 0) — the
/// columns t, q, u, g, p of the CLI's CSV/.npy, bit for bit. The loop runs
/// in Rust with the GIL released. RuntimeError when a step fails or the
/// state diverges (|x| > 1e100).
#[pyfunction]
#[pyo3(signature = (model, dt, steps, x0=None, force=None, scheme="paoli-schatzman", every=1))]
#[allow(clippy::too_many_arguments)]
pub fn simulate<'py>(
    py: Python<'py>,
    model: &PyModel,
    dt: f64,
    steps: u64,
    x0: Option<&Bound<'py, PyAny>>,
    force: Option<&Bound<'py, PyAny>>,
    scheme: &str,
    every: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let model = &model.inner;
    let (n, m, s) = (model.dof(), model.num_constraints(), model.num_inputs());
    if !(dt.is_finite() && dt > 0.0) {
        return Err(PyValueError::new_err(format!("dt must be positive and finite, got {}", dt)));
    }
    if steps == 0 {
        return Err(PyValueError::new_err("steps must be at least 1"));
    }
    if every == 0 {
        return Err(PyValueError::new_err("every must be at least 1"));
    }
    let rows = steps / every + 1;
    let columns = 1 + 2 * n as u64 + 2 * m as u64;
    if rows.saturating_mul(columns) > MAX_VALUES {
        return Err(PyValueError::new_err(format!(
            "{} rows × {} columns is more than the limit of {} values; use a larger `every` or fewer steps",
            rows, columns, MAX_VALUES
        )));
    }
    let x0 = match x0 {
        Some(o) if !o.is_none() => f64_1d(o, "x0", 2 * n)?,
        _ => vec![0.0; 2 * n],
    };
    // Kept alive (and borrowed read-only) for the loop.
    let force_arr;
    let force_ro;
    let force = match force {
        None => Force::Const(vec![0.0; s]),
        Some(o) if o.is_none() => Force::Const(vec![0.0; s]),
        Some(o) => {
            let ndim = o.getattr("ndim").ok().and_then(|d| d.extract::<usize>().ok());
            if ndim == Some(2) {
                force_arr = f64_2d(o, "force", Some(steps as usize), s, &format!("(steps, s) = ({}, {})", steps, s))?;
                force_ro = force_arr.readonly();
                let rows = force_ro.as_slice()?;
                crate::arrays::finite("force", rows)?;
                Force::Rows(rows)
            } else {
                Force::Const(f64_1d(o, "force", s)?)
            }
        }
    };
    let scheme = Scheme::from_name(scheme)
        .ok_or_else(|| PyValueError::new_err(format!("scheme must be \"paoli-schatzman\" or \"moreau\", not {:?}", scheme)))?;
    let mut stepper = Stepper::new(model, scheme, dt).map_err(|e| PyValueError::new_err(e.to_string()))?;
    stepper.set_state(&x0[..n], &x0[n..]).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let r = rows as usize;
    let mut out = Columns { t: Vec::with_capacity(r), parts: [n, n, m, m].map(|w| Vec::with_capacity(r * w)) };
    let result = py.detach(|| run(&mut stepper, &force, s, dt, steps, every, &mut out));
    result.map_err(PyRuntimeError::new_err)?;
    let d = PyDict::new(py);
    d.set_item("t", to_1d(py, out.t))?;
    let [q, u, g, p] = out.parts;
    d.set_item("q", to_2d(py, q, r, n))?;
    d.set_item("u", to_2d(py, u, r, n))?;
    d.set_item("gaps", to_2d(py, g, r, m))?;
    d.set_item("impulses", to_2d(py, p, r, m))?;
    Ok(d)
}

/// The stepping loop (no Python objects; runs without the GIL).
fn run(st: &mut Stepper, force: &Force, s: usize, dt: f64, steps: u64, every: u64, out: &mut Columns) -> Result<(), String> {
    let mut f = match force {
        Force::Const(c) => c.clone(),
        Force::Rows(_) => vec![0.0; s],
    };
    for k in 0..=steps {
        if k > 0 {
            if let Force::Rows(rows) = force {
                let i = (k - 1) as usize * s;
                f.copy_from_slice(&rows[i..i + s]);
            }
            st.advance(&f).map_err(|e| match e {
                StepFailure::Diverged { .. } => format!("{}; try a smaller dt", e),
                StepFailure::Step { .. } => e.to_string(),
            })?;
        }
        if k % every == 0 {
            out.t.push(k as f64 * dt);
            for (dst, src) in out.parts.iter_mut().zip([st.q(), st.u(), st.gaps(), st.percussion()]) {
                dst.extend_from_slice(src);
            }
        }
    }
    Ok(())
}
