//! Writing the MCAP log: compression and file writes happen on a writer
//! thread fed by a bounded channel, with rotation by size and age and a new
//! file on request (SIGHUP); the estimation loop only ever `try_send`s
//! (realtime) or `send`s (fast replay). Record layouts: [`crate::mcap_schema`].

use crate::diag::Diagnostics;
use crate::frame::CanFrame;
use crate::mcap_schema::*;
use crate::payload::EstimateMessage;
use crossbeam_channel::{bounded, Receiver, Sender, TryRecvError, TrySendError};
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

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
    /// Records queued for the writer. The writer runs at the daemon's own
    /// priority (never below other local processes, such as a viewer or
    /// its clients: a starved writer loses the clinical record); the queue
    /// covers a writer stall of `queue` / ~8,000 records per second.
    pub queue: usize,
    /// Written as a metadata record at the start of every file.
    pub metadata: BTreeMap<String, String>,
}

impl LogOptions {
    /// The options of the configuration's `[outputs]`; `metadata`: the
    /// record every file starts with.
    pub fn of(o: &crate::config::OutputsConfig, metadata: BTreeMap<String, String>) -> LogOptions {
        LogOptions {
            dir: o.mcap_dir.clone(),
            prefix: o.mcap_prefix.clone(),
            compression: o.compression == crate::config::Compression::Zstd,
            chunk_bytes: o.chunk_bytes,
            rotate_bytes: o.rotate_mib << 20,
            rotate_after: Duration::from_secs(o.rotate_s),
            flush_every: Duration::from_millis(o.flush_ms),
            fsync: o.fsync,
            queue: o.log_queue,
            metadata,
        }
    }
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
        create_log_dir(&opts.dir).map_err(|source| LogError::Io {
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
/// records at 500,000 frames/s) well below the queue's default 24,576.
pub const WRITER_TICK: Duration = Duration::from_millis(5);
const DRAIN_BATCH: usize = 1024;

fn writer_thread(
    o: LogOptions,
    first: LogFile,
    rx: Receiver<LogRecord>,
    reopen: &std::sync::atomic::AtomicBool,
) -> Result<LogSummary, LogError> {
    let mut sum = LogSummary::default();
    let mut file = first;
    let mut buf = Vec::with_capacity(1024);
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
        match create_log_file(&path) {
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

/// Mode of every log file: the daemon's user writes, its group reads
/// (patient metadata: no one else).
pub const LOG_FILE_MODE: u32 = 0o640;
/// Mode of a log directory the daemon creates.
pub const LOG_DIR_MODE: u32 = 0o750;

/// A new log file (create_new), mode [`LOG_FILE_MODE`] whatever the umask
/// (set on the open file: outside systemd the umask is often 022 or 0).
pub fn create_log_file(path: &Path) -> std::io::Result<File> {
    use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
    let f = OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(LOG_FILE_MODE)
        .open(path)?;
    if let Err(e) = f.set_permissions(std::fs::Permissions::from_mode(LOG_FILE_MODE)) {
        let _ = std::fs::remove_file(path);
        return Err(e);
    }
    Ok(f)
}

/// The log directory and its missing parents, mode [`LOG_DIR_MODE`]
/// whatever the umask; an existing directory keeps its mode (the
/// operator's choice).
fn create_log_dir(dir: &Path) -> std::io::Result<()> {
    use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
    if dir.is_dir() {
        return Ok(());
    }
    let mut missing = Vec::new();
    let mut d = Some(dir);
    while let Some(p) = d.filter(|p| !p.as_os_str().is_empty() && !p.exists()) {
        missing.push(p);
        d = p.parent();
    }
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(LOG_DIR_MODE)
        .create(dir)?;
    for p in missing {
        std::fs::set_permissions(p, std::fs::Permissions::from_mode(LOG_DIR_MODE))?;
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamp_is_civil_time() {
        let t = std::time::UNIX_EPOCH + Duration::from_secs(1_700_000_000);
        assert_eq!(utc_stamp(t), "20231114T221320Z");
    }
}
