//! numpy in and out: input arrays are checked (type, dtype, shape,
//! C-contiguity, finiteness where asked) with messages that name the
//! argument and the shape the model needs; outputs move Rust vectors into
//! numpy arrays without copying.

use nalgebra::DMatrix;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayDescrMethods, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// Which element type an input must have.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    F64,
    Bool,
}

impl Dtype {
    fn name(self) -> &'static str {
        match self {
            Dtype::F64 => "float64",
            Dtype::Bool => "bool",
        }
    }
}

/// `obj` as a numpy array of `dtype`, `ndim` dimensions and C order, or a
/// TypeError/ValueError naming `what` and the expected `shape` text.
fn checked<'py>(obj: &Bound<'py, PyAny>, what: &str, dtype: Dtype, ndim: usize, shape: &str) -> PyResult<Bound<'py, PyUntypedArray>> {
    let arr = obj.cast::<PyUntypedArray>().map_err(|_| {
        PyTypeError::new_err(format!(
            "{} must be a numpy array of {} with shape {}, not {}",
            what,
            dtype.name(),
            shape,
            obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "an unknown type".into())
        ))
    })?;
    let d = arr.dtype();
    let (kind, size) = (d.kind(), d.itemsize());
    let ok = match dtype {
        Dtype::F64 => kind == b'f' && size == 8 && d.is_native_byteorder().unwrap_or(false),
        Dtype::Bool => kind == b'b',
    };
    if !ok {
        return Err(PyTypeError::new_err(format!(
            "{} must have dtype {}, not {} (convert with numpy.asarray({}, dtype={}))",
            what,
            dtype.name(),
            d.str().map(|s| s.to_string()).unwrap_or_default(),
            what,
            if dtype == Dtype::F64 { "numpy.float64" } else { "bool" }
        )));
    }
    if arr.ndim() != ndim {
        return Err(PyValueError::new_err(format!("{} must have shape {}, got shape {:?}", what, shape, arr.shape())));
    }
    if !arr.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{} must be C-contiguous (a slice or transpose is not; pass numpy.ascontiguousarray({}))",
            what, what
        )));
    }
    Ok(arr.clone())
}

/// A read-only (rows × cols) float64 array; `rows` None accepts any.
pub fn f64_2d<'py>(obj: &Bound<'py, PyAny>, what: &str, rows: Option<usize>, cols: usize, shape: &str) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let arr = checked(obj, what, Dtype::F64, 2, shape)?;
    let s = arr.shape();
    if rows.is_some_and(|r| r != s[0]) || s[1] != cols {
        return Err(PyValueError::new_err(format!("{} must have shape {}, got shape {:?}", what, shape, s)));
    }
    Ok(arr.cast_into::<PyArray2<f64>>()?)
}

/// A read-only float64 vector of length `len`.
pub fn f64_1d<'py>(obj: &Bound<'py, PyAny>, what: &str, len: usize) -> PyResult<Vec<f64>> {
    let shape = format!("({},)", len);
    let arr = match obj.cast::<PyUntypedArray>() {
        Ok(_) => checked(obj, what, Dtype::F64, 1, &shape)?.cast_into::<PyArray1<f64>>()?,
        // Plain sequences of numbers are fine for short vectors.
        Err(_) => {
            let v: Vec<f64> = obj.extract().map_err(|_| {
                PyTypeError::new_err(format!("{} must be a float64 array or a sequence of {} numbers", what, len))
            })?;
            return check_len(what, v, len);
        }
    };
    check_len(what, arr.readonly().as_slice()?.to_vec(), len)
}

fn check_len(what: &str, v: Vec<f64>, len: usize) -> PyResult<Vec<f64>> {
    if v.len() != len {
        return Err(PyValueError::new_err(format!("{} must have shape ({},), got {} values", what, len, v.len())));
    }
    finite(what, &v)?;
    Ok(v)
}

/// A read-only (rows × cols) bool array.
pub fn bool_2d<'py>(obj: &Bound<'py, PyAny>, what: &str, rows: usize, cols: usize, shape: &str) -> PyResult<Bound<'py, PyArray2<bool>>> {
    let arr = checked(obj, what, Dtype::Bool, 2, shape)?;
    let s = arr.shape();
    if s[0] != rows || s[1] != cols {
        return Err(PyValueError::new_err(format!("{} must have shape {}, got shape {:?}", what, shape, s)));
    }
    Ok(arr.cast_into::<PyArray2<bool>>()?)
}

/// ValueError naming the first non-finite entry of `v`.
pub fn finite(what: &str, v: &[f64]) -> PyResult<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(PyValueError::new_err(format!("{} has a non-finite number ({}) at flat index {}", what, v[i], i))),
        None => Ok(()),
    }
}

/// A row-major (rows × cols) vector as a numpy array (moved, not copied).
pub fn to_2d(py: Python<'_>, v: Vec<f64>, rows: usize, cols: usize) -> Bound<'_, PyArray2<f64>> {
    Array2::from_shape_vec((rows, cols), v).expect("rows × cols values").into_pyarray(py)
}

/// A vector as a 1-D numpy array (moved, not copied).
pub fn to_1d(py: Python<'_>, v: Vec<f64>) -> Bound<'_, PyArray1<f64>> {
    v.into_pyarray(py)
}

/// A nalgebra matrix (column-major) as a C-order numpy array.
pub fn matrix<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    let (r, c) = m.shape();
    let mut v = Vec::with_capacity(r * c);
    for i in 0..r {
        v.extend(m.row(i).iter().copied());
    }
    to_2d(py, v, r, c)
}

/// A 2-D float64 array-like (array or nested lists) as a nalgebra matrix.
pub fn to_matrix(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<DMatrix<f64>> {
    let rows: Vec<Vec<f64>> = match obj.cast::<PyUntypedArray>() {
        Ok(_) => {
            let a = checked(obj, what, Dtype::F64, 2, "(rows, cols)")?.cast_into::<PyArray2<f64>>()?;
            let ro = a.readonly();
            let s = ro.as_array();
            s.outer_iter().map(|r| r.to_vec()).collect()
        }
        Err(_) => obj.extract().map_err(|_| PyTypeError::new_err(format!("{} must be a 2-D float64 array or nested lists of numbers", what)))?,
    };
    let r = rows.len();
    let c = rows.first().map_or(0, |x| x.len());
    if rows.iter().any(|x| x.len() != c) {
        return Err(PyValueError::new_err(format!("{}: rows of different lengths", what)));
    }
    let m = DMatrix::from_fn(r, c, |i, j| rows[i][j]);
    finite(what, m.as_slice())?;
    Ok(m)
}
