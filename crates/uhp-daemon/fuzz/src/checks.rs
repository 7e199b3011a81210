//! The bodies of the fuzz targets, shared by the cargo-fuzz harnesses
//! (fuzz_targets/*.rs, nightly) and by the stable test that replays the
//! committed corpora and regressions (crates/uhp-daemon/tests/fuzz_corpora.rs).
//! Each panics on a finding.

use std::sync::OnceLock;
use uhp_daemon::assembly::Assembler;
use uhp_daemon::config::{BusConfig, Config, MappingConfig};
use uhp_daemon::dbc::Dbc;
use uhp_daemon::frame::CanFrame;
use uhp_daemon::mapping::Mapping;
use uhp_daemon::source::candump::{format_line, parse_line, CandumpFeed};
use uhp_daemon::source::mcap_replay::McapFeed;
use uhp_daemon::source::FrameFeed;

fn tables() -> &'static (Dbc, Mapping) {
    static T: OnceLock<(Dbc, Mapping)> = OnceLock::new();
    T.get_or_init(|| {
        let dbc = Dbc::parse(include_str!("../../../../config/uhp.dbc")).unwrap();
        let map = Mapping::resolve(&MappingConfig::default(), &dbc).unwrap();
        (dbc, map)
    })
}

/// Frames (13 bytes each: can_id word, time step + DLC, data) through the DBC
/// decoder, the mapping and the cycle assembler: no panic, whatever arrives.
pub fn frame_dbc(data: &[u8]) {
    let (dbc, map) = tables();
    let mut asm = Assembler::new(dbc.clone(), map.clone(), &BusConfig::default()).unwrap();
    let mut values = vec![0.0; dbc.slots()];
    let mut t = 1_000_000_000u64;
    for c in data.chunks_exact(13) {
        let word = u32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        let mut d = [0u8; 8];
        d.copy_from_slice(&c[5..13]);
        // The time step comes from the dlc byte's high bits: bursts and gaps.
        t += (c[4] >> 4) as u64 * 100_000;
        let f = CanFrame::from_id_word(t, word, c[4] & 0x0F, d);
        let _ = dbc.decode(&f, &mut values);
        asm.on_frame(&f, &mut |cy| {
            assert!(cy.frames >= 1 || cy.sync_counter.is_none());
        });
    }
    asm.on_idle(t + 10_000_000_000, &mut |_| {});
    asm.finish(&mut |_| {});
}

/// The candump -L line parser: any text gives a frame or a typed error, and a
/// parsed frame formats back to a line that parses to the same frame.
/// `format_line` writes microseconds (as candump does) while the parser keeps
/// finer digits, so the round trip is checked for microsecond timestamps.
pub fn candump(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for line in text.lines() {
        if let Ok(f) = parse_line(line) {
            if f.t_ns % 1000 != 0 {
                continue;
            }
            let again = parse_line(&format_line(&f, "can0"));
            assert_eq!(again.ok(), Some(f), "round trip of {line:?}");
        }
    }
}

/// The MCAP replay reader on a cut or corrupt log: frames or Malformed items
/// until the end, never a panic or a hang.
pub fn mcap_replay(data: &[u8]) {
    let path = std::env::temp_dir().join(format!(
        "uhp-fuzz-{}-{:?}.mcap",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::write(&path, data).unwrap();
    if let Ok(mut feed) = McapFeed::open(&path) {
        // Each item consumes input; bound the loop anyway.
        for _ in 0..(data.len() + 16) {
            if feed.next_frame().is_none() {
                break;
            }
        }
    }
    let _ = std::fs::remove_file(&path);
}

/// A whole replay: the input is a candump log (first byte even) or an MCAP
/// log (odd), read by the daemon's own feed, assembled into cycles and run
/// through the estimator as `uhp-daemon replay` does (iceoryx2 aside). No
/// panic, no hang, and no silent NaN: an estimate whose contact force is not
/// finite carries a flag that says why.
pub fn replay(data: &[u8]) {
    let Some((&kind, body)) = data.split_first() else {
        return;
    };
    let (dbc, map) = tables();
    let mut asm = Assembler::new(dbc.clone(), map.clone(), &BusConfig::default()).unwrap();
    let mut est = uhp_dyn::estimator::Estimator::new(
        uhp_kin::Model::default(),
        uhp_dyn::estimator::EstimatorConfig::default(),
    )
    .unwrap();
    let mut on_cycle = |c: &uhp_daemon::assembly::Cycle| {
        let e = c.estimate(&mut est);
        let nan = e.f_cn.iter().chain(e.x_cn.iter()).any(|v| !v.is_finite());
        assert!(!nan || e.flags != 0, "unflagged NaN from {:?}", c.sample);
    };
    let mut feed: Box<dyn FrameFeed> = if kind % 2 == 0 {
        Box::new(CandumpFeed::new(body, body.len() as u64, "fuzz".into()))
    } else {
        let path = std::env::temp_dir().join(format!(
            "uhp-fuzz-replay-{}-{:?}.mcap",
            std::process::id(),
            std::thread::current().id()
        ));
        std::fs::write(&path, body).unwrap();
        let f = McapFeed::open(&path);
        let _ = std::fs::remove_file(&path);
        match f {
            Ok(f) => Box::new(f),
            Err(_) => return,
        }
    };
    // Each item consumes input; bound the loop anyway.
    for _ in 0..(body.len() + 16) {
        match feed.next_frame() {
            None => break,
            Some(Ok(f)) => asm.on_frame(&f, &mut on_cycle),
            Some(Err(_)) => asm.flag_next(uhp_daemon::diag::cycle_flags::MALFORMED_INPUT),
        }
    }
    asm.finish(&mut on_cycle);
}

/// The configuration parser: any text is a Config or a ConfigError naming a
/// line; never a panic.
pub fn config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Err(e) = Config::parse(text, "fuzz.toml") {
        let _ = e.to_string();
    }
}

/// A fuzz target: checks one input, panics only on a bug.
pub type Check = fn(&[u8]);

/// Every target by name (the directory names under corpus/ and regressions/).
pub const TARGETS: [(&str, Check); 5] = [
    ("frame_dbc", frame_dbc),
    ("candump", candump),
    ("mcap_replay", mcap_replay),
    ("config", config),
    ("replay", replay),
];
