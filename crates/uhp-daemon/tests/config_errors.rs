//! A broken configuration line gives an error that names the file, the line
//! and the key, from `check-config` and from `run` alike.

mod common;
use common::*;
use std::process::Command;

fn check(text: &str) -> (bool, String) {
    let dir = scratch(&format!(
        "config-{:x}",
        text.len() * 31 + text.bytes().map(|b| b as usize).sum::<usize>()
    ));
    let p = dir.join("broken.toml");
    std::fs::write(&p, text).unwrap();
    let out = Command::new(bin())
        .args(["check-config", p.to_str().unwrap()])
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

#[test]
fn shipped_configs_are_valid() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
    for f in ["sim.toml", "socketcan.toml", "ident-excitation.toml"] {
        let out = Command::new(bin())
            .args(["check-config", root.join(f).to_str().unwrap()])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{f}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn a_bad_value_names_line_and_key() {
    let (ok, err) = check("[source]\nkind = \"sim\"\n\n[mapping]\npot_mm_per_mv = -0.001\n");
    assert!(!ok);
    assert!(
        err.contains("broken.toml:5:") && err.contains("mapping.pot_mm_per_mv"),
        "{err}"
    );
}

#[test]
fn an_unknown_key_names_line_and_key() {
    let (ok, err) = check("[outputs]\nservice = \"x\"\nflush_every = 3\n");
    assert!(!ok);
    assert!(
        err.contains("broken.toml:3:")
            && err.contains("flush_every")
            && err.contains("unknown field"),
        "{err}"
    );
}

#[test]
fn a_wrong_type_and_a_bad_enum_name_their_lines() {
    let (ok, err) = check("[bus]\nperiod_us = \"fast\"\n");
    assert!(
        !ok && err.contains("broken.toml:2:") && err.contains("period_us"),
        "{err}"
    );
    let (ok, err) = check("[source]\n\nkind = \"usb\"\n");
    assert!(
        !ok && err.contains("broken.toml:3:") && err.contains("kind"),
        "{err}"
    );
    let (ok, err) = check("[params]\nl1 = 0.575\nl2 = -1.0\n");
    assert!(
        !ok && err.contains("broken.toml:3:") && err.contains("params.l2"),
        "{err}"
    );
}

#[test]
fn a_mapping_to_an_unknown_signal_is_named() {
    let dbc = dbc_path();
    let text = format!("[bus]\ndbc = \"{}\"\n[mapping]\ninclinometer = [\"INCLINOMETER_TPDO1.roll\", \"INCLINOMETER_TPDO1.yaw\"]\n", dbc.display());
    let (ok, err) = check(&text);
    assert!(
        !ok && err.contains("broken.toml:4:")
            && err.contains("INCLINOMETER_TPDO1.yaw")
            && err.contains("mapping.inclinometer"),
        "{err}"
    );
    let (ok, err) = check("[bus]\ndbc = \"missing.dbc\"\n");
    assert!(
        !ok && err.contains("broken.toml:2:") && err.contains("bus.dbc"),
        "{err}"
    );
}

#[test]
fn run_refuses_a_broken_config() {
    let dir = scratch("config-run");
    let p = dir.join("broken.toml");
    std::fs::write(
        &p,
        "[source]\nkind = \"sim\"\n[bus]\ncycle_timeout_us = 0\n",
    )
    .unwrap();
    let out = Command::new(bin())
        .args(["run", "--config", p.to_str().unwrap(), "--duration", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains("broken.toml:4:")
            && err.contains("bus.cycle_timeout_us"),
        "{err}"
    );
}
