//! `candump -L` log files: `(1436509052.249713) can0 123#DEADBEEF`.
//! Remote frames are `123#R` (optionally `R<dlc>`), extended ids have 8 hex
//! digits, error frames carry CAN_ERR_FLAG in an 8-digit id. CAN FD (`##`)
//! and anything else that does not parse is malformed input, not a panic;
//! so is a line that is not UTF-8 or longer than [`MAX_LINE`] (the next line
//! is read as usual).

use super::{FrameFeed, SourceError};
use crate::frame::{CanFrame, CAN_EFF_FLAG, CAN_ERR_FLAG, CAN_RTR_FLAG};
use std::io::{BufRead, BufReader, Read};
use std::path::Path;

/// Why a line is not a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LineError {
    Timestamp,
    Interface,
    Identifier,
    Data,
    CanFd,
}

impl LineError {
    pub fn as_str(self) -> &'static str {
        match self {
            LineError::Timestamp => "candump: bad timestamp",
            LineError::Interface => "candump: missing interface or frame",
            LineError::Identifier => "candump: bad identifier",
            LineError::Data => "candump: bad data",
            LineError::CanFd => "candump: CAN FD frame (not supported)",
        }
    }
}

/// Parse one `candump -L` line.
pub fn parse_line(line: &str) -> Result<CanFrame, LineError> {
    let mut parts = line.split_ascii_whitespace();
    let ts = parts.next().ok_or(LineError::Timestamp)?;
    let ts = ts
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or(LineError::Timestamp)?;
    let (sec, frac) = ts.split_once('.').ok_or(LineError::Timestamp)?;
    let sec: u64 = sec.parse().map_err(|_| LineError::Timestamp)?;
    if frac.is_empty() || frac.len() > 9 || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return Err(LineError::Timestamp);
    }
    let frac_ns: u64 =
        frac.parse::<u64>().map_err(|_| LineError::Timestamp)? * 10u64.pow(9 - frac.len() as u32);
    let t_ns = sec
        .checked_mul(1_000_000_000)
        .and_then(|s| s.checked_add(frac_ns))
        .ok_or(LineError::Timestamp)?;
    let _iface = parts.next().ok_or(LineError::Interface)?;
    let frame = parts.next().ok_or(LineError::Interface)?;
    let (id, data) = frame.split_once('#').ok_or(LineError::Identifier)?;
    if data.starts_with('#') {
        return Err(LineError::CanFd);
    }
    if id.is_empty()
        || !(id.len() == 3 || id.len() == 8)
        || !id.bytes().all(|b| b.is_ascii_hexdigit())
    {
        return Err(LineError::Identifier);
    }
    let mut word = u32::from_str_radix(id, 16).map_err(|_| LineError::Identifier)?;
    // Eight digits: a 29-bit id, or an error frame (CAN_ERR_FLAG + class
    // bits). The RTR and EFF flag bits are never part of the text (a fuzz
    // finding: `57638894#60` became a remote frame and lost its data).
    if id.len() == 8 && word & (CAN_EFF_FLAG | CAN_RTR_FLAG) != 0 {
        return Err(LineError::Identifier);
    }
    if id.len() == 8 && word & CAN_ERR_FLAG == 0 {
        word |= CAN_EFF_FLAG;
    }
    if id.len() == 3 && word > 0x7FF {
        return Err(LineError::Identifier);
    }
    let mut bytes = [0u8; 8];
    let dlc;
    if let Some(r) = data.strip_prefix(['R', 'r']) {
        word |= CAN_RTR_FLAG;
        dlc = if r.is_empty() {
            0
        } else {
            r.parse::<u8>()
                .ok()
                .filter(|d| *d <= 8)
                .ok_or(LineError::Data)?
        };
    } else {
        let data = data.split('_').next().unwrap_or(""); // len8_dlc suffix
        if data.len() % 2 != 0 || data.len() > 16 || !data.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(LineError::Data);
        }
        for (i, b) in bytes.iter_mut().enumerate().take(data.len() / 2) {
            *b = u8::from_str_radix(&data[2 * i..2 * i + 2], 16).map_err(|_| LineError::Data)?;
        }
        dlc = (data.len() / 2) as u8;
    }
    Ok(CanFrame::from_id_word(t_ns, word, dlc, bytes))
}

/// Format a frame as a `candump -L` line (microsecond timestamps, like candump).
pub fn format_line(f: &CanFrame, iface: &str) -> String {
    let id = if f.error {
        format!("{:08X}", CAN_ERR_FLAG | f.id)
    } else if f.extended {
        format!("{:08X}", f.id)
    } else {
        format!("{:03X}", f.id)
    };
    let data = if f.rtr {
        if f.dlc > 0 {
            format!("R{}", f.dlc)
        } else {
            "R".to_string()
        }
    } else {
        f.payload().iter().map(|b| format!("{b:02X}")).collect()
    };
    format!(
        "({}.{:06}) {iface} {id}#{data}",
        f.t_ns / 1_000_000_000,
        f.t_ns % 1_000_000_000 / 1000
    )
}

/// What a candump replay reads, and the command that writes it.
pub const EXPECTED_FORMAT: &str = "expected `candump -L` lines such as \
`(1436509052.249713) can0 123#DEADBEEF`, as `candump -L can0 > session.log` writes them \
(plain `candump can0` output has no timestamps and cannot be replayed)";

/// The longest line read as a line (a `candump -L` line of a classic frame
/// is under 60 bytes): a longer one is malformed input, the reader goes on
/// after its newline and never holds more than this.
pub const MAX_LINE: usize = 1024;

/// An over-long line is reported once per this many bytes skipped, so that
/// a reader of an endless line (`/dev/zero`) still returns to the loop.
pub const SKIP_REPORT_BYTES: u64 = 16 << 20;

pub struct CandumpFeed<R> {
    reader: BufReader<R>,
    line: Vec<u8>,
    /// Inside an over-long line: bytes skipped since the last report.
    skipping: Option<u64>,
    failed: bool,
    read: u64,
    total: u64,
    name: String,
    /// The file's name for positions (`path:line`).
    file: String,
    /// 1-based number of the line read last.
    line_no: u64,
}

impl CandumpFeed<std::fs::File> {
    pub fn open(path: &Path) -> Result<Self, SourceError> {
        let f = std::fs::File::open(path).map_err(|e| SourceError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        let total = f.metadata().map(|m| m.len()).unwrap_or(0);
        let mut feed = CandumpFeed::new(f, total, format!("candump log {}", path.display()));
        feed.file = path.display().to_string();
        Ok(feed)
    }
}

/// What one bounded read of a line gave.
enum Line {
    /// A line of at most MAX_LINE bytes is in `line` (newline removed).
    Complete,
    /// The line is longer than MAX_LINE (or another SKIP_REPORT_BYTES of it).
    TooLong,
    End,
    Failed,
}

impl<R: Read> CandumpFeed<R> {
    pub fn new(r: R, total: u64, name: String) -> Self {
        CandumpFeed {
            reader: BufReader::new(r),
            line: Vec::with_capacity(MAX_LINE),
            skipping: None,
            failed: false,
            read: 0,
            total,
            name,
            file: "candump log".into(),
            line_no: 0,
        }
    }

    /// Bytes of the line buffer (bounded by MAX_LINE whatever the input).
    pub fn line_capacity(&self) -> usize {
        self.line.capacity()
    }

    fn next_line(&mut self) -> Line {
        self.line.clear();
        if self.skipping.is_none() {
            self.line_no += 1;
        }
        loop {
            let buf = match self.reader.fill_buf() {
                Ok(b) => b,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(_) => return Line::Failed,
            };
            if buf.is_empty() {
                // The last line may lack its newline.
                return match self.skipping.take() {
                    Some(_) => Line::End,
                    None if self.line.is_empty() => Line::End,
                    None => Line::Complete,
                };
            }
            let newline = buf.iter().position(|&b| b == b'\n');
            let take = newline.map_or(buf.len(), |i| i + 1);
            if let Some(skipped) = self.skipping.as_mut() {
                *skipped += take as u64;
                let report = *skipped >= SKIP_REPORT_BYTES;
                self.reader.consume(take);
                self.read += take as u64;
                if newline.is_some() {
                    // The over-long line ends; the next one is read now.
                    self.skipping = None;
                    self.line_no += 1;
                } else if report {
                    self.skipping = Some(0);
                    return Line::TooLong;
                }
                continue;
            }
            let data = newline.map_or(buf, |i| &buf[..i]);
            if self.line.len() + data.len() > MAX_LINE {
                self.reader.consume(take);
                self.read += take as u64;
                if newline.is_none() {
                    self.skipping = Some(0);
                }
                return Line::TooLong;
            }
            self.line.extend_from_slice(data);
            self.reader.consume(take);
            self.read += take as u64;
            if newline.is_some() {
                return Line::Complete;
            }
        }
    }
}

impl<R: Read> FrameFeed for CandumpFeed<R> {
    fn next_frame(&mut self) -> Option<Result<CanFrame, &'static str>> {
        if self.failed {
            return None;
        }
        loop {
            match self.next_line() {
                Line::End => return None,
                Line::Failed => {
                    self.failed = true;
                    return Some(Err("candump: read error (end of the log)"));
                }
                Line::TooLong => return Some(Err("candump: line longer than 1024 bytes")),
                Line::Complete => {}
            }
            let Ok(l) = std::str::from_utf8(&self.line) else {
                return Some(Err("candump: line is not UTF-8"));
            };
            let l = l.trim();
            if l.is_empty() || l.starts_with('#') {
                continue;
            }
            return Some(parse_line(l).map_err(LineError::as_str));
        }
    }

    fn progress(&self) -> Option<f64> {
        (self.total > 0).then(|| (self.read as f64 / self.total as f64).min(1.0))
    }

    fn position(&self) -> Option<String> {
        Some(format!("{}:{}", self.file, self.line_no))
    }

    fn expected_format(&self) -> Option<&'static str> {
        Some(EXPECTED_FORMAT)
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_candump_forms() {
        let f = parse_line("(1436509052.249713) can0 181#0102030405060708").unwrap();
        assert_eq!(
            (f.t_ns, f.id, f.dlc, f.data[7]),
            (1_436_509_052_249_713_000, 0x181, 8, 8)
        );
        let e = parse_line("(1.000001) can0 12345678#AA").unwrap();
        assert!(e.extended && e.id == 0x12345678);
        let r = parse_line("(1.000001) vcan0 190#R4").unwrap();
        assert!(r.rtr && r.dlc == 4);
        let err = parse_line("(1.000001) can0 20000040#0000000000000000").unwrap();
        assert!(err.error && err.id == 0x40);
        assert_eq!(parse_line("(1.0) can0 080#").unwrap().dlc, 0);
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        use LineError::*;
        for (l, want) in [
            ("garbage", Timestamp),
            ("(x.1) can0 080#01", Timestamp),
            ("(1.1) can0", Interface),
            ("(1.1) can0 08G#01", Identifier),
            ("(1.1) can0 080#0", Data),
            ("(1.1) can0 080#001122334455667788", Data),
            ("(1.1) can0 123##1AA", CanFd),
            ("(1.1) can0 FFF#00", Identifier),
            ("(1.1) can0 080#R9", Data),
            ("(1.1) can0 57638894#60", Identifier),
            ("(1.1) can0 9FFFFFFF#00", Identifier),
            ("(99999999999999999999.1) can0 080#01", Timestamp),
        ] {
            assert_eq!(parse_line(l), Err(want), "{l}");
        }
    }

    #[test]
    fn bad_bytes_and_endless_lines_cost_one_line_and_bounded_memory() {
        let good = "(1.000001) can0 080#01\n";
        let mut log = Vec::new();
        log.extend_from_slice(good.as_bytes());
        log.extend_from_slice(b"\xff\xfe garbage\n");
        log.extend_from_slice(good.as_bytes());
        log.extend(std::iter::repeat_n(b'0', 3 * MAX_LINE));
        log.extend_from_slice(b"\n");
        log.extend_from_slice(good.as_bytes());
        log.extend(std::iter::repeat_n(
            0u8,
            (SKIP_REPORT_BYTES * 2) as usize + 16 * MAX_LINE,
        ));
        let n = log.len() as u64;
        let mut feed = CandumpFeed::new(&log[..], n, "test".into());
        let mut items = Vec::new();
        while let Some(i) = feed.next_frame() {
            items.push(i.map(|f| f.id));
        }
        assert_eq!(
            items,
            [
                Ok(0x080),
                Err("candump: line is not UTF-8"),
                Ok(0x080),
                Err("candump: line longer than 1024 bytes"),
                Ok(0x080),
                Err("candump: line longer than 1024 bytes"),
                Err("candump: line longer than 1024 bytes"),
                Err("candump: line longer than 1024 bytes"),
            ]
        );
        assert!(
            feed.line_capacity() <= 2 * MAX_LINE,
            "{}",
            feed.line_capacity()
        );
        assert_eq!(feed.progress(), Some(1.0));
    }

    #[test]
    fn format_and_parse_round_trip() {
        let mut frames = vec![
            CanFrame::data(1_700_000_000_123_456_000, 0x181, &[1, 2, 3, 4, 5, 6, 7, 8]),
            CanFrame::data(5_000, 0x080, &[]),
            CanFrame {
                t_ns: 7_000,
                id: 0x1ABCDEF,
                extended: true,
                dlc: 2,
                data: [9, 8, 0, 0, 0, 0, 0, 0],
                ..Default::default()
            },
            CanFrame {
                t_ns: 8_000,
                id: 0x40,
                error: true,
                dlc: 8,
                ..Default::default()
            },
        ];
        frames.push(CanFrame {
            t_ns: 9_000,
            id: 0x190,
            rtr: true,
            dlc: 4,
            ..Default::default()
        });
        for f in frames {
            let l = format_line(&f, "can0");
            assert_eq!(parse_line(&l).unwrap(), f, "{l}");
        }
    }
}
