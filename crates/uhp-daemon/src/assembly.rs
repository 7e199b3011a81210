//! Cycle assembly: frames after SYNC k belong to cycle k. A cycle closes at
//! SYNC k+1, at its timeout, or as soon as every expected message is in,
//! whichever is first. Missing messages hold their last value for a few
//! cycles (flagged stale), then go missing (NaN / None, flagged). Without
//! SYNC, cycles are fixed periods of the frame clock.
//!
//! Everything is driven by frame timestamps, plus `on_idle(now)` from live
//! sources, so replaying a log closes the same cycles as the live run.
//! No allocation after `new`.

use crate::config::{BusConfig, TimeBase};
use crate::dbc::{Dbc, Decoded};
use crate::diag::{cycle_flags as cf, Counters};
use crate::frame::CanFrame;
use crate::mapping::{Channel, Mapping, CHANNELS, STATUSWORD_FAULT};
use uhp_dyn::{Estimate, Estimator, Flags, Sample};

/// One closed cycle, ready for the estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cycle {
    pub seq: u64,
    /// SYNC counter, if the SYNC carried one.
    pub sync_counter: Option<u8>,
    /// SYNC (or period start) timestamp, ns since the epoch.
    pub t_start_ns: u64,
    /// Timestamp of the last frame of the cycle.
    pub t_last_ns: u64,
    pub frames: u32,
    pub sample: Sample,
    /// To OR into the estimate's flags (MISSING_INPUT, STALE_INPUT, INCOMPLETE_CYCLE, OUT_OF_RANGE).
    pub input_flags: Flags,
    /// Daemon cycle flags (diag::cycle_flags).
    pub cycle_flags: u32,
    /// Bit i: DBC message i expected but missing / stale.
    pub missing_messages: u32,
    pub stale_messages: u32,
}

impl Cycle {
    /// The cycle's estimate as the daemon publishes and logs it: the
    /// estimator's step on the cycle's sample, with the cycle's input flags
    /// (missing, stale, out-of-range inputs) ORed into the estimate's flags.
    /// The one copy: the daemon, uhp-py's decoder, the tests' reference and
    /// the benchmarks all call it.
    pub fn estimate(&self, estimator: &mut Estimator) -> Estimate {
        let mut e = estimator.step(&self.sample);
        e.flags |= self.input_flags.0;
        e
    }
}

#[derive(Clone, Copy, Debug)]
struct Open {
    seq: u64,
    sync_counter: Option<u8>,
    t_start_ns: u64,
    t_last_ns: u64,
    /// Period index in no-SYNC mode.
    period: u64,
    /// Sample time since the first cycle (ns), per `bus.time_base`.
    t_sample_ns: i64,
    seen: u64,
    frames: u32,
    out_of_range: bool,
}

const NEVER: u64 = u64::MAX;

/// DLC and data, zero beyond the DLC: what makes two frames of an id equal.
fn payload(f: &CanFrame) -> (u8, [u8; 8]) {
    let mut d = [0u8; 8];
    let n = (f.dlc as usize).min(8);
    d[..n].copy_from_slice(&f.data[..n]);
    (f.dlc, d)
}

pub struct Assembler {
    dbc: Dbc,
    map: Mapping,
    sync: bool,
    sync_message: Option<usize>,
    sync_slot: Option<usize>,
    counter_max: u32,
    period_ns: u64,
    timeout_ns: u64,
    close_when_complete: bool,
    max_hold: u64,
    silent_ns: u64,
    values: Vec<f64>,
    last_cycle_of: Vec<u64>,
    /// (DLC, data) of each message's frame in the open cycle.
    payload_of: Vec<(u8, [u8; 8])>,
    open: Option<Open>,
    next_seq: u64,
    origin_ns: Option<u64>,
    last_counter: Option<u8>,
    last_sync_ns: Option<u64>,
    /// Sample time of the last SYNC cycle (ns since the first).
    last_t_sample_ns: Option<i64>,
    time_base: TimeBase,
    last_closed_period: Option<u64>,
    last_frame_ns: Option<u64>,
    silent: bool,
    /// Flags of events that happened while no cycle was open: go to the next cycle.
    pending_flags: u32,
    pub counters: Counters,
}

#[derive(Debug, thiserror::Error)]
pub enum AssemblyError {
    #[error("bus.sync_counter: `{0}` is not a signal of the DBC")]
    NoSyncSignal(String),
}

impl Assembler {
    pub fn new(dbc: Dbc, map: Mapping, bus: &BusConfig) -> Result<Assembler, AssemblyError> {
        let (sync_message, sync_slot) = if bus.sync {
            let (m, s) = dbc
                .find(&bus.sync_counter)
                .ok_or_else(|| AssemblyError::NoSyncSignal(bus.sync_counter.clone()))?;
            (Some(m), Some(s))
        } else {
            (None, None)
        };
        let n = dbc.messages.len();
        let slots = dbc.slots();
        Ok(Assembler {
            dbc,
            map,
            sync: bus.sync,
            sync_message,
            sync_slot,
            counter_max: bus.sync_counter_max,
            period_ns: bus.period_us as u64 * 1000,
            timeout_ns: bus.cycle_timeout_us as u64 * 1000,
            close_when_complete: bus.close_when_complete,
            max_hold: bus.max_hold_cycles as u64,
            silent_ns: bus.silent_after_ms as u64 * 1_000_000,
            values: vec![f64::NAN; slots],
            last_cycle_of: vec![NEVER; n],
            payload_of: vec![(0, [0; 8]); n],
            open: None,
            next_seq: 0,
            origin_ns: None,
            last_counter: None,
            last_sync_ns: None,
            last_t_sample_ns: None,
            time_base: bus.time_base,
            last_closed_period: None,
            last_frame_ns: None,
            silent: false,
            pending_flags: 0,
            counters: Counters::default(),
        })
    }

    pub fn dbc(&self) -> &Dbc {
        &self.dbc
    }

    pub fn mapping(&self) -> &Mapping {
        &self.map
    }

    pub fn bus_silent(&self) -> bool {
        self.silent
    }

    /// Flag the next closed cycle (events seen by the caller, e.g. malformed input).
    pub fn flag_next(&mut self, flags: u32) {
        self.pending_flags |= flags;
    }

    /// Feed one frame; closed cycles go to `emit`.
    pub fn on_frame(&mut self, f: &CanFrame, emit: &mut dyn FnMut(&Cycle)) {
        self.counters.frames += 1;
        if let Some(last) = self.last_frame_ns {
            if f.t_ns < last {
                self.counters.time_backwards += 1;
                self.pending_flags |= cf::TIME_BACKWARDS;
            } else if f.t_ns - last > self.silent_ns {
                if !self.silent {
                    self.counters.silent_events += 1;
                }
                self.pending_flags |= cf::AFTER_SILENCE;
            }
        }
        self.silent = false;
        self.last_frame_ns = Some(self.last_frame_ns.map_or(f.t_ns, |l| l.max(f.t_ns)));

        // Time-based close before this frame is placed.
        if let Some(o) = self.open {
            if self.sync {
                if f.t_ns > o.t_start_ns.saturating_add(self.timeout_ns) {
                    self.close(cf::TIMEOUT, emit);
                }
            } else if f.t_ns >= self.period_end(o.period) {
                self.close(cf::NO_SYNC, emit);
            }
        }

        if f.error {
            self.counters.error_frames += 1;
            for (i, c) in self.counters.error_classes.iter_mut().enumerate() {
                if f.id & (1 << i) != 0 {
                    *c += 1;
                }
            }
            self.pending_flags |= cf::ERROR_FRAME;
            return;
        }

        let Some(mi) = self.dbc.message_index(f.id, f.extended) else {
            self.counters.unknown_id += 1;
            self.pending_flags |= cf::UNKNOWN_ID;
            return;
        };

        if self.sync && Some(mi) == self.sync_message && !f.rtr {
            self.on_sync(f, mi, emit);
            return;
        }

        if !self.sync && self.open.is_none() {
            self.open_period(f.t_ns);
        }

        let Some(mut o) = self.open else {
            // Decode anyway (keeps held values and counters honest) but belongs to no cycle.
            self.counters.outside_cycle += 1;
            self.decode_into(f, None);
            return;
        };
        if o.seen & (1 << mi) != 0 {
            self.counters.duplicates += 1;
            self.pending_flags |= cf::DUPLICATE;
            if self.payload_of[mi] == payload(f) {
                return; // a copy: the first is as good
            }
            // Different data: synchronous TPDOs of one node come in order, so
            // the first was the previous cycle's frame, late (or a lost
            // SYNC merged two cycles). The newer one is this cycle's.
            self.counters.late_frames += 1;
            self.pending_flags |= cf::LATE_FRAME;
        }
        if self.decode_into(f, Some(&mut o)) {
            o.seen |= 1 << mi;
            self.last_cycle_of[mi] = o.seq;
            self.payload_of[mi] = payload(f);
        }
        o.frames += 1;
        o.t_last_ns = o.t_last_ns.max(f.t_ns);
        self.open = Some(o);
        if self.close_when_complete && o.seen & self.map.expected == self.map.expected {
            self.close(if self.sync { 0 } else { cf::NO_SYNC }, emit);
        }
    }

    /// A live source had no frame until `now_ns`: close a cycle whose time is up.
    pub fn on_idle(&mut self, now_ns: u64, emit: &mut dyn FnMut(&Cycle)) {
        if let Some(o) = self.open {
            if self.sync {
                if now_ns > o.t_start_ns.saturating_add(self.timeout_ns) {
                    self.close(cf::TIMEOUT, emit);
                }
            } else if now_ns >= self.period_end(o.period) {
                self.close(cf::NO_SYNC, emit);
            }
        }
        if let Some(last) = self.last_frame_ns {
            if !self.silent && now_ns.saturating_sub(last) > self.silent_ns {
                self.silent = true;
                self.counters.silent_events += 1;
            }
        }
    }

    /// The source ended: close what is open.
    pub fn finish(&mut self, emit: &mut dyn FnMut(&Cycle)) {
        if self.open.is_some() {
            self.close(cf::END_OF_STREAM, emit);
        }
    }

    /// Time by which the open cycle closes at the latest (for the source's wait).
    pub fn deadline_ns(&self) -> Option<u64> {
        let o = self.open?;
        Some(if self.sync {
            o.t_start_ns.saturating_add(self.timeout_ns) + 1
        } else {
            self.period_end(o.period)
        })
    }

    fn period_end(&self, period: u64) -> u64 {
        self.origin_ns.unwrap_or(0) + (period + 1) * self.period_ns
    }

    fn open_period(&mut self, t_ns: u64) {
        let origin = *self.origin_ns.get_or_insert(t_ns);
        let period = t_ns.saturating_sub(origin) / self.period_ns;
        if self.last_closed_period.is_some_and(|p| period <= p) {
            return; // this period was closed already (complete): frame is outside
        }
        self.open = Some(Open {
            seq: self.next_seq,
            sync_counter: None,
            t_start_ns: origin + period * self.period_ns,
            t_last_ns: t_ns,
            period,
            t_sample_ns: (period * self.period_ns) as i64,
            seen: 0,
            frames: 0,
            out_of_range: false,
        });
        self.next_seq += 1;
    }

    fn on_sync(&mut self, f: &CanFrame, mi: usize, emit: &mut dyn FnMut(&Cycle)) {
        self.counters.sync_frames += 1;
        // Flags of the SYNC frame itself belong to the cycle it opens.
        let held = core::mem::take(&mut self.pending_flags);
        let counter = match f.dlc {
            0 => None,
            d if d == self.dbc.messages[mi].dlc => {
                self.decode_into(f, None);
                let v = self.values[self.sync_slot.unwrap_or(0)];
                if v.is_finite() && v >= 1.0 && v <= self.counter_max as f64 {
                    Some(v as u8)
                } else {
                    self.pending_flags |= cf::OUT_OF_RANGE;
                    None
                }
            }
            _ => {
                self.counters.wrong_dlc += 1;
                self.pending_flags |= cf::WRONG_DLC;
                None
            }
        };
        let sync_flags = core::mem::replace(&mut self.pending_flags, held);
        // The same SYNC again within half a period (a repeating gateway, a
        // frame received twice): a duplicate, not a new cycle and not a wrap
        // of the counter. The open cycle goes on; the time base is untouched.
        let dt = self.last_sync_ns.map(|p| f.t_ns.saturating_sub(p));
        if dt.is_some_and(|d| d < self.period_ns / 2) && counter == self.last_counter {
            self.counters.duplicates += 1;
            self.pending_flags |= sync_flags | cf::DUPLICATE;
            return;
        }
        if self.open.is_some() {
            self.close(0, emit);
        }
        self.pending_flags |= sync_flags;
        // SYNCs lost by the time since the last one (whole periods, rounded;
        // up to half a period of jitter is no loss).
        let lost_by_time = self.last_sync_ns.map_or(0, |prev| {
            let dt = f.t_ns.saturating_sub(prev);
            if dt > self.period_ns + self.period_ns / 2 {
                ((dt + self.period_ns / 2) / self.period_ns).saturating_sub(1)
            } else {
                0
            }
        });
        let span = self.counter_max as u64;
        let lost = match (counter, self.last_counter) {
            // A repeated counter half a period or more later is not a wrap
            // either: the lost SYNCs, if any, are counted from the time.
            (Some(c), Some(p)) if c != p => {
                let expected = if p as u32 >= self.counter_max {
                    1
                } else {
                    p as u32 + 1
                };
                let by_counter =
                    (c as i64 - expected as i64).rem_euclid(self.counter_max as i64) as u64;
                // The counter gives the loss modulo its span. When SYNCs were
                // lost (by_counter > 0) and the time says the hole is longer
                // than the span, add the whole spans the time base counts.
                // A contiguous counter after such a time step stays 0 lost:
                // a late batch or a clock step looks the same.
                if by_counter > 0 && lost_by_time >= span {
                    by_counter + (lost_by_time - by_counter + span / 2) / span * span
                } else {
                    by_counter
                }
            }
            _ => lost_by_time,
        };
        if lost > 0 {
            self.counters.lost_sync = self.counters.lost_sync.saturating_add(lost);
            self.pending_flags |= cf::SYNC_GAP;
        }
        if counter.is_some() {
            self.last_counter = counter;
        }
        self.last_sync_ns = Some(f.t_ns);
        let origin = *self.origin_ns.get_or_insert(f.t_ns);
        // Saturating: a timestamp centuries away (a damaged log) must not overflow.
        let received =
            (f.t_ns as i128 - origin as i128).clamp(i64::MIN as i128, i64::MAX as i128) as i64;
        let t_sample_ns = match (self.time_base, self.last_t_sample_ns) {
            (TimeBase::Nominal, Some(prev)) => {
                // Whole periods since the last SYNC (lost ones included),
                // disciplined to the receive clock with a 1024-cycle time
                // constant (tracks clock drift, not arrival jitter); after a
                // gap longer than half the counter's span, resynchronise.
                let periods = (lost as i64).saturating_add(1);
                let nominal = prev.saturating_add(periods.saturating_mul(self.period_ns as i64));
                let err = received.saturating_sub(nominal);
                if err.unsigned_abs() > self.counter_max as u64 * self.period_ns / 2 {
                    received
                } else {
                    nominal.saturating_add(err / 1024)
                }
            }
            _ => received,
        };
        self.last_t_sample_ns = Some(t_sample_ns);
        self.open = Some(Open {
            seq: self.next_seq,
            sync_counter: counter,
            t_start_ns: f.t_ns,
            t_last_ns: f.t_ns,
            period: 0,
            t_sample_ns,
            seen: 0,
            frames: 1,
            out_of_range: false,
        });
        self.next_seq += 1;
    }

    /// Decode a non-SYNC frame into the value slots. True if its data is usable.
    fn decode_into(&mut self, f: &CanFrame, open: Option<&mut Open>) -> bool {
        match self.dbc.decode(f, &mut self.values) {
            Decoded::Ok {
                message,
                out_of_range,
            } => {
                self.counters.frames_decoded += 1;
                if out_of_range > 0 {
                    self.counters.out_of_range_values += out_of_range as u64;
                    self.pending_flags |= cf::OUT_OF_RANGE;
                    if let Some(o) = open {
                        o.out_of_range = true;
                    }
                }
                for sw in self.map.statusword.iter().flatten() {
                    if sw.0 == message {
                        let v = self.values[sw.1];
                        if v.is_finite() && (v as u16) & STATUSWORD_FAULT != 0 {
                            self.counters.drive_faults += 1;
                            self.pending_flags |= cf::DRIVE_FAULT;
                        }
                    }
                }
                true
            }
            Decoded::WrongDlc { .. } => {
                self.counters.wrong_dlc += 1;
                self.pending_flags |= cf::WRONG_DLC;
                false
            }
            Decoded::Remote { .. } => {
                self.counters.remote_frames += 1;
                self.pending_flags |= cf::REMOTE_FRAME;
                false
            }
            Decoded::Unknown => {
                self.counters.unknown_id += 1;
                self.pending_flags |= cf::UNKNOWN_ID;
                false
            }
            Decoded::ErrorFrame => false,
        }
    }

    fn close(&mut self, reason: u32, emit: &mut dyn FnMut(&Cycle)) {
        let Some(o) = self.open.take() else { return };
        if !self.sync {
            self.last_closed_period = Some(o.period);
        }
        let mut cycle_flags = reason | core::mem::take(&mut self.pending_flags);
        let mut input = Flags::empty();
        let mut missing = 0u32;
        let mut stale = 0u32;
        let mut si = [f64::NAN; CHANNELS];
        let mut present = [false; CHANNELS];
        for (i, ch) in self.map.channels.iter().enumerate() {
            let Some(l) = ch else { continue };
            let bit = 1u64 << l.message;
            if o.seen & bit != 0 {
                si[i] = l.to_si(self.values[l.slot]);
                present[i] = true;
            } else {
                let last = self.last_cycle_of[l.message];
                if last != NEVER && o.seq - last <= self.max_hold {
                    si[i] = l.to_si(self.values[l.slot]);
                    present[i] = true;
                    stale |= 1 << l.message;
                } else {
                    missing |= 1 << l.message;
                }
            }
        }
        if missing != 0 {
            cycle_flags |= cf::MISSING_MESSAGE;
            input.insert(Flags::MISSING_INPUT);
            self.counters.missing_messages += missing.count_ones() as u64;
        }
        if stale != 0 {
            cycle_flags |= cf::STALE_MESSAGE;
            input.insert(Flags::STALE_INPUT);
            self.counters.stale_messages += stale.count_ones() as u64;
        }
        if o.seen & self.map.expected != self.map.expected {
            input.insert(Flags::INCOMPLETE_CYCLE);
            self.counters.cycles_incomplete += 1;
        }
        if o.out_of_range {
            input.insert(Flags::OUT_OF_RANGE);
        }
        if reason & cf::TIMEOUT != 0 {
            self.counters.cycles_timeout += 1;
        }
        let t = o.t_sample_ns as f64 * 1e-9;
        let pair = |a: Channel, b: Channel| [si[a as usize], si[b as usize]];
        let group2 = |a: Channel, b: Channel| {
            (present[a as usize] && present[b as usize]).then(|| pair(a, b))
        };
        let sample = Sample {
            t,
            q_m: pair(Channel::QM1, Channel::QM2),
            d_ab: pair(Channel::DA, Channel::DB),
            inclinometer: if self.map.has_inclinometer {
                group2(Channel::Roll, Channel::Pitch)
            } else {
                None
            },
            tau_m: group2(Channel::Tau1, Channel::Tau2),
            f_cn: if self.map.has_force
                && present[Channel::Fx as usize]
                && present[Channel::Fy as usize]
                && present[Channel::Fz as usize]
            {
                Some([
                    si[Channel::Fx as usize],
                    si[Channel::Fy as usize],
                    si[Channel::Fz as usize],
                ])
            } else {
                None
            },
        };
        self.counters.cycles += 1;
        emit(&Cycle {
            seq: o.seq,
            sync_counter: o.sync_counter,
            t_start_ns: o.t_start_ns,
            t_last_ns: o.t_last_ns,
            frames: o.frames,
            sample,
            input_flags: input,
            cycle_flags,
            missing_messages: missing,
            stale_messages: stale,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MappingConfig;

    fn asm(bus: BusConfig) -> Assembler {
        let dbc = Dbc::parse(include_str!("../../../config/uhp.dbc")).unwrap();
        let map = Mapping::resolve(&MappingConfig::default(), &dbc).unwrap();
        Assembler::new(dbc, map, &bus).unwrap()
    }

    fn frames_of_cycle(a: &Assembler, k: u8, t0: u64, skip: Option<u32>) -> Vec<CanFrame> {
        let dbc = a.dbc();
        let vals = vec![1.0; dbc.slots()];
        let mut out = vec![CanFrame::data(t0, 0x080, &[k])];
        for (mi, m) in dbc.messages.iter().enumerate().skip(1) {
            if Some(m.id) == skip {
                continue;
            }
            out.push(dbc.encode(mi, &vals, t0 + 100_000 * mi as u64).0);
        }
        out
    }

    fn run(a: &mut Assembler, frames: &[CanFrame]) -> Vec<Cycle> {
        let mut v = Vec::new();
        for f in frames {
            a.on_frame(f, &mut |c| v.push(*c));
        }
        v
    }

    #[test]
    fn complete_cycles_close_early_and_carry_every_channel() {
        let mut a = asm(BusConfig::default());
        let mut fr = frames_of_cycle(&a, 1, 1_000_000_000, None);
        fr.extend(frames_of_cycle(&a, 2, 1_001_000_000, None));
        let c = run(&mut a, &fr);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].cycle_flags, 0);
        assert_eq!(c[0].input_flags, Flags::empty());
        assert_eq!(c[0].frames, 7);
        assert_eq!(c[1].sample.t, 1e-3);
        assert!(c[0].sample.inclinometer.is_some() && c[0].sample.f_cn.is_some());
        assert_eq!(a.counters.lost_sync, 0);
    }

    #[test]
    fn a_missing_message_is_held_then_missing() {
        let mut a = asm(BusConfig::default());
        let mut fr = frames_of_cycle(&a, 1, 0, None);
        for k in 0..4u8 {
            fr.extend(frames_of_cycle(
                &a,
                2 + k,
                (k as u64 + 1) * 1_000_000,
                Some(0x190),
            ));
        }
        fr.push(CanFrame::data(5_000_000, 0x080, &[6]));
        let c = run(&mut a, &fr);
        assert_eq!(c.len(), 5);
        let bit = 1 << 5; // INCLINOMETER_TPDO1
        assert_eq!(c[1].stale_messages, bit);
        assert!(c[1]
            .input_flags
            .contains(Flags::STALE_INPUT | Flags::INCOMPLETE_CYCLE));
        assert!(c[1].sample.inclinometer.is_some());
        assert_eq!(c[3].missing_messages, bit);
        assert!(c[3].input_flags.contains(Flags::MISSING_INPUT));
        assert!(c[3].sample.inclinometer.is_none());
        assert!(c[3].cycle_flags & cf::MISSING_MESSAGE != 0);
        // The timeout (950 us) comes before the next SYNC (1000 us).
        assert!(c[1].cycle_flags & cf::TIMEOUT != 0);
    }

    #[test]
    fn a_late_frame_then_the_fresh_one_keeps_the_fresh_one() {
        let mut a = asm(BusConfig::default());
        let mut fr = frames_of_cycle(&a, 1, 0, None);
        // Cycle 2 lacks the inclinometer; its frame comes after SYNC 3,
        // before cycle 3's own (other data), which is the one to use.
        fr.extend(frames_of_cycle(&a, 2, 1_000_000, Some(0x190)));
        let mut c3 = frames_of_cycle(&a, 3, 2_000_000, None);
        let mi = a.dbc().messages.iter().position(|m| m.id == 0x190).unwrap();
        let late = a.dbc().encode(mi, &vec![2.0; a.dbc().slots()], 2_000_100).0;
        c3.insert(1, late);
        fr.extend(c3);
        // A plain copy is only a duplicate.
        let mut c4 = frames_of_cycle(&a, 4, 3_000_000, None);
        c4.insert(2, c4[1]);
        fr.extend(c4);
        fr.push(CanFrame::data(4_000_000, 0x080, &[5]));
        let c = run(&mut a, &fr);
        assert_eq!(c.len(), 4);
        assert!(c[1].input_flags.contains(Flags::STALE_INPUT));
        assert!(c[2].cycle_flags & cf::LATE_FRAME != 0);
        assert!(c[2].cycle_flags & cf::DUPLICATE != 0);
        assert_eq!(
            c[2].sample.inclinometer, c[0].sample.inclinometer,
            "the fresh frame"
        );
        assert_eq!(c[2].input_flags, Flags::empty());
        assert!(c[3].cycle_flags & cf::DUPLICATE != 0 && c[3].cycle_flags & cf::LATE_FRAME == 0);
        assert_eq!((a.counters.late_frames, a.counters.duplicates), (1, 2));
    }

    #[test]
    fn sync_gap_counts_lost_syncs_with_wrap() {
        let mut a = asm(BusConfig::default());
        let mut fr = Vec::new();
        for (i, k) in [239u8, 240, 3].iter().enumerate() {
            fr.extend(frames_of_cycle(&a, *k, i as u64 * 1_000_000, None));
        }
        let c = run(&mut a, &fr);
        assert_eq!(a.counters.lost_sync, 2); // 1 and 2 lost after the wrap 240 -> 1
        assert!(c[2].cycle_flags & cf::SYNC_GAP != 0);
        assert!(c[1].cycle_flags & cf::SYNC_GAP == 0);
    }

    #[test]
    fn a_hole_longer_than_the_counter_span_is_counted_from_the_time() {
        // 1,002 cycles lost between SYNC 10 and the next one (a skipped
        // corrupt chunk of a log): the counter alone says 1002 mod 240 = 42.
        let mut a = asm(BusConfig::default());
        let mut fr = Vec::new();
        for k in 1..=10u8 {
            fr.extend(frames_of_cycle(&a, k, k as u64 * 1_000_000, None));
        }
        let next = (10 + 1002) % 240 + 1;
        fr.extend(frames_of_cycle(&a, next as u8, 1013 * 1_000_000, None));
        fr.push(CanFrame::data(1014 * 1_000_000, 0x080, &[next as u8 + 1]));
        let c = run(&mut a, &fr);
        assert_eq!(a.counters.lost_sync, 1002);
        assert!(c[10].cycle_flags & cf::SYNC_GAP != 0);
        // On the nominal time base the hole is whole periods, not a resync.
        assert!((c[10].sample.t - 1.012).abs() < 1e-6, "{}", c[10].sample.t);
        // A contiguous counter after a long time step (a late batch, a
        // clock step) stays no loss.
        let mut b = asm(BusConfig::default());
        let mut fr = frames_of_cycle(&b, 1, 0, None);
        fr.extend(frames_of_cycle(&b, 2, 500 * 1_000_000, None));
        fr.push(CanFrame::data(501 * 1_000_000, 0x080, &[3]));
        run(&mut b, &fr);
        assert_eq!(b.counters.lost_sync, 0);
    }

    #[test]
    fn nominal_time_base_ignores_arrival_jitter() {
        let mut a = asm(BusConfig::default());
        let mut r = asm(BusConfig {
            time_base: TimeBase::Receive,
            ..BusConfig::default()
        });
        let mut fr = Vec::new();
        for k in 0..6u64 {
            let jitter = [0, 40_000, 0, 300_000, 10_000, 0][k as usize];
            fr.extend(frames_of_cycle(
                &a,
                k as u8 + 1,
                k * 1_000_000 + jitter,
                None,
            ));
        }
        // SYNC 7 is lost, then SYNC 8 arrives on time.
        fr.extend(frames_of_cycle(&a, 8, 7_000_000, None));
        let c = run(&mut a, &fr);
        let t: Vec<f64> = c.iter().map(|c| c.sample.t).collect();
        assert_eq!(t.len(), 7);
        for (k, tk) in t.iter().take(6).enumerate() {
            assert!((tk - k as f64 * 1e-3).abs() < 1e-6, "cycle {k}: {tk}");
        }
        assert!(
            (t[6] - 7e-3).abs() < 1e-6,
            "the lost SYNC's period is counted: {}",
            t[6]
        );
        let tr: Vec<f64> = run(&mut r, &fr).iter().map(|c| c.sample.t).collect();
        assert!(
            (tr[3] - 3.3e-3).abs() < 1e-12,
            "receive time base keeps the jitter: {}",
            tr[3]
        );
    }

    #[test]
    fn timeout_and_silence() {
        let mut a = asm(BusConfig::default());
        let fr = frames_of_cycle(&a, 1, 0, Some(0x1A0));
        let c = run(&mut a, &fr);
        assert!(c.is_empty());
        let mut v = Vec::new();
        a.on_idle(900_000, &mut |c| v.push(*c));
        assert!(v.is_empty());
        a.on_idle(2_000_000, &mut |c| v.push(*c));
        assert_eq!(v.len(), 1);
        assert!(v[0].cycle_flags & cf::TIMEOUT != 0);
        a.on_idle(500_000_000, &mut |c| v.push(*c));
        assert!(a.bus_silent());
        assert_eq!(a.counters.silent_events, 1);
    }

    #[test]
    fn bad_frames_are_counted_and_flag_the_cycle() {
        let mut a = asm(BusConfig::default());
        let mut fr = frames_of_cycle(&a, 1, 0, Some(0x181));
        fr.insert(1, CanFrame::data(10, 0x181, &[1, 2, 3])); // truncated
        fr.insert(2, CanFrame::data(20, 0x7FF, &[0; 8])); // unknown
        let mut e = CanFrame::data(30, crate::frame::err_class::BUS_OFF, &[0; 8]);
        e.error = true;
        fr.insert(3, e);
        fr.push(CanFrame::data(1_000_000, 0x080, &[2]));
        let c = run(&mut a, &fr);
        assert_eq!(c.len(), 1);
        let f = c[0].cycle_flags;
        assert!(f & cf::WRONG_DLC != 0 && f & cf::UNKNOWN_ID != 0 && f & cf::ERROR_FRAME != 0);
        assert_eq!(a.counters.wrong_dlc, 1);
        assert_eq!(a.counters.unknown_id, 1);
        assert_eq!(a.counters.error_classes[6], 1);
        assert!(c[0].sample.q_m[0].is_nan());
        assert!(c[0].input_flags.contains(Flags::MISSING_INPUT));
    }

    #[test]
    fn no_sync_mode_closes_on_the_period() {
        let bus = BusConfig {
            sync: false,
            close_when_complete: false,
            ..BusConfig::default()
        };
        let mut a = asm(bus);
        let mut fr = Vec::new();
        for k in 0..3u64 {
            fr.extend(
                frames_of_cycle(&a, 1, k * 1_000_000 + 50_000, None)
                    .into_iter()
                    .skip(1),
            );
        }
        let c = run(&mut a, &fr);
        assert_eq!(c.len(), 2);
        assert!(c[0].cycle_flags & cf::NO_SYNC != 0);
        assert_eq!(c[1].sample.t, 1e-3);
        assert_eq!(c[0].input_flags, Flags::empty());
    }
}
