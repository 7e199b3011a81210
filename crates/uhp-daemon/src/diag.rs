//! Counters of everything that went wrong (or right), and the daemon's own
//! cycle flags. Plain integers: updated in the 1 kHz loop without allocation,
//! logged once a second on the diagnostics channel.
//!
//! Status and diagnostic lines go to stderr through [`say`]: a write that
//! fails (stderr on a full disk, a closed pipe or journal) is counted, never a
//! panic, so that output can never stop the estimation loop.

use std::sync::atomic::{AtomicU64, Ordering};

static LOST_LINES: AtomicU64 = AtomicU64::new(0);

/// Write one line to stderr. No allocation (stderr is unbuffered and
/// `format_args!` formats in place); a failed write is counted in
/// [`lost_lines`].
pub fn say(args: std::fmt::Arguments) {
    use std::io::Write;
    let mut e = std::io::stderr().lock();
    if e.write_fmt(args).and_then(|_| e.write_all(b"\n")).is_err() {
        LOST_LINES.fetch_add(1, Ordering::Relaxed);
    }
}

/// Lines [`say`] could not write since start.
pub fn lost_lines() -> u64 {
    LOST_LINES.load(Ordering::Relaxed)
}

/// `eprintln!` that never panics: see [`say`].
#[macro_export]
macro_rules! say {
    ($($t:tt)*) => { $crate::diag::say(format_args!($($t)*)) };
}

/// Daemon cycle flags (payload header `cycle_flags`), a bit set.
pub mod cycle_flags {
    /// The SYNC counter (or SYNC timing) jumped before this cycle: SYNCs were lost.
    pub const SYNC_GAP: u32 = 1 << 0;
    /// Closed by the timeout, not by the next SYNC or by completion.
    pub const TIMEOUT: u32 = 1 << 1;
    /// At least one expected message is missing (see `missing_messages`).
    pub const MISSING_MESSAGE: u32 = 1 << 2;
    /// At least one message holds an old value (see `stale_messages`).
    pub const STALE_MESSAGE: u32 = 1 << 3;
    /// A frame with a known id had the wrong DLC (truncated or padded).
    pub const WRONG_DLC: u32 = 1 << 4;
    /// A frame with an id the DBC does not know.
    pub const UNKNOWN_ID: u32 = 1 << 5;
    /// A decoded value was outside its DBC range (its channel is NaN).
    pub const OUT_OF_RANGE: u32 = 1 << 6;
    /// An error frame was received (bus errors; see diagnostics).
    pub const ERROR_FRAME: u32 = 1 << 7;
    /// A message came twice in one cycle (a copy: the first was kept; other
    /// data: see LATE_FRAME).
    pub const DUPLICATE: u32 = 1 << 8;
    /// A drive statusword has its fault bit set.
    pub const DRIVE_FAULT: u32 = 1 << 9;
    /// Closed on the fixed period (no-SYNC mode).
    pub const NO_SYNC: u32 = 1 << 10;
    /// A remote (RTR) frame on a known id.
    pub const REMOTE_FRAME: u32 = 1 << 11;
    /// The source reported malformed input (garbage line or record).
    pub const MALFORMED_INPUT: u32 = 1 << 12;
    /// A frame timestamp went backwards.
    pub const TIME_BACKWARDS: u32 = 1 << 13;
    /// Closed because the source ended.
    pub const END_OF_STREAM: u32 = 1 << 14;
    /// The bus was silent for longer than `bus.silent_after_ms` before this cycle.
    pub const AFTER_SILENCE: u32 = 1 << 15;
    /// A log record was dropped (writer queue full).
    pub const LOG_DROPPED: u32 = 1 << 16;
    /// A message came twice with different data: the first was the previous
    /// cycle's frame, arriving late; the second (this cycle's) was used.
    pub const LATE_FRAME: u32 = 1 << 17;

    pub const NAMES: [&str; 18] = [
        "sync_gap",
        "timeout",
        "missing_message",
        "stale_message",
        "wrong_dlc",
        "unknown_id",
        "out_of_range",
        "error_frame",
        "duplicate",
        "drive_fault",
        "no_sync",
        "remote_frame",
        "malformed_input",
        "time_backwards",
        "end_of_stream",
        "after_silence",
        "log_dropped",
        "late_frame",
    ];
}

/// Monotonic counters since start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    pub frames: u64,
    pub frames_decoded: u64,
    pub unknown_id: u64,
    pub wrong_dlc: u64,
    pub remote_frames: u64,
    pub out_of_range_values: u64,
    pub error_frames: u64,
    /// Error frames per class bit (frame::err_class::NAMES).
    pub error_classes: [u64; 9],
    pub malformed_input: u64,
    pub duplicates: u64,
    /// Duplicates with different data (a late frame, see LATE_FRAME).
    pub late_frames: u64,
    /// Frames that belonged to no open cycle (before the first SYNC, after a
    /// cycle closed early, after a timeout).
    pub outside_cycle: u64,
    pub sync_frames: u64,
    pub lost_sync: u64,
    pub cycles: u64,
    pub cycles_incomplete: u64,
    pub cycles_timeout: u64,
    pub missing_messages: u64,
    pub stale_messages: u64,
    pub silent_events: u64,
    pub drive_faults: u64,
    pub time_backwards: u64,
    pub log_dropped: u64,
    pub published: u64,
    pub publish_errors: u64,
    /// Cycles whose estimate carried any of uhp_dyn::Flags::UNTRUSTED.
    pub untrusted_estimates: u64,
    /// Cycles whose estimate carried uhp_dyn::Flags::SENSOR_STUCK.
    pub stuck_sensor: u64,
    /// Values the simulated robot had to clamp to fit the DBC.
    pub encode_clamped: u64,
    /// Status and diagnostic lines that could not be written to stderr.
    pub stderr_lost_lines: u64,
    /// Estimates that subscribers lost (overwritten in a full buffer), as
    /// they reported them (`losses`).
    pub subscriber_lost: u64,
    /// Diagnostics records that could not be published over iceoryx2.
    pub diagnostics_publish_errors: u64,
}

/// One diagnostics record: the counters plus what was seen in the last period.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Diagnostics {
    pub t_ns: u64,
    pub counters: Counters,
    /// OR of cycle flags since the previous record.
    pub cycle_flags_seen: u32,
    /// OR of estimate flags since the previous record.
    pub estimate_flags_seen: u32,
    pub bus_silent: bool,
    /// Subscribers connected to the estimate service (last publish).
    pub subscribers: u32,
    /// Replay progress 0..1, or -1 for a live source.
    pub progress: f64,
}

impl Counters {
    /// Frames rejected by decoding, of any kind.
    pub fn bad_frames(&self) -> u64 {
        self.unknown_id + self.wrong_dlc + self.remote_frames + self.malformed_input
    }
}
