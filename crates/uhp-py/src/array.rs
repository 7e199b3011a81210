//! Input checking and the batch loop shared by every model function.
//!
//! An argument is one sample (shape `tail`, e.g. `(3,)` for x_Tr or `(3, 2)`
//! for J_Cn) or N samples (shape `(N, *tail)`). Inputs are copied into owned
//! buffers so that the loop over N runs with the GIL released; a single
//! sample broadcasts against a batch.
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;

/// One checked argument, owned (no reference into Python memory).
pub struct Arg {
    data: Vec<f64>,
    width: usize,
    /// Number of samples; None for a single sample.
    n: Option<usize>,
}

impl Arg {
    /// Row i, or the single sample for every i.
    #[inline]
    pub fn row(&self, i: usize) -> &[f64] {
        match self.n {
            Some(_) => &self.data[i * self.width..(i + 1) * self.width],
            None => &self.data,
        }
    }
    #[inline]
    pub fn v2(&self, i: usize) -> nalgebra::Vector2<f64> {
        let r = self.row(i);
        nalgebra::Vector2::new(r[0], r[1])
    }
    #[inline]
    pub fn v3(&self, i: usize) -> nalgebra::Vector3<f64> {
        let r = self.row(i);
        nalgebra::Vector3::new(r[0], r[1], r[2])
    }
    #[inline]
    pub fn a<const K: usize>(&self, i: usize) -> [f64; K] {
        let mut out = [0.0; K];
        out.copy_from_slice(self.row(i));
        out
    }
    /// A 3x2 matrix from its row-major (3, 2) numpy layout.
    #[inline]
    pub fn m32(&self, i: usize) -> nalgebra::Matrix3x2<f64> {
        nalgebra::Matrix3x2::from_row_slice(self.row(i))
    }
    pub fn n(&self) -> Option<usize> {
        self.n
    }
}

fn shape_str(s: &[usize]) -> String {
    let inner: Vec<String> = s.iter().map(|d| d.to_string()).collect();
    if s.len() == 1 {
        format!("({},)", inner[0])
    } else {
        format!("({})", inner.join(", "))
    }
}

/// Convert `obj` to float64 without loss: float and integer arrays, Python
/// numbers and nested lists are accepted, anything else is a ValueError.
pub fn as_f64_array<'py>(
    py: Python<'py>,
    obj: &Bound<'py, PyAny>,
    name: &str,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        return Ok(a.clone());
    }
    let np = py.import("numpy")?;
    let arr = np.call_method1("asarray", (obj,)).map_err(|e| {
        PyValueError::new_err(format!(
            "`{name}`: not convertible to an array of numbers ({e})"
        ))
    })?;
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "f" | "i" | "u") {
        let dt = arr.getattr("dtype")?.str()?.to_string();
        return Err(PyValueError::new_err(format!(
            "`{name}`: expected real numbers (a float or integer dtype), got dtype {dt}"
        )));
    }
    let f = arr.call_method1("astype", (np.getattr("float64")?,))?;
    Ok(f.cast_into::<PyArrayDyn<f64>>()?)
}

/// Check one argument's shape and values (finite) and copy it out.
pub fn arg(py: Python<'_>, obj: &Bound<'_, PyAny>, name: &str, tail: &[usize]) -> PyResult<Arg> {
    arg_opts(py, obj, name, tail, false)
}

/// As [`arg`]; with `allow_nan` NaN passes (a sensor channel that is absent).
/// Infinities never pass.
pub fn arg_opts(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    name: &str,
    tail: &[usize],
    allow_nan: bool,
) -> PyResult<Arg> {
    let a = as_f64_array(py, obj, name)?;
    let shape = a.shape().to_vec();
    let n = if shape == tail {
        None
    } else if shape.len() == tail.len() + 1 && shape[1..] == *tail {
        Some(shape[0])
    } else {
        let mut batch = vec![0];
        batch.extend_from_slice(tail);
        let b = shape_str(&batch).replacen('0', "N", 1);
        return Err(PyValueError::new_err(format!(
            "`{name}`: expected shape {} or {b}, got {}",
            shape_str(tail),
            shape_str(&shape)
        )));
    };
    let ro = a.readonly();
    // as_slice() also accepts Fortran order, whose memory order is not the
    // logical one: only a C-contiguous array is copied as a slice.
    let data: Vec<f64> = match ro.as_slice() {
        Ok(s) if a.is_c_contiguous() => s.to_vec(),
        _ => ro.as_array().iter().copied().collect(),
    };
    if let Some(k) = data
        .iter()
        .position(|v| !(v.is_finite() || allow_nan && v.is_nan()))
    {
        let width: usize = tail.iter().product::<usize>().max(1);
        let what = if data[k].is_nan() {
            "NaN"
        } else {
            "an infinite value"
        };
        return Err(PyValueError::new_err(match n {
            Some(_) => format!("`{name}`: sample {} contains {what}", k / width),
            None => format!("`{name}`: contains {what}"),
        }));
    }
    Ok(Arg {
        data,
        width: tail.iter().product::<usize>().max(1),
        n,
    })
}

/// The common batch size of the arguments: None if every one is a single
/// sample, a ValueError if two batches differ in length.
pub fn common_n(args: &[(&str, &Arg)]) -> PyResult<Option<usize>> {
    let mut n: Option<(usize, &str)> = None;
    for (name, a) in args {
        if let Some(m) = a.n() {
            match n {
                Some((k, other)) if k != m => {
                    return Err(PyValueError::new_err(format!(
                        "`{other}` has {k} samples but `{name}` has {m}"
                    )))
                }
                None => n = Some((m, name)),
                _ => {}
            }
        }
    }
    Ok(n.map(|(k, _)| k))
}

/// One output buffer: N rows of the per-sample shape `tail`.
pub struct Out {
    pub tail: &'static [usize],
    pub data: Vec<f64>,
}

impl Out {
    pub fn width(&self) -> usize {
        self.tail.iter().product::<usize>().max(1)
    }
}

/// Run `f(i, outputs)` for every sample with the GIL released. `f` writes
/// each output's row and returns whether the sample is valid; the rows of an
/// invalid sample are NaN.
pub fn run_batch<const NO: usize, F>(
    py: Python<'_>,
    n: Option<usize>,
    tails: [&'static [usize]; NO],
    f: F,
) -> ([Out; NO], Vec<bool>)
where
    F: Fn(usize, &mut [&mut [f64]; NO]) -> bool + Send + Sync,
{
    let count = n.unwrap_or(1);
    py.detach(move || {
        let mut outs: [Out; NO] = core::array::from_fn(|j| {
            let w = tails[j].iter().product::<usize>().max(1);
            Out {
                tail: tails[j],
                data: vec![f64::NAN; count * w],
            }
        });
        let widths: [usize; NO] = core::array::from_fn(|j| outs[j].width());
        let mut ok = vec![false; count];
        for (i, ok_i) in ok.iter_mut().enumerate() {
            let mut rows: [&mut [f64]; NO] = {
                let mut it = outs.iter_mut().zip(widths.iter());
                core::array::from_fn(|_| {
                    let (o, w) = it.next().expect("one row per output");
                    &mut o.data[i * w..(i + 1) * w]
                })
            };
            *ok_i = f(i, &mut rows);
            if !*ok_i {
                for r in rows.iter_mut() {
                    r.fill(f64::NAN);
                }
            }
        }
        (outs, ok)
    })
}

/// Numpy array for an output: shape `tail` for a single sample, `(N, *tail)`
/// for a batch; a scalar output of a single sample is a Python float.
pub fn out_to_py<'py>(py: Python<'py>, n: Option<usize>, o: Out) -> PyResult<Bound<'py, PyAny>> {
    if n.is_none() && o.tail.is_empty() {
        return Ok(o.data[0].into_pyobject(py)?.into_any());
    }
    let mut shape: Vec<usize> = Vec::with_capacity(o.tail.len() + 1);
    if let Some(k) = n {
        shape.push(k);
    }
    shape.extend_from_slice(o.tail);
    let flat = PyArray1::from_vec(py, o.data);
    Ok(flat.reshape(shape)?.into_any())
}

/// A boolean mask: a Python bool for a single sample, a bool array for a batch.
pub fn mask_to_py<'py>(
    py: Python<'py>,
    n: Option<usize>,
    ok: Vec<bool>,
) -> PyResult<Bound<'py, PyAny>> {
    match n {
        None => Ok(pyo3::types::PyBool::new(py, ok[0]).to_owned().into_any()),
        Some(_) => Ok(PyArray1::from_vec(py, ok).into_any()),
    }
}

/// Boolean output of shape tail (e.g. the four slack flags).
pub fn bools_to_py<'py>(
    py: Python<'py>,
    n: Option<usize>,
    tail: &[usize],
    data: Vec<bool>,
) -> PyResult<Bound<'py, PyAny>> {
    if n.is_none() && tail.is_empty() {
        return Ok(pyo3::types::PyBool::new(py, data[0]).to_owned().into_any());
    }
    let mut shape: Vec<usize> = Vec::new();
    if let Some(k) = n {
        shape.push(k);
    }
    shape.extend_from_slice(tail);
    Ok(PyArray1::from_vec(py, data).reshape(shape)?.into_any())
}

/// `(out_0, ..., out_k)` as a tuple, or the single output alone.
pub fn outs_to_py<'py, const NO: usize>(
    py: Python<'py>,
    n: Option<usize>,
    outs: [Out; NO],
    ok: Option<Vec<bool>>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut items: Vec<Bound<'py, PyAny>> = Vec::with_capacity(NO + 1);
    for o in outs {
        items.push(out_to_py(py, n, o)?);
    }
    if let Some(ok) = ok {
        items.push(mask_to_py(py, n, ok)?);
    }
    if items.len() == 1 {
        Ok(items.pop().expect("one item"))
    } else {
        Ok(PyTuple::new(py, items)?.into_any())
    }
}

/// A 2-tuple `(a, b)`.
pub fn pair<'py>(
    py: Python<'py>,
    a: Bound<'py, PyAny>,
    b: Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyTuple::new(py, [a, b])?.into_any())
}
