//! Conversions between Python objects and the crates' types: errors as Python exceptions that
//! name the field, dicts as TOML values (so that a dict goes through the same `deny_unknown_fields`
//! parsing and validation as a file), JSON values as Python objects, and checked NumPy arrays.

use numpy::{PyArrayDescrMethods, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use pyo3::{IntoPyObjectExt, create_exception};
use quad_dynamics::{DynamicsError, FieldError};

create_exception!(
    _quadpinn,
    ConfigError,
    PyValueError,
    "An invalid vehicle, controller, experiment config, conditions or option: the message names \
     every invalid field with its value and allowed range (also in `fields`: a list of \
     (name, value, expected) tuples when the Rust side listed them), or the unknown key."
);
create_exception!(
    _quadpinn,
    SimulationError,
    pyo3::exceptions::PyRuntimeError,
    "A simulation stopped: the state became non-finite (the message gives the time and the state \
     component) or the adaptive integrator's step underflowed."
);

/// A [`ConfigError`] `context: message`, with the invalid fields in its `fields` attribute.
pub fn config_error(
    py: Python<'_>,
    context: &str,
    message: impl std::fmt::Display,
    fields: &[FieldError],
) -> PyErr {
    let err = ConfigError::new_err(if context.is_empty() {
        message.to_string()
    } else {
        format!("{context}: {message}")
    });
    let list: Vec<(String, String, String)> =
        fields.iter().map(|f| (f.name.clone(), f.value.clone(), f.expected.clone())).collect();
    // Setting an attribute on a fresh exception instance cannot fail in practice; if it did, the
    // message alone still names the fields.
    let _ = err.value(py).setattr("fields", list);
    err
}

/// A plant error: invalid parameters or TOML as [`ConfigError`], a stopped simulation as
/// [`SimulationError`].
pub fn dynamics_error(py: Python<'_>, context: &str, e: DynamicsError) -> PyErr {
    match &e {
        DynamicsError::InvalidParams(fields) => config_error(py, context, &e, fields),
        DynamicsError::Toml(_) => config_error(py, context, &e, &[]),
        DynamicsError::NonFinite { .. } | DynamicsError::StepUnderflow { .. } => {
            SimulationError::new_err(if context.is_empty() {
                e.to_string()
            } else {
                format!("{context}: {e}")
            })
        }
    }
}

/// A Python value (None is refused: TOML has no null) as a TOML value: bool, int, float, str,
/// sequences (lists, tuples, NumPy arrays through `tolist()`) and dicts with string keys.
pub fn to_toml(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<toml::Value> {
    if obj.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(obj.extract()?));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(obj.extract()?));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(obj.extract()?));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, v) in d.iter() {
            let key: String = k.extract().map_err(|_| {
                PyTypeError::new_err(format!("`{name}`: dict keys must be strings, got {}", type_name(&k)))
            })?;
            let child = if name.is_empty() { key.clone() } else { format!("{name}.{key}") };
            t.insert(key, to_toml(&v, &child)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut a = Vec::new();
        for (i, v) in obj.try_iter()?.enumerate() {
            a.push(to_toml(&v?, &format!("{name}[{i}]"))?);
        }
        return Ok(toml::Value::Array(a));
    }
    if obj.hasattr("tolist")? {
        // NumPy arrays and scalars.
        return to_toml(&obj.call_method0("tolist")?, name);
    }
    if obj.is_none() {
        return Err(PyTypeError::new_err(format!(
            "`{name}`: None is not a value (leave the key out instead)"
        )));
    }
    Err(PyTypeError::new_err(format!(
        "`{name}`: cannot use a {} here (expected bool, int, float, str, list or dict)",
        type_name(obj)
    )))
}

/// Merges `patch` into `base`: tables key by key (recursively), anything else replaced.
pub fn merge_toml(base: &mut toml::Table, patch: toml::Table) {
    for (k, v) in patch {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(p)) => merge_toml(b, p),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// The keyword arguments (or a dict) as a TOML table.
pub fn dict_to_table(d: &Bound<'_, PyDict>, name: &str) -> PyResult<toml::Table> {
    match to_toml(d.as_any(), name)? {
        toml::Value::Table(t) => Ok(t),
        _ => unreachable!("a dict converts to a table"),
    }
}

/// A JSON value as a Python object (dicts, lists, floats, ints, strings, None).
pub fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_bound_py_any(py)?,
        Value::Number(n) => match (n.as_i64(), n.as_f64()) {
            (Some(i), _) if !n.is_f64() => i.into_bound_py_any(py)?,
            (_, Some(f)) => f.into_bound_py_any(py)?,
            _ => n.to_string().into_bound_py_any(py)?,
        },
        Value::String(s) => s.into_bound_py_any(py)?,
        Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(json_to_py(py, x)?)?;
            }
            l.into_any()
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

/// A serializable value as a Python object (through JSON; non-finite floats become None).
pub fn to_py<'py>(py: Python<'py>, v: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let j = serde_json::to_value(v).map_err(|e| PyValueError::new_err(e.to_string()))?;
    json_to_py(py, &j)
}

/// The Python type name of `obj`.
pub fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "object".into())
}

/// Checks that `obj` is a float64 NumPy array of `ndim` dimensions whose trailing dimension is
/// `cols` (when given) and returns its shape; a clear TypeError or ValueError otherwise.
pub fn check_f64_array(
    obj: &Bound<'_, PyAny>,
    name: &str,
    ndim: usize,
    cols: Option<usize>,
) -> PyResult<Vec<usize>> {
    let Ok(arr) = obj.cast::<PyUntypedArray>() else {
        return Err(PyTypeError::new_err(format!(
            "`{name}` must be a NumPy float64 array, got {} (use numpy.asarray(x, dtype=numpy.float64))",
            type_name(obj)
        )));
    };
    let dtype = arr.dtype();
    if !dtype.is_equiv_to(&numpy::dtype::<f64>(obj.py())) {
        return Err(PyTypeError::new_err(format!(
            "`{name}` must have dtype float64, got {} (use .astype(numpy.float64))",
            dtype.str().map(|s| s.to_string()).unwrap_or_else(|_| "another dtype".into())
        )));
    }
    let shape = arr.shape().to_vec();
    let want = match (ndim, cols) {
        (2, Some(c)) => format!("(n, {c})"),
        (1, Some(c)) => format!("({c},)"),
        _ => format!("{ndim} dimensions"),
    };
    if shape.len() != ndim || cols.is_some_and(|c| shape[ndim - 1] != c) {
        return Err(PyValueError::new_err(format!("`{name}` must have shape {want}, got {shape:?}")));
    }
    Ok(shape)
}

/// The values of a float64 array (checked by [`check_f64_array`]) without a copy when it is
/// C-contiguous, else copied in C order; every value must be finite.
pub fn with_f64_values<R>(
    obj: &Bound<'_, PyAny>,
    name: &str,
    ndim: usize,
    cols: Option<usize>,
    f: impl FnOnce(&[f64], &[usize]) -> PyResult<R>,
) -> PyResult<R> {
    let shape = check_f64_array(obj, name, ndim, cols)?;
    let arr = obj.cast::<numpy::PyArrayDyn<f64>>()?;
    let ro = arr.try_readonly().map_err(|e| PyValueError::new_err(format!("`{name}`: {e}")))?;
    let copied;
    let values = match ro.as_slice() {
        Ok(s) => s,
        Err(_) => {
            copied = ro.as_array().iter().copied().collect::<Vec<f64>>();
            &copied[..]
        }
    };
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        let c = cols.unwrap_or(1).max(1);
        return Err(PyValueError::new_err(format!(
            "`{name}` has a non-finite value {} at row {}, column {}: every value must be finite",
            values[i],
            i / c,
            i % c
        )));
    }
    f(values, &shape)
}

/// A vector of exactly `N` finite floats from any sequence (a list, a tuple, a float64 array).
pub fn fixed<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; N]> {
    let v: Vec<f64> = if obj.cast::<PyUntypedArray>().is_ok() {
        with_f64_values(obj, name, 1, Some(N), |v, _| Ok(v.to_vec()))?
    } else {
        obj.extract().map_err(|_| {
            PyTypeError::new_err(format!("`{name}` must be a sequence of {N} floats, got {}", type_name(obj)))
        })?
    };
    if v.len() != N {
        return Err(PyValueError::new_err(format!("`{name}` must have {N} values, got {}", v.len())));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!("`{name}`[{i}] = {} is not finite", v[i])));
    }
    Ok(std::array::from_fn(|i| v[i]))
}
