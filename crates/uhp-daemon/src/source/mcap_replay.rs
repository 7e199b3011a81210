//! Replay of the daemon's own MCAP logs: the raw CAN channel, frame for
//! frame. A file cut by SIGKILL replays up to its last flushed chunk; a
//! damaged chunk is skipped and the replay goes on with the next intact one.

use super::{FrameFeed, SourceError};
use crate::frame::CanFrame;
use crate::mcap_read::{log_files, LogReader, Logged};
use std::path::{Path, PathBuf};

pub struct McapFeed {
    files: Vec<PathBuf>,
    next_file: usize,
    reader: Option<LogReader>,
    sizes: Vec<u64>,
    done_bytes: u64,
    total: u64,
    name: String,
}

impl McapFeed {
    pub fn open(path: &Path) -> Result<McapFeed, SourceError> {
        let err = |reason: String| SourceError::File {
            path: path.display().to_string(),
            reason,
        };
        let files = log_files(path).map_err(|e| err(e.to_string()))?;
        if files.is_empty() {
            return Err(err("no .mcap files".into()));
        }
        let sizes: Vec<u64> = files
            .iter()
            .map(|f| std::fs::metadata(f).map(|m| m.len()).unwrap_or(0))
            .collect();
        for f in &files {
            std::fs::File::open(f).map_err(|e| err(format!("{}: {e}", f.display())))?;
        }
        Ok(McapFeed {
            total: sizes.iter().sum(),
            name: format!("MCAP log {} ({} file(s))", path.display(), files.len()),
            files,
            next_file: 0,
            reader: None,
            sizes,
            done_bytes: 0,
        })
    }
}

impl FrameFeed for McapFeed {
    fn next_frame(&mut self) -> Option<Result<CanFrame, &'static str>> {
        loop {
            if self.reader.is_none() {
                let path = self.files.get(self.next_file)?;
                self.next_file += 1;
                match LogReader::open(path) {
                    Ok(r) => self.reader = Some(r),
                    Err(_) => return Some(Err("mcap: cannot open a log file")),
                }
            }
            match self.reader.as_mut().and_then(Iterator::next) {
                Some(Ok(Logged::Frame(f))) => return Some(Ok(f)),
                Some(Ok(_)) => continue,
                // A chunk that fails its CRC, a damaged record, a cut tail:
                // skipped (counted and flagged by the loop), reading goes on.
                Some(Err(_)) => return Some(Err("mcap: damaged chunk or record skipped")),
                None => self.finish_file(),
            }
        }
    }

    fn progress(&self) -> Option<f64> {
        let current = self.reader.as_ref().map_or(0, LogReader::bytes_read);
        (self.total > 0).then(|| ((self.done_bytes + current) as f64 / self.total as f64).min(1.0))
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}

impl McapFeed {
    fn finish_file(&mut self) {
        self.reader = None;
        if let Some(s) = self.sizes.get(self.next_file.wrapping_sub(1)) {
            self.done_bytes += s;
        }
    }
}
