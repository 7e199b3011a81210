//! # uhp-faults: fault injection, for tests only
//!
//! A [`FrameFeed`] wrapper that damages a clean feed (the simulated robot, a
//! candump or MCAP replay) the way a bus and its sensors fail, during chosen
//! input cycles. Used by the daemon's fault tests, the soak, the synthetic
//! fleet and docs/reliability.md; the daemon itself never wraps its source in
//! it, so it is not part of the daemon.
//!
//! Input cycle k is the span from the clean feed's k-th SYNC (k = 0 first)
//! to the next one, whatever the fault does to that SYNC.

use std::collections::{BTreeSet, VecDeque};
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use uhp_daemon::dbc::Dbc;
use uhp_daemon::frame::{err_class, CanFrame};
use uhp_daemon::source::FrameFeed;

/// A signal of the DBC by `MESSAGE.signal`, e.g. `DRIVE1_TPDO2.analog_input_1`.
pub type SignalRef = &'static str;

#[derive(Clone, Debug, PartialEq)]
pub enum FaultKind {
    /// Every frame of this id is lost (0x080: lost SYNCs, a SYNC gap).
    Drop { id: u32 },
    /// Each frame is lost with probability `p` (xorshift, seeded).
    DropRandom { p: f64, seed: u64 },
    /// Every frame of this id arrives twice.
    Duplicate { id: u32 },
    /// Every frame of this id arrives again `after_ns` later (a gateway that
    /// repeats it), before any later frame.
    Echo { id: u32, after_ns: u64 },
    /// The frame of this id arrives after `frames` later frames, stamped at
    /// its arrival (1 = swapped with the next frame: reordering).
    Delay { id: u32, frames: usize },
    /// `n` frames of an id the DBC does not know after each SYNC (bus load).
    Burst { id: u32, n: usize },
    /// The window's frames are delivered stamped all at once, at the time of
    /// the window's last frame (a USB adapter that batches).
    Batch,
    /// One error frame of these class bits after each SYNC.
    ErrorFrames { class: u32 },
    /// Bus-off: a BUS_OFF error frame, nothing during the window, then a
    /// RESTARTED error frame and the bus again.
    BusOff,
    /// The signal keeps the value it had in the window's first cycle.
    Stuck { signal: SignalRef },
    /// The signal reads `by` (physical units) more than it should.
    Offset { signal: SignalRef, by: f64 },
    /// The signal reads `value` (physical units; may be outside the DBC range).
    Set { signal: SignalRef, value: f64 },
}

#[derive(Clone, Debug, PartialEq)]
pub struct Fault {
    pub cycles: Range<u64>,
    pub kind: FaultKind,
}

impl Fault {
    pub fn new(cycles: Range<u64>, kind: FaultKind) -> Fault {
        Fault { cycles, kind }
    }
}

/// What the wrapper did, readable while the feed is inside the daemon.
#[derive(Debug, Default)]
pub struct FaultLog {
    /// Frames handed to the daemon (injected ones included).
    pub frames_out: AtomicU64,
    /// SYNC frames handed to the daemon.
    pub syncs_out: AtomicU64,
    /// Input cycles in which a fault changed anything.
    pub touched: Mutex<BTreeSet<u64>>,
}

impl FaultLog {
    pub fn frames(&self) -> u64 {
        self.frames_out.load(Ordering::Relaxed)
    }
    pub fn syncs(&self) -> u64 {
        self.syncs_out.load(Ordering::Relaxed)
    }
    pub fn touched(&self) -> BTreeSet<u64> {
        self.touched.lock().map(|t| t.clone()).unwrap_or_default()
    }
}

pub struct FaultyFeed<F> {
    inner: F,
    dbc: Dbc,
    sync_id: u32,
    faults: Vec<Fault>,
    /// Resolved (message, slot) of each fault's signal.
    targets: Vec<Option<(usize, usize)>>,
    stuck: Vec<Option<f64>>,
    rng: Vec<u64>,
    values: Vec<f64>,
    cycle: Option<u64>,
    out: VecDeque<CanFrame>,
    delayed: Vec<(usize, CanFrame)>,
    batch: Vec<CanFrame>,
    bus_off: bool,
    log: Arc<FaultLog>,
}

impl<F: FrameFeed> FaultyFeed<F> {
    /// `sync_id`: the SYNC's COB-ID (0x080 on the UHP profile). A signal
    /// reference the DBC lacks is an error naming it.
    pub fn new(inner: F, dbc: Dbc, sync_id: u32, faults: Vec<Fault>) -> Result<Self, String> {
        let mut targets = Vec::new();
        for f in &faults {
            targets.push(match &f.kind {
                FaultKind::Stuck { signal }
                | FaultKind::Offset { signal, .. }
                | FaultKind::Set { signal, .. } => Some(
                    dbc.find(signal)
                        .ok_or_else(|| format!("fault: `{signal}` is not a signal of the DBC"))?,
                ),
                _ => None,
            });
        }
        let rng = faults
            .iter()
            .map(|f| match f.kind {
                FaultKind::DropRandom { seed, .. } => seed | 1,
                _ => 1,
            })
            .collect();
        Ok(FaultyFeed {
            values: vec![f64::NAN; dbc.slots()],
            stuck: vec![None; faults.len()],
            inner,
            dbc,
            sync_id,
            faults,
            targets,
            rng,
            cycle: None,
            out: VecDeque::new(),
            delayed: Vec::new(),
            batch: Vec::new(),
            bus_off: false,
            log: Arc::new(FaultLog::default()),
        })
    }

    pub fn log(&self) -> Arc<FaultLog> {
        self.log.clone()
    }

    fn touch(&self, k: u64) {
        if let Ok(mut t) = self.log.touched.lock() {
            t.insert(k);
        }
    }

    fn error_frame(t_ns: u64, class: u32) -> CanFrame {
        CanFrame {
            t_ns,
            id: class,
            error: true,
            dlc: 8,
            ..CanFrame::default()
        }
    }

    /// Apply the faults to one clean frame; what the daemon gets goes to `out`.
    fn process(&mut self, mut f: CanFrame) {
        let is_sync = !f.error && !f.rtr && f.id == self.sync_id;
        if is_sync {
            self.cycle = Some(self.cycle.map_or(0, |k| k + 1));
        }
        let k = self.cycle.unwrap_or(0);
        let active: Vec<usize> = (0..self.faults.len())
            .filter(|&i| self.faults[i].cycles.contains(&k) && self.cycle.is_some())
            .collect();

        // Bus-off ends at the first frame after its window.
        let off_now = active
            .iter()
            .any(|&i| self.faults[i].kind == FaultKind::BusOff);
        if self.bus_off && !off_now {
            self.bus_off = false;
            self.out
                .push_back(Self::error_frame(f.t_ns, err_class::RESTARTED));
        }
        let batching = active
            .iter()
            .any(|&i| self.faults[i].kind == FaultKind::Batch);
        if !batching && !self.batch.is_empty() {
            let t = self.batch.last().map_or(0, |b| b.t_ns);
            for mut b in self.batch.drain(..) {
                b.t_ns = t;
                self.out.push_back(b);
            }
        }

        let mut copies = 1usize;
        let mut extra: Vec<CanFrame> = Vec::new();
        let mut delay = None;
        for &i in &active {
            let kind = self.faults[i].kind.clone();
            match kind {
                FaultKind::Drop { id } if !f.error && f.id == id => copies = 0,
                FaultKind::DropRandom { p, .. } => {
                    let r = &mut self.rng[i];
                    *r ^= *r << 13;
                    *r ^= *r >> 7;
                    *r ^= *r << 17;
                    if (*r >> 11) as f64 / (1u64 << 53) as f64 > p {
                        continue;
                    }
                    copies = 0;
                }
                FaultKind::Duplicate { id } if !f.error && f.id == id => copies = 2,
                FaultKind::Echo { id, after_ns } if !f.error && f.id == id => {
                    let mut echo = f;
                    echo.t_ns += after_ns;
                    extra.push(echo);
                }
                FaultKind::Delay { id, frames } if !f.error && f.id == id => delay = Some(frames),
                FaultKind::Burst { id, n } if is_sync => {
                    for j in 0..n {
                        extra.push(CanFrame::data(f.t_ns + 1 + j as u64, id, &[0x55; 8]));
                    }
                }
                FaultKind::ErrorFrames { class } if is_sync => {
                    extra.push(Self::error_frame(f.t_ns + 1, class))
                }
                FaultKind::BusOff => {
                    if !self.bus_off {
                        self.bus_off = true;
                        self.out
                            .push_back(Self::error_frame(f.t_ns, err_class::BUS_OFF));
                    }
                    copies = 0;
                }
                FaultKind::Stuck { .. } | FaultKind::Offset { .. } | FaultKind::Set { .. } => {
                    let Some((mi, slot)) = self.targets[i] else {
                        continue;
                    };
                    if f.error || f.rtr || self.dbc.message_index(f.id, f.extended) != Some(mi) {
                        continue;
                    }
                    if !matches!(
                        self.dbc.decode(&f, &mut self.values),
                        uhp_daemon::dbc::Decoded::Ok { .. }
                    ) {
                        continue;
                    }
                    let v = self.values[slot];
                    self.values[slot] = match kind {
                        FaultKind::Stuck { .. } => *self.stuck[i].get_or_insert(v),
                        FaultKind::Offset { by, .. } => v + by,
                        FaultKind::Set { value, .. } => value,
                        _ => v,
                    };
                    f = self.dbc.encode(mi, &self.values, f.t_ns).0;
                }
                _ => continue,
            }
            self.touch(k);
        }

        // Frames delayed earlier arrive after this one.
        let mut released = Vec::new();
        self.delayed.retain_mut(|(n, d)| {
            *n -= 1;
            if *n == 0 {
                released.push(*d);
                false
            } else {
                true
            }
        });
        let mut now: Vec<CanFrame> = Vec::new();
        match delay {
            Some(n) if n > 0 && copies > 0 => self.delayed.push((n, f)),
            _ => now.extend(std::iter::repeat_n(f, copies)),
        }
        now.extend(extra);
        for mut d in released {
            d.t_ns = f.t_ns.max(d.t_ns);
            now.push(d);
        }
        if batching {
            self.batch.extend(now);
        } else {
            self.out.extend(now);
        }
    }
}

impl<F: FrameFeed> FrameFeed for FaultyFeed<F> {
    fn next_frame(&mut self) -> Option<Result<CanFrame, &'static str>> {
        loop {
            if let Some(f) = self.out.pop_front() {
                self.log.frames_out.fetch_add(1, Ordering::Relaxed);
                if !f.error && !f.rtr && f.id == self.sync_id {
                    self.log.syncs_out.fetch_add(1, Ordering::Relaxed);
                }
                return Some(Ok(f));
            }
            match self.inner.next_frame()? {
                Ok(f) => self.process(f),
                Err(why) => return Some(Err(why)),
            }
        }
    }

    fn progress(&self) -> Option<f64> {
        self.inner.progress()
    }

    fn encode_clamped(&self) -> u64 {
        self.inner.encode_clamped()
    }

    fn describe(&self) -> String {
        format!(
            "{} with {} injected faults",
            self.inner.describe(),
            self.faults.len()
        )
    }
}
