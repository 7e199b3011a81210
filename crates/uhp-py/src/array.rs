//! Input checking and the batch loop shared by every model function.
//!
//! An argument is one sample (shape `tail`, e.g. `(3,)` for x_Tr or `(3, 2)`
//! for J_Cn) or N samples (shape `(N, *tail)`). Inputs are copied into owned
//! buffers ([`Arg`]) so that the loop over N runs with the GIL released, or
//! read in place by it ([`InPlace`]); a single sample broadcasts against a
//! batch.
use numpy::ndarray::{ArrayViewD, IxDyn};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicUsize, Ordering};

/// One checked argument, owned (no reference into Python memory).
pub struct Arg {
    data: Vec<f64>,
    width: usize,
    /// Elements from one sample to the next: `width`, or 0 for a single
    /// sample (it then serves every i, without a branch per access).
    stride: usize,
    /// Number of samples; None for a single sample.
    n: Option<usize>,
}

impl Arg {
    /// Row i, or the single sample for every i.
    #[inline]
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.stride..i * self.stride + self.width]
    }
    /// Row i of an argument `K` wide (checked when the argument was made).
    #[inline]
    pub fn a<const K: usize>(&self, i: usize) -> [f64; K] {
        debug_assert_eq!(self.width, K, "row width");
        let r: &[f64; K] = self.data[i * self.stride..]
            .first_chunk()
            .expect("row inside the data");
        *r
    }
    #[inline]
    pub fn v2(&self, i: usize) -> nalgebra::Vector2<f64> {
        nalgebra::Vector2::from(self.a::<2>(i))
    }
    #[inline]
    pub fn v3(&self, i: usize) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::from(self.a::<3>(i))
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

/// The batch size of an array of shape `shape` for per-sample shape `tail`:
/// None for one sample, N for `(N, *tail)`, else a ValueError.
fn batch_len(shape: &[usize], tail: &[usize], name: &str) -> PyResult<Option<usize>> {
    if shape == tail {
        Ok(None)
    } else if shape.len() == tail.len() + 1 && shape[1..] == *tail {
        Ok(Some(shape[0]))
    } else {
        let mut batch = vec![0];
        batch.extend_from_slice(tail);
        let b = shape_str(&batch).replacen('0', "N", 1);
        Err(PyValueError::new_err(format!(
            "`{name}`: expected shape {} or {b}, got {}",
            shape_str(tail),
            shape_str(shape)
        )))
    }
}

/// The ValueError for the non-finite `value` of argument `name` in `sample`
/// (no sample index for a single sample).
fn not_finite(name: &str, n: Option<usize>, sample: usize, value: f64) -> PyErr {
    let what = if value.is_nan() {
        "NaN"
    } else {
        "an infinite value"
    };
    PyValueError::new_err(match n {
        Some(_) => format!("`{name}`: sample {sample} contains {what}"),
        None => format!("`{name}`: contains {what}"),
    })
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

/// The array's elements in C order, copied out. One- and two-dimensional
/// arrays of any strides are read here, by their byte strides (columns of
/// an (N, 8) array, reversed or Fortran order, fields of a structured
/// array, even unaligned): numpy's `ascontiguousarray` copied a strided
/// one with a memcpy per row, 30 ns per sample for the core's four inputs,
/// and an ndarray view would misread strides that are not a multiple of 8.
/// Other strided layouts go through numpy's copy.
fn gather(py: Python<'_>, a: &Bound<'_, PyArrayDyn<f64>>) -> PyResult<Vec<f64>> {
    let ro = a.readonly();
    let aligned = (a.data() as usize).is_multiple_of(align_of::<f64>());
    if a.is_c_contiguous() && aligned {
        return Ok(ro.as_slice()?.to_vec());
    }
    let (shape, st) = (a.shape(), a.strides());
    if matches!(shape.len(), 1 | 2) {
        let (rows, cols) = (shape[0], shape.get(1).copied().unwrap_or(1));
        let (s0, s1) = (st[0], st.get(1).copied().unwrap_or(0));
        let base = a.data() as *const u8;
        let mut d = vec![0.0; rows * cols];
        for (i, row) in d.chunks_exact_mut(cols.max(1)).enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                // SAFETY: (i, j) is inside the shape, so this byte offset is
                // an element of the array, which `ro` keeps borrowed.
                *x = unsafe {
                    base.offset(i as isize * s0 + j as isize * s1)
                        .cast::<f64>()
                        .read_unaligned()
                };
            }
        }
        return Ok(d);
    }
    let c = py
        .import("numpy")?
        .call_method1("ascontiguousarray", (a,))?
        .cast_into::<PyArrayDyn<f64>>()?;
    let v = c.readonly().as_slice()?.to_vec();
    Ok(v)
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
    let n = batch_len(a.shape(), tail, name)?;
    let data = gather(py, &a)?;
    let width = width(tail);
    // One pass without an early exit (it vectorises), then the position.
    let bad = |v: &f64| !(v.is_finite() || allow_nan && v.is_nan());
    let any_bad = data.iter().fold(false, |b, v| b | bad(v));
    if let Some(k) = any_bad.then(|| data.iter().position(bad)).flatten() {
        return Err(not_finite(name, n, k / width, data[k]));
    }
    Ok(Arg {
        data,
        width,
        stride: if n.is_some() { width } else { 0 },
        n,
    })
}

/// A batch argument read in place by the batch threads, without a copy:
/// rows of `W` numbers at byte strides. For arguments that are large next to
/// the work per sample: copying the core's four strided inputs first was a
/// serial 95 us of a batch of 8,192 samples. As in numpy's own functions
/// that release the GIL, the arrays must not be changed from another thread
/// during the call.
pub struct InPlace<'py, const W: usize> {
    /// The readonly borrow (and, if the array had to be converted or was
    /// unaligned, the copy) that `base` points into.
    _keep: (PyReadonlyArrayDyn<'py, f64>, Option<Vec<f64>>),
    pub rows: InRows<W>,
}

/// The pointer, strides and length of an [`InPlace`] argument; the part
/// the batch threads get.
#[derive(Clone, Copy)]
pub struct InRows<const W: usize> {
    base: *const f64,
    /// Byte strides between samples (0 for a single sample) and elements.
    s0: isize,
    s1: isize,
    n: Option<usize>,
}

// SAFETY: `base` is only read, within the array (or copy) that the
// `InPlace` keeps alive for the whole call, and the caller must not change
// the array meanwhile (see InPlace).
unsafe impl<const W: usize> Send for InRows<W> {}
unsafe impl<const W: usize> Sync for InRows<W> {}

impl<const W: usize> InRows<W> {
    /// Sample i (every i for a single sample); i < n.
    #[inline(always)]
    pub fn at(&self, i: usize) -> [f64; W] {
        let b = self.base.cast::<u8>();
        // SAFETY: i is a sample of the array and j < W an element of its
        // row, so the offset is an aligned f64 of the array (checked when
        // made).
        core::array::from_fn(|j| unsafe {
            b.offset(i as isize * self.s0 + j as isize * self.s1)
                .cast::<f64>()
                .read()
        })
    }
    pub fn n(&self) -> Option<usize> {
        self.n
    }
}

impl<'py, const W: usize> InPlace<'py, W> {
    /// The argument `name` of shape (W,) or (N, W), any float or integer
    /// dtype and layout. Its values are not checked here: the kernel checks
    /// the samples it reads (see [`first_bad`]).
    pub fn new(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Self> {
        let a = as_f64_array(py, obj, name)?;
        let n = batch_len(a.shape(), &[W], name)?;
        let st = a.strides().to_vec();
        let aligned = (a.data() as usize).is_multiple_of(align_of::<f64>())
            && st.iter().all(|s| s % size_of::<f64>() as isize == 0);
        let ro = a.readonly();
        if aligned {
            let (s0, s1) = match n {
                None => (0, st[0]),
                Some(_) => (st[0], st[1]),
            };
            let rows = InRows {
                base: a.data() as *const f64,
                s0,
                s1,
                n,
            };
            return Ok(InPlace {
                _keep: (ro, None),
                rows,
            });
        }
        // Unaligned: a copy (rare: a field of a packed record).
        let v = gather(py, &a)?;
        let rows = InRows {
            base: v.as_ptr(),
            s0: if n.is_some() {
                (W * size_of::<f64>()) as isize
            } else {
                0
            },
            s1: size_of::<f64>() as isize,
            n,
        };
        Ok(InPlace {
            _keep: (ro, Some(v)),
            rows,
        })
    }
}

/// The first non-finite number of the arguments (NaN or infinity), in
/// argument order, as the ValueError that [`arg`] would raise; `first[k]` is
/// the first sample of argument k that a kernel found bad (usize::MAX: none).
pub fn first_bad<const W: usize>(args: &[(&str, &InRows<W>)], first: &[usize]) -> PyResult<()> {
    for ((name, rows), &i) in args.iter().zip(first) {
        if i == usize::MAX {
            continue;
        }
        // The kernel saw a NaN or an infinity in this row; a NaN is named first.
        let nan = rows.at(i).iter().any(|v| v.is_nan());
        let v = if nan { f64::NAN } else { f64::INFINITY };
        return Err(not_finite(name, rows.n(), i, v));
    }
    Ok(())
}

/// The common batch size of the arguments: None if every one is a single
/// sample, a ValueError if two batches differ in length.
pub fn common_n(args: &[(&str, &Arg)]) -> PyResult<Option<usize>> {
    let ns: Vec<(&str, Option<usize>)> = args.iter().map(|(k, a)| (*k, a.n())).collect();
    common_len(&ns)
}

/// [`common_n`] from each argument's batch size.
pub fn common_len(args: &[(&str, Option<usize>)]) -> PyResult<Option<usize>> {
    let mut n: Option<(usize, &str)> = None;
    for (name, m) in args {
        if let Some(m) = *m {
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

/// The outputs of one batch in one allocation, output after output (each
/// N rows of its per-sample shape). One buffer, not one per output: the
/// allocator keeps a freed block of this size for the next call, where
/// separate buffers went back to the kernel and every call page-faulted
/// all its outputs in again (a quarter of the time of `dynamics_terms`).
pub struct Outs<const NO: usize> {
    pub tails: [&'static [usize]; NO],
    starts: [usize; NO],
    count: usize,
    data: Vec<f64>,
}

fn width(tail: &[usize]) -> usize {
    tail.iter().product::<usize>().max(1)
}

impl<const NO: usize> Outs<NO> {
    /// Buffers for `count` samples, allocated but not yet initialised: the
    /// threads of [`run_ranges`] write their own parts (zeroing 3 MB on the
    /// calling thread first was a serial 5 % of a batch).
    fn uninit(tails: [&'static [usize]; NO], count: usize) -> Self {
        let mut at = 0;
        let starts = tails.map(|t| {
            let s = at;
            at += count * width(t);
            s
        });
        Outs {
            tails,
            starts,
            count,
            data: Vec::with_capacity(at),
        }
    }

    /// Output `j`'s N rows, flat.
    pub fn get(&self, j: usize) -> &[f64] {
        let s = self.starts[j];
        &self.data[s..s + self.count * width(self.tails[j])]
    }

    /// Every output as numpy: shape `tail` for a single sample, `(N, *tail)`
    /// for a batch (views of one array); a scalar output of a single sample
    /// is a Python float; the outputs listed in `bools` (0/1) become bool arrays.
    pub fn into_py<'py>(
        self,
        py: Python<'py>,
        n: Option<usize>,
        bools: &[usize],
    ) -> PyResult<Vec<Bound<'py, PyAny>>> {
        let shape =
            |tail: &[usize]| -> Vec<usize> { n.into_iter().chain(tail.iter().copied()).collect() };
        let mut items: Vec<Option<Bound<'py, PyAny>>> = (0..NO).map(|_| None).collect();
        for &j in bools {
            let b: Vec<bool> = self.get(j).iter().map(|x| *x == 1.0).collect();
            items[j] = Some(bools_to_py(py, n, self.tails[j], b)?);
        }
        if n.is_none() {
            for (j, item) in items.iter_mut().enumerate() {
                if item.is_none() && self.tails[j].is_empty() {
                    *item = Some(self.get(j)[0].into_pyobject(py)?.into_any());
                }
            }
        }
        let (tails, starts) = (self.tails, self.starts);
        let base = PyArray1::from_vec(py, self.data);
        let data = base.data() as *const f64;
        let mut out = Vec::with_capacity(NO);
        for (j, item) in items.into_iter().enumerate() {
            out.push(match item {
                Some(v) => v,
                None => {
                    // A view made by numpy's C API, not by slicing and
                    // reshaping from Python (two calls per output, 50 us
                    // per call of `contact_force_estimate`).
                    // SAFETY: output j's rows are elements starts[j] ..
                    // starts[j] + count * width of `base`'s buffer, in C
                    // order for this shape, and the view holds `base`.
                    unsafe {
                        let v = ArrayViewD::from_shape_ptr(
                            IxDyn(&shape(tails[j])),
                            data.add(starts[j]),
                        );
                        PyArrayDyn::borrow_from_array(&v, base.clone().into_any()).into_any()
                    }
                }
            });
        }
        Ok(out)
    }
}

/// Outputs computed outside `run_batch` (one output, `count` rows).
pub fn single_output(tail: &'static [usize], count: usize, data: Vec<f64>) -> Outs<1> {
    debug_assert_eq!(data.len(), count * width(tail));
    Outs {
        tails: [tail],
        starts: [0],
        count,
        data,
    }
}

/// Worker threads of the batch loops: `UHP_NUM_THREADS` at import, else
/// the machine's parallelism; `uhp.set_num_threads` changes it.
static THREADS: AtomicUsize = AtomicUsize::new(0);

pub fn num_threads() -> usize {
    match THREADS.load(Ordering::Relaxed) {
        0 => {
            let n = std::env::var("UHP_NUM_THREADS")
                .ok()
                .and_then(|v| v.trim().parse::<usize>().ok())
                .filter(|n| *n > 0)
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            THREADS.store(n, Ordering::Relaxed);
            n
        }
        n => n,
    }
}

/// Set the number of threads the batch functions use (>= 1); returns the
/// previous number.
#[pyfunction]
pub fn set_num_threads(n: usize) -> PyResult<usize> {
    if n == 0 {
        return Err(PyValueError::new_err(
            "set_num_threads: n must be at least 1",
        ));
    }
    let old = num_threads();
    THREADS.store(n, Ordering::Relaxed);
    Ok(old)
}

/// The number of threads the batch functions use.
#[pyfunction]
pub fn get_num_threads() -> usize {
    num_threads()
}

/// Below this many samples per thread a batch runs on the calling thread
/// alone (handing ranges to the pool and waiting for them costs tens of us).
const MIN_PER_THREAD: usize = 2048;

/// Ranges per thread of a batch split over threads.
const RANGES_PER_THREAD: usize = 4;

/// Run `f(i, outputs)` for every sample with the GIL released, the samples
/// split into contiguous ranges over [`num_threads`] threads. `f` writes each
/// output's row and returns whether the sample is valid; the rows of an
/// invalid sample are NaN (set by [`run_ranges`]).
pub fn run_batch<const NO: usize, F>(
    py: Python<'_>,
    n: Option<usize>,
    tails: [&'static [usize]; NO],
    f: F,
) -> (Outs<NO>, Vec<bool>)
where
    F: Fn(usize, &mut [&mut [f64]; NO]) -> bool + Send + Sync,
{
    let widths: [usize; NO] = tails.map(width);
    let kernel = |start: usize, mine: &mut [&mut [MaybeUninit<f64>]; NO], ok_mine: &mut [bool]| {
        let mut mine = mine.each_mut().map(|m| {
            m.fill(MaybeUninit::new(0.0));
            // SAFETY: every element was just initialised, and
            // MaybeUninit<f64> has the layout of f64.
            unsafe { &mut *(&mut **m as *mut [MaybeUninit<f64>] as *mut [f64]) }
        });
        for (k, ok_i) in ok_mine.iter_mut().enumerate() {
            *ok_i = f(start + k, &mut rows_at(&mut mine, &widths, k));
        }
    };
    // SAFETY: the kernel initialises every element of its range (zeros,
    // then f's rows).
    unsafe { run_ranges(py, n, tails, kernel) }
}

/// Row `k` of every output of a range (`widths` from the outputs' tails).
fn rows_at<'a, T, const NO: usize>(
    outputs: &'a mut [&mut [T]; NO],
    widths: &[usize; NO],
    k: usize,
) -> [&'a mut [T]; NO] {
    let mut it = outputs.iter_mut().zip(widths.iter());
    core::array::from_fn(|_| {
        let (o, w) = it.next().expect("one row per output");
        &mut o[k * w..(k + 1) * w]
    })
}

/// The threads of the batch loops, kept between calls: starting a thread
/// per call cost 30-50 us, a fifth of a batch of 8,192 core samples. The
/// pool has `num_threads() - 1` threads; the calling thread takes ranges
/// too. Rebuilt when the number of threads changes, and in a child process
/// after `fork` (os.fork, multiprocessing): the child has the pool's memory
/// but none of its threads, so a job sent there would never run.
fn pool(threads: usize) -> Option<std::sync::Arc<rayon::ThreadPool>> {
    type Pool = (u32, usize, std::sync::Arc<rayon::ThreadPool>);
    static POOL: std::sync::Mutex<Option<Pool>> = std::sync::Mutex::new(None);
    let pid = std::process::id();
    let mut guard = POOL.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((owner, k, p)) = &*guard {
        if *owner == pid && *k == threads {
            return Some(p.clone());
        }
    }
    if let Some((owner, _, p)) = guard.take() {
        if owner != pid {
            // Dropping the parent's pool in the child would signal threads
            // that do not exist here: leave it.
            core::mem::forget(p);
        }
    }
    let p = rayon::ThreadPoolBuilder::new()
        .num_threads(threads - 1)
        .thread_name(|i| format!("uhp-batch-{i}"))
        .build()
        .ok()?;
    let p = std::sync::Arc::new(p);
    *guard = Some((pid, threads, p.clone()));
    Some(p)
}

/// Run `f(start, outputs, ok)` over contiguous ranges of the samples with the
/// GIL released, on [`num_threads`] threads: `outputs[j]` holds
/// output `j`'s rows of samples `start..start + ok.len()`, not yet
/// initialised; `f` fills `ok` and the rows of the samples it marks valid,
/// and the rows of every sample it marks invalid become NaN here. For
/// kernels that take several samples at once; [`run_batch`] is the
/// per-sample form.
///
/// # Safety
/// `f` must initialise, for every sample it marks valid, its row in every
/// output (the outputs are read as f64 afterwards).
pub unsafe fn run_ranges<const NO: usize, F>(
    py: Python<'_>,
    n: Option<usize>,
    tails: [&'static [usize]; NO],
    f: F,
) -> (Outs<NO>, Vec<bool>)
where
    F: Fn(usize, &mut [&mut [MaybeUninit<f64>]; NO], &mut [bool]) + Send + Sync,
{
    let count = n.unwrap_or(1);
    let threads = num_threads().min(count / MIN_PER_THREAD).max(1);
    py.detach(move || {
        let mut outs = Outs::uninit(tails, count);
        let widths: [usize; NO] = tails.map(width);
        let total: usize = widths.iter().map(|w| w * count).sum();
        let mut ok = vec![false; count];
        // A few ranges per thread, taken in turn from a queue: a thread
        // that the host slows down does less of the batch instead of
        // holding up the call (halves per thread scaled 1.1-1.5x here).
        let per = if threads == 1 {
            count
        } else {
            count
                .div_ceil(threads * RANGES_PER_THREAD)
                .next_multiple_of(8)
        };
        // Each output's buffer, split off the one allocation.
        let mut rest: [&mut [MaybeUninit<f64>]; NO] = {
            let mut tail = &mut outs.data.spare_capacity_mut()[..total];
            core::array::from_fn(|j| {
                let (a, b) = core::mem::take(&mut tail).split_at_mut(count * widths[j]);
                tail = b;
                a
            })
        };
        let mut ok_rest = ok.as_mut_slice();
        let mut ranges = Vec::with_capacity(threads);
        let mut start = 0;
        while start < count {
            let len = per.min(count - start);
            let mine: [&mut [MaybeUninit<f64>]; NO] = core::array::from_fn(|j| {
                let (a, b) = core::mem::take(&mut rest[j]).split_at_mut(len * widths[j]);
                rest[j] = b;
                a
            });
            let (ok_mine, r) = core::mem::take(&mut ok_rest).split_at_mut(len);
            ok_rest = r;
            ranges.push((start, mine, ok_mine));
            start += len;
        }
        let f = &f;
        let run = move |(start, mut mine, ok_mine): (
            usize,
            [&mut [MaybeUninit<f64>]; NO],
            &mut [bool],
        )| {
            f(start, &mut mine, ok_mine);
            for (k, _) in ok_mine.iter().enumerate().filter(|(_, ok)| !**ok) {
                for r in rows_at(&mut mine, &widths, k) {
                    r.fill(MaybeUninit::new(f64::NAN));
                }
            }
        };
        if threads == 1 {
            ranges.into_iter().for_each(run);
        } else {
            let queue = std::sync::Mutex::new(ranges.into_iter());
            let take = || queue.lock().unwrap_or_else(|e| e.into_inner()).next();
            let drain = || {
                while let Some(r) = take() {
                    run(r);
                }
            };
            match pool(threads) {
                Some(pool) => pool.in_place_scope(|s| {
                    for _ in 1..threads {
                        s.spawn(|_| drain());
                    }
                    drain();
                }),
                // No pool (the OS refused a thread): every range here.
                None => drain(),
            }
        }
        // SAFETY: the ranges cover all `total` elements (count samples of
        // every output); in each, `f` initialised the rows of the valid
        // samples (the caller's contract) and `run` those of the others.
        unsafe { outs.data.set_len(total) };
        (outs, ok)
    })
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
    outs: Outs<NO>,
    ok: Option<Vec<bool>>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut items = outs.into_py(py, n, &[])?;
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
