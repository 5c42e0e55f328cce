//! `impactobs.compare`: the virtual chapter-7 experiment of `impactobs
//! compare` (Table 7.2's comparison, measures (7.6)–(7.8)). The comparison
//! lives in the CLI (src/cmd_compare.rs: designs, table, figures), so this
//! runs that binary and returns its table.json as a dict: one
//! implementation, the same numbers.

use crate::model::PyModel;
use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyTypeError};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::process::Command;

/// The CLI next to the target directory this module was built in.
fn built_binary() -> PathBuf {
    let target = option_env!("CARGO_TARGET_DIR").map(PathBuf::from).unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../target")));
    target.join("release").join("impactobs")
}

/// Where the `impactobs` CLI is: `binary`, else $IMPACTOBS_BIN, else the
/// one built beside this module, else `impactobs` on PATH.
fn find_binary(binary: Option<PathBuf>) -> PyResult<PathBuf> {
    if let Some(b) = binary.or_else(|| std::env::var_os("IMPACTOBS_BIN").map(PathBuf::from)) {
        return if b.is_file() { Ok(b) } else { Err(PyFileNotFoundError::new_err(format!("impactobs CLI not found at {}", b.display()))) };
    }
    let built = built_binary();
    if built.is_file() {
        return Ok(built);
    }
    let on_path = std::env::var_os("PATH").and_then(|p| std::env::split_paths(&p).map(|d| d.join("impactobs")).find(|p| p.is_file()));
    on_path.ok_or_else(|| {
        PyFileNotFoundError::new_err(format!(
            "compare() runs the impactobs CLI, not found (not at {} nor on PATH): build it with \
             `cargo build --release --workspace`, or pass binary= or set IMPACTOBS_BIN",
            built.display()
        ))
    })
}

/// The virtual chapter-7 experiment (§7.5, Table 7.2): runs `impactobs
/// compare` and returns its table.json (rows with e_q, e_u, e_q_rel,
/// e_u_rel of (7.6)–(7.7), ...). `args` are passed on to the CLI; `out`
/// keeps the figures. The CLI is `binary`, else $IMPACTOBS_BIN, else the
/// one built beside this module, else `impactobs` on PATH.
#[pyfunction]
#[pyo3(signature = (model=None, duration=100.0, seed=1, dt6=None, model_error=None, spring_mode=false, out=None, args=Vec::new(), binary=None))]
#[allow(clippy::too_many_arguments)]
pub fn compare<'py>(
    py: Python<'py>,
    model: Option<&Bound<'py, PyAny>>,
    duration: f64,
    seed: u64,
    dt6: Option<f64>,
    model_error: Option<f64>,
    spring_mode: bool,
    out: Option<PathBuf>,
    args: Vec<String>,
    binary: Option<PathBuf>,
) -> PyResult<Bound<'py, PyAny>> {
    let bin = find_binary(binary)?;
    let tempfile = py.import("tempfile")?;
    // A scratch directory for the model file and (without `out`) the table.
    let scratch = tempfile.getattr("TemporaryDirectory")?.call1(("", "impactobs_compare_"))?;
    let dir: PathBuf = scratch.getattr("name")?.extract()?;
    let mut cmd = Command::new(&bin);
    cmd.arg("compare");
    if let Some(m) = model.filter(|m| !m.is_none()) {
        let path = if let Ok(m) = m.cast::<PyModel>() {
            let p = dir.join("model.toml");
            std::fs::write(&p, m.get().inner.to_toml_string()).map_err(|e| PyRuntimeError::new_err(format!("cannot write {}: {}", p.display(), e)))?;
            p
        } else {
            m.extract::<PathBuf>().map_err(|_| PyTypeError::new_err("model must be a Model, a path or None"))?
        };
        cmd.arg("--model").arg(path);
    }
    let out_dir = out.unwrap_or_else(|| dir.join("out"));
    cmd.args(["--duration", &duration.to_string(), "--seed", &seed.to_string()]).arg("--out").arg(&out_dir);
    if let Some(h) = dt6 {
        cmd.args(["--dt6", &h.to_string()]);
    }
    if let Some(e) = model_error {
        cmd.args(["--model-error", &e.to_string()]);
    }
    if spring_mode {
        cmd.arg("--spring-mode");
    }
    cmd.args(&args);
    let output = py.detach(|| cmd.output()).map_err(|e| PyRuntimeError::new_err(format!("cannot run {}: {}", bin.display(), e)))?;
    let result = if output.status.success() {
        let table = out_dir.join("table.json");
        match std::fs::read_to_string(&table) {
            Ok(text) => py.import("json")?.getattr("loads")?.call1((text,)),
            Err(e) => Err(PyRuntimeError::new_err(format!("{} did not write {}: {}", bin.display(), table.display(), e))),
        }
    } else {
        let stderr = String::from_utf8_lossy(&output.stderr);
        let last: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
        Err(PyRuntimeError::new_err(format!(
            "impactobs compare failed ({}): {}",
            output.status,
            last[last.len().saturating_sub(5)..].join("\n")
        )))
    };
    scratch.call_method0("cleanup")?;
    result
}
