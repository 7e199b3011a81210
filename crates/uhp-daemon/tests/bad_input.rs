//! Bad input: unknown ids, wrong DLC, truncated and garbage frames, values
//! out of range, a missing channel, a silent bus, error frames, a SYNC gap,
//! duplicates and remote frames. Each is counted, flags its cycle, is logged,
//! and the daemon runs on to clean cycles.

mod common;
use common::*;
use uhp_daemon::config::{Config, Pacing};
use uhp_daemon::daemon::{run, Pipeline, RunOptions};
use uhp_daemon::diag::cycle_flags as cf;
use uhp_daemon::frame::{err_class, CanFrame};
use uhp_daemon::source::candump::{format_line, CandumpFeed};
use uhp_daemon::source::{FrameFeed, Paced};
use uhp_dyn::Flags;

const N: usize = 2000;

/// N clean cycles of the simulated robot, one Vec of frames per cycle.
fn clean_cycles(p: &Pipeline) -> Vec<Vec<CanFrame>> {
    let mut feed = p.sim_feed().unwrap();
    let mut cycles: Vec<Vec<CanFrame>> = Vec::new();
    while cycles.len() < N || cycles.last().unwrap().len() < 7 {
        let f = feed.next_frame().unwrap().unwrap();
        if f.id == 0x080 {
            if cycles.len() == N {
                break;
            }
            cycles.push(Vec::new());
        }
        cycles.last_mut().unwrap().push(f);
    }
    cycles
}

fn replace(c: &mut [CanFrame], id: u32, f: impl Fn(&mut CanFrame)) {
    let fr = c.iter_mut().find(|x| x.id == id).unwrap();
    f(fr);
}

#[test]
fn every_kind_of_bad_input_is_counted_flagged_logged_and_survived() {
    let dir = scratch("bad-input");
    let svc = service("bad-input");
    let config = write_config(
        &dir,
        &svc,
        "kind = \"candump\"\npath = \"bad.log\"\npacing = \"fast\"",
        "",
        "",
    );
    let p = Pipeline::new(Config::load(&config).unwrap()).unwrap();
    let mut cycles = clean_cycles(&p);

    // Unknown ids in 5 cycles.
    for c in &mut cycles[100..105] {
        // Before the cycle's last frame: a frame after it flags the next cycle.
        let t = c[1].t_ns + 1000;
        c.insert(2, CanFrame::data(t, 0x555, &[0xAA; 8]));
    }
    // Truncated position frame (DLC 3), padded inclinometer frame (DLC 8).
    replace(&mut cycles[200], 0x181, |f| f.dlc = 3);
    replace(&mut cycles[300], 0x190, |f| f.dlc = 8);
    // Roll of 95 deg: beyond the DBC range [-90|90].
    replace(&mut cycles[500], 0x190, |f| {
        f.data[..2].copy_from_slice(&9500i16.to_le_bytes())
    });
    // The inclinometer silent for 10 cycles: 2 held (stale), then 8 missing.
    for c in &mut cycles[600..610] {
        c.retain(|f| f.id != 0x190);
    }
    // Error frames: bus-off and a controller problem.
    for (i, class) in [err_class::BUS_OFF, err_class::CONTROLLER]
        .into_iter()
        .enumerate()
    {
        let t = cycles[800][2].t_ns + 10 + i as u64;
        cycles[800].insert(
            3,
            CanFrame {
                t_ns: t,
                id: class,
                error: true,
                dlc: 8,
                ..Default::default()
            },
        );
    }
    // A duplicate and a remote frame.
    let dup = cycles[1000][1];
    cycles[1000].insert(2, dup);
    let mut rtr = CanFrame::data(cycles[1100][1].t_ns + 5, 0x190, &[]);
    rtr.rtr = true;
    rtr.dlc = 4;
    cycles[1100].insert(2, rtr);
    // A SYNC gap: cycles 900..903 never reach us (3 SYNCs lost).
    let sync_at = |c: &Vec<CanFrame>| c[0].t_ns;
    let mut lines = Vec::new();
    let shift = 500_000_000u64; // a silent bus of 0.5 s before cycle 700
    let mut kept_syncs = Vec::new();
    for (k, c) in cycles.iter().enumerate() {
        if (900..903).contains(&k) {
            continue;
        }
        if k == 400 {
            lines.push("this is not a candump line".to_string());
            lines.push("(123.456) can0 1G1#00".to_string());
        }
        for f in c {
            let mut f = *f;
            if k >= 700 {
                f.t_ns += shift;
            }
            lines.push(format_line(&f, "can0"));
        }
        kept_syncs.push((k, sync_at(c) + if k >= 700 { shift } else { 0 }));
    }
    let log = dir.join("bad.log");
    std::fs::write(&log, lines.join("\n") + "\n").unwrap();

    let source = Paced::new(CandumpFeed::open(&log).unwrap(), Pacing::Fast);
    let mut opts = RunOptions::new();
    opts.status = false;
    let s = run(&p, Box::new(source), opts).expect("the daemon keeps running through bad input");
    let c = s.counters;
    assert_eq!(c.unknown_id, 5, "unknown ids");
    assert_eq!(c.wrong_dlc, 2, "truncated + padded");
    assert_eq!(c.malformed_input, 2, "garbage lines");
    assert_eq!(c.out_of_range_values, 1);
    // Held (stale): the truncated and the padded frame's cycles, then 2 of the
    // 10 silent inclinometer cycles; the other 8 are missing.
    assert_eq!(
        (c.stale_messages, c.missing_messages),
        (4, 8),
        "held, then missing"
    );
    assert_eq!(c.silent_events, 1);
    assert_eq!(c.error_frames, 2);
    assert_eq!(
        (c.error_classes[6], c.error_classes[2]),
        (1, 1),
        "bus-off, controller"
    );
    assert_eq!(c.lost_sync, 3);
    assert_eq!(c.duplicates, 1);
    assert_eq!(c.remote_frames, 1);
    assert_eq!(c.cycles, (N - 3) as u64, "every received cycle estimated");
    assert_eq!(c.published, c.cycles);

    // Logged: every frame (bad ones too) and the flagged estimates.
    let logged = read_log(&only_log(&dir));
    assert_eq!(
        logged.frames.len(),
        lines.len() - 2,
        "every frame but the two garbage lines"
    );
    let est_at = |k: usize| {
        let t = kept_syncs.iter().find(|(i, _)| *i == k).unwrap().1;
        *logged
            .estimates
            .iter()
            .find(|m| m.header.t_first_frame_ns == t)
            .unwrap()
    };
    let has = |k: usize, flag: u32| est_at(k).header.cycle_flags & flag == flag;
    assert!(has(100, cf::UNKNOWN_ID));
    assert!(has(200, cf::WRONG_DLC | cf::STALE_MESSAGE));
    assert!(est_at(200)
        .estimate
        .flags()
        .contains(Flags::STALE_INPUT | Flags::INCOMPLETE_CYCLE));
    assert!(
        est_at(200).header.stale_messages == 1 << 1,
        "DRIVE1_TPDO1 held from the cycle before"
    );
    assert!(has(300, cf::WRONG_DLC));
    assert!(has(401, cf::MALFORMED_INPUT) || has(400, cf::MALFORMED_INPUT));
    assert!(has(500, cf::OUT_OF_RANGE));
    assert!(est_at(500).estimate.flags().contains(Flags::OUT_OF_RANGE));
    assert!(
        has(600, cf::STALE_MESSAGE) && est_at(600).estimate.flags().contains(Flags::STALE_INPUT)
    );
    assert!(
        has(605, cf::MISSING_MESSAGE)
            && est_at(605).estimate.flags().contains(Flags::MISSING_INPUT)
    );
    assert!(has(700, cf::AFTER_SILENCE));
    assert!(has(800, cf::ERROR_FRAME));
    assert!(has(903, cf::SYNC_GAP));
    assert!(has(1000, cf::DUPLICATE));
    assert!(has(1100, cf::REMOTE_FRAME));
    // And it ran on: the last 500 cycles are clean and trusted.
    for m in &logged.estimates[logged.estimates.len() - 500..] {
        assert_eq!(m.header.cycle_flags, 0);
        assert!(
            !m.estimate.flags().intersects(Flags::UNTRUSTED),
            "flags {:#x}",
            m.estimate.flags
        );
    }
}

#[test]
fn a_missing_optional_channel_still_gives_estimates() {
    // The force sensor is optional: with it unmapped the cycle is complete.
    let dir = scratch("no-force");
    let config = write_config(
        &dir,
        &service("no-force"),
        "kind = \"sim\"\npacing = \"fast\"",
        "",
        "[mapping]\nforce = []\n",
    );
    let stderr = run_ok(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--duration",
        "1",
        "--no-mcap",
        "-q",
    ]);
    assert!(!stderr.contains("uhp-daemon: error"), "{stderr}");
    let p = Pipeline::new(Config::load(&config).unwrap()).unwrap();
    assert_eq!(p.mapping.expected.count_ones(), 5);
}

#[test]
fn a_line_that_is_not_utf8_or_endless_costs_that_line_only() {
    // Before: a non-UTF-8 line also swallowed the next line (here a SYNC
    // or a TPDO: frames missing from /uhp/can too), and a line had no length
    // limit (a 1 GB line was held whole).
    let dir = scratch("bad-bytes");
    let config = write_config(
        &dir,
        &service("bad-bytes"),
        "kind = \"candump\"\npath = \"bad.log\"\npacing = \"fast\"",
        "",
        "",
    );
    let p = Pipeline::new(Config::load(&config).unwrap()).unwrap();
    let cycles = clean_cycles(&p);
    let mut log: Vec<u8> = Vec::new();
    let mut frames = 0;
    for (k, c) in cycles.iter().enumerate() {
        match k {
            400 => log.extend_from_slice(b"(1.0) can0 \xff\xfe\xfd#00\n"),
            800 => log.extend(std::iter::repeat_n(b'7', 1 << 20).chain([b'\n'])),
            1200 => log.extend(std::iter::repeat_n(0u8, 2 << 20).chain([b'\n'])),
            _ => {}
        }
        for f in c {
            log.extend_from_slice(format_line(f, "can0").as_bytes());
            log.push(b'\n');
            frames += 1;
        }
    }
    std::fs::write(dir.join("bad.log"), &log).unwrap();
    let feed = CandumpFeed::open(&dir.join("bad.log")).unwrap();
    let mut opts = RunOptions::new();
    opts.status = false;
    let s = run(&p, Box::new(Paced::new(feed, Pacing::Fast)), opts).unwrap();
    let c = s.counters;
    assert_eq!(c.malformed_input, 3, "the three bad lines");
    assert_eq!(c.lost_sync, 0, "no SYNC swallowed");
    assert_eq!(c.cycles, N as u64);
    assert_eq!(c.cycles_incomplete, 0, "no frame swallowed");
    assert_eq!(read_log(&only_log(&dir)).frames.len(), frames);
}
