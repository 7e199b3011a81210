//! MCAP logging: raw CAN frames, estimates and diagnostics, as ros2msg
//! schemas with CDR messages (Foxglove and the Python `mcap-ros2-support`
//! decoder read them with no generated code). Compression and file writes
//! happen on a writer thread fed by a bounded channel; the estimation loop
//! only ever `try_send`s (realtime) or `send`s (fast replay).

use crate::cdr;
use crate::diag::{Counters, Diagnostics};
use crate::frame::CanFrame;
use crate::payload::{estimate_f64_fields, CycleHeader, EstimateMessage};
use crossbeam_channel::{bounded, Receiver, Sender, TryRecvError, TrySendError};
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use uhp_dyn::Estimate;

pub const TOPIC_CAN: &str = "/uhp/can";
pub const TOPIC_ESTIMATE: &str = "/uhp/estimate";
pub const TOPIC_DIAGNOSTICS: &str = "/uhp/diagnostics";
pub const SCHEMA_CAN: &str = "uhp_msgs/msg/CanFrame";
pub const SCHEMA_ESTIMATE: &str = "uhp_msgs/msg/Estimate";
pub const SCHEMA_DIAGNOSTICS: &str = "uhp_msgs/msg/Diagnostics";

pub const CAN_FRAME_MSG: &str = "\
# One classic CAN frame as received (enough to replay the bus bit for bit).
uint64 t_ns      # receive time, ns since the Unix epoch
uint32 id        # 11/29-bit identifier; error class bits for an error frame
bool extended
bool rtr
bool error
uint8 dlc
uint8[8] data
";

/// ros2msg text of the estimate message, generated from the payload's field table.
pub fn estimate_msg() -> String {
    let mut s = String::from(
        "# One estimate per cycle: the iceoryx2 payload, flattened.\n\
uint32 layout_version\nuint32 cycle_flags\nuint64 sequence\nint32 sync_counter\nuint32 frames\n\
uint32 missing_messages\nuint32 stale_messages\nuint64 t_first_frame_ns\nuint64 t_close_ns\nuint64 t_publish_ns\n",
    );
    let e = Estimate::invalid(0.0, uhp_dyn::Flags::empty());
    for (name, v) in estimate_f64_fields(&e) {
        if v.len() == 1 {
            s += &format!("float64 {name}\n");
        } else {
            s += &format!("float64[{}] {name}\n", v.len());
        }
    }
    s += "uint32 flags\n";
    s
}

/// The counters in a fixed order: one table for schema and encoding.
pub const N_COUNTERS: usize = 30;

pub fn counter_fields(c: &Counters) -> [(&'static str, u64); N_COUNTERS] {
    [
        ("frames", c.frames),
        ("frames_decoded", c.frames_decoded),
        ("unknown_id", c.unknown_id),
        ("wrong_dlc", c.wrong_dlc),
        ("remote_frames", c.remote_frames),
        ("out_of_range_values", c.out_of_range_values),
        ("error_frames", c.error_frames),
        ("malformed_input", c.malformed_input),
        ("duplicates", c.duplicates),
        ("late_frames", c.late_frames),
        ("outside_cycle", c.outside_cycle),
        ("sync_frames", c.sync_frames),
        ("lost_sync", c.lost_sync),
        ("cycles", c.cycles),
        ("cycles_incomplete", c.cycles_incomplete),
        ("cycles_timeout", c.cycles_timeout),
        ("missing_messages", c.missing_messages),
        ("stale_messages", c.stale_messages),
        ("silent_events", c.silent_events),
        ("drive_faults", c.drive_faults),
        ("time_backwards", c.time_backwards),
        ("log_dropped", c.log_dropped),
        ("published", c.published),
        ("publish_errors", c.publish_errors),
        ("untrusted_estimates", c.untrusted_estimates),
        ("stuck_sensor", c.stuck_sensor),
        ("encode_clamped", c.encode_clamped),
        ("bus_off", c.error_classes[6]),
        ("bus_error", c.error_classes[7]),
        ("stderr_lost_lines", c.stderr_lost_lines),
    ]
}

pub fn diagnostics_msg() -> String {
    let mut s = String::from("# Daemon diagnostics, once a second.\nuint64 t_ns\n");
    for (name, _) in counter_fields(&Counters::default()) {
        s += &format!("uint64 {name}\n");
    }
    s += "uint64[9] error_classes   # tx_timeout lost_arbitration controller protocol transceiver no_ack bus_off bus_error restarted\n\
uint32 cycle_flags_seen\nuint32 estimate_flags_seen\nuint32 subscribers\nbool bus_silent\nfloat64 progress\n";
    s
}

pub fn encode_frame(buf: &mut Vec<u8>, f: &CanFrame) {
    let mut w = cdr::Writer::new(buf);
    w.u64(f.t_ns);
    w.u32(f.id);
    w.bool(f.extended);
    w.bool(f.rtr);
    w.bool(f.error);
    w.u8(f.dlc);
    for b in f.data {
        w.u8(b);
    }
}

pub fn decode_frame(data: &[u8]) -> Result<CanFrame, cdr::CdrError> {
    let mut r = cdr::Reader::new(data)?;
    let mut f = CanFrame {
        t_ns: r.u64()?,
        id: r.u32()?,
        extended: r.bool()?,
        rtr: r.bool()?,
        error: r.bool()?,
        dlc: r.u8()?,
        data: [0; 8],
    };
    for b in f.data.iter_mut() {
        *b = r.u8()?;
    }
    Ok(f)
}

pub fn encode_estimate(buf: &mut Vec<u8>, m: &EstimateMessage) {
    let mut w = cdr::Writer::new(buf);
    let h = &m.header;
    w.u32(h.layout_version);
    w.u32(h.cycle_flags);
    w.u64(h.sequence);
    w.i32(h.sync_counter);
    w.u32(h.frames);
    w.u32(h.missing_messages);
    w.u32(h.stale_messages);
    w.u64(h.t_first_frame_ns);
    w.u64(h.t_close_ns);
    w.u64(h.t_publish_ns);
    for (_, v) in estimate_f64_fields(&m.estimate) {
        for x in v {
            w.f64(*x);
        }
    }
    w.u32(m.estimate.flags);
}

pub fn decode_estimate(data: &[u8]) -> Result<EstimateMessage, cdr::CdrError> {
    let mut r = cdr::Reader::new(data)?;
    let header = CycleHeader {
        layout_version: r.u32()?,
        cycle_flags: r.u32()?,
        sequence: r.u64()?,
        sync_counter: r.i32()?,
        frames: r.u32()?,
        missing_messages: r.u32()?,
        stale_messages: r.u32()?,
        t_first_frame_ns: r.u64()?,
        t_close_ns: r.u64()?,
        t_publish_ns: r.u64()?,
    };
    let mut e = Estimate::invalid(0.0, uhp_dyn::Flags::empty());
    let mut vals = [0.0f64; 64];
    let n: usize = estimate_f64_fields(&e).iter().map(|(_, v)| v.len()).sum();
    for v in vals.iter_mut().take(n) {
        *v = r.f64()?;
    }
    let mut it = vals.iter().copied();
    let mut fill = |dst: &mut [f64]| {
        dst.iter_mut()
            .for_each(|d| *d = it.next().unwrap_or(f64::NAN))
    };
    fill(core::slice::from_mut(&mut e.t));
    fill(&mut e.x_tr);
    fill(&mut e.q);
    fill(&mut e.qd);
    fill(&mut e.qdd);
    fill(&mut e.x_cn);
    fill(&mut e.x_cn_dot);
    fill(&mut e.elongation);
    fill(&mut e.tension);
    fill(&mut e.f_tr);
    fill(&mut e.tau_s);
    fill(&mut e.tau_c);
    fill(&mut e.f_cn);
    fill(&mut e.tau_c_observer);
    fill(&mut e.f_cn_observer);
    fill(&mut e.f_cn_unobservable);
    fill(&mut e.d_ab_from_torque);
    fill(&mut e.f_tr_tangent_from_f_cn);
    fill(&mut e.f_tr_tangent);
    fill(core::slice::from_mut(&mut e.tilt));
    e.flags = r.u32()?;
    Ok(EstimateMessage {
        header,
        estimate: e,
    })
}

pub fn encode_diagnostics(buf: &mut Vec<u8>, d: &Diagnostics) {
    let mut w = cdr::Writer::new(buf);
    w.u64(d.t_ns);
    for (_, v) in counter_fields(&d.counters) {
        w.u64(v);
    }
    for v in d.counters.error_classes {
        w.u64(v);
    }
    w.u32(d.cycle_flags_seen);
    w.u32(d.estimate_flags_seen);
    w.u32(d.subscribers);
    w.bool(d.bus_silent);
    w.f64(d.progress);
}

/// A diagnostics record as read back from a log: the counters in
/// [`counter_fields`] order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiagnosticsRecord {
    pub t_ns: u64,
    pub counters: [u64; N_COUNTERS],
    pub error_classes: [u64; 9],
    pub cycle_flags_seen: u32,
    pub estimate_flags_seen: u32,
    pub subscribers: u32,
    pub bus_silent: bool,
    pub progress: f64,
}

pub fn decode_diagnostics(data: &[u8]) -> Result<DiagnosticsRecord, cdr::CdrError> {
    let mut r = cdr::Reader::new(data)?;
    let t_ns = r.u64()?;
    let mut counters = [0u64; N_COUNTERS];
    for c in counters.iter_mut() {
        *c = r.u64()?;
    }
    let mut error_classes = [0u64; 9];
    for c in error_classes.iter_mut() {
        *c = r.u64()?;
    }
    Ok(DiagnosticsRecord {
        t_ns,
        counters,
        error_classes,
        cycle_flags_seen: r.u32()?,
        estimate_flags_seen: r.u32()?,
        subscribers: r.u32()?,
        bus_silent: r.bool()?,
        progress: r.f64()?,
    })
}

/// What the estimation loop sends to the writer thread. Not boxed: the
/// channel's ring is preallocated and a Box would allocate per cycle.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug)]
pub enum LogRecord {
    Frame(CanFrame),
    /// An estimate and the frame-clock time its cycle closed (its log time;
    /// the SYNC time it was sampled at stays in the message).
    Estimate {
        msg: EstimateMessage,
        closed_ns: u64,
    },
    Diagnostics(Diagnostics),
}

#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("MCAP log {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// With the cause: the mcap crate's own text hides the io::Error
    /// (e.g. "No space left on device").
    #[error("MCAP log {path}: {}", with_causes(source))]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("MCAP writer thread panicked")]
    Panicked,
}

/// An error's text followed by each cause's (`a: b: c`).
fn with_causes(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let t = c.to_string();
        if !s.contains(&t) {
            s += ": ";
            s += &t;
        }
        cause = c.source();
    }
    s
}

#[derive(Clone, Debug)]
pub struct LogOptions {
    pub dir: PathBuf,
    pub prefix: String,
    pub compression: bool,
    pub chunk_bytes: u64,
    pub rotate_bytes: u64,
    pub rotate_after: Duration,
    pub flush_every: Duration,
    pub fsync: bool,
    pub queue: usize,
    /// Run the writer at nice +10, so the estimation loop of a live source
    /// wins the CPU; off for a fast replay, where nothing is live and the
    /// loop waits on the writer's queue.
    pub yield_to_loop: bool,
    /// Written as a metadata record at the start of every file.
    pub metadata: BTreeMap<String, String>,
}

/// What the writer did.
#[derive(Clone, Debug, Default)]
pub struct LogSummary {
    pub files: Vec<PathBuf>,
    pub frames: u64,
    pub estimates: u64,
    pub diagnostics: u64,
}

/// Handle of the writer thread.
pub struct McapLogger {
    tx: Option<Sender<LogRecord>>,
    /// Asks the writer for a new file at its next flush (SIGHUP).
    reopen: std::sync::Arc<std::sync::atomic::AtomicBool>,
    handle: Option<JoinHandle<Result<LogSummary, LogError>>>,
    first_file: PathBuf,
}

impl McapLogger {
    /// Opens the first file here, so that a bad directory fails at start.
    pub fn start(opts: LogOptions) -> Result<McapLogger, LogError> {
        std::fs::create_dir_all(&opts.dir).map_err(|source| LogError::Io {
            path: opts.dir.clone(),
            source,
        })?;
        let mut opts = opts;
        let file = LogFile::create(&opts)?;
        let first_file = file.path.clone();
        // Every file of this run names the run's first file as its session.
        opts.metadata
            .entry(SESSION_ID.into())
            .or_insert_with(|| file_stem(&first_file));
        let (tx, rx) = bounded(opts.queue);
        let reopen = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let reopen_w = reopen.clone();
        let handle = std::thread::Builder::new()
            .name("uhp-mcap".into())
            .spawn(move || {
                // Said when it happens, not only at exit: the loop goes on
                // publishing and counts every record it can no longer log.
                writer_thread(opts, file, rx, &reopen_w).inspect_err(|e| {
                    crate::say!(
                        "uhp-daemon: MCAP logging stopped: {e}; estimates are still published, \
                         further records are dropped (counted as log drops, cycles flagged log_dropped)"
                    )
                })
            })
            .map_err(|source| LogError::Io {
                path: first_file.clone(),
                source,
            })?;
        Ok(McapLogger {
            tx: Some(tx),
            reopen,
            handle: Some(handle),
            first_file,
        })
    }

    pub fn first_file(&self) -> &Path {
        &self.first_file
    }

    /// Queue a record. With `block` false a full queue drops it (returns false).
    pub fn log(&self, rec: LogRecord, block: bool) -> bool {
        let Some(tx) = &self.tx else { return false };
        if block {
            tx.send(rec).is_ok()
        } else {
            match tx.try_send(rec) {
                Ok(()) => true,
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => false,
            }
        }
    }

    /// Finish the current file and go on in a new one, at the writer's next
    /// flush (within `flush_every`): what SIGHUP does.
    pub fn reopen(&self) {
        self.reopen
            .store(true, std::sync::atomic::Ordering::Relaxed);
    }

    /// Stop without keeping anything: for a start that failed after the
    /// logger started (no file of a run that never ran is left behind).
    pub fn discard(self) {
        let first = self.first_file.clone();
        let files = match self.finish() {
            Ok(s) => s.files,
            Err(_) => vec![first],
        };
        for f in files {
            let _ = std::fs::remove_file(f);
        }
    }

    /// Close the queue, let the writer drain it and finish the file cleanly.
    pub fn finish(mut self) -> Result<LogSummary, LogError> {
        self.tx.take();
        match self.handle.take() {
            Some(h) => h.join().map_err(|_| LogError::Panicked)?,
            None => Ok(LogSummary::default()),
        }
    }
}

impl Drop for McapLogger {
    fn drop(&mut self) {
        self.tx.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// A file handle whose `flush` can also fsync.
struct SyncFile {
    inner: BufWriter<File>,
    fsync: bool,
}
impl Write for SyncFile {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.inner.write(b)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()?;
        if self.fsync {
            self.inner.get_ref().sync_data()?;
        }
        Ok(())
    }
}
impl Seek for SyncFile {
    fn seek(&mut self, p: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(p)
    }
}

struct LogFile {
    path: PathBuf,
    writer: mcap::Writer<SyncFile>,
    opened: Instant,
    can: u16,
    est: u16,
    diag: u16,
    seq: [u32; 3],
    /// The latest log time written to this file.
    last_log_time: u64,
}

impl LogFile {
    /// A new file with its header, schemas, channels and metadata on disk;
    /// a file that cannot get them (a full disk) is removed, not left empty.
    fn create(o: &LogOptions) -> Result<LogFile, LogError> {
        let (path, file) = new_file(&o.dir, &o.prefix)?;
        LogFile::start(o, path.clone(), file).inspect_err(|_| {
            let _ = std::fs::remove_file(&path);
        })
    }

    fn start(o: &LogOptions, path: PathBuf, file: File) -> Result<LogFile, LogError> {
        let mcap_err = |source| LogError::Mcap {
            path: path.clone(),
            source,
        };
        let sink = SyncFile {
            inner: BufWriter::with_capacity(1 << 20, file),
            fsync: o.fsync,
        };
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("uhp-daemon ", env!("CARGO_PKG_VERSION")))
            .compression(if o.compression {
                Some(mcap::Compression::Zstd)
            } else {
                None
            })
            .chunk_size(Some(o.chunk_bytes))
            // Compress on the writer thread itself: zstd's worker threads
            // would compete with the estimation loop for the two cores.
            .compression_threads(0)
            .create(sink)
            .map_err(mcap_err)?;
        let s_can = writer
            .add_schema(SCHEMA_CAN, "ros2msg", CAN_FRAME_MSG.as_bytes())
            .map_err(mcap_err)?;
        let s_est = writer
            .add_schema(SCHEMA_ESTIMATE, "ros2msg", estimate_msg().as_bytes())
            .map_err(mcap_err)?;
        let s_diag = writer
            .add_schema(SCHEMA_DIAGNOSTICS, "ros2msg", diagnostics_msg().as_bytes())
            .map_err(mcap_err)?;
        let none = BTreeMap::new();
        let can = writer
            .add_channel(s_can, TOPIC_CAN, "cdr", &none)
            .map_err(mcap_err)?;
        let est = writer
            .add_channel(s_est, TOPIC_ESTIMATE, "cdr", &none)
            .map_err(mcap_err)?;
        let diag = writer
            .add_channel(s_diag, TOPIC_DIAGNOSTICS, "cdr", &none)
            .map_err(mcap_err)?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.into(),
                metadata: {
                    let mut m = o.metadata.clone();
                    m.entry(SESSION_ID.into())
                        .or_insert_with(|| file_stem(&path));
                    m
                },
            })
            .map_err(mcap_err)?;
        // Schemas, channels and metadata reach the disk before the first frame.
        writer.flush().map_err(mcap_err)?;
        Ok(LogFile {
            path,
            writer,
            opened: Instant::now(),
            can,
            est,
            diag,
            seq: [0; 3],
            last_log_time: 0,
        })
    }

    fn write(
        &mut self,
        rec: &LogRecord,
        buf: &mut Vec<u8>,
        sum: &mut LogSummary,
    ) -> Result<(), LogError> {
        let (channel_id, i, log_time, publish_time) = match rec {
            LogRecord::Frame(f) => {
                encode_frame(buf, f);
                sum.frames += 1;
                (self.can, 0, f.t_ns, f.t_ns)
            }
            LogRecord::Estimate { msg, closed_ns } => {
                encode_estimate(buf, msg);
                sum.estimates += 1;
                (self.est, 1, *closed_ns, msg.header.t_publish_ns)
            }
            LogRecord::Diagnostics(d) => {
                encode_diagnostics(buf, d);
                sum.diagnostics += 1;
                (self.diag, 2, d.t_ns, d.t_ns)
            }
        };
        self.seq[i] = self.seq[i].wrapping_add(1);
        // Records in non-decreasing log time (MCAP readers, `mcap doctor
        // --strict-message-order`, chunks that do not overlap): a frame
        // stamped before the previous record (a clock that went backwards,
        // counted TIME_BACKWARDS) is logged at that record's time; its
        // message keeps the stamp it came with.
        let log_time = log_time.max(self.last_log_time);
        self.last_log_time = log_time;
        let header = MessageHeader {
            channel_id,
            sequence: self.seq[i],
            log_time,
            publish_time,
        };
        self.writer
            .write_to_known_channel(&header, buf)
            .map_err(|source| LogError::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    fn flush(&mut self) -> Result<(), LogError> {
        self.writer.flush().map_err(|source| LogError::Mcap {
            path: self.path.clone(),
            source,
        })
    }

    fn finish(mut self) -> Result<PathBuf, LogError> {
        self.writer.finish().map_err(|source| LogError::Mcap {
            path: self.path.clone(),
            source,
        })?;
        let mut sink = self.writer.into_inner();
        sink.flush().map_err(|source| LogError::Io {
            path: self.path.clone(),
            source,
        })?;
        Ok(self.path)
    }
}

/// How long the writer sleeps between drains of the queue. At 1 kHz that
/// is 40 records per wake-up; fast replay fills a tick's worth (~2,500
/// records at 500,000 frames/s) well below the queue's default 8,192.
pub const WRITER_TICK: Duration = Duration::from_millis(5);
const DRAIN_BATCH: usize = 1024;

/// The writer yields to a live estimation loop: nice +10 for this thread only
/// (Linux `setpriority` on a thread id; raising niceness needs no privilege).
fn lower_priority() {
    // SAFETY: plain syscalls; gettid has no arguments, setpriority takes ints.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 10);
    }
}

fn writer_thread(
    o: LogOptions,
    first: LogFile,
    rx: Receiver<LogRecord>,
    reopen: &std::sync::atomic::AtomicBool,
) -> Result<LogSummary, LogError> {
    let mut sum = LogSummary::default();
    let mut file = first;
    let mut buf = Vec::with_capacity(1024);
    if o.yield_to_loop {
        lower_priority();
    }
    let mut next_flush = Instant::now() + o.flush_every;
    loop {
        // Drain what is queued, then sleep a tick: the writer never parks on
        // the channel, so the loop's `try_send` never has a thread to wake
        // (a futex syscall and a competing thread per record otherwise).
        // At most DRAIN_BATCH records between looks at the clock: a queue
        // kept full (fast replay) must not starve the periodic flush.
        let mut open = true;
        for _ in 0..DRAIN_BATCH {
            match rx.try_recv() {
                Ok(rec) => file.write(&rec, &mut buf, &mut sum)?,
                Err(TryRecvError::Empty) => {
                    let left = next_flush.saturating_duration_since(Instant::now());
                    std::thread::sleep(WRITER_TICK.min(left));
                    break;
                }
                Err(TryRecvError::Disconnected) => {
                    open = false;
                    break;
                }
            }
        }
        if !open {
            break;
        }
        if Instant::now() >= next_flush {
            file.flush()?;
            next_flush = Instant::now() + o.flush_every;
            let size = std::fs::metadata(&file.path).map(|m| m.len()).unwrap_or(0);
            let asked = reopen.swap(false, std::sync::atomic::Ordering::Relaxed);
            if asked || size >= o.rotate_bytes || file.opened.elapsed() >= o.rotate_after {
                let next = LogFile::create(&o)?;
                let done = std::mem::replace(&mut file, next);
                sum.files.push(done.finish()?);
            }
        }
    }
    sum.files.push(file.finish()?);
    Ok(sum)
}

/// The name of the metadata record every log starts with.
pub const METADATA_NAME: &str = "uhp-daemon";
/// Its key naming the session: the stem of the run's first file (rotated
/// files of one run share it).
pub const SESSION_ID: &str = "session_id";

fn file_stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// A new file `PREFIX-YYYYMMDDTHHMMSSZ-NNN.mcap` that did not exist before
/// (create_new: a restarted daemon never overwrites an old log).
fn new_file(dir: &Path, prefix: &str) -> Result<(PathBuf, File), LogError> {
    let stamp = utc_stamp(std::time::SystemTime::now());
    for n in 0..10_000 {
        let path = dir.join(format!("{prefix}-{stamp}-{n:03}.mcap"));
        match OpenOptions::new().write(true).create_new(true).open(&path) {
            Ok(f) => return Ok((path, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(source) => return Err(LogError::Io { path, source }),
        }
    }
    Err(LogError::Io {
        path: dir.to_path_buf(),
        source: std::io::Error::other("no free log file name"),
    })
}

/// `YYYYMMDDTHHMMSSZ` (civil-from-days, no date crate needed).
pub fn utc_stamp(t: std::time::SystemTime) -> String {
    let secs = t
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// The MCAP files of `path`: the file itself, or a directory's `*.mcap`
/// files in name (= time) order.
pub fn log_files(path: &Path) -> std::io::Result<Vec<PathBuf>> {
    if path.is_dir() {
        let mut v: Vec<PathBuf> = std::fs::read_dir(path)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        v.sort();
        Ok(v)
    } else {
        Ok(vec![path.to_path_buf()])
    }
}

pub use crate::mcap_read::{LogReader, Logged, MAX_RECORD_LEN};

/// What `recover` kept and skipped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Recovered {
    pub messages: u64,
    /// Metadata records (the daemon's version, configuration and DBC).
    pub metadata: u64,
    /// Damaged chunks or records left out (a cut tail is one).
    pub skipped: u64,
}

/// Everything of one log file an offline reader needs, in file order.
#[derive(Debug, Default)]
pub struct LogContents {
    /// The header record's library (e.g. `uhp-daemon 0.1.0`) and profile.
    pub library: String,
    pub profile: String,
    /// Every metadata record: (name, key-values).
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// (topic, schema name) of every channel, by channel id.
    pub channels: Vec<(String, String)>,
    pub estimates: Vec<EstimateMessage>,
    pub diagnostics: Vec<DiagnosticsRecord>,
    /// Raw CAN frames counted, not kept.
    pub frames: u64,
    /// The data-end record was reached (the writer finished the file).
    pub complete: bool,
    /// Damaged pieces skipped (a chunk failing its CRC, a cut tail, an
    /// undecodable message); reading went on after each.
    pub skipped: u64,
    /// Why the first of them was skipped (and how many more were).
    pub problem: Option<String>,
    /// File size (bytes).
    pub bytes: u64,
}

/// Reads a whole log through [`crate::mcap_read::Records`]: messages only from
/// chunks whose CRC checks, a damaged piece skipped and reading resumed.
pub fn read_contents(path: &Path) -> std::io::Result<LogContents> {
    use crate::mcap_read::{Item, Records};
    let mut records = Records::open(path)?;
    let mut out = LogContents {
        bytes: std::fs::metadata(path)?.len(),
        ..Default::default()
    };
    let mut first_problem = None;
    while let Some(item) = records.next() {
        let decoded = match item {
            Item::Metadata(m) => {
                out.metadata.push((m.name, m.metadata));
                Ok(())
            }
            Item::Corrupt(why) => Err(why),
            Item::Message { header, data } => {
                match records
                    .channels
                    .get(&header.channel_id)
                    .map(|c| c.topic.as_str())
                {
                    Some(TOPIC_ESTIMATE) => decode_estimate(&data)
                        .map(|m| out.estimates.push(m))
                        .map_err(|e| format!("{TOPIC_ESTIMATE} message: {e}")),
                    Some(TOPIC_DIAGNOSTICS) => decode_diagnostics(&data)
                        .map(|d| out.diagnostics.push(d))
                        .map_err(|e| format!("{TOPIC_DIAGNOSTICS} message: {e}")),
                    Some(TOPIC_CAN) => {
                        out.frames += 1;
                        Ok(())
                    }
                    Some(_) => Ok(()),
                    None => Err(format!("message on unknown channel {}", header.channel_id)),
                }
            }
        };
        if let Err(why) = decoded {
            out.skipped += 1;
            first_problem.get_or_insert(why);
        }
    }
    out.problem = first_problem.map(|why| match out.skipped {
        1 => why,
        n => format!("{why} (and {} more damaged pieces skipped)", n - 1),
    });
    if let Some(h) = records.header.take() {
        out.library = h.library;
        out.profile = h.profile;
    }
    out.complete = records.reached_end;
    let mut channels: Vec<_> = records.channels.values().collect();
    channels.sort_by_key(|c| c.id);
    out.channels = channels
        .into_iter()
        .map(|c| {
            let schema = records.schemas.get(&c.schema_id);
            (
                c.topic.clone(),
                schema.map(|s| s.header.name.clone()).unwrap_or_default(),
            )
        })
        .collect();
    Ok(out)
}

/// Rewrite a cut or damaged log into a complete one (what `mcap recover`
/// does): every message of an intact chunk, every metadata record, with the
/// original schema and channel ids.
pub fn recover(input: &Path, output: &Path) -> Result<Recovered, LogError> {
    let io = |source, p: &Path| LogError::Io {
        path: p.to_path_buf(),
        source,
    };
    let mcap_err = |source| LogError::Mcap {
        path: output.into(),
        source,
    };
    let mut records = crate::mcap_read::Records::open(input).map_err(|e| io(e, input))?;
    let out = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(output)
        .map_err(|e| io(e, output))?;
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!("uhp-daemon ", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        .create(BufWriter::new(out))
        .map_err(mcap_err)?;
    let mut added = std::collections::HashSet::new();
    let mut n = Recovered::default();
    while let Some(item) = records.next() {
        match item {
            crate::mcap_read::Item::Message { header, data } => {
                let id = header.channel_id;
                if added.insert(id) {
                    let Some(c) = records.channels.get(&id).cloned() else {
                        n.skipped += 1;
                        added.remove(&id);
                        continue;
                    };
                    if let Some(s) = records.schemas.get(&c.schema_id) {
                        w.add_schema_with_id(
                            s.header.id,
                            &s.header.name,
                            &s.header.encoding,
                            &s.data,
                        )
                        .map_err(mcap_err)?;
                    }
                    w.add_channel_with_id(
                        c.id,
                        c.schema_id,
                        &c.topic,
                        &c.message_encoding,
                        &c.metadata,
                    )
                    .map_err(mcap_err)?;
                }
                w.write_to_known_channel(&header, &data).map_err(mcap_err)?;
                n.messages += 1;
            }
            crate::mcap_read::Item::Metadata(m) => {
                w.write_metadata(&m).map_err(mcap_err)?;
                n.metadata += 1;
            }
            crate::mcap_read::Item::Corrupt(_) => n.skipped += 1,
        }
    }
    w.finish().map_err(mcap_err)?;
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamp_is_civil_time() {
        let t = std::time::UNIX_EPOCH + Duration::from_secs(1_700_000_000);
        assert_eq!(utc_stamp(t), "20231114T221320Z");
    }

    #[test]
    fn diagnostics_round_trip_through_cdr() {
        let mut d = Diagnostics {
            t_ns: 77,
            counters: Counters::default(),
            cycle_flags_seen: 3,
            estimate_flags_seen: 9,
            bus_silent: true,
            subscribers: 2,
            progress: 0.25,
        };
        d.counters.lost_sync = 5;
        d.counters.error_classes[6] = 4;
        let mut b = Vec::new();
        encode_diagnostics(&mut b, &d);
        let r = decode_diagnostics(&b).unwrap();
        let names = counter_fields(&d.counters);
        let at = |n: &str| names.iter().position(|(k, _)| *k == n).unwrap();
        assert_eq!(r.t_ns, 77);
        assert_eq!(r.counters[at("lost_sync")], 5);
        assert_eq!(r.counters[at("bus_off")], 4);
        assert_eq!(r.error_classes[6], 4);
        assert_eq!(
            (r.cycle_flags_seen, r.estimate_flags_seen, r.subscribers),
            (3, 9, 2)
        );
        assert!(r.bus_silent && r.progress == 0.25);
        assert!(decode_diagnostics(&b[..b.len() - 3]).is_err());
    }

    #[test]
    fn frame_and_estimate_round_trip_through_cdr() {
        let f = CanFrame {
            t_ns: 123,
            id: 0x181,
            dlc: 8,
            data: [1, 2, 3, 4, 5, 6, 7, 8],
            ..Default::default()
        };
        let mut b = Vec::new();
        encode_frame(&mut b, &f);
        assert_eq!(b.len(), 4 + 24);
        assert_eq!(decode_frame(&b).unwrap(), f);
        let mut e = Estimate::invalid(0.5, uhp_dyn::Flags::MISSING_INPUT);
        e.x_cn = [1.0, -2.0, 3.5];
        let m = EstimateMessage {
            header: CycleHeader {
                sequence: 9,
                sync_counter: -1,
                ..Default::default()
            },
            estimate: e,
        };
        encode_estimate(&mut b, &m);
        let back = decode_estimate(&b).unwrap();
        assert_eq!(back.header, m.header);
        assert_eq!(back.estimate.x_cn, e.x_cn);
        assert_eq!(back.estimate.flags, e.flags);
        assert!(back.estimate.q[0].is_nan());
        assert!(estimate_msg().contains("float64[3] x_cn\n"));
    }
}
