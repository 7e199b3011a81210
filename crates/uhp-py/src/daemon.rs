//! The daemon's library in Python: CAN decoding and cycle assembly
//! (`Decoder`), the simulated robot's frames (`SimulatedRobot`), MCAP logs
//! (`read_mcap`) and the iceoryx2 estimates (`Subscriber`). Everything is
//! `uhp_daemon` code; this module only converts.
use crate::convert::{from_py, merge_kwargs, to_py};
use crate::params::PyParams;
use crate::records::{
    estimate_layout, samples_to_py, table_to_py, write_estimate, write_record, Field, Kind, Layout,
    Rows, Writer,
};
use core::mem::{offset_of, size_of};
use numpy::{PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;
use uhp_daemon::assembly::{Assembler, Cycle};
use uhp_daemon::config::Config;
use uhp_daemon::daemon::Pipeline;
use uhp_daemon::dbc::Dbc;
use uhp_daemon::diag::cycle_flags as cf;
use uhp_daemon::frame::CanFrame;
use uhp_daemon::ipc_root::Iceoryx2Root;
use uhp_daemon::mapping::Mapping;
use uhp_daemon::mcap_read::{log_files, LogReader, Logged};
use uhp_daemon::mcap_schema::counter_fields;
use uhp_daemon::payload::{CycleHeader, EstimateMessage, LAYOUT_VERSION, TYPE_NAME};
use uhp_daemon::publish::{EstimateSubscriber, Qos};
use uhp_daemon::source::realtime_ns;
use uhp_daemon::source::sim::SimFeed;
use uhp_daemon::source::FrameFeed;
use uhp_dyn::{Estimator, Sample};
use uhp_sim::SimConfig;

/// The repository's DBC (config/uhp.dbc), used when no configuration file is given.
pub const DEFAULT_DBC: &str = include_str!("../../../config/uhp.dbc");

// ---- record layouts -------------------------------------------------------------

/// `CycleHeader` as laid out by rustc (`#[repr(C)]`), from its table.
pub fn header_layout() -> Layout {
    Layout::of_table(&CycleHeader::FIELDS, size_of::<CycleHeader>())
}

/// `EstimateMessage` (what the daemon publishes and logs): header, estimate.
pub fn message_dtype<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
    let np = py.import("numpy")?;
    let spec = PyDict::new(py);
    spec.set_item("names", ["header", "estimate"])?;
    spec.set_item(
        "formats",
        PyList::new(
            py,
            [header_layout().dtype(py)?, estimate_layout().dtype(py)?],
        )?,
    )?;
    spec.set_item(
        "offsets",
        [
            offset_of!(EstimateMessage, header),
            offset_of!(EstimateMessage, estimate),
        ],
    )?;
    spec.set_item("itemsize", size_of::<EstimateMessage>())?;
    np.call_method1("dtype", (spec,))
}

/// One classic CAN frame (uhp_daemon::frame::CanFrame, the MCAP `/uhp/can` record).
pub fn frame_layout() -> Layout {
    let f = |name, kind, count, offset| Field {
        name,
        kind,
        count,
        offset,
    };
    Layout {
        fields: vec![
            f("t_ns", Kind::U64, 1, 0),
            f("id", Kind::U32, 1, 8),
            f("extended", Kind::Bool, 1, 12),
            f("rtr", Kind::Bool, 1, 13),
            f("error", Kind::Bool, 1, 14),
            f("dlc", Kind::U8, 1, 15),
            f("data", Kind::U8, 8, 16),
        ],
        itemsize: 24,
    }
}

pub fn messages_to_py<'py>(py: Python<'py>, ms: &[EstimateMessage]) -> PyResult<Bound<'py, PyAny>> {
    let mut rows = Rows::new(size_of::<EstimateMessage>(), ms.len());
    for (i, m) in ms.iter().enumerate() {
        write_record(
            &mut rows,
            i,
            offset_of!(EstimateMessage, header),
            &CycleHeader::FIELDS,
            &m.header.values(),
        );
        write_estimate(
            &mut rows,
            i,
            offset_of!(EstimateMessage, estimate),
            &m.estimate,
        );
    }
    rows.into_py(py, message_dtype(py)?)
}

pub fn frames_to_py<'py>(py: Python<'py>, fs: &[CanFrame]) -> PyResult<Bound<'py, PyAny>> {
    let l = frame_layout();
    let w = Writer {
        layout: &l,
        base: 0,
    };
    let mut rows = Rows::new(l.itemsize, fs.len());
    for (i, f) in fs.iter().enumerate() {
        w.u64(&mut rows, i, "t_ns", f.t_ns);
        w.u32(&mut rows, i, "id", f.id);
        w.bools(&mut rows, i, "extended", &[f.extended]);
        w.bools(&mut rows, i, "rtr", &[f.rtr]);
        w.bools(&mut rows, i, "error", &[f.error]);
        w.u8s(&mut rows, i, "dlc", &[f.dlc]);
        w.u8s(&mut rows, i, "data", &f.data);
    }
    rows.into_py(py, l.dtype(py)?)
}

/// The daemon's layout table (uhp_daemon::payload::layout): name, C type,
/// count, offset; for tests and tools that mirror the payload.
#[pyfunction]
pub fn message_layout() -> Vec<(String, &'static str, usize, usize)> {
    uhp_daemon::payload::layout()
        .into_iter()
        .map(|f| (f.name, f.ctype, f.count, f.offset))
        .collect()
}

// ---- configuration ----------------------------------------------------------------

fn config_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The daemon configuration and its decoding side (DBC, mapping), from a
/// file or the built-in defaults with the repository's DBC.
fn pipeline(config: Option<&Path>) -> PyResult<Pipeline> {
    match config {
        Some(path) => {
            if !path.exists() {
                return Err(PyFileNotFoundError::new_err(format!(
                    "daemon configuration {} does not exist",
                    path.display()
                )));
            }
            let c = Config::load(path).map_err(config_error)?;
            Pipeline::new(c).map_err(config_error)
        }
        None => {
            let c = Config::parse("", "<defaults>").map_err(config_error)?;
            let dbc = Dbc::parse(DEFAULT_DBC).map_err(config_error)?;
            let mapping = Mapping::resolve(&c.mapping, &dbc).map_err(config_error)?;
            Assembler::new(dbc.clone(), mapping.clone(), &c.bus).map_err(config_error)?;
            Ok(Pipeline {
                config: c,
                dbc,
                mapping,
            })
        }
    }
}

/// Write the example daemon configuration (the simulated robot: `sim.toml`
/// and its DBC `uhp.dbc`) into `directory`; returns the path of `sim.toml`.
#[pyfunction]
pub fn write_example_config(directory: PathBuf) -> PyResult<String> {
    uhp_daemon::example::write(&directory)
        .map(|p| p.display().to_string())
        .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("{}: {e}", directory.display())))
}

/// The `[params]`, `[estimator]` and `[sim]` tables of a daemon configuration
/// file, validated exactly as the daemon validates the whole file:
/// {"params": Params, "estimator": dict, "sim": dict}.
#[pyfunction]
pub fn load_config<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let p = pipeline(Some(&path))?;
    let d = PyDict::new(py);
    d.set_item(
        "params",
        PyParams {
            inner: p.config.params,
        },
    )?;
    d.set_item("estimator", to_py(py, &p.config.estimator)?)?;
    d.set_item("sim", to_py(py, &p.config.sim)?)?;
    Ok(d)
}

/// `uhp-ident` from Python (docs/identification.md): fit the robot's
/// parameters to a daemon MCAP log decoded with `config` (whose `[params]`
/// are the prior); optionally write the parameter file and the plot.
/// The last `holdout` of the log is held out of the fit and checks it
/// against the prior; writing `out` is refused (ValueError) when the fit is
/// worse there, unless `write_anyway`.
/// Returns {"params": Params, "parameters": [dict], "residuals": [dict],
/// "held_out": dict, "samples": int, "seconds": float}; bad input raises ValueError.
#[pyfunction]
#[pyo3(signature = (log, config, out=None, plot=None, hold=None, threshold=None, holdout=None, write_anyway=false))]
#[allow(clippy::too_many_arguments)]
pub fn identify<'py>(
    py: Python<'py>,
    log: PathBuf,
    config: PathBuf,
    out: Option<PathBuf>,
    plot: Option<PathBuf>,
    hold: Option<Vec<String>>,
    threshold: Option<f64>,
    holdout: Option<f64>,
    write_anyway: bool,
) -> PyResult<Bound<'py, PyDict>> {
    use uhp_ident::{identify, samples_from_log, IdentOptions};
    if !log.exists() {
        return Err(PyFileNotFoundError::new_err(format!(
            "log {} does not exist",
            log.display()
        )));
    }
    let p = pipeline(Some(&config))?;
    let prior = p.config.params;
    let err = |e: uhp_ident::IdentError| PyValueError::new_err(e.to_string());
    let samples = samples_from_log(&log, p.assembler()).map_err(err)?;
    let mut o = IdentOptions {
        estimator: p.config.estimator,
        write_if_worse: write_anyway,
        ..Default::default()
    };
    o.hold.extend(hold.unwrap_or_default());
    if let Some(t) = threshold {
        o.threshold = t;
    }
    if let Some(h) = holdout {
        o.holdout = h;
    }
    let r = py.detach(|| identify(&samples, &prior, &o)).map_err(err)?;
    let name = log.display().to_string();
    if let Some(f) = &out {
        r.write_toml(f, &name).map_err(err)?;
    }
    if let Some(f) = &plot {
        r.plot(f, 20.0).map_err(err)?;
    }
    let rec = r.record(&name);
    let d = PyDict::new(py);
    d.set_item("params", PyParams { inner: r.params })?;
    // By hand, not through JSON: an infinite sigma stays inf.
    let params = PyList::empty(py);
    for f in &rec.parameter {
        let e = PyDict::new(py);
        e.set_item("name", &f.name)?;
        e.set_item("prior", f.prior)?;
        e.set_item("value", f.value)?;
        e.set_item("sigma", f.sigma)?;
        e.set_item("identified", f.identified)?;
        e.set_item("note", &f.note)?;
        params.append(e)?;
    }
    d.set_item("parameters", params)?;
    d.set_item("residuals", to_py(py, &rec.residual)?)?;
    d.set_item("held_out", to_py(py, &rec.held_out)?)?;
    d.set_item("samples", rec.samples)?;
    d.set_item("seconds", rec.seconds)?;
    Ok(d)
}

// ---- frames from Python ------------------------------------------------------------

/// A python-can `Message` as the daemon's frame; Err for what no classic CAN
/// frame can carry (CAN FD payloads, bad timestamps).
fn frame_from_message(m: &Bound<'_, PyAny>) -> PyResult<Result<CanFrame, &'static str>> {
    let ts: f64 = m.getattr("timestamp")?.extract()?;
    if !(ts.is_finite() && ts >= 0.0) {
        return Ok(Err("python-can message with an invalid timestamp"));
    }
    let is_fd: bool = m
        .getattr("is_fd")
        .and_then(|v| v.extract())
        .unwrap_or(false);
    let data: Vec<u8> = m.getattr("data")?.extract()?;
    if is_fd && data.len() > 8 {
        return Ok(Err("CAN FD frame with more than 8 data bytes"));
    }
    let dlc: usize = m.getattr("dlc")?.extract()?;
    let mut d = [0u8; 8];
    let n = data.len().min(8);
    d[..n].copy_from_slice(&data[..n]);
    Ok(Ok(CanFrame {
        // A float of seconds since the epoch resolves ~0.24 us: whole
        // microseconds (what candump logs and the simulated robot carry) are
        // kept exactly, finer digits would only be rounding noise.
        t_ns: (ts * 1e6).round() as u64 * 1000,
        id: m.getattr("arbitration_id")?.extract()?,
        extended: m.getattr("is_extended_id")?.extract()?,
        rtr: m.getattr("is_remote_frame")?.extract()?,
        error: m.getattr("is_error_frame")?.extract()?,
        dlc: dlc.min(15) as u8,
        data: d,
    }))
}

/// Frames of a CAN_FRAME_DTYPE structured array.
fn frames_from_array(a: &Bound<'_, PyAny>) -> PyResult<Vec<CanFrame>> {
    let names: Vec<String> = a
        .getattr("dtype")?
        .getattr("names")?
        .extract()
        .unwrap_or_default();
    for n in ["t_ns", "id", "extended", "rtr", "error", "dlc", "data"] {
        if !names.iter().any(|x| x == n) {
            return Err(PyValueError::new_err(format!(
                "frames: a structured array of uhp.CAN_FRAME_DTYPE is needed (no field `{n}`)"
            )));
        }
    }
    let col = |name: &str, dt: &str| -> PyResult<Bound<'_, PyAny>> {
        a.get_item(name)?.call_method1("astype", (dt,))
    };
    let t: Vec<u64> = col("t_ns", "u8")?
        .cast_into::<numpy::PyArray1<u64>>()?
        .to_vec()?;
    let id: Vec<u32> = col("id", "u4")?
        .cast_into::<numpy::PyArray1<u32>>()?
        .to_vec()?;
    let ext: Vec<bool> = col("extended", "?")?
        .cast_into::<numpy::PyArray1<bool>>()?
        .to_vec()?;
    let rtr: Vec<bool> = col("rtr", "?")?
        .cast_into::<numpy::PyArray1<bool>>()?
        .to_vec()?;
    let err: Vec<bool> = col("error", "?")?
        .cast_into::<numpy::PyArray1<bool>>()?
        .to_vec()?;
    let dlc: Vec<u8> = col("dlc", "u1")?
        .cast_into::<numpy::PyArray1<u8>>()?
        .to_vec()?;
    let data = col("data", "u1")?.cast_into::<numpy::PyArray2<u8>>()?;
    if data.shape().get(1) != Some(&8) {
        return Err(PyValueError::new_err(
            "frames: `data` must hold 8 bytes per frame",
        ));
    }
    let data: Vec<u8> = data.to_vec()?;
    Ok((0..t.len())
        .map(|i| {
            let mut d = [0u8; 8];
            d.copy_from_slice(&data[8 * i..8 * i + 8]);
            CanFrame {
                t_ns: t[i],
                id: id[i],
                extended: ext[i],
                rtr: rtr[i],
                error: err[i],
                dlc: dlc[i],
                data: d,
            }
        })
        .collect())
}

// ---- Decoder -----------------------------------------------------------------------------

/// CAN frames to cycles to samples and estimates, exactly as uhp-daemon does
/// it: the same DBC decoding, `[mapping]`, cycle assembly (`[bus]`) and
/// estimator (`[params]`, `[estimator]`), with the cycle's input flags ORed
/// into the estimate.
///
/// `Decoder(config=None)`: `config` is the path of a daemon configuration
/// file (its DBC is found relative to it); None uses the daemon's defaults
/// with the repository's DBC (config/uhp.dbc).
///
/// `feed`, `idle` and `finish` return the cycles they closed as
/// `(samples, messages)`: a SAMPLE_DTYPE array and a MESSAGE_DTYPE array
/// (header + estimate, what the daemon publishes; `t_publish_ns` is 0).
#[pyclass(name = "Decoder", module = "uhp")]
pub struct PyDecoder {
    asm: Assembler,
    estimator: Estimator,
    params: uhp_kin::Params,
    estimator_config: uhp_dyn::EstimatorConfig,
    samples: Vec<Sample>,
    messages: Vec<EstimateMessage>,
}

impl PyDecoder {
    fn on_frame(&mut self, f: &CanFrame) {
        let (est, samples, messages) = (&mut self.estimator, &mut self.samples, &mut self.messages);
        self.asm
            .on_frame(f, &mut |c| emit(est, samples, messages, c));
    }

    fn malformed(&mut self) {
        self.asm.counters.malformed_input += 1;
        self.asm.flag_next(cf::MALFORMED_INPUT);
    }

    fn take<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let s = samples_to_py(py, &std::mem::take(&mut self.samples))?;
        let m = messages_to_py(py, &std::mem::take(&mut self.messages))?;
        PyTuple::new(py, [s, m])
    }
}

/// Each closed cycle estimated as the daemon does ([`Cycle::estimate`]),
/// kept with its sample.
fn emit(
    est: &mut Estimator,
    samples: &mut Vec<Sample>,
    messages: &mut Vec<EstimateMessage>,
    c: &Cycle,
) {
    samples.push(c.sample);
    messages.push(EstimateMessage::new(c, c.estimate(est), realtime_ns()));
}

#[pymethods]
impl PyDecoder {
    #[new]
    #[pyo3(signature = (config=None))]
    fn new(config: Option<PathBuf>) -> PyResult<Self> {
        let p = pipeline(config.as_deref())?;
        let model = uhp_kin::Model::new(p.config.params)
            .map_err(|e| PyValueError::new_err(format!("estimator: {e}")))?;
        let estimator = Estimator::new(model, p.config.estimator)
            .map_err(|e| PyValueError::new_err(format!("estimator: {e}")))?;
        Ok(Self {
            asm: p.assembler(),
            estimator,
            params: p.config.params,
            estimator_config: p.config.estimator,
            samples: Vec::new(),
            messages: Vec::new(),
        })
    }

    /// Feed frames: one python-can `Message`, an iterable of them (a bus
    /// reader, a log reader, a list) or a CAN_FRAME_DTYPE array. Returns the
    /// cycles closed: (samples, messages).
    fn feed<'py>(
        &mut self,
        py: Python<'py>,
        frames: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        if frames.hasattr("arbitration_id")? {
            match frame_from_message(frames)? {
                Ok(f) => self.on_frame(&f),
                Err(_) => self.malformed(),
            }
        } else if frames.hasattr("dtype")? {
            let fs = frames_from_array(frames)?;
            let (asm, est, samples, messages) = (
                &mut self.asm,
                &mut self.estimator,
                &mut self.samples,
                &mut self.messages,
            );
            py.detach(|| {
                for f in &fs {
                    asm.on_frame(f, &mut |c| emit(est, samples, messages, c));
                }
            });
        } else {
            for m in frames.try_iter()? {
                let m = m?;
                if !m.hasattr("arbitration_id")? {
                    return Err(PyValueError::new_err(format!(
                        "feed: expected can.Message objects, got {}",
                        m.get_type().name()?
                    )));
                }
                match frame_from_message(&m)? {
                    Ok(f) => self.on_frame(&f),
                    Err(_) => self.malformed(),
                }
            }
        }
        self.take(py)
    }

    /// No frame has arrived until `now` (s since the epoch, default: the wall
    /// clock): closes a cycle whose timeout has passed. Returns (samples, messages).
    #[pyo3(signature = (now=None))]
    fn idle<'py>(&mut self, py: Python<'py>, now: Option<f64>) -> PyResult<Bound<'py, PyTuple>> {
        let t_ns = match now {
            Some(t) if t.is_finite() && t >= 0.0 => (t * 1e9).round() as u64,
            Some(t) => {
                return Err(PyValueError::new_err(format!(
                    "now must be a time >= 0, got {t}"
                )))
            }
            None => realtime_ns(),
        };
        let (est, samples, messages) = (&mut self.estimator, &mut self.samples, &mut self.messages);
        self.asm
            .on_idle(t_ns, &mut |c| emit(est, samples, messages, c));
        self.take(py)
    }

    /// The input ended: close the open cycle. Returns (samples, messages).
    fn finish<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let (est, samples, messages) = (&mut self.estimator, &mut self.samples, &mut self.messages);
        self.asm.finish(&mut |c| emit(est, samples, messages, c));
        self.take(py)
    }

    /// The daemon's counters (frames, cycles, unknown ids, out-of-range
    /// values, ...) as a dict.
    #[getter]
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in counter_fields(&self.asm.counters) {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    /// The model parameters of the configuration.
    #[getter]
    fn params(&self) -> PyParams {
        PyParams { inner: self.params }
    }

    /// The estimator settings of the configuration, as a dict.
    #[getter]
    fn estimator_config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.estimator_config)
    }
}

// ---- SimulatedRobot ----------------------------------------------------------------------

/// The simulated robot's CAN frames (uhp-daemon's `sim` source): every
/// sample of uhp.Simulator encoded by the DBC and `[mapping]` into exactly
/// the frames a real UHP sends (SYNC, then the TPDOs in id order, spaced by
/// their time on the wire), stamped from the wall clock at creation.
///
/// `SimulatedRobot(config=None, **sim)`: `config` is a daemon configuration
/// file (None: defaults and the repository's DBC); `sim` overrides top-level
/// keys of its `[sim]` table (`seed=3`, `human={"enabled": True}`).
#[pyclass(name = "SimulatedRobot", module = "uhp")]
pub struct PySimulatedRobot {
    feed: SimFeed,
    frames_per_cycle: usize,
}

#[pymethods]
impl PySimulatedRobot {
    #[new]
    #[pyo3(signature = (config=None, **sim))]
    fn new<'py>(
        py: Python<'py>,
        config: Option<PathBuf>,
        sim: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Self> {
        let p = pipeline(config.as_deref())?;
        let c = &p.config;
        let sim_cfg: SimConfig = match sim {
            Some(_) => {
                let base = to_py(py, &c.sim)?;
                let merged = merge_kwargs(py, Some(&base), sim)?;
                from_py(merged.as_ref(), "sim config")?
            }
            None => c.sim,
        };
        let per_cycle = (p.mapping.expected.count_ones()
            - c.bus
                .sync
                .then(|| {
                    p.dbc
                        .find(&c.bus.sync_counter)
                        .map(|(m, _)| (p.mapping.expected >> m) & 1)
                })
                .flatten()
                .unwrap_or(0) as u32) as usize
            + c.bus.sync as usize;
        let feed = SimFeed::new(
            c.params,
            sim_cfg,
            p.dbc,
            p.mapping,
            &c.bus,
            c.source.bitrate,
        )
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Self {
            feed,
            frames_per_cycle: per_cycle,
        })
    }

    /// The frames of the next `cycles` samples (GIL released), a
    /// CAN_FRAME_DTYPE array; `uhp.canbus.to_messages` makes can.Messages.
    fn frames<'py>(&mut self, py: Python<'py>, cycles: usize) -> PyResult<Bound<'py, PyAny>> {
        let n = cycles * self.frames_per_cycle;
        let feed = &mut self.feed;
        let fs: Result<Vec<CanFrame>, &'static str> = py.detach(move || {
            (0..n)
                .map(|_| {
                    feed.next_frame()
                        .unwrap_or(Err("the simulated robot stopped"))
                })
                .collect()
        });
        let fs = fs.map_err(PyRuntimeError::new_err)?;
        frames_to_py(py, &fs)
    }

    /// Frames per cycle (SYNC included).
    #[getter]
    fn frames_per_cycle(&self) -> usize {
        self.frames_per_cycle
    }

    /// Values that had to be clamped to fit the DBC so far.
    #[getter]
    fn encode_clamped(&self) -> u64 {
        self.feed.encode_clamped()
    }
}

// ---- MCAP ------------------------------------------------------------------------------------

/// Read daemon MCAP logs (a file, or a directory of `*.mcap` in name order):
/// (messages MESSAGE_DTYPE, frames CAN_FRAME_DTYPE, diagnostics record count,
/// problems). A file cut by SIGKILL is read up to its last flushed chunk and
/// the cut is reported in `problems`.
#[pyfunction]
pub fn read_mcap_arrays<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyTuple>> {
    if !path.exists() {
        return Err(PyFileNotFoundError::new_err(format!(
            "{} does not exist",
            path.display()
        )));
    }
    let files =
        log_files(&path).map_err(|e| PyOSError::new_err(format!("{}: {e}", path.display())))?;
    if files.is_empty() {
        return Err(PyValueError::new_err(format!(
            "{}: no .mcap files",
            path.display()
        )));
    }
    type Read = (Vec<EstimateMessage>, Vec<CanFrame>, u64, Vec<String>);
    let result: Result<Read, String> = py.detach(|| {
        let (mut ms, mut fs, mut diag, mut problems) = (Vec::new(), Vec::new(), 0u64, Vec::new());
        for f in &files {
            let r = LogReader::open(f).map_err(|e| format!("{}: {e}", f.display()))?;
            for item in r {
                match item {
                    Ok(Logged::Frame(fr)) => fs.push(fr),
                    Ok(Logged::Estimate(m)) => ms.push(m),
                    Ok(Logged::Diagnostics) => diag += 1,
                    Err(e) => problems.push(format!("{}: {e}", f.display())),
                }
            }
        }
        Ok((ms, fs, diag, problems))
    });
    let (ms, fs, diag, problems) = result.map_err(PyOSError::new_err)?;
    PyTuple::new(
        py,
        [
            messages_to_py(py, &ms)?,
            frames_to_py(py, &fs)?,
            diag.into_pyobject(py)?.into_any(),
            PyList::new(py, problems)?.into_any(),
        ],
    )
}

/// One daemon log file, whole, for offline analysis (uhp.dataset): a dict of
/// "messages" (MESSAGE_DTYPE), "diagnostics" (column name -> list: t_ns, each
/// counter, error_classes, cycle_flags_seen, estimate_flags_seen,
/// subscribers, bus_silent, progress), "metadata" [(name, dict)], "channels"
/// [(topic, schema)], "library", "profile", "frames" (count), "complete"
/// (the writer finished the file), "problem" (why the first damaged piece was
/// skipped, or None), "skipped" (damaged pieces) and "bytes". Messages of a
/// chunk failing its CRC or cut by a crash are not returned; reading resumes
/// at the next intact chunk.
#[pyfunction]
pub fn read_log<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    use uhp_daemon::mcap_read::read_contents;
    use uhp_daemon::mcap_schema::DiagnosticsRecord;
    let c = py
        .detach(|| read_contents(&path))
        .map_err(|e| PyOSError::new_err(format!("{}: {e}", path.display())))?;
    let d = PyDict::new(py);
    d.set_item("messages", messages_to_py(py, &c.estimates)?)?;
    let diag = PyDict::new(py);
    let col = |f: &dyn Fn(&DiagnosticsRecord) -> u64| -> Vec<u64> {
        c.diagnostics.iter().map(f).collect()
    };
    diag.set_item("t_ns", col(&|r| r.t_ns))?;
    let names = counter_fields(&Default::default());
    for (i, (name, _)) in names.iter().enumerate() {
        diag.set_item(*name, col(&|r| r.counters[i]))?;
    }
    let classes: Vec<Vec<u64>> = c
        .diagnostics
        .iter()
        .map(|r| r.error_classes.to_vec())
        .collect();
    diag.set_item("error_classes", classes)?;
    diag.set_item("cycle_flags_seen", col(&|r| r.cycle_flags_seen as u64))?;
    diag.set_item(
        "estimate_flags_seen",
        col(&|r| r.estimate_flags_seen as u64),
    )?;
    diag.set_item("subscribers", col(&|r| r.subscribers as u64))?;
    diag.set_item("bus_silent", col(&|r| r.bus_silent as u64))?;
    let progress: Vec<f64> = c.diagnostics.iter().map(|r| r.progress).collect();
    diag.set_item("progress", progress)?;
    d.set_item("diagnostics", diag)?;
    let md = PyList::empty(py);
    for (name, kv) in &c.metadata {
        md.append((name, kv.clone().into_pyobject(py)?))?;
    }
    d.set_item("metadata", md)?;
    d.set_item("channels", c.channels.clone())?;
    d.set_item("library", &c.library)?;
    d.set_item("profile", &c.profile)?;
    d.set_item("frames", c.frames)?;
    d.set_item("complete", c.complete)?;
    d.set_item("problem", c.problem.clone())?;
    d.set_item("skipped", c.skipped)?;
    d.set_item("bytes", c.bytes)?;
    Ok(d)
}

// ---- iceoryx2 subscriber ------------------------------------------------------------------

/// A subscriber to the daemon's iceoryx2 estimates (uhp_daemon::publish),
/// on a thread of its own so that waiting never holds the GIL.
///
/// `Subscriber(service="uhp/estimate", subscriber_buffer=1024,
/// max_subscribers=8, root=None)`: the QoS must equal the daemon's
/// `[outputs]` (these are its defaults). In iceoryx2's shared root (`root`
/// None) the service may be opened before the daemon starts; under the
/// daemon's private `outputs.iceoryx2_root` it must be running.
/// `receive(timeout)` returns every message that arrived as a MESSAGE_DTYPE
/// array, waiting up to `timeout` s for the first.
#[pyclass(name = "Subscriber", module = "uhp")]
pub struct PySubscriber {
    rx: Mutex<mpsc::Receiver<EstimateMessage>>,
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
    service: String,
}

/// Messages the subscriber thread queues for Python before it drops new ones.
const QUEUE: usize = 100_000;

#[pymethods]
impl PySubscriber {
    #[new]
    #[pyo3(signature = (service="uhp/estimate".to_string(), subscriber_buffer=1024, max_subscribers=8, root=None))]
    fn new(
        py: Python<'_>,
        service: String,
        subscriber_buffer: usize,
        max_subscribers: usize,
        root: Option<PathBuf>,
    ) -> PyResult<Self> {
        let root = Iceoryx2Root::from_setting(root.as_deref());
        let (tx, rx) = mpsc::sync_channel::<EstimateMessage>(QUEUE);
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), String>>();
        let stop = Arc::new(AtomicBool::new(false));
        let dropped = Arc::new(AtomicU64::new(0));
        let (stop2, dropped2, name) = (stop.clone(), dropped.clone(), service.clone());
        let qos = Qos {
            subscriber_buffer,
            max_subscribers,
        };
        let thread = std::thread::Builder::new()
            .name("uhp-subscriber".into())
            .spawn(move || {
                let sub = match EstimateSubscriber::in_root(&name, qos, &root) {
                    Ok(s) => {
                        let _ = ready_tx.send(Ok(()));
                        s
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e.to_string()));
                        return;
                    }
                };
                while !stop2.load(Ordering::Relaxed) {
                    let r = sub.wait_and_drain(Duration::from_millis(50), &mut |m| {
                        if tx.try_send(*m).is_err() {
                            dropped2.fetch_add(1, Ordering::Relaxed);
                        }
                    });
                    if r.is_err() {
                        std::thread::sleep(Duration::from_millis(50));
                    }
                }
            })
            .map_err(|e| {
                PyRuntimeError::new_err(format!("cannot start the subscriber thread: {e}"))
            })?;
        let ready = py.detach(move || ready_rx.recv());
        match ready {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = thread.join();
                return Err(PyRuntimeError::new_err(e));
            }
            Err(_) => return Err(PyRuntimeError::new_err("the subscriber thread died")),
        }
        Ok(Self {
            rx: Mutex::new(rx),
            stop,
            dropped,
            thread: Some(thread),
            service,
        })
    }

    /// Every message received so far, waiting up to `timeout` s (GIL
    /// released) for the first; at most `max` messages. MESSAGE_DTYPE array.
    #[pyo3(signature = (timeout=1.0, max=None))]
    fn receive<'py>(
        &self,
        py: Python<'py>,
        timeout: f64,
        max: Option<usize>,
    ) -> PyResult<Bound<'py, PyAny>> {
        if !(timeout.is_finite() && timeout >= 0.0) {
            return Err(PyValueError::new_err(format!(
                "timeout must be >= 0 s, got {timeout}"
            )));
        }
        let limit = max.unwrap_or(usize::MAX);
        let rx = &self.rx;
        let got: Vec<EstimateMessage> = py.detach(|| {
            let rx = rx.lock().unwrap_or_else(|e| e.into_inner());
            let mut out = Vec::new();
            if limit == 0 {
                return out;
            }
            if let Ok(m) = rx.recv_timeout(Duration::from_secs_f64(timeout)) {
                out.push(m);
            }
            while out.len() < limit {
                match rx.try_recv() {
                    Ok(m) => out.push(m),
                    Err(_) => break,
                }
            }
            out
        });
        messages_to_py(py, &got)
    }

    /// Messages dropped because Python did not receive them fast enough.
    #[getter]
    fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    #[getter]
    fn service(&self) -> String {
        self.service.clone()
    }

    /// Stop the subscriber thread (also on garbage collection and `with`).
    fn close(&mut self, py: Python<'_>) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            py.detach(|| {
                let _ = t.join();
            });
        }
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __exit__(
        &mut self,
        py: Python<'_>,
        _a: Option<&Bound<'_, PyAny>>,
        _b: Option<&Bound<'_, PyAny>>,
        _c: Option<&Bound<'_, PyAny>>,
    ) {
        self.close(py);
    }
}

impl Drop for PySubscriber {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

pub fn add(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<PyDecoder>()?;
    m.add_class::<PySimulatedRobot>()?;
    m.add_class::<PySubscriber>()?;
    m.add_function(wrap_pyfunction!(read_mcap_arrays, m)?)?;
    m.add_function(wrap_pyfunction!(read_log, m)?)?;
    m.add_function(wrap_pyfunction!(load_config, m)?)?;
    m.add_function(wrap_pyfunction!(write_example_config, m)?)?;
    m.add_function(wrap_pyfunction!(identify, m)?)?;
    m.add_function(wrap_pyfunction!(message_layout, m)?)?;
    m.add("HEADER_DTYPE", header_layout().dtype(py)?)?;
    m.add("HEADER_FIELDS", table_to_py(&CycleHeader::FIELDS))?;
    m.add("MESSAGE_DTYPE", message_dtype(py)?)?;
    m.add("CAN_FRAME_DTYPE", frame_layout().dtype(py)?)?;
    m.add("MESSAGE_TYPE_NAME", TYPE_NAME)?;
    m.add("LAYOUT_VERSION", LAYOUT_VERSION)?;
    m.add("DEFAULT_DBC", DEFAULT_DBC)?;
    let names = PyDict::new(py);
    for (i, n) in cf::NAMES.iter().enumerate() {
        names.set_item(*n, 1u32 << i)?;
    }
    m.add("CYCLE_FLAGS", names)?;
    Ok(())
}
