//! Reading the daemon's MCAP logs back, chunk by chunk, trusting nothing:
//! every chunk's CRC is checked before any of its messages is used, a
//! corrupt chunk or record is skipped (one `Corrupt` item) and reading goes
//! on at the next intact chunk, found by its record header if lengths are
//! damaged too. A cut tail (SIGKILL, power loss) ends the file after its last
//! complete chunk. Used by the replay, identification, `recover` and uhp-py; `recover` also
//! rewrites a damaged log into a complete one.

use crate::frame::CanFrame;
use crate::mcap_schema::{
    decode_diagnostics, decode_estimate, decode_frame, DiagnosticsRecord, TOPIC_CAN,
    TOPIC_DIAGNOSTICS, TOPIC_ESTIMATE,
};
use crate::mcap_writer::LogError;
use crate::payload::EstimateMessage;
use mcap::records::{op, Channel, Header, MessageHeader, Metadata, Record, SchemaHeader};
use std::collections::BTreeMap;
use std::collections::{HashMap, VecDeque};
use std::fs::File;
use std::io::BufWriter;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;
use std::path::PathBuf;

/// The largest record or decompressed chunk a log reader accepts (bytes).
pub const MAX_RECORD_LEN: usize = 256 << 20;

/// One item of a log's data section.
#[derive(Debug)]
pub enum Item {
    Message {
        header: MessageHeader,
        data: Vec<u8>,
    },
    Metadata(Metadata),
    /// A damaged or cut piece of the file, skipped (what and where).
    Corrupt(String),
}

/// A schema as recorded (id, name, encoding, text).
#[derive(Clone, Debug)]
pub struct Schema {
    pub header: SchemaHeader,
    pub data: Vec<u8>,
}

/// The records of one MCAP file in file order, with chunk CRCs checked.
pub struct Records {
    file: BufReader<File>,
    len: u64,
    /// Offset of the next top-level record.
    pos: u64,
    body: Vec<u8>,
    queue: VecDeque<Item>,
    done: bool,
    /// Every schema and channel seen (data section and summary).
    pub schemas: HashMap<u16, Schema>,
    pub channels: HashMap<u16, Channel>,
    /// The header record (library, profile), once read.
    pub header: Option<Header>,
    /// The data-end (or footer) record was reached: the writer finished the file.
    pub reached_end: bool,
}

/// Bytes of a record's opcode and length.
const RECORD_HEAD: u64 = 9;

impl Records {
    pub fn open(path: &Path) -> std::io::Result<Records> {
        let file = File::open(path)?;
        let len = file.metadata()?.len();
        let mut r = Records {
            file: BufReader::with_capacity(1 << 16, file),
            len,
            pos: mcap::MAGIC.len() as u64,
            body: Vec::new(),
            queue: VecDeque::new(),
            done: false,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            header: None,
            reached_end: false,
        };
        let mut magic = [0u8; 8];
        let ok = r.file.read_exact(&mut magic).is_ok() && magic == mcap::MAGIC;
        if !ok {
            r.queue
                .push_back(Item::Corrupt("no MCAP magic at the start".into()));
            r.resync(0);
        }
        // A complete file names its channels in the summary too: messages of
        // intact chunks stay readable when the chunk that defined them is not.
        r.read_summary();
        Ok(r)
    }

    /// Bytes of the file consumed so far.
    pub fn position(&self) -> u64 {
        self.pos.min(self.len)
    }

    fn read_at(&mut self, pos: u64, n: usize) -> std::io::Result<&[u8]> {
        self.file.seek(SeekFrom::Start(pos))?;
        self.body.resize(n, 0);
        self.file.read_exact(&mut self.body)?;
        Ok(&self.body)
    }

    /// (opcode, body length) of a plausible record at `pos`.
    fn head_at(&mut self, pos: u64) -> Option<(u8, u64)> {
        if pos + RECORD_HEAD > self.len {
            return None;
        }
        let h = self.read_at(pos, RECORD_HEAD as usize).ok()?;
        let len = u64::from_le_bytes(h[1..9].try_into().ok()?);
        let op = h[0];
        (len <= MAX_RECORD_LEN as u64 && pos + RECORD_HEAD + len <= self.len).then_some((op, len))
    }

    fn read_summary(&mut self) {
        // Footer: opcode, length 20, summary_start, summary_offset_start, crc; then magic.
        let Some(footer) = self.len.checked_sub(8 + RECORD_HEAD + 20) else {
            return;
        };
        let Ok(tail) = self.read_at(footer, (RECORD_HEAD + 20 + 8) as usize) else {
            return;
        };
        if tail[0] != op::FOOTER || tail[29..] != *mcap::MAGIC {
            return;
        }
        let mut p = u64::from_le_bytes(tail[9..17].try_into().unwrap_or_default());
        if p == 0 || p >= footer {
            return;
        }
        while p < footer {
            let Some((opcode, n)) = self.head_at(p) else {
                break;
            };
            if matches!(opcode, op::SCHEMA | op::CHANNEL) {
                let Ok(body) = self.read_at(p + RECORD_HEAD, n as usize) else {
                    break;
                };
                let body = body.to_vec();
                if let Ok(rec) = mcap::parse_record(opcode, &body) {
                    self.remember(&rec);
                }
            }
            p += RECORD_HEAD + n;
        }
    }

    fn remember(&mut self, rec: &Record) {
        match rec {
            Record::Schema { header, data } => {
                self.schemas.entry(header.id).or_insert_with(|| Schema {
                    header: header.clone(),
                    data: data.to_vec(),
                });
            }
            Record::Channel(c) => {
                self.channels.entry(c.id).or_insert_with(|| c.clone());
            }
            _ => {}
        }
    }

    /// The next plausible chunk record at or after `from` (a damaged length
    /// or header loses the record boundaries). Ends the file if none.
    fn resync(&mut self, from: u64) {
        const WINDOW: usize = 1 << 20;
        let mut start = from;
        let mut buf = vec![0u8; (self.len.saturating_sub(from) as usize).min(WINDOW)];
        while start + RECORD_HEAD < self.len {
            let n = ((self.len - start) as usize).min(WINDOW);
            if self.file.seek(SeekFrom::Start(start)).is_err()
                || self.file.read_exact(&mut buf[..n]).is_err()
            {
                break;
            }
            for i in 0..n {
                if buf[i] != op::CHUNK {
                    continue;
                }
                // Most candidates fail on their length: no read needed.
                if i + 9 <= n {
                    let len = u64::from_le_bytes(buf[i + 1..i + 9].try_into().unwrap_or_default());
                    if len > MAX_RECORD_LEN as u64
                        || start + i as u64 + RECORD_HEAD + len > self.len
                    {
                        continue;
                    }
                }
                if self.chunk_head_at(start + i as u64) {
                    self.pos = start + i as u64;
                    return;
                }
            }
            start += n as u64;
        }
        self.done = true;
    }

    /// A chunk record at `pos` whose lengths agree with each other and the file.
    fn chunk_head_at(&mut self, pos: u64) -> bool {
        let Some((op::CHUNK, len)) = self.head_at(pos) else {
            return false;
        };
        // start, end, uncompressed size, crc, compression (u32 length + text), records length.
        if len < 8 + 8 + 8 + 4 + 4 + 8 {
            return false;
        }
        let Ok(h) = self.read_at(pos + RECORD_HEAD, 32) else {
            return false;
        };
        let uncompressed = u64::from_le_bytes(h[16..24].try_into().unwrap_or_default());
        let c = u32::from_le_bytes(h[28..32].try_into().unwrap_or_default()) as u64;
        if c > 8 || uncompressed > MAX_RECORD_LEN as u64 || len < 32 + c + 8 {
            return false;
        }
        let Ok(tail) = self.read_at(pos + RECORD_HEAD + 32, (c + 8) as usize) else {
            return false;
        };
        let name = &tail[..c as usize];
        let compressed = u64::from_le_bytes(tail[c as usize..].try_into().unwrap_or_default());
        matches!(name, b"" | b"zstd" | b"lz4") && 32 + c + 8 + compressed == len
    }

    /// A message index record (channel id, then a byte array of entries)
    /// whose length agrees with its body.
    fn message_index_at(&mut self, pos: u64, len: u64) -> bool {
        let Ok(h) = self.read_at(pos + RECORD_HEAD, 6.min(len as usize)) else {
            return false;
        };
        h.len() == 6 && 6 + u32::from_le_bytes(h[2..6].try_into().unwrap_or_default()) as u64 == len
    }

    /// Read the top-level record at `pos` into the queue.
    fn step(&mut self) {
        let at = self.pos;
        let Some((opcode, n)) = self.head_at(at) else {
            if at < self.len {
                let cut = self.len - at;
                self.queue.push_back(Item::Corrupt(format!(
                    "damaged or cut record at byte {at} ({cut} bytes to the end)"
                )));
                self.resync(at + 1);
            } else {
                self.done = true;
            }
            return;
        };
        let plausible = match opcode {
            op::CHUNK => self.chunk_head_at(at),
            op::MESSAGE_INDEX => self.message_index_at(at, n),
            op::HEADER | op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA => true,
            op::ATTACHMENT | op::DATA_END | op::FOOTER => true,
            _ => false,
        };
        if !plausible {
            self.queue.push_back(Item::Corrupt(format!(
                "damaged record header at byte {at} (opcode {opcode:#04x})"
            )));
            self.resync(at + 1);
            return;
        }
        self.pos = at + RECORD_HEAD + n;
        if matches!(opcode, op::DATA_END | op::FOOTER) {
            // The summary follows: read at open.
            self.reached_end = true;
            self.done = true;
            return;
        }
        if !matches!(
            opcode,
            op::HEADER | op::CHUNK | op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA
        ) {
            return; // indexes, attachments: not ours to replay
        }
        let body = match self.read_at(at + RECORD_HEAD, n as usize) {
            Ok(b) => b.to_vec(),
            Err(e) => {
                self.queue
                    .push_back(Item::Corrupt(format!("record at byte {at}: {e}")));
                self.done = true;
                return;
            }
        };
        let rec = match mcap::parse_record(opcode, &body) {
            Ok(r) => r,
            Err(e) => {
                self.queue
                    .push_back(Item::Corrupt(format!("record at byte {at}: {e}")));
                self.resync(at + 1);
                return;
            }
        };
        match rec {
            Record::Chunk { header, data } => {
                if header.uncompressed_size > MAX_RECORD_LEN as u64 {
                    self.queue.push_back(Item::Corrupt(format!(
                        "chunk at byte {at}: uncompressed size {} (skipped)",
                        header.uncompressed_size
                    )));
                    return;
                }
                drop(data);
                let result = chunk_records(opcode, &body);
                if let Err(e) = &result {
                    self.queue
                        .push_back(Item::Corrupt(format!("chunk at byte {at}: {e} (skipped)")));
                    return;
                }
                for r in result.unwrap_or_default() {
                    self.take(r);
                }
            }
            other => self.take(other),
        }
    }

    fn take(&mut self, rec: Record) {
        match rec {
            Record::Message { header, data } => self.queue.push_back(Item::Message {
                header,
                data: data.into_owned(),
            }),
            Record::Metadata(m) => self.queue.push_back(Item::Metadata(m)),
            Record::Header(h) => self.header = Some(h),
            other => self.remember(&other),
        }
    }
}

/// The records of one chunk record (`opcode`, `body`), decompressed with
/// every length bounded (an inner record's too) and the CRC checked before
/// any record is returned.
fn chunk_records(opcode: u8, body: &[u8]) -> mcap::McapResult<Vec<Record<'static>>> {
    use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let opts = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_prevalidate_chunk_crcs(true)
        .with_record_length_limit(MAX_RECORD_LEN);
    let mut reader = LinearReader::new_with_options(opts);
    let head = [&[opcode][..], &(body.len() as u64).to_le_bytes()].concat();
    let mut parts = [&head[..], body];
    let mut out = Vec::new();
    while let Some(event) = reader.next_event() {
        match event? {
            LinearReadEvent::ReadRequest(n) => {
                let part = parts.iter_mut().find(|p| !p.is_empty());
                let k = part.as_ref().map_or(0, |p| p.len().min(n));
                if let Some(p) = part {
                    reader.insert(k).copy_from_slice(&p[..k]);
                    *p = &p[k..];
                }
                reader.notify_read(k);
            }
            LinearReadEvent::Record { data, opcode } => {
                out.push(mcap::parse_record(opcode, data)?.into_owned());
            }
        }
    }
    Ok(out)
}

impl Iterator for Records {
    type Item = Item;
    fn next(&mut self) -> Option<Item> {
        loop {
            if let Some(i) = self.queue.pop_front() {
                return Some(i);
            }
            if self.done {
                return None;
            }
            self.step();
        }
    }
}

/// One message read back from a log.
#[allow(clippy::large_enum_variant)]
pub enum Logged {
    Frame(CanFrame),
    Estimate(EstimateMessage),
    /// A diagnostics record (not decoded here; Python and Foxglove read them).
    Diagnostics,
}

/// A daemon log's messages, decoded. `Err` is a damaged piece that was
/// skipped (a chunk failing its CRC, a cut tail, an undecodable message);
/// reading goes on after it.
pub struct LogReader {
    records: Records,
}

impl LogReader {
    pub fn open(path: &Path) -> std::io::Result<LogReader> {
        Ok(LogReader {
            records: Records::open(path)?,
        })
    }

    /// Bytes of the file consumed so far.
    pub fn bytes_read(&self) -> u64 {
        self.records.position()
    }
}

impl Iterator for LogReader {
    type Item = Result<Logged, String>;
    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let (header, data) = match self.records.next()? {
                Item::Message { header, data } => (header, data),
                Item::Metadata(_) => continue,
                Item::Corrupt(why) => return Some(Err(why)),
            };
            let Some(topic) = self.records.channels.get(&header.channel_id) else {
                return Some(Err(format!(
                    "message on unknown channel {}",
                    header.channel_id
                )));
            };
            let r = match topic.topic.as_str() {
                TOPIC_CAN => decode_frame(&data).map(Logged::Frame),
                TOPIC_ESTIMATE => decode_estimate(&data).map(Logged::Estimate),
                TOPIC_DIAGNOSTICS => Ok(Logged::Diagnostics),
                _ => continue,
            };
            return Some(r.map_err(|e| format!("{} message: {e}", topic.topic)));
        }
    }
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
    let out = crate::mcap_writer::create_log_file(output).map_err(|e| io(e, output))?;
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
