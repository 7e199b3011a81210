//! Frames (13 bytes each: can_id word, dlc, data) through the DBC decoder,
//! the mapping and the cycle assembler: no panic, whatever arrives.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;
use uhp_daemon::assembly::Assembler;
use uhp_daemon::config::{BusConfig, MappingConfig};
use uhp_daemon::dbc::Dbc;
use uhp_daemon::frame::CanFrame;
use uhp_daemon::mapping::Mapping;

fn tables() -> &'static (Dbc, Mapping) {
    static T: OnceLock<(Dbc, Mapping)> = OnceLock::new();
    T.get_or_init(|| {
        let dbc = Dbc::parse(include_str!("../../../../config/uhp.dbc")).unwrap();
        let map = Mapping::resolve(&MappingConfig::default(), &dbc).unwrap();
        (dbc, map)
    })
}

fuzz_target!(|data: &[u8]| {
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
});
