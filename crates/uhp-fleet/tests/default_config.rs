//! Without `--config`, uhp-fleet runs on the built-in example configuration
//! from any directory (not only a checkout's root) and leaves that
//! configuration beside the fleet.

use std::process::Command;

#[test]
fn without_config_the_example_is_used_outside_a_checkout() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("uhp-fleet-default-config-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_uhp-fleet"))
        .current_dir(&dir)
        .args([
            "--out",
            "fleet",
            "--robots",
            "1",
            "--patients",
            "1",
            "--weeks",
            "1",
        ])
        .args(["--sessions-per-week", "1", "--seconds", "1", "--no-cut"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let fleet = dir.join("fleet");
    for f in ["config/sim.toml", "config/uhp.dbc", "manifest.jsonl"] {
        assert!(fleet.join(f).is_file(), "no {f} in {}", fleet.display());
    }
    let manifest = std::fs::read_to_string(fleet.join("manifest.jsonl")).unwrap();
    assert_eq!(manifest.lines().count(), 1, "{manifest}");
    std::fs::remove_dir_all(&dir).unwrap();
}
