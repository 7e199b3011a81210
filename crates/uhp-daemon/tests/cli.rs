//! The subscriber commands (`echo`, `stats`) and `layout` against a running daemon.

mod common;
use common::*;
use std::os::unix::net::UnixDatagram;
use std::process::Command;
use std::time::Duration;

#[test]
fn echo_and_stats_print_live_estimates() {
    let dir = scratch("cli");
    let config = write_config(&dir, &service("cli"), "kind = \"sim\"", "mcap = false", "");
    let cfg = config.to_str().unwrap();
    let mut daemon = spawn(&["run", "--config", cfg, "--duration", "5", "-q"]);
    let echo = Command::new(bin())
        .args(["echo", "--config", cfg, "-n", "5", "--timeout", "10"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&echo.stdout);
    assert!(
        echo.status.success(),
        "{}",
        String::from_utf8_lossy(&echo.stderr)
    );
    assert_eq!(
        out.lines().filter(|l| l.starts_with("seq ")).count(),
        5,
        "{out}"
    );
    let stats = Command::new(bin())
        .args(["stats", "--config", cfg, "--seconds", "2.2"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&stats.stdout);
    assert!(stats.status.success());
    // "<n> estimates/s  total <t>  sequence gaps <g>  flags seen <f>"
    let last = out
        .lines()
        .last()
        .unwrap_or_default()
        .split_whitespace()
        .collect::<Vec<_>>();
    assert!(last.len() >= 7 && last[1] == "estimates/s", "{out}");
    assert!(last[3].parse::<u64>().unwrap() > 0, "{out}");
    assert_eq!(last[6], "0", "no sequence gaps: {out}");
    assert!(daemon.wait().unwrap().success());
}

#[test]
fn echo_without_a_daemon_fails_clearly() {
    let dir = scratch("cli-none");
    let config = write_config(&dir, &service("cli-none"), "kind = \"sim\"", "", "");
    let r = Command::new(bin())
        .args([
            "echo",
            "--config",
            config.to_str().unwrap(),
            "--timeout",
            "0.3",
        ])
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("no estimate"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
}

#[test]
fn layout_lists_every_field() {
    let r = Command::new(bin()).arg("layout").output().unwrap();
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(
        text.starts_with("type_name uhp::EstimateMessage.v2"),
        "{text}"
    );
    assert_eq!(text.lines().count(), 1 + 10 + 23, "{text}");
}

#[test]
fn a_second_daemon_on_the_same_service_is_refused() {
    let dir = scratch("cli-twice");
    let config = write_config(
        &dir,
        &service("cli-twice"),
        "kind = \"sim\"",
        "mcap = false",
        "",
    );
    let cfg = config.to_str().unwrap();
    // The second starts once the first is READY (its publisher exists), not
    // after a guessed delay: a loaded machine may start the first slowly.
    let sock_path = dir.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(120)))
        .unwrap();
    let mut first = Command::new(bin())
        .args(["run", "--config", cfg, "--duration", "60", "-q"])
        .env("NOTIFY_SOCKET", &sock_path)
        .spawn()
        .unwrap();
    let mut buf = [0u8; 256];
    let n = sock.recv(&mut buf).expect("READY from the first daemon");
    assert_eq!(&buf[..n], b"READY=1\n");
    let second = Command::new(bin())
        .args(["run", "--config", cfg, "--duration", "1", "-q"])
        .output()
        .unwrap();
    // SAFETY: signalling our own child.
    unsafe { libc::kill(first.id() as i32, libc::SIGTERM) };
    let first_status = first.wait().unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "two publishers on one service");
    assert!(
        err.contains("refusing to publish: another process publishes on this service"),
        "{err}"
    );
    // The line says who holds the service: the first daemon.
    assert!(
        err.contains(&format!("held by pid {} (uhp-daemon, user ", first.id())),
        "{err}"
    );
    assert!(first_status.success(), "the first daemon: {first_status}");
}

#[test]
fn without_sync_cycles_close_on_the_period() {
    let dir = scratch("cli-nosync");
    let config = write_config(
        &dir,
        &service("cli-nosync"),
        "kind = \"sim\"\npacing = \"fast\"",
        "",
        "",
    );
    // The [bus] section is written by write_config: add the key to it.
    let text = std::fs::read_to_string(&config)
        .unwrap()
        .replace("[bus]\n", "[bus]\nsync = false\n");
    std::fs::write(&config, text).unwrap();
    run_ok(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--duration",
        "2",
        "-q",
    ]);
    let log = read_log(&only_log(&dir));
    assert!(
        log.frames.iter().all(|f| f.id != 0x080),
        "the robot sends no SYNC"
    );
    assert!(
        (1999..=2000).contains(&log.estimates.len()),
        "{}",
        log.estimates.len()
    );
    for m in &log.estimates[..1999] {
        assert_eq!(m.header.cycle_flags, uhp_daemon::diag::cycle_flags::NO_SYNC);
        assert_eq!((m.header.sync_counter, m.header.frames), (-1, 6));
    }
}

/// Runs `args`; fails if it takes more than 20 s (a wait that never ends).
fn bounded(args: &[&str]) -> std::process::Output {
    let mut child = Command::new(bin())
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            panic!("uhp-daemon {args:?} hangs");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn times_on_the_command_line_are_positive_and_finite() {
    let dir = scratch("cli-args");
    let config = write_config(
        &dir,
        &service("cli-args"),
        "kind = \"sim\"",
        "mcap = false",
        "",
    );
    let cfg = config.to_str().unwrap();
    for args in [
        vec!["run", "--config", cfg, "--duration", "1e300", "-q"],
        vec!["run", "--config", cfg, "--duration", "nan", "-q"],
        vec!["echo", "--config", cfg, "--timeout", "nan"],
        vec!["echo", "--config", cfg, "--timeout", "inf"],
        vec!["echo", "--config", cfg, "--timeout=-1"],
        vec!["stats", "--config", cfg, "--seconds", "nan"],
        vec!["stats", "--config", cfg, "--seconds=-1"],
        vec!["stats", "--config", cfg, "--seconds", "1e300"],
    ] {
        let out = bounded(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("must be a positive, finite number of seconds"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn a_diagnostics_service_another_process_publishes_on_is_refused() {
    use iceoryx2::prelude::*;
    use uhp_daemon::payload::DiagnosticsMessage;
    use uhp_daemon::publish::{diagnostics_service, Qos};
    let dir = scratch("cli-diag-squat");
    let svc = service("cli-diag-squat");
    let config = write_config(&dir, &svc, "kind = \"sim\"", "mcap = false", "");
    // This process publishes on the daemon's diagnostics service first, with
    // the daemon's own settings (plain `ipc`, as any other program would).
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let diag = diagnostics_service(&svc);
    let name: ServiceName = diag.as_str().try_into().unwrap();
    let qos = Qos {
        subscriber_buffer: 16384,
        max_subscribers: 8,
    }
    .diagnostics();
    let factory = node
        .service_builder(&name)
        .publish_subscribe::<DiagnosticsMessage>()
        .subscriber_max_buffer_size(qos.subscriber_buffer)
        .history_size(0)
        .max_subscribers(qos.max_subscribers)
        .max_publishers(1)
        .create()
        .unwrap();
    let squatter = factory.publisher_builder().create().unwrap();
    let out = run_a_second(&config);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the daemon started: {err}");
    assert!(
        err.contains("refusing to publish: another process publishes on this service")
            && err.contains(&format!("`{diag}`")),
        "{err}"
    );
    assert!(
        err.contains(&format!("held by pid {} (", std::process::id())),
        "{err}"
    );
    drop((squatter, factory));
}

/// The 1-based number of the first line a `candump -L` reader rejects:
/// not UTF-8, or neither blank nor a `#` comment.
fn first_content_line(bytes: &[u8]) -> usize {
    bytes
        .split(|&b| b == b'\n')
        .position(|l| match std::str::from_utf8(l) {
            Ok(s) => !(s.trim().is_empty() || s.trim().starts_with('#')),
            Err(_) => true,
        })
        .expect("a line with content")
        + 1
}

#[test]
fn a_replay_of_a_file_that_is_not_candump_l_fails_says_why_and_keeps_no_log() {
    let dir = scratch("cli-not-candump");
    let config = write_config(&dir, &service("cli-not-candump"), "kind = \"sim\"", "", "");
    // Random bytes from a fixed xorshift.
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let random: Vec<u8> = (0..4096)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 56) as u8
        })
        .collect();
    let inputs: [(&str, Vec<u8>); 3] = [
        // What `candump can0` prints without -L: no timestamps.
        (
            "plain.log",
            b"  can0  080   [1]  01\n  can0  181   [8]  00 01 02 03 04 05 06 07\n".to_vec(),
        ),
        (
            "frames.csv",
            b"# exported\n\nt,id,data\n0.001,0x080,01\n".to_vec(),
        ),
        ("random.bin", random),
    ];
    for (name, bytes) in inputs {
        let input = dir.join(name);
        std::fs::write(&input, &bytes).unwrap();
        let line = first_content_line(&bytes);
        for pacing in [&["--fast"][..], &[][..]] {
            let mut args = vec!["replay", "--config", config.to_str().unwrap(), "-q"];
            args.extend_from_slice(pacing);
            args.push(input.to_str().unwrap());
            let out = bounded(&args);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(1), "{name} {pacing:?}: {err}");
            let at = format!("{}:{line}: ", input.display());
            assert!(
                err.contains("no CAN frame could be read") && err.contains(&at),
                "{name}: the error names neither the failure nor {at}: {err}"
            );
            assert!(
                err.contains("candump -L can0 > "),
                "{name}: no command that writes the expected format: {err}"
            );
            let logs = dir.join("logs");
            let left: Vec<_> = std::fs::read_dir(&logs)
                .map(|d| d.flatten().map(|e| e.path()).collect())
                .unwrap_or_default();
            assert!(
                left.is_empty(),
                "{name}: files left in {}: {left:?}",
                logs.display()
            );
        }
    }
    assert_eq!(
        first_content_line(b"# exported\n\nt,id,data\n"),
        3,
        "the CSV's first malformed line is its header"
    );
}
