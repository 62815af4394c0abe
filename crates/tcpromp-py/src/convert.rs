//! Conversions at the boundary: numpy arrays ⇄ nalgebra, library errors → Python exceptions,
//! JSON values → Python objects, Python objects → TOML, and the call wrapper that releases the
//! GIL and turns a panic into an exception.

use crate::NoSolution;
use nalgebra::DMatrix;
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// The Python exception of a library error: `NoSolution` for a task without a solution,
/// `FileNotFoundError`/`OSError` for files, `ValueError` for every bad input.
pub fn to_py_err(e: tcpromp::Error) -> PyErr {
    match e {
        tcpromp::Error::NoSolution(reason) => NoSolution::new_err(reason),
        tcpromp::Error::Io { path, source } => {
            let msg = format!("{}: {source}", path.display());
            if source.kind() == std::io::ErrorKind::NotFound {
                PyFileNotFoundError::new_err(msg)
            } else {
                PyOSError::new_err(msg)
            }
        }
        other => PyValueError::new_err(other.to_string()),
    }
}

/// Runs `f` without the GIL; a library error becomes its exception, a panic a `RuntimeError`.
pub fn run<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> tcpromp::Result<T> + Send,
{
    py.detach(|| catch_unwind(AssertUnwindSafe(f)))
        .map_err(|panic| {
            let what = panic
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| panic.downcast_ref::<&str>().copied())
                .unwrap_or("(no message)");
            PyRuntimeError::new_err(format!(
                "internal error in tcpromp (a bug; please report it): {what}"
            ))
        })?
        .map_err(to_py_err)
}

/// A library result as a Python result.
pub fn lib<T>(r: tcpromp::Result<T>) -> PyResult<T> {
    r.map_err(to_py_err)
}

fn as_float64<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<Bound<'py, PyAny>> {
    let np = obj.py().import("numpy")?;
    np.call_method1("asarray", (obj, "float64"))
        .map_err(|e| PyValueError::new_err(format!("{what}: not an array of numbers ({e})")))
}

/// A 1-D float64 array (a list or any array-like is converted) as a vector.
pub fn vector(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f64>> {
    if let Ok(a) = obj.extract::<PyReadonlyArray1<'_, f64>>() {
        return Ok(match a.as_slice() {
            Ok(s) => s.to_vec(),
            Err(_) => a.as_array().iter().copied().collect(),
        });
    }
    let arr = as_float64(obj, what)?;
    let a: PyReadonlyArray1<'_, f64> = arr.extract().map_err(|_| {
        PyValueError::new_err(format!(
            "{what}: expected a 1-D array, got shape {}",
            shape_of(&arr)
        ))
    })?;
    Ok(a.as_array().iter().copied().collect())
}

/// A 2-D float64 array (rows are time) as a matrix.
pub fn matrix(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<DMatrix<f64>> {
    let arr = match obj.extract::<PyReadonlyArray2<'_, f64>>() {
        Ok(a) => a,
        Err(_) => {
            let arr = as_float64(obj, what)?;
            arr.extract().map_err(|_| {
                PyValueError::new_err(format!(
                    "{what}: expected a 2-D array (rows are steps), got shape {}",
                    shape_of(&arr)
                ))
            })?
        }
    };
    let view = arr.as_array();
    let (r, c) = view.dim();
    Ok(DMatrix::from_fn(r, c, |i, j| view[[i, j]]))
}

fn shape_of(arr: &Bound<'_, PyAny>) -> String {
    arr.getattr("shape")
        .and_then(|s| s.str().map(|s| s.to_string()))
        .unwrap_or_else(|_| "?".into())
}

/// A matrix as a new 2-D numpy array.
pub fn to_array2<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// Rows of equal length as a new 2-D numpy array.
pub fn rows_to_array2<'py>(
    py: Python<'py>,
    rows: &[Vec<f64>],
    n_cols: usize,
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((rows.len(), n_cols), |(i, j)| rows[i][j]).into_pyarray(py)
}

/// Matrices of one shape as a new 3-D numpy array `(n, rows, cols)`.
pub fn to_array3<'py>(
    py: Python<'py>,
    ms: &[DMatrix<f64>],
    rows: usize,
    cols: usize,
) -> Bound<'py, numpy::PyArray3<f64>> {
    Array3::from_shape_fn((ms.len(), rows, cols), |(k, i, j)| ms[k][(i, j)]).into_pyarray(py)
}

/// A vector as a new 1-D numpy array.
pub fn to_array1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// A JSON value as the Python object `json.loads` would give (dicts keep the key order).
pub fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any(),
            (None, Some(u)) => u.into_pyobject(py)?.into_any(),
            _ => PyFloat::new(py, n.as_f64().unwrap_or(f64::NAN)).into_any(),
        },
        Value::String(s) => PyString::new(py, s).into_any(),
        Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| json_to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A serialisable library record as a Python dict (through its JSON form).
pub fn record_to_py<'py, S: serde::Serialize>(
    py: Python<'py>,
    s: &S,
) -> PyResult<Bound<'py, PyAny>> {
    let v = serde_json::to_value(s)
        .map_err(|e| PyRuntimeError::new_err(format!("serialising a report: {e}")))?;
    json_to_py(py, &v)
}

/// A Python object (dicts with string keys, lists/tuples, str, bool, int, float) as TOML;
/// `path` names the entry in errors.
pub fn py_to_toml(obj: &Bound<'_, PyAny>, path: &str) -> PyResult<toml::Value> {
    if obj.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        let i: i64 = obj
            .extract()
            .map_err(|_| PyValueError::new_err(format!("{path}: integer out of range")))?;
        return Ok(toml::Value::Integer(i));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(obj.extract()?));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut table = toml::map::Map::new();
        for (k, v) in d.iter() {
            let key: String = k.extract().map_err(|_| {
                PyValueError::new_err(format!("{path}: keys must be strings, got {k}"))
            })?;
            let sub = if path.is_empty() {
                key.clone()
            } else {
                format!("{path}.{key}")
            };
            if v.is_none() {
                continue; // TOML has no null: an absent entry.
            }
            table.insert(key, py_to_toml(&v, &sub)?);
        }
        return Ok(toml::Value::Table(table));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() || obj.hasattr("tolist")? {
        let items: Vec<Bound<'_, PyAny>> =
            if obj.hasattr("tolist")? && !obj.is_instance_of::<PyList>() {
                let l = obj.call_method0("tolist")?;
                if !l.is_instance_of::<PyList>() {
                    return py_to_toml(&l, path);
                }
                l.try_iter()?.collect::<PyResult<_>>()?
            } else {
                obj.try_iter()?.collect::<PyResult<_>>()?
            };
        let values = items
            .iter()
            .enumerate()
            .map(|(i, x)| py_to_toml(x, &format!("{path}[{i}]")))
            .collect::<PyResult<Vec<_>>>()?;
        return Ok(toml::Value::Array(values));
    }
    match obj.extract::<f64>() {
        Ok(f) => Ok(toml::Value::Float(f)),
        Err(_) => Err(PyValueError::new_err(format!(
            "{path}: {} is not a TOML value (use dicts, lists, strings, numbers, booleans)",
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default()
        ))),
    }
}
