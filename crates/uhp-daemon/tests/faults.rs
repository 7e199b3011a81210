//! Fault injection (docs/reliability.md): the simulated robot and replays of
//! its logs, damaged by `uhp_faults::FaultyFeed`, through the daemon's
//! real loop (assembler, estimator, iceoryx2, MCAP). For every fault: the
//! daemon keeps running, no cycle that arrived is lost (estimated, published
//! and logged), every frame delivered is logged, the damaged cycles are
//! flagged, the fault is counted, and the estimates are clean again after it.
//! The bad-input cases of tests/bad_input.rs are not repeated here.

mod common;
use common::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use uhp_daemon::config::{Config, Pacing};
use uhp_daemon::daemon::{run, Pipeline, RunOptions};
use uhp_daemon::diag::{cycle_flags as cf, Counters};
use uhp_daemon::frame::err_class;
use uhp_daemon::payload::EstimateMessage;
use uhp_daemon::source::mcap_replay::McapFeed;
use uhp_daemon::source::{FrameFeed, Paced};
use uhp_dyn::Flags;
use uhp_faults::{Fault, FaultKind as K, FaultLog, FaultyFeed};

/// Cycles per run: 3 s of the robot, the fault in the middle second.
const CYCLES: u64 = 3000;
const FAULT: std::ops::Range<u64> = 1000..1200;
/// Cycles the estimates may take to be clean again after a fault.
const SETTLE: u64 = 300;
const SYNC: u32 = 0x080;

struct Outcome {
    counters: Counters,
    estimates: Vec<EstimateMessage>,
    frames_logged: usize,
    fault: Arc<FaultLog>,
    /// Input cycle of each estimate (from its SYNC time; the sim's SYNCs are 1 ms apart).
    cycle_of: Vec<u64>,
}

impl Outcome {
    fn at(&self, k: u64) -> Option<&EstimateMessage> {
        self.cycle_of
            .iter()
            .position(|&c| c == k)
            .map(|i| &self.estimates[i])
    }
}

fn untrusted(m: &EstimateMessage) -> bool {
    m.estimate.flags().intersects(Flags::UNTRUSTED)
}

fn clean(m: &EstimateMessage) -> bool {
    m.header.cycle_flags == 0 && !untrusted(m)
}

fn pipeline(tag: &str, source: &str) -> (PathBuf, Pipeline) {
    let dir = scratch(tag);
    let config = write_config(&dir, &service(tag), source, "", "[sim]\nseed = 11\n");
    let p = Pipeline::new(Config::load(&config).unwrap()).unwrap();
    (dir, p)
}

/// Run `feed` with `faults` through the daemon (fast pacing) for `CYCLES` ms
/// of frame time, then read the log back.
fn run_faulty<F: FrameFeed + 'static>(
    dir: &Path,
    p: &Pipeline,
    feed: F,
    faults: Vec<Fault>,
) -> Outcome {
    run_faulty_echoed(dir, p, feed, faults, 0)
}

/// `run_faulty` where `echoed_syncs` of the SYNCs delivered are copies (no cycle of their own).
fn run_faulty_echoed<F: FrameFeed + 'static>(
    dir: &Path,
    p: &Pipeline,
    feed: F,
    faults: Vec<Fault>,
    echoed_syncs: u64,
) -> Outcome {
    let feed = FaultyFeed::new(feed, p.dbc.clone(), SYNC, faults).unwrap();
    let fault = feed.log();
    let mut opts = RunOptions::new();
    opts.status = false;
    opts.duration = Some(Duration::from_millis(CYCLES));
    let s = run(p, Box::new(Paced::new(feed, Pacing::Fast)), opts)
        .expect("the daemon keeps running through the fault");
    let log = read_log(&only_log(dir));
    assert_eq!(log.errors, 0, "clean log");
    let t0 = log
        .frames
        .iter()
        .find(|f| !f.error && f.id == SYNC)
        .unwrap()
        .t_ns;
    let cycle_of = log
        .estimates
        .iter()
        .map(|m| (m.header.t_first_frame_ns - t0 + 500_000) / 1_000_000)
        .collect();
    let o = Outcome {
        counters: s.counters,
        estimates: log.estimates,
        frames_logged: log.frames.len(),
        fault,
        cycle_of,
    };
    no_loss(&o, echoed_syncs);
    o
}

/// Every cycle that arrived is estimated, published and logged; every frame
/// delivered is logged (the last frame, past the duration, is not read).
fn no_loss(o: &Outcome, echoed_syncs: u64) {
    let c = &o.counters;
    let delivered = o.fault.frames() as usize;
    assert!(
        o.frames_logged + 1 >= delivered && o.frames_logged <= delivered,
        "frames: {} logged of {delivered} delivered",
        o.frames_logged
    );
    // One cycle per SYNC that reached the daemon (the SYNC past the duration
    // is delivered but not read).
    let syncs = o.fault.syncs() - echoed_syncs;
    assert!(
        c.cycles == syncs || c.cycles + 1 == syncs,
        "{} cycles for {syncs} SYNCs",
        c.cycles
    );
    assert_eq!(c.published, c.cycles, "published");
    assert_eq!(c.publish_errors, 0);
    assert_eq!(c.log_dropped, 0);
    assert_eq!(o.estimates.len() as u64, c.cycles, "logged estimates");
    for (i, m) in o.estimates.iter().enumerate() {
        assert_eq!(m.header.sequence, i as u64, "no sequence gap");
    }
}

/// After the fault (plus `SETTLE`), every estimate is clean.
fn recovers(o: &Outcome, after: u64) {
    let from = after + SETTLE;
    let mut n = 0;
    for (m, &k) in o.estimates.iter().zip(&o.cycle_of) {
        if k >= from {
            assert!(
                clean(m),
                "cycle {k} after the fault: cycle flags {:#x}, estimate flags {:#x}",
                m.header.cycle_flags,
                m.estimate.flags
            );
            n += 1;
        }
    }
    assert!(
        n as u64 + 2 >= CYCLES - from,
        "only {n} cycles after the fault"
    );
}

/// Each of `cycles` that has an estimate carries `cycle_flag` in its header,
/// or in the next cycle's (a frame after a cycle closed flags the next one),
/// and, when `estimate_flag` is given, the estimate flag.
fn flagged(o: &Outcome, cycles: &BTreeSet<u64>, cycle_flag: u32, estimate_flag: Option<Flags>) {
    assert!(!cycles.is_empty(), "the fault touched no cycle");
    for &k in cycles {
        let Some(m) = o.at(k) else { continue };
        let hdr = m.header.cycle_flags & cycle_flag != 0
            || o.at(k + 1)
                .is_some_and(|n| n.header.cycle_flags & cycle_flag != 0);
        assert!(
            hdr,
            "cycle {k}: cycle flags {:#x} lack {cycle_flag:#x}",
            m.header.cycle_flags
        );
        if let Some(f) = estimate_flag {
            assert!(
                m.estimate.flags().contains(f),
                "cycle {k}: estimate flags {:#x} lack {:#x}",
                m.estimate.flags,
                f.0
            );
        }
    }
}

fn window() -> BTreeSet<u64> {
    FAULT.collect()
}

fn sim_run(tag: &str, faults: Vec<Fault>) -> Outcome {
    let (dir, p) = pipeline(tag, "kind = \"sim\"\npacing = \"fast\"");
    let feed = p.sim_feed().unwrap();
    run_faulty(&dir, &p, feed, faults)
}

#[test]
fn clean_baseline_is_clean_after_warm_up() {
    let o = sim_run("faults-clean", vec![]);
    recovers(&o, 0);
    assert_eq!(o.counters.cycles_incomplete, 0);
    assert!(o.fault.touched().is_empty());
}

#[test]
fn dropped_frames_are_held_then_missing_and_flagged() {
    // One drive's TPDO1 lost for 200 cycles: held 2 cycles, then missing.
    let o = sim_run(
        "faults-drop",
        vec![Fault::new(FAULT, K::Drop { id: 0x181 })],
    );
    let c = &o.counters;
    assert_eq!(c.stale_messages, 2);
    assert_eq!(c.missing_messages, FAULT.end - FAULT.start - 2);
    assert_eq!(c.cycles_incomplete, FAULT.end - FAULT.start);
    flagged(
        &o,
        &window(),
        cf::STALE_MESSAGE | cf::MISSING_MESSAGE,
        Some(Flags::INCOMPLETE_CYCLE),
    );
    for k in FAULT.start + 2..FAULT.end {
        let m = o.at(k).unwrap();
        assert!(m.estimate.flags().contains(Flags::MISSING_INPUT));
        assert!(m.header.missing_messages == 1 << 1);
    }
    recovers(&o, FAULT.end);
}

#[test]
fn random_frame_loss_flags_exactly_the_damaged_cycles() {
    let o = sim_run(
        "faults-drop-random",
        vec![Fault::new(FAULT, K::DropRandom { p: 0.05, seed: 42 })],
    );
    let touched = o.fault.touched();
    assert!(touched.len() > 20, "{} cycles lost a frame", touched.len());
    // A lost SYNC merges two cycles (its frames land in the previous one as
    // duplicates): flagged SYNC_GAP on the next; every other damaged cycle
    // is incomplete.
    for &k in &touched {
        let Some(m) = o.at(k) else { continue };
        assert!(
            untrusted(m) || m.header.cycle_flags != 0,
            "cycle {k} lost a frame but is clean; around it: {:?}",
            (k - 1..k + 2)
                .map(|j| o.at(j).map(|m| (
                    j,
                    m.header.cycle_flags,
                    m.estimate.flags,
                    m.header.frames
                )))
                .collect::<Vec<_>>()
        );
    }
    assert!(o.counters.cycles_incomplete > 0);
    recovers(&o, FAULT.end);
}

#[test]
fn duplicated_frames_are_counted_and_the_first_is_kept() {
    // close_when_complete closes the cycle at its last TPDO, so duplicate the
    // first TPDO (the copy arrives while the cycle is open).
    let o = sim_run(
        "faults-dup",
        vec![Fault::new(FAULT, K::Duplicate { id: 0x181 })],
    );
    assert_eq!(o.counters.duplicates, FAULT.end - FAULT.start);
    flagged(&o, &window(), cf::DUPLICATE, None);
    // A copy carries the same data: the estimate itself is trustworthy.
    for k in FAULT {
        assert!(!untrusted(o.at(k).unwrap()));
    }
    recovers(&o, FAULT.end);
}

#[test]
fn a_repeated_sync_is_a_duplicate_not_a_wrap_of_the_counter() {
    // Every SYNC of the window again 5 us later, same counter: before, each
    // copy counted as 239 lost SYNCs, opened a cycle of its own and moved
    // the time base by 5 us.
    let (dir, p) = pipeline("faults-sync-echo", "kind = \"sim\"\npacing = \"fast\"");
    let feed = p.sim_feed().unwrap();
    let n = FAULT.end - FAULT.start;
    let echo = K::Echo {
        id: SYNC,
        after_ns: 5_000,
    };
    let o = run_faulty_echoed(&dir, &p, feed, vec![Fault::new(FAULT, echo)], n);
    let c = &o.counters;
    assert_eq!(c.lost_sync, 0);
    assert_eq!(c.duplicates, n);
    flagged(&o, &window(), cf::DUPLICATE, None);
    for k in FAULT {
        assert!(
            !untrusted(o.at(k).unwrap()),
            "cycle {k}: the copy is harmless"
        );
    }
    // t stays on its 1 ms grid, during the window and after it.
    for w in o.estimates.windows(2) {
        let dt = w[1].estimate.t - w[0].estimate.t;
        assert!(
            (dt - 1e-3).abs() < 1e-7,
            "t step {dt} at seq {}",
            w[1].header.sequence
        );
    }
    recovers(&o, FAULT.end);
}

#[test]
fn reordered_and_delayed_frames() {
    // Within a cycle, order does not matter: swapping two TPDOs is harmless.
    let o = sim_run(
        "faults-reorder",
        vec![Fault::new(
            FAULT,
            K::Delay {
                id: 0x181,
                frames: 1,
            },
        )],
    );
    for k in FAULT {
        assert!(clean(o.at(k).unwrap()), "cycle {k}");
    }
    recovers(&o, FAULT.end);

    // The inclinometer delayed by 8 frames (past the next SYNC): the first
    // cycle of the window misses it (held: stale), each later cycle gets the
    // previous cycle's reading, and the cycle after the window gets two.
    // A one-cycle-late TPDO carries nothing that tells it from a fresh one
    // (no sample counter in the payload): not detected, see docs/reliability.md.
    let o = sim_run(
        "faults-delay",
        vec![Fault::new(
            FAULT,
            K::Delay {
                id: 0x190,
                frames: 8,
            },
        )],
    );
    let first = o.at(FAULT.start).unwrap();
    assert!(first.header.cycle_flags & cf::STALE_MESSAGE != 0);
    assert!(first
        .estimate
        .flags()
        .contains(Flags::STALE_INPUT | Flags::INCOMPLETE_CYCLE));
    let undetected = (FAULT.start + 1..FAULT.end)
        .filter(|&k| clean(o.at(k).unwrap()))
        .count();
    eprintln!(
        "delayed inclinometer: {undetected} of {} one-cycle-late cycles unflagged",
        FAULT.end - FAULT.start - 1
    );
    // The last late frame arrives after its cycle closed complete: counted
    // as outside any cycle (no flag: the next cycle brings its own reading).
    assert_eq!(o.counters.duplicates + o.counters.outside_cycle, 1);
    recovers(&o, FAULT.end + 1);

    // The SYNC arrives after the first TPDO of its cycle: that TPDO lands in
    // the previous cycle, the SYNC's own cycle lacks it.
    let o = sim_run(
        "faults-delay-sync",
        vec![Fault::new(
            FAULT,
            K::Delay {
                id: SYNC,
                frames: 1,
            },
        )],
    );
    // It lands outside any cycle (the previous one closed complete), so the
    // SYNC's own cycle holds it, then has it missing.
    flagged(
        &o,
        &window(),
        cf::STALE_MESSAGE | cf::MISSING_MESSAGE | cf::DUPLICATE,
        None,
    );
    for k in FAULT {
        let m = o.at(k).unwrap();
        assert!(
            untrusted(m) || m.header.cycle_flags & cf::DUPLICATE != 0,
            "cycle {k}"
        );
    }
    recovers(&o, FAULT.end);
}

#[test]
fn a_frame_one_cycle_late_is_flagged_and_the_fresh_one_used() {
    // The inclinometer frame of cycle 1000 arrives just after SYNC 1001,
    // before that cycle's own: cycle 1000 holds the old reading (stale),
    // cycle 1001 sees the message twice with different data, flags
    // LATE_FRAME and uses the second (its own) frame.
    let o = sim_run(
        "faults-late",
        vec![Fault::new(
            1000..1001,
            K::Delay {
                id: 0x190,
                frames: 2,
            },
        )],
    );
    let late = o.at(1000).unwrap();
    assert!(late.header.cycle_flags & cf::STALE_MESSAGE != 0);
    assert!(late.estimate.flags().contains(Flags::STALE_INPUT));
    let next = o.at(1001).unwrap();
    assert!(
        next.header.cycle_flags & cf::LATE_FRAME != 0,
        "cycle flags {:#x}",
        next.header.cycle_flags
    );
    assert!(!untrusted(next), "its own, fresh reading");
    assert_eq!(o.counters.late_frames, 1);
    assert_eq!(o.counters.stale_messages, 1);
    recovers(&o, 1001);
}

#[test]
fn bursts_of_foreign_frames_and_batched_delivery() {
    // 40 unknown frames after every SYNC for 200 cycles.
    let o = sim_run(
        "faults-burst",
        vec![Fault::new(FAULT, K::Burst { id: 0x5F0, n: 40 })],
    );
    assert_eq!(o.counters.unknown_id, 40 * (FAULT.end - FAULT.start));
    flagged(&o, &window(), cf::UNKNOWN_ID, None);
    recovers(&o, FAULT.end);

    // 50 cycles delivered at once (one timestamp): the counter says no SYNC
    // was lost and the nominal time base keeps t within 5 % of its 1 ms grid
    // (the 1024-cycle discipline to the receive clock).
    let batch = |tag: &str, cycles: std::ops::Range<u64>| {
        let (dir, p) = pipeline(tag, "kind = \"sim\"\npacing = \"fast\"");
        let feed = p.sim_feed().unwrap();
        run_faulty(&dir, &p, feed, vec![Fault::new(cycles, K::Batch)])
    };
    let o = batch("faults-batch", 1000..1050);
    assert_eq!(o.counters.lost_sync, 0);
    for (i, w) in o.estimates.windows(2).enumerate() {
        let dt = w[1].estimate.t - w[0].estimate.t;
        assert!((dt - 1e-3).abs() < 5e-5, "t step at {i}: {dt}");
    }
    // The data of a batch is good, only late: estimates stay trustworthy.
    for m in &o.estimates[SETTLE as usize..] {
        assert!(!untrusted(m), "flags {:#x}", m.estimate.flags);
    }
    // A batch longer than half the SYNC counter's span (120 ms) looks like a
    // silent bus: t is resynchronised to the receive clock; a cycle whose t
    // jumps (by more than half a period) must be flagged.
    let o = batch("faults-batch-long", FAULT);
    let mut off_grid = 0;
    for w in o.estimates.windows(2) {
        let dt = w[1].estimate.t - w[0].estimate.t;
        if (dt - 1e-3).abs() > 5e-5 {
            off_grid += 1;
        }
        if (dt - 1e-3).abs() > 5e-4 {
            assert!(
                untrusted(&w[1]),
                "t step {dt} at seq {} unflagged: {:#x}",
                w[1].header.sequence,
                w[1].estimate.flags
            );
        }
    }
    eprintln!("long batch: {off_grid} t steps off the 1 ms grid");
    recovers(&o, FAULT.end);
}

#[test]
fn sync_gap_and_bus_off() {
    // 50 SYNCs lost: their cycles' frames land in the cycle before, as
    // duplicates; the next SYNC is flagged.
    let gap = 1000..1050;
    let o = sim_run(
        "faults-sync-gap",
        vec![Fault::new(gap.clone(), K::Drop { id: SYNC })],
    );
    assert_eq!(o.counters.lost_sync, 50);
    assert!(o.at(1050).unwrap().header.cycle_flags & cf::SYNC_GAP != 0);
    assert!(
        o.at(999).unwrap().header.cycle_flags & cf::DUPLICATE != 0 || o.counters.outside_cycle > 0
    );
    recovers(&o, gap.end);

    // Bus-off for 150 ms: nothing arrives, then the bus restarts.
    let off = 1000..1150;
    let o = sim_run("faults-bus-off", vec![Fault::new(off.clone(), K::BusOff)]);
    let c = &o.counters;
    assert_eq!(c.error_frames, 2);
    assert_eq!(
        (c.error_classes[6], c.error_classes[8]),
        (1, 1),
        "bus-off, restarted"
    );
    assert_eq!(c.lost_sync, 150);
    assert_eq!(c.silent_events, 1, "150 ms > silent_after_ms (100)");
    let first = o.at(1150).unwrap();
    assert!(
        first.header.cycle_flags & (cf::SYNC_GAP | cf::ERROR_FRAME | cf::AFTER_SILENCE)
            == cf::SYNC_GAP | cf::ERROR_FRAME | cf::AFTER_SILENCE,
        "flags {:#x}",
        first.header.cycle_flags
    );
    recovers(&o, off.end);

    // Error frames in every cycle (a noisy bus that still delivers).
    let o = sim_run(
        "faults-error-frames",
        vec![Fault::new(
            FAULT,
            K::ErrorFrames {
                class: err_class::PROTOCOL | err_class::BUS_ERROR,
            },
        )],
    );
    assert_eq!(o.counters.error_frames, FAULT.end - FAULT.start);
    assert_eq!(o.counters.error_classes[3], FAULT.end - FAULT.start);
    flagged(&o, &window(), cf::ERROR_FRAME, None);
    recovers(&o, FAULT.end);
}

#[test]
fn out_of_range_values_become_flagged_nan_channels() {
    // Potentiometer A beyond its DBC range [-32000|32000] mV; NaN itself is
    // not representable in the integer signals, so this is how a NaN reaches
    // the estimator.
    let o = sim_run(
        "faults-range",
        vec![Fault::new(
            FAULT,
            K::Set {
                signal: "DRIVE1_TPDO2.analog_input_1",
                value: 32500.0,
            },
        )],
    );
    assert_eq!(o.counters.out_of_range_values, FAULT.end - FAULT.start);
    flagged(
        &o,
        &window(),
        cf::OUT_OF_RANGE,
        Some(Flags::OUT_OF_RANGE | Flags::MISSING_INPUT),
    );
    recovers(&o, FAULT.end);
}

#[test]
fn potentiometer_disagreeing_with_motor_torque_is_flagged_not_a_wrong_force() {
    // dA reads 10 mm more than the spring's true elongation (threshold 6 mm).
    let o = sim_run(
        "faults-pot",
        vec![Fault::new(
            FAULT,
            K::Offset {
                signal: "DRIVE1_TPDO2.analog_input_1",
                by: 10_000.0,
            },
        )],
    );
    for k in FAULT {
        let m = o.at(k).unwrap();
        assert!(
            m.estimate.flags().contains(Flags::SENSOR_DISAGREEMENT),
            "cycle {k}: flags {:#x}",
            m.estimate.flags
        );
    }
    assert!(o.counters.untrusted_estimates >= FAULT.end - FAULT.start);
    recovers(&o, FAULT.end);
}

#[test]
fn a_jumping_encoder_is_flagged() {
    // Drive 1's encoder jumps by 2000 increments (44 deg) for 200 cycles.
    let o = sim_run(
        "faults-jump",
        vec![Fault::new(
            FAULT,
            K::Offset {
                signal: "DRIVE1_TPDO1.position_actual",
                by: 2000.0,
            },
        )],
    );
    let bad: Vec<u64> = FAULT.filter(|&k| !untrusted(o.at(k).unwrap())).collect();
    assert!(bad.is_empty(), "unflagged cycles during the jump: {bad:?}");
    recovers(&o, FAULT.end);
}

/// Cycles a frozen sensor may go unflagged: the stuck test (uhp_dyn::monitor)
/// waits until the other sensors say it should have moved by several quanta
/// (for the encoder 10 mrad: here the drum is slow, near a turning point).
const STUCK_LATENCY: u64 = 250;

/// `signals` frozen for 1.2 s while the robot moves: SENSOR_STUCK from at
/// most `STUCK_LATENCY` cycles in until the end, on every cycle, counted;
/// never before; clean again after.
fn stuck(tag: &str, signals: &[&'static str]) {
    let window = 1000..2200u64;
    let faults = signals
        .iter()
        .map(|&signal| Fault::new(window.clone(), K::Stuck { signal }))
        .collect();
    let o = sim_run(tag, faults);
    let is_stuck = |k: u64| {
        o.at(k)
            .is_some_and(|m| m.estimate.flags().contains(Flags::SENSOR_STUCK))
    };
    let first = window
        .clone()
        .find(|&k| is_stuck(k))
        .unwrap_or_else(|| panic!("{signals:?} stuck: never flagged"));
    eprintln!(
        "{signals:?} stuck: flagged from cycle {} of the freeze to its end",
        first - window.start
    );
    assert!(
        first - window.start <= STUCK_LATENCY,
        "flagged late: {first}"
    );
    let gaps: Vec<u64> = (first..window.end).filter(|&k| !is_stuck(k)).collect();
    assert!(gaps.is_empty(), "unflagged while stuck: {gaps:?}");
    let before: Vec<u64> = (0..window.start).filter(|&k| is_stuck(k)).collect();
    assert!(before.is_empty(), "flagged before the freeze: {before:?}");
    let flagged = o
        .estimates
        .iter()
        .filter(|m| m.estimate.flags().contains(Flags::SENSOR_STUCK))
        .count() as u64;
    assert_eq!(o.counters.stuck_sensor, flagged, "counted");
    assert!(flagged >= window.end - first);
    recovers(&o, window.end);
}

#[test]
fn a_stuck_encoder_is_flagged_while_stuck() {
    stuck("faults-stuck-enc", &["DRIVE1_TPDO1.position_actual"]);
}

#[test]
fn a_stuck_potentiometer_is_flagged_while_stuck() {
    stuck("faults-stuck-pot", &["DRIVE1_TPDO2.analog_input_1"]);
}

#[test]
fn a_stuck_inclinometer_is_flagged_while_stuck() {
    stuck(
        "faults-stuck-incl",
        &["INCLINOMETER_TPDO1.roll", "INCLINOMETER_TPDO1.pitch"],
    );
}

/// The same faults on a replay: a clean simulated run logged to MCAP, then
/// replayed through the fault injector.
#[test]
fn faults_on_an_mcap_replay() {
    let (dir, p) = pipeline("faults-replay-rec", "kind = \"sim\"\npacing = \"fast\"");
    let feed = p.sim_feed().unwrap();
    let rec = run_faulty(&dir, &p, feed, vec![]);
    recovers(&rec, 0);
    let log = only_log(&dir);

    let (dir2, p2) = pipeline("faults-replay", "kind = \"sim\"\npacing = \"fast\"");
    let faults = vec![
        Fault::new(500..520, K::Drop { id: 0x282 }),
        Fault::new(800..810, K::Drop { id: SYNC }),
        Fault::new(
            1100..1150,
            K::Set {
                signal: "INCLINOMETER_TPDO1.roll",
                value: 95.0,
            },
        ),
        Fault::new(
            1400..1450,
            K::Offset {
                signal: "DRIVE2_TPDO2.analog_input_1",
                by: -10_000.0,
            },
        ),
        Fault::new(1700..1750, K::BusOff),
    ];
    let o = run_faulty(&dir2, &p2, McapFeed::open(&log).unwrap(), faults);
    let c = &o.counters;
    assert_eq!(c.lost_sync, 10 + 50);
    assert_eq!(c.out_of_range_values, 50);
    assert_eq!(c.missing_messages, 18);
    for k in (500..520).chain(1100..1150).chain(1400..1450) {
        assert!(untrusted(o.at(k).unwrap()), "cycle {k}");
    }
    for k in 1400..1450 {
        assert!(o
            .at(k)
            .unwrap()
            .estimate
            .flags()
            .contains(Flags::SENSOR_DISAGREEMENT));
    }
    recovers(&o, 1750);
}
