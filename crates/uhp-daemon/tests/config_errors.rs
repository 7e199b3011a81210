//! A broken configuration line gives an error that names the file, the line
//! and the key, from `check-config` and from `run` alike.

mod common;
use common::*;
use std::os::unix::fs::PermissionsExt;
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
    // socketcan.toml's iceoryx2 root is in the unit's RuntimeDirectory
    // (/run/uhp-daemon), which systemd creates before check-config runs;
    // where it does not exist the same file is checked with only that
    // root moved (its DBC made absolute).
    let scratch_dir = scratch("config-shipped");
    let socketcan = if std::path::Path::new("/run/uhp-daemon").is_dir() {
        root.join("socketcan.toml")
    } else {
        let text = std::fs::read_to_string(root.join("socketcan.toml")).unwrap();
        let moved = text
            .replace(
                "iceoryx2_root = \"/run/uhp-daemon/iceoryx2\"",
                &format!(
                    "iceoryx2_root = \"{}\"",
                    scratch_dir.join("iceoryx2").display()
                ),
            )
            .replace(
                "dbc = \"uhp.dbc\"",
                &format!("dbc = \"{}\"", root.join("uhp.dbc").display()),
            );
        assert!(moved != text && moved.matches(&*scratch_dir.display().to_string()).count() == 1);
        let p = scratch_dir.join("socketcan.toml");
        std::fs::write(&p, moved).unwrap();
        p
    };
    for f in [
        root.join("sim.toml"),
        socketcan,
        root.join("ident-excitation.toml"),
    ] {
        let out = Command::new(bin())
            .args(["check-config", f.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}: {}",
            f.display(),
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

/// `check-config` and `run` on the same file: both refuse it, naming the
/// file, the line and the key, and `run` leaves nothing behind.
fn refused_by_both(text: &str, line: usize, key: &str) {
    let dbc = dbc_path();
    let text = format!("[bus]\ndbc = \"{}\"\n{text}", dbc.display());
    let line = line + 2;
    let (ok, err) = check(&text);
    let want = format!("broken.toml:{line}:");
    assert!(
        !ok && err.contains(&want) && err.contains(key),
        "check-config of {text:?}: {err}"
    );
    let dir = scratch(&format!(
        "config-run-{:x}",
        text.len() * 131 + text.bytes().map(|b| b as usize).sum::<usize>()
    ));
    let p = dir.join("broken.toml");
    let logs = dir.join("logs");
    std::fs::write(
        &p,
        text.replace(
            "[outputs]\n",
            &format!("[outputs]\nmcap_dir = \"{}\"\n", logs.display()),
        ),
    )
    .unwrap();
    let text2 = std::fs::read_to_string(&p).unwrap();
    let text2 = if text2.contains("[outputs]") {
        text2
    } else {
        format!("{text2}\n[outputs]\nmcap_dir = \"{}\"\n", logs.display())
    };
    std::fs::write(&p, &text2).unwrap();
    let out = Command::new(bin())
        .args([
            "run",
            "--config",
            p.to_str().unwrap(),
            "--duration",
            "1",
            "--service",
        ])
        .arg(service("config-run"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains(key),
        "run of {text2:?}: {err}"
    );
    assert!(!logs.exists(), "run left {}", logs.display());
}

#[test]
fn unbounded_sizes_are_refused() {
    refused_by_both(
        "[outputs]\nlog_queue = 1000000000000\n",
        2,
        "outputs.log_queue",
    );
    refused_by_both("[outputs]\nlog_queue = 2000000\n", 2, "outputs.log_queue");
    refused_by_both(
        "[outputs]\n\nsubscriber_buffer = 1000000000000\n",
        3,
        "outputs.subscriber_buffer",
    );
    refused_by_both(
        "[outputs]\nmax_subscribers = 1000000000\n",
        2,
        "outputs.max_subscribers",
    );
    refused_by_both(
        "[outputs]\nsubscriber_buffer = 60000\nmax_subscribers = 60\n",
        2,
        "outputs.subscriber_buffer",
    );
}

#[test]
fn what_run_refuses_check_config_refuses() {
    refused_by_both("[sim]\nsample_period = -0.001\n", 2, "sim.sample_period");
    refused_by_both("[sim]\nsample_period = nan\n", 2, "sim.sample_period");
    refused_by_both("[sim]\nsample_period = 0.002\n", 2, "sim.sample_period");
    refused_by_both("[sim]\nseed = 3\nsubsteps = 0\n", 3, "sim.substeps");
    refused_by_both(
        "[outputs]\nservice = \"uhp\\u0000x\"\n",
        2,
        "outputs.service",
    );
    let long = "x".repeat(2000);
    refused_by_both(
        &format!("[outputs]\nservice = \"{long}\"\n"),
        2,
        "outputs.service",
    );
    // Short enough alone, too long with the diagnostics service's suffix.
    let long = "x".repeat(250);
    refused_by_both(
        &format!("[outputs]\nservice = \"{long}\"\n"),
        2,
        "outputs.service",
    );
    refused_by_both(
        "[outputs]\nmcap_prefix = \"../../x/y\"\n",
        2,
        "outputs.mcap_prefix",
    );
    refused_by_both("[system]\ncpus = [1000]\n", 2, "system.cpus");
}

#[test]
fn nonsense_settings_are_refused() {
    refused_by_both("[outputs]\nchunk_bytes = 0\n", 2, "outputs.chunk_bytes");
    // The [bus] section is the helper's: a second one would be a TOML error.
    let (ok, err) = check("[bus]\nsilent_after_ms = 0\n");
    assert!(
        !ok && err.contains("broken.toml:2:") && err.contains("bus.silent_after_ms"),
        "{err}"
    );
    refused_by_both(
        "[mapping]\nposition = [\"DRIVE1_TPDO1.position_actual\", \"DRIVE1_TPDO1.position_actual\"]\n",
        2,
        "mapping.position",
    );
    // A DBC signal whose range has min > max, and one overlapping another.
    let dir = scratch("config-dbc-nonsense");
    let dbc = std::fs::read_to_string(dbc_path()).unwrap();
    for (from, to, want) in [
        ("[-90|90]", "[90|-90]", "min must not exceed max"),
        (" roll : 0|16@1-", " roll : 0|32@1-", "share bits"),
    ] {
        assert!(dbc.contains(from), "{from}");
        let bad = dir.join("bad.dbc");
        std::fs::write(&bad, dbc.replacen(from, to, 1)).unwrap();
        let (ok, err) = check(&format!("[bus]\ndbc = \"{}\"\n", bad.display()));
        assert!(
            !ok && err.contains("broken.toml:2:") && err.contains(want),
            "{err}"
        );
    }
}

/// `outputs.iceoryx2_root` values run through `check-config` and `run`:
/// both refuse the same ones, with the same reason; a root that does not
/// exist yet passes both, and `check-config` leaves it uncreated.
#[test]
fn check_config_and_run_refuse_the_same_iceoryx2_roots() {
    // SAFETY: geteuid has no preconditions.
    let root_user = unsafe { libc::geteuid() } == 0;
    let dir = scratch("config-roots");
    let group_writable = dir.join("group-writable");
    std::fs::create_dir(&group_writable).unwrap();
    std::fs::set_permissions(&group_writable, std::fs::Permissions::from_mode(0o770)).unwrap();
    std::fs::write(dir.join("a-file"), "").unwrap();
    let link = dir.join("link");
    std::os::unix::fs::symlink(&dir, &link).unwrap();
    let fresh = dir.join("fresh");
    let p = |p: &std::path::Path| p.display().to_string();
    // (root, the reason both must give; None: both accept)
    let mut table: Vec<(String, Option<&str>)> = vec![
        // Mode 1777, owned by root: for another user the owner is refused first.
        (
            "/tmp".into(),
            Some(if root_user {
                "is writable by group or others"
            } else {
                "is owned by another user"
            }),
        ),
        (p(&group_writable), Some("is writable by group or others")),
        (p(&link), Some("is not a directory")),
        ("relative/iceoryx2".into(), Some("must be an absolute path")),
        (
            "/nonexistent-uhp-parent/iceoryx2".into(),
            Some("cannot create the directory"),
        ),
        (
            p(&dir.join("a-file/iceoryx2")),
            Some("cannot create the directory"),
        ),
        (
            "/proc/uhp-iceoryx2".into(),
            Some("cannot create the directory"),
        ),
        (p(&fresh), None),
    ];
    if root_user {
        let other = dir.join("others");
        std::fs::create_dir(&other).unwrap();
        std::os::unix::fs::chown(&other, Some(65534), Some(65534)).unwrap();
        std::fs::set_permissions(&other, std::fs::Permissions::from_mode(0o750)).unwrap();
        table.push((p(&other), Some("is owned by another user")));
    }
    let mut wrong = Vec::new();
    for (i, (root, reason)) in table.iter().enumerate() {
        let case = dir.join(format!("case-{i}"));
        std::fs::create_dir(&case).unwrap();
        let cfg = write_config(
            &case,
            &service("config-roots"),
            "kind = \"sim\"",
            &format!("iceoryx2_root = \"{root}\""),
            "",
        );
        let line = std::fs::read_to_string(&cfg)
            .unwrap()
            .lines()
            .position(|l| l.starts_with("iceoryx2_root"))
            .unwrap()
            + 1;
        let check = Command::new(bin())
            .args(["check-config", cfg.to_str().unwrap()])
            .output()
            .unwrap();
        if reason.is_none() && fresh.exists() {
            wrong.push(format!("check-config created {}", fresh.display()));
        }
        let run = Command::new(bin())
            .args([
                "run",
                "--config",
                cfg.to_str().unwrap(),
                "--duration",
                "0.2",
                "-q",
            ])
            .output()
            .unwrap();
        let check_err = String::from_utf8_lossy(&check.stderr).to_string();
        let run_err = String::from_utf8_lossy(&run.stderr).to_string();
        let at = format!("uhp.toml:{line}:");
        let ok = match reason {
            Some(r) => {
                !check.status.success()
                    && !run.status.success()
                    && check_err.contains(r)
                    && run_err.contains(r)
                    && check_err.contains(&at)
                    && run_err.contains(&at)
                    && check_err.contains("outputs.iceoryx2_root")
                    && !case.join("logs").exists()
            }
            None => check.status.success() && run.status.success() && fresh.is_dir(),
        };
        eprintln!(
            "{root}: check-config {}, run {}",
            check.status.code().unwrap_or(-1),
            run.status.code().unwrap_or(-1)
        );
        if !ok {
            wrong.push(format!(
                "{root}: want {reason:?}; check-config {} {check_err:?}; run {} {run_err:?}",
                check.status, run.status
            ));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    if !root_user {
        cannot_run("a root directory owned by another user (chown) needs root");
    }
}

/// A file that cannot be read is named with the key that names it, and a
/// configuration file that cannot be read has no empty key in its message.
#[test]
fn a_path_that_cannot_be_read_names_its_key() {
    let dir = scratch("config-paths");
    let missing = dir.join("absent.toml");
    let out = Command::new(bin())
        .args(["check-config", missing.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains(&format!("{}: cannot read", missing.display()))
            && !err.contains("``")
            && !err.contains(": :"),
        "{err}"
    );
    assert!(
        err.contains("example configuration"),
        "no pointer to an example: {err}"
    );

    let dbc = dbc_path();
    let (ok, err) = check(&format!(
        "params_file = \"absent-params.toml\"\n[bus]\ndbc = \"{}\"\n",
        dbc.display()
    ));
    assert!(
        !ok && err.contains("`params_file`") && err.contains("absent-params.toml"),
        "{err}"
    );

    // `run` opens the source: a replay file that is not there names
    // source.path and its line.
    let p = dir.join("replay.toml");
    std::fs::write(
        &p,
        format!(
            "[source]\nkind = \"candump\"\npath = \"absent.log\"\n[bus]\ndbc = \"{}\"\n[outputs]\nmcap = false\n",
            dbc.display()
        ),
    )
    .unwrap();
    let out = Command::new(bin())
        .args(["run", "--config", p.to_str().unwrap(), "-q"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() == Some(1)
            && err.contains("replay.toml:3: `source.path`")
            && err.contains("absent.log"),
        "{err}"
    );
}
