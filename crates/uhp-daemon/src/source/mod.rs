//! CAN sources behind one trait. Live: SocketCAN. Replays and the simulated
//! robot are [`FrameFeed`]s (frames in order, no waiting) wrapped in
//! [`Paced`], which plays them at their recorded rate or as fast as possible.

pub mod candump;
pub mod mcap_replay;
pub mod sim;
pub mod socketcan;

use crate::config::Pacing;
use crate::frame::CanFrame;
use std::time::{Duration, Instant};

/// What a source has for the loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SourceEvent {
    Frame(CanFrame),
    /// Nothing arrived within the wait.
    Idle,
    /// An input item that is not a frame (garbage log line, corrupt record).
    Malformed(&'static str),
    /// The source has no more frames.
    End,
}

#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error("cannot open CAN interface `{iface}`: {reason}")]
    Open { iface: String, reason: String },
    #[error("CAN interface `{iface}`: {source}")]
    Read {
        iface: String,
        source: std::io::Error,
    },
    #[error("cannot open {path}: {reason}")]
    File { path: String, reason: String },
    #[error("simulated robot: {0}")]
    Sim(String),
}

pub trait CanSource {
    /// The next event, waiting at most `max_wait` (live and paced sources).
    fn next(&mut self, max_wait: Duration) -> Result<SourceEvent, SourceError>;
    /// The current time on the frame clock (ns since the epoch) for a source
    /// whose frames arrive in real time; `None` for one played as fast as possible.
    fn now_ns(&self) -> Option<u64>;
    /// Fraction of a replay done (0..=1); `None` for a live source.
    fn progress(&self) -> Option<f64> {
        None
    }
    /// Values the source had to clamp to encode (the simulated robot).
    fn encode_clamped(&self) -> u64 {
        0
    }
    /// Played as fast as possible (outputs may block instead of dropping).
    fn is_fast(&self) -> bool {
        self.now_ns().is_none()
    }
    /// Where the last item was read (a log's `path:line`), for messages.
    fn position(&self) -> Option<String> {
        None
    }
    /// The input format a replay expects and how to make it, for messages
    /// about input that is not in it.
    fn expected_format(&self) -> Option<&'static str> {
        None
    }
    fn describe(&self) -> String;
}

/// Frames in order, produced without waiting.
pub trait FrameFeed {
    /// `None` at the end; `Err` for an input item that is not a frame.
    fn next_frame(&mut self) -> Option<Result<CanFrame, &'static str>>;
    fn progress(&self) -> Option<f64> {
        None
    }
    fn encode_clamped(&self) -> u64 {
        0
    }
    /// See [`CanSource::position`].
    fn position(&self) -> Option<String> {
        None
    }
    /// See [`CanSource::expected_format`].
    fn expected_format(&self) -> Option<&'static str> {
        None
    }
    fn describe(&self) -> String;
}

/// Plays a feed on the wall clock (first frame = now) or as fast as possible.
pub struct Paced<F> {
    feed: F,
    pacing: Pacing,
    pending: Option<CanFrame>,
    /// (wall clock at the first frame, its timestamp)
    anchor: Option<(Instant, u64)>,
}

impl<F: FrameFeed> Paced<F> {
    pub fn new(feed: F, pacing: Pacing) -> Self {
        Paced {
            feed,
            pacing,
            pending: None,
            anchor: None,
        }
    }
}

impl<F: FrameFeed> CanSource for Paced<F> {
    fn next(&mut self, max_wait: Duration) -> Result<SourceEvent, SourceError> {
        let f = match self.pending.take() {
            Some(f) => f,
            None => match self.feed.next_frame() {
                None => return Ok(SourceEvent::End),
                Some(Err(why)) => return Ok(SourceEvent::Malformed(why)),
                Some(Ok(f)) => f,
            },
        };
        if self.pacing == Pacing::Fast {
            return Ok(SourceEvent::Frame(f));
        }
        let (wall, t0) = *self.anchor.get_or_insert((Instant::now(), f.t_ns));
        let due = wall + Duration::from_nanos(f.t_ns.saturating_sub(t0));
        let now = Instant::now();
        if due <= now {
            return Ok(SourceEvent::Frame(f));
        }
        let wait = due - now;
        if wait > max_wait {
            std::thread::sleep(max_wait);
            self.pending = Some(f);
            return Ok(SourceEvent::Idle);
        }
        std::thread::sleep(wait);
        Ok(SourceEvent::Frame(f))
    }

    fn now_ns(&self) -> Option<u64> {
        if self.pacing == Pacing::Fast {
            return None;
        }
        let (wall, t0) = self.anchor?;
        Some(t0 + wall.elapsed().as_nanos() as u64)
    }

    fn progress(&self) -> Option<f64> {
        self.feed.progress()
    }

    fn encode_clamped(&self) -> u64 {
        self.feed.encode_clamped()
    }

    fn is_fast(&self) -> bool {
        self.pacing == Pacing::Fast
    }

    fn position(&self) -> Option<String> {
        self.feed.position()
    }

    fn expected_format(&self) -> Option<&'static str> {
        self.feed.expected_format()
    }

    fn describe(&self) -> String {
        let how = match self.pacing {
            Pacing::Fast => "as fast as possible",
            Pacing::Realtime => "in real time",
        };
        format!("{} ({how})", self.feed.describe())
    }
}

/// Wall clock, ns since the Unix epoch (the kernel's receive-timestamp clock).
pub fn realtime_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}
