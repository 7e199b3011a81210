//! `uhp.Params`: the model's parameter set (uhp_kin::Params), immutable.
use crate::convert::{from_py, json_to_py, py_to_json, to_py};
use pyo3::exceptions::{PyAttributeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use serde::Deserialize;
use uhp_kin::Params;

/// Every parameter of the UHP wrist-mode model (docs/model.md Sec. 2), SI units.
///
/// `Params()` is paper Table 1 with the model's assumptions; keyword
/// arguments override single values (`Params(l3=0.2)`). A parameter set is
/// validated when it is made (ValueError naming the parameter) and is
/// immutable: `replace(**changes)` gives a modified copy.
///
/// Arrays indexed by motor are `[m1, m2]`, by spring `[A, B, C, D]`;
/// inertias are dicts `{"x", "y", "z"}` in Table 1's axes (y along the
/// element). Fields read as attributes (`p.l3`, `p.k_s`), each a copy.
#[pyclass(name = "Params", module = "uhp", frozen, eq, from_py_object)]
#[derive(Clone, Copy, PartialEq)]
pub struct PyParams {
    pub inner: Params,
}

/// The `[params]` table of a daemon configuration file; other tables are
/// the daemon's business and are ignored here.
#[derive(Deserialize)]
struct ParamsTable {
    #[serde(default)]
    params: Params,
}

fn validated(p: Params) -> PyResult<PyParams> {
    p.validate()
        .map_err(|e| PyValueError::new_err(format!("invalid parameters: {e}")))?;
    Ok(PyParams { inner: p })
}

impl PyParams {
    fn dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        Ok(to_py(py, &self.inner)?.cast_into::<PyDict>()?)
    }

    fn with_changes(base: &Params, changes: Option<&Bound<'_, PyDict>>) -> PyResult<PyParams> {
        let mut v = serde_json::to_value(base).map_err(|e| PyValueError::new_err(e.to_string()))?;
        if let Some(c) = changes {
            let patch = py_to_json(c.as_any(), "params")?;
            if let (Some(obj), Some(p)) = (v.as_object_mut(), patch.as_object()) {
                for (k, x) in p {
                    obj.insert(k.clone(), x.clone());
                }
            }
        }
        let p: Params =
            serde_json::from_value(v).map_err(|e| PyValueError::new_err(format!("params: {e}")))?;
        validated(p)
    }
}

#[pymethods]
impl PyParams {
    #[new]
    #[pyo3(signature = (**changes))]
    fn new(changes: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Self::with_changes(&Params::TABLE1, changes)
    }

    /// A parameter set from a dict; missing keys take the Table 1 value,
    /// unknown keys are a ValueError.
    #[staticmethod]
    fn from_dict(d: &Bound<'_, PyAny>) -> PyResult<Self> {
        validated(from_py::<Params>(Some(d), "params")?)
    }

    /// The `[params]` table of a daemon configuration file (TOML); the
    /// file's other tables are not read. A file without `[params]` gives
    /// Table 1. Errors name the file, line and key.
    #[staticmethod]
    fn from_toml(path: std::path::PathBuf) -> PyResult<Self> {
        let text = std::fs::read_to_string(&path).map_err(|e| {
            pyo3::exceptions::PyOSError::new_err(format!("{}: {e}", path.display()))
        })?;
        let t: ParamsTable = toml::from_str(&text)
            .map_err(|e| PyValueError::new_err(format!("{}: {e}", path.display())))?;
        t.params.validate().map_err(|e| {
            PyValueError::new_err(format!("{}: invalid parameters: {e}", path.display()))
        })?;
        Ok(PyParams { inner: t.params })
    }

    /// Every parameter as a plain dict (a copy), the form `from_dict` reads.
    #[allow(clippy::wrong_self_convention)]
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.dict(py)
    }

    /// A copy with some parameters changed, validated.
    #[pyo3(signature = (**changes))]
    fn replace(&self, changes: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        Self::with_changes(&self.inner, changes)
    }

    /// The largest tilt of the actuated bar (rad): asin(l6 / l10), 17.77 deg
    /// for Table 1 (docs/model.md Sec. 4).
    fn max_tilt(&self) -> f64 {
        self.inner.max_tilt()
    }

    /// The workspace edge as the height of P_Tr: l3 (1 - sqrt(1 - (l6/l10)^2)).
    fn max_z_tr(&self) -> f64 {
        self.inner.max_z_tr()
    }

    fn __getattr__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        match self.dict(py)?.get_item(name)? {
            Some(v) => Ok(v),
            None => Err(PyAttributeError::new_err(format!(
                "'Params' object has no attribute '{name}'"
            ))),
        }
    }

    fn __dir__<'py>(&self, py: Python<'py>) -> PyResult<Vec<String>> {
        let mut names: Vec<String> = self.dict(py)?.keys().extract()?;
        for m in [
            "from_dict",
            "from_toml",
            "to_dict",
            "replace",
            "max_tilt",
            "max_z_tr",
        ] {
            names.push(m.to_string());
        }
        Ok(names)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let mine =
            serde_json::to_value(self.inner).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let base = serde_json::to_value(Params::TABLE1)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let (Some(m), Some(b)) = (mine.as_object(), base.as_object()) else {
            return Ok("Params()".into());
        };
        let mut parts = Vec::new();
        for (k, v) in m {
            if b.get(k) != Some(v) {
                parts.push(format!("{k}={}", json_to_py(py, v)?.repr()?));
            }
        }
        Ok(format!("Params({})", parts.join(", ")))
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let ctor = py.get_type::<PyParams>().getattr("from_dict")?;
        let d = slf.get().dict(py)?;
        PyTuple::new(py, [ctor, PyTuple::new(py, [d])?.into_any()])
    }
}
