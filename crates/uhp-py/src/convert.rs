//! Python values <-> serde, through `serde_json::Value`, so that every
//! configuration struct of the Rust crates (Params, EstimatorConfig,
//! SimConfig) is read from a dict with the same serde rules as from the
//! daemon's TOML: unknown keys are errors, missing keys take the default.
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde_json::{Map, Number, Value};

/// A Python value as JSON; `path` names it in errors (`sim.motors.period`).
pub fn py_to_json(obj: &Bound<'_, PyAny>, path: &str) -> PyResult<Value> {
    if obj.is_none() {
        return Ok(Value::Null);
    }
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(Value::Bool(b.is_true()));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::String(s.to_cow()?.into_owned()));
    }
    if obj.is_instance_of::<PyInt>() {
        if let Ok(v) = obj.extract::<i64>() {
            return Ok(Value::Number(v.into()));
        }
        if let Ok(v) = obj.extract::<u64>() {
            return Ok(Value::Number(v.into()));
        }
        return Err(PyValueError::new_err(format!(
            "`{path}`: integer out of range"
        )));
    }
    if obj.is_instance_of::<PyFloat>() {
        return float(obj.extract::<f64>()?, path);
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut m = Map::new();
        for (k, v) in d.iter() {
            let key: String = k.extract().map_err(|_| {
                PyValueError::new_err(format!("`{path}`: keys must be strings, got {k}"))
            })?;
            let sub = if path.is_empty() {
                key.clone()
            } else {
                format!("{path}.{key}")
            };
            m.insert(key, py_to_json(&v, &sub)?);
        }
        return Ok(Value::Object(m));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut out = Vec::new();
        for (i, v) in obj.try_iter()?.enumerate() {
            out.push(py_to_json(&v?, &format!("{path}[{i}]"))?);
        }
        return Ok(Value::Array(out));
    }
    // numpy arrays and numpy scalars: through their Python equivalents.
    if obj.hasattr("tolist")? && obj.hasattr("dtype")? {
        let kind: String = obj.getattr("dtype")?.getattr("kind")?.extract()?;
        if !matches!(kind.as_str(), "f" | "i" | "u" | "b") {
            return Err(PyValueError::new_err(format!(
                "`{path}`: expected numbers, got a numpy array of kind `{kind}`"
            )));
        }
        return py_to_json(&obj.call_method0("tolist")?, path);
    }
    if obj.hasattr("keys")? {
        let d = PyDict::new(obj.py());
        d.update(obj.cast::<pyo3::types::PyMapping>()?)?;
        return py_to_json(d.as_any(), path);
    }
    Err(PyValueError::new_err(format!(
        "`{path}`: unsupported value of type {}",
        obj.get_type().name()?
    )))
}

fn float(v: f64, path: &str) -> PyResult<Value> {
    Number::from_f64(v)
        .map(Value::Number)
        .ok_or_else(|| PyValueError::new_err(format!("`{path}`: must be finite, got {v}")))
}

/// JSON as plain Python values (dict, list, float, int, bool, str, None).
pub fn json_to_py<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                i.into_pyobject(py)?.into_any()
            } else if let Some(u) = n.as_u64() {
                u.into_pyobject(py)?.into_any()
            } else {
                n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any()
            }
        }
        Value::String(s) => PyString::new(py, s).into_any(),
        Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| json_to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        Value::Object(m) => {
            let d = PyDict::new(py);
            for (k, x) in m {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// Deserialize a configuration struct from a Python mapping (None = defaults),
/// with `what` naming it in the error.
pub fn from_py<T: serde::de::DeserializeOwned>(
    obj: Option<&Bound<'_, PyAny>>,
    what: &str,
) -> PyResult<T> {
    let v = match obj {
        None => Value::Object(Map::new()),
        Some(o) => py_to_json(o, what)?,
    };
    if !v.is_object() && !v.is_null() {
        return Err(PyValueError::new_err(format!("`{what}` must be a dict")));
    }
    let v = if v.is_null() {
        Value::Object(Map::new())
    } else {
        v
    };
    serde_json::from_value(v).map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
}

/// Merge `kwargs` into the mapping `base` (kwargs win), as JSON.
pub fn merge_kwargs<'py>(
    py: Python<'py>,
    base: Option<&Bound<'py, PyAny>>,
    kwargs: Option<&Bound<'py, PyDict>>,
) -> PyResult<Option<Bound<'py, PyAny>>> {
    match (base, kwargs) {
        (b, None) => Ok(b.cloned()),
        (b, Some(k)) => {
            let d = PyDict::new(py);
            if let Some(b) = b {
                if !b.is_none() {
                    let m = b
                        .cast::<pyo3::types::PyMapping>()
                        .map_err(|_| PyValueError::new_err("config must be a dict"))?;
                    d.update(m)?;
                }
            }
            d.update(k.as_mapping())?;
            Ok(Some(d.into_any()))
        }
    }
}

/// A serializable struct as a Python dict.
pub fn to_py<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    let j = serde_json::to_value(v).map_err(|e| PyValueError::new_err(e.to_string()))?;
    json_to_py(py, &j)
}
