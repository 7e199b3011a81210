//! The record types as numpy structured dtypes: `SAMPLE_DTYPE` (the
//! estimator's input, NaN = channel absent), `ESTIMATE_DTYPE` (byte for
//! byte the `#[repr(C)]` uhp_dyn::Estimate, the layout the daemon publishes)
//! and `TRUTH_DTYPE` (the simulator's true state).
//!
//! Records are built in Rust as rows of f64 words (bool and u32 fields
//! packed into words) and handed to numpy as one f64 buffer viewed with the
//! dtype: no copy, no unsafe.
use crate::array::{arg_opts, common_n, Arg};
use core::mem::size_of;
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use uhp_dyn::record::{Elem, Field as TableField, Value};
use uhp_dyn::{Estimate, Sample};
use uhp_sim::Truth;

/// Element type of a record field.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    F64,
    U64,
    U32,
    I32,
    U8,
    Bool,
}

impl Kind {
    fn numpy(self) -> &'static str {
        match self {
            Kind::F64 => "f8",
            Kind::U64 => "u8",
            Kind::U32 => "u4",
            Kind::I32 => "i4",
            Kind::U8 => "u1",
            Kind::Bool => "?",
        }
    }
}

/// One field: name, element type, element count (1 = scalar), byte offset.
#[derive(Clone, Copy)]
pub struct Field {
    pub name: &'static str,
    pub kind: Kind,
    pub count: usize,
    pub offset: usize,
}

/// A record layout; `itemsize` is a multiple of 8.
pub struct Layout {
    pub fields: Vec<Field>,
    pub itemsize: usize,
}

impl Layout {
    /// f64 fields packed in order, then bool fields packed in the last word(s).
    fn packed(f64s: &[(&'static str, usize)], bools: &[(&'static str, usize)]) -> Layout {
        let mut fields = Vec::new();
        let mut off = 0;
        for (name, count) in f64s {
            fields.push(Field {
                name,
                kind: Kind::F64,
                count: *count,
                offset: off,
            });
            off += 8 * count;
        }
        for (name, count) in bools {
            fields.push(Field {
                name,
                kind: Kind::Bool,
                count: *count,
                offset: off,
            });
            off += count;
        }
        Layout {
            fields,
            itemsize: off.div_ceil(8) * 8,
        }
    }

    pub fn field(&self, name: &str) -> &Field {
        self.fields
            .iter()
            .find(|f| f.name == name)
            .expect("known field")
    }

    /// The numpy dtype (native byte order, explicit offsets).
    pub fn dtype<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let np = py.import("numpy")?;
        let names = PyList::new(py, self.fields.iter().map(|f| f.name))?;
        let formats = PyList::empty(py);
        for f in &self.fields {
            let base = f.kind.numpy();
            if f.count == 1 {
                formats.append(base)?;
            } else {
                formats.append(PyTuple::new(
                    py,
                    [
                        base.into_pyobject(py)?.into_any(),
                        (f.count,).into_pyobject(py)?.into_any(),
                    ],
                )?)?;
            }
        }
        let offsets = PyList::new(py, self.fields.iter().map(|f| f.offset))?;
        let spec = PyDict::new(py);
        spec.set_item("names", names)?;
        spec.set_item("formats", formats)?;
        spec.set_item("offsets", offsets)?;
        spec.set_item("itemsize", self.itemsize)?;
        np.call_method1("dtype", (spec,))
    }
}

/// Rows of f64 words being filled, one record per row; fields are written
/// by byte offset (a field of a nested record adds its parent's offset).
pub struct Rows {
    words: usize,
    pub buf: Vec<f64>,
}

impl Rows {
    pub fn new(itemsize: usize, n: usize) -> Self {
        debug_assert!(itemsize.is_multiple_of(8));
        Rows {
            words: itemsize / 8,
            buf: vec![0.0; n * itemsize / 8],
        }
    }

    fn word(&mut self, row: usize, byte_offset: usize) -> &mut f64 {
        &mut self.buf[row * self.words + byte_offset / 8]
    }

    pub fn f64s(&mut self, row: usize, offset: usize, v: &[f64]) {
        debug_assert!(offset.is_multiple_of(8));
        let at = row * self.words + offset / 8;
        self.buf[at..at + v.len()].copy_from_slice(v);
    }

    /// Store bytes at an arbitrary byte offset, inside the row's words.
    pub fn bytes(&mut self, row: usize, offset: usize, b: &[u8]) {
        for (k, byte) in b.iter().enumerate() {
            let at = offset + k;
            let w = self.word(row, at);
            let mut bytes = w.to_ne_bytes();
            bytes[at % 8] = *byte;
            *w = f64::from_ne_bytes(bytes);
        }
    }

    /// The records as a numpy structured array of shape (n,).
    pub fn into_py<'py>(
        self,
        py: Python<'py>,
        dtype: Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        PyArray1::from_vec(py, self.buf).call_method1("view", (dtype,))
    }
}

/// Writes named fields of one layout, at a base offset.
pub struct Writer<'a> {
    pub layout: &'a Layout,
    pub base: usize,
}

impl Writer<'_> {
    fn off(&self, name: &str) -> usize {
        self.base + self.layout.field(name).offset
    }
    pub fn f64s(&self, rows: &mut Rows, row: usize, name: &str, v: &[f64]) {
        debug_assert!(
            self.layout.field(name).kind == Kind::F64 && self.layout.field(name).count == v.len()
        );
        rows.f64s(row, self.off(name), v);
    }
    pub fn bools(&self, rows: &mut Rows, row: usize, name: &str, v: &[bool]) {
        let b: Vec<u8> = v.iter().map(|x| *x as u8).collect();
        rows.bytes(row, self.off(name), &b);
    }
    pub fn u8s(&self, rows: &mut Rows, row: usize, name: &str, v: &[u8]) {
        rows.bytes(row, self.off(name), v);
    }
    pub fn u32(&self, rows: &mut Rows, row: usize, name: &str, v: u32) {
        debug_assert!(self.layout.field(name).kind == Kind::U32);
        rows.bytes(row, self.off(name), &v.to_ne_bytes());
    }
    pub fn u64(&self, rows: &mut Rows, row: usize, name: &str, v: u64) {
        debug_assert!(self.layout.field(name).kind == Kind::U64);
        rows.bytes(row, self.off(name), &v.to_ne_bytes());
    }
}

/// The estimator's input: f64 fields, NaN = channel absent.
pub fn sample_layout() -> Layout {
    Layout::packed(
        &[
            ("t", 1),
            ("q_m", 2),
            ("d_ab", 2),
            ("inclinometer", 2),
            ("tau_m", 2),
            ("f_cn", 3),
        ],
        &[],
    )
}

impl From<Elem> for Kind {
    fn from(e: Elem) -> Kind {
        match e {
            Elem::F64 => Kind::F64,
            Elem::U64 => Kind::U64,
            Elem::U32 => Kind::U32,
            Elem::I32 => Kind::I32,
        }
    }
}

impl Layout {
    /// A `#[repr(C)]` record from its field table (`layout_record!`).
    pub fn of_table(fields: &'static [TableField], itemsize: usize) -> Layout {
        Layout {
            fields: fields
                .iter()
                .map(|f| Field {
                    name: f.name,
                    kind: f.elem.into(),
                    count: f.count,
                    offset: f.offset,
                })
                .collect(),
            itemsize,
        }
    }
}

/// A field table as Python tuples `(name, offset, type, count, unit)`
/// (`type`: "float64", "uint64", "uint32" or "int32", a numpy type name).
pub fn table_to_py(
    fields: &[TableField],
) -> Vec<(&'static str, usize, &'static str, usize, &'static str)> {
    fields
        .iter()
        .map(|f| (f.name, f.offset, f.elem.c_name(), f.count, f.unit))
        .collect()
}

/// Write one `layout_record!` record (its table and `values()`) at byte
/// offset `base` of a row: no lookup by name, no allocation.
pub fn write_record(
    rows: &mut Rows,
    row: usize,
    base: usize,
    fields: &[TableField],
    values: &[Value<'_>],
) {
    for (f, v) in fields.iter().zip(values) {
        let at = base + f.offset;
        match *v {
            Value::F64(x) => rows.f64s(row, at, x),
            Value::U64(x) => {
                (0..x.len()).for_each(|k| rows.bytes(row, at + 8 * k, &x[k].to_ne_bytes()))
            }
            Value::U32(x) => {
                (0..x.len()).for_each(|k| rows.bytes(row, at + 4 * k, &x[k].to_ne_bytes()))
            }
            Value::I32(x) => {
                (0..x.len()).for_each(|k| rows.bytes(row, at + 4 * k, &x[k].to_ne_bytes()))
            }
        }
    }
}

/// Write one Estimate at byte offset `base` (a multiple of 8) of a row.
pub fn write_estimate(rows: &mut Rows, row: usize, base: usize, e: &Estimate) {
    write_record(rows, row, base, &Estimate::FIELDS, &e.values());
}

/// `Estimate` exactly as laid out by rustc (`#[repr(C)]`), from its table.
pub fn estimate_layout() -> Layout {
    Layout::of_table(&Estimate::FIELDS, size_of::<Estimate>())
}

pub fn estimates_to_py<'py>(py: Python<'py>, es: &[Estimate]) -> PyResult<Bound<'py, PyAny>> {
    estimate_rows(es.len(), es.iter().copied()).into_py(py, estimate_layout().dtype(py)?)
}

/// Rows of ESTIMATE_DTYPE filled as the estimates come (e.g. from a loop
/// with the GIL released): no intermediate `Vec<Estimate>`.
pub fn estimate_rows(n: usize, es: impl Iterator<Item = Estimate>) -> Rows {
    let mut rows = Rows::new(size_of::<Estimate>(), n);
    for (i, e) in es.take(n).enumerate() {
        write_estimate(&mut rows, i, 0, &e);
    }
    rows
}

pub fn samples_to_py<'py>(py: Python<'py>, ss: &[Sample]) -> PyResult<Bound<'py, PyAny>> {
    let layout = sample_layout();
    let mut rows = Rows::new(layout.itemsize, ss.len());
    let w = Writer {
        layout: &layout,
        base: 0,
    };
    const N: f64 = f64::NAN;
    for (i, s) in ss.iter().enumerate() {
        w.f64s(&mut rows, i, "t", &[s.t]);
        w.f64s(&mut rows, i, "q_m", &s.q_m);
        w.f64s(&mut rows, i, "d_ab", &s.d_ab);
        w.f64s(
            &mut rows,
            i,
            "inclinometer",
            &s.inclinometer.unwrap_or([N; 2]),
        );
        w.f64s(&mut rows, i, "tau_m", &s.tau_m.unwrap_or([N; 2]));
        w.f64s(&mut rows, i, "f_cn", &s.f_cn.unwrap_or([N; 3]));
    }
    rows.into_py(py, layout.dtype(py)?)
}

pub fn truth_layout() -> Layout {
    Layout::packed(
        &[
            ("t", 1),
            ("q_m", 2),
            ("qd_m", 2),
            ("qdd_m", 2),
            ("q_m_ref", 2),
            ("tau_m", 2),
            ("q", 2),
            ("qd", 2),
            ("qdd", 2),
            ("x_tr", 3),
            ("x_cn", 3),
            ("x_cn_dot", 3),
            ("elongation", 4),
            ("tension", 4),
            ("f_tr", 3),
            ("tau_s", 2),
            ("f_cn", 3),
            ("f_cn_observable", 3),
            ("tau_c", 2),
        ],
        &[("slack", 4), ("end_stop", 1)],
    )
}

pub fn truths_to_py<'py>(py: Python<'py>, ts: &[Truth]) -> PyResult<Bound<'py, PyAny>> {
    let layout = truth_layout();
    let mut rows = Rows::new(layout.itemsize, ts.len());
    let w = Writer {
        layout: &layout,
        base: 0,
    };
    for (i, t) in ts.iter().enumerate() {
        // Destructured so that a new Truth field is a compile error here.
        let Truth {
            t: time,
            q_m,
            qd_m,
            qdd_m,
            q_m_ref,
            tau_m,
            q,
            qd,
            qdd,
            x_tr,
            x_cn,
            x_cn_dot,
            elongation,
            tension,
            slack,
            f_tr,
            tau_s,
            f_cn,
            f_cn_observable,
            tau_c,
            end_stop,
        } = *t;
        w.f64s(&mut rows, i, "t", &[time]);
        w.f64s(&mut rows, i, "q_m", &q_m);
        w.f64s(&mut rows, i, "qd_m", &qd_m);
        w.f64s(&mut rows, i, "qdd_m", &qdd_m);
        w.f64s(&mut rows, i, "q_m_ref", &q_m_ref);
        w.f64s(&mut rows, i, "tau_m", &tau_m);
        w.f64s(&mut rows, i, "q", &q);
        w.f64s(&mut rows, i, "qd", &qd);
        w.f64s(&mut rows, i, "qdd", &qdd);
        w.f64s(&mut rows, i, "x_tr", &x_tr);
        w.f64s(&mut rows, i, "x_cn", &x_cn);
        w.f64s(&mut rows, i, "x_cn_dot", &x_cn_dot);
        w.f64s(&mut rows, i, "elongation", &elongation);
        w.f64s(&mut rows, i, "tension", &tension);
        w.f64s(&mut rows, i, "f_tr", &f_tr);
        w.f64s(&mut rows, i, "tau_s", &tau_s);
        w.f64s(&mut rows, i, "f_cn", &f_cn);
        w.f64s(&mut rows, i, "f_cn_observable", &f_cn_observable);
        w.f64s(&mut rows, i, "tau_c", &tau_c);
        w.bools(&mut rows, i, "slack", &slack);
        w.bools(&mut rows, i, "end_stop", &[end_stop]);
    }
    rows.into_py(py, layout.dtype(py)?)
}

/// The field names of a record-like object: a structured array or record
/// (`dtype.names`) or a mapping (`keys()`).
fn field_names(obj: &Bound<'_, PyAny>) -> PyResult<Vec<String>> {
    if let Ok(dt) = obj.getattr("dtype") {
        let names = dt.getattr("names")?;
        if names.is_none() {
            return Err(PyValueError::new_err(
                "samples: a numpy array must be a structured array with the fields of uhp.SAMPLE_DTYPE",
            ));
        }
        return names.extract();
    }
    if obj.hasattr("keys")? {
        return obj
            .call_method0("keys")?
            .try_iter()?
            .map(|k| k?.extract())
            .collect();
    }
    Err(PyValueError::new_err(
        "samples: expected a dict of arrays, a record or a structured array of uhp.SAMPLE_DTYPE",
    ))
}

/// Samples from a dict (of one sample's values or of N-sample arrays), a
/// record or a structured array. t, q_m and d_ab are required; the
/// optional channels may be missing, None or NaN (absent). Returns the
/// batch size (None for one sample) and the samples.
pub fn samples_from_py(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
) -> PyResult<(Option<usize>, Vec<Sample>)> {
    let names = field_names(obj)?;
    let known = ["t", "q_m", "d_ab", "inclinometer", "tau_m", "f_cn"];
    if let Some(u) = names.iter().find(|n| !known.contains(&n.as_str())) {
        return Err(PyValueError::new_err(format!(
            "samples: unknown field `{u}` (expected {})",
            known.join(", ")
        )));
    }
    let get = |name: &str, width: usize, required: bool| -> PyResult<Option<Arg>> {
        if !names.iter().any(|n| n == name) {
            if required {
                return Err(PyValueError::new_err(format!(
                    "samples: missing field `{name}`"
                )));
            }
            return Ok(None);
        }
        let v = obj.get_item(name)?;
        if v.is_none() && !required {
            return Ok(None);
        }
        let tail: &[usize] = if width == 1 {
            &[]
        } else {
            std::slice::from_ref(&width)
        };
        Ok(Some(arg_opts(py, &v, name, tail, true)?))
    };
    let t = get("t", 1, true)?.expect("required");
    let q_m = get("q_m", 2, true)?.expect("required");
    let d_ab = get("d_ab", 2, true)?.expect("required");
    let inc = get("inclinometer", 2, false)?;
    let tau = get("tau_m", 2, false)?;
    let f = get("f_cn", 3, false)?;
    let mut named: Vec<(&str, &Arg)> = vec![("t", &t), ("q_m", &q_m), ("d_ab", &d_ab)];
    for (name, a) in [("inclinometer", &inc), ("tau_m", &tau), ("f_cn", &f)] {
        if let Some(a) = a {
            named.push((name, a));
        }
    }
    let n = common_n(&named)?;
    if n.is_some() && t.n().is_none() {
        return Err(PyValueError::new_err(
            "samples: `t` must have one time per sample",
        ));
    }
    // No allocation per sample: each channel row is copied into the Sample.
    let samples = (0..n.unwrap_or(1))
        .map(|i| Sample {
            t: t.row(i)[0],
            q_m: q_m.a::<2>(i),
            d_ab: d_ab.a::<2>(i),
            inclinometer: inc.as_ref().map(|a| a.a::<2>(i)),
            tau_m: tau.as_ref().map(|a| a.a::<2>(i)),
            f_cn: f.as_ref().map(|a| a.a::<3>(i)),
        })
        .collect();
    Ok((n, samples))
}
