//! The systemd protocol without systemd: READY once running, WATCHDOG kicks
//! from the loop at half of WATCHDOG_USEC, STOPPING on SIGTERM, STATUS lines.
//! The kicks' timing is checked for what systemd needs, with room for a busy
//! machine: no gap of WATCHDOG_USEC or more (systemd would kill the daemon),
//! the first kick within WATCHDOG_USEC of READY, the median interval near
//! WATCHDOG_USEC / 2 (not kicking on every cycle, not late by design).

mod common;
use common::*;
use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn notify_ready_watchdog_stopping() {
    let dir = scratch("systemd");
    let sock_path = dir.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(60)))
        .unwrap();
    let config = write_config(
        &dir,
        &service("systemd"),
        "kind = \"sim\"",
        "mcap = false",
        "",
    );
    let text = std::fs::read_to_string(&config)
        .unwrap()
        .replace("status_ms = 0", "status_ms = 500");
    std::fs::write(&config, text).unwrap();
    // 1 s: a stall of the loaded 2-core machine stays well below it.
    let watchdog = Duration::from_secs(1);
    let child = Command::new(bin())
        .args(["run", "--config", config.to_str().unwrap()])
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", watchdog.as_micros().to_string())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut msgs = Vec::new();
    let mut ready_at = None;
    let mut kicks = Vec::new();
    let mut buf = [0u8; 4096];
    while kicks.len() < 9 {
        let n = sock.recv(&mut buf).expect("a notification within 60 s");
        let m = String::from_utf8_lossy(&buf[..n]).to_string();
        if m.starts_with("READY=1") {
            ready_at = Some(Instant::now());
        } else if m.starts_with("WATCHDOG=1") {
            kicks.push(Instant::now());
        }
        msgs.push(m);
    }
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    loop {
        let n = sock.recv(&mut buf).expect("STOPPING within 60 s");
        let m = String::from_utf8_lossy(&buf[..n]).to_string();
        let stop = m.starts_with("STOPPING=1");
        msgs.push(m);
        if stop {
            break;
        }
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(msgs[0], "READY=1\n", "READY first: {msgs:?}");
    assert!(
        msgs.iter()
            .any(|m| m.starts_with("STATUS=uhp-daemon:") && m.contains("cycles")),
        "{msgs:?}"
    );
    assert_eq!(msgs.last().unwrap(), "STOPPING=1\n");

    let first = kicks[0].duration_since(ready_at.expect("READY"));
    assert!(first < watchdog, "first kick {first:?} after READY");
    let mut gaps: Vec<Duration> = kicks.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(
        gaps.iter().all(|&g| g < watchdog),
        "a gap of WATCHDOG_USEC or more: {gaps:?}"
    );
    gaps.sort();
    let median = gaps[gaps.len() / 2];
    let half = watchdog / 2;
    assert!(
        median >= half * 9 / 10 && median <= half * 3 / 2,
        "median kick interval {median:?}, want about {half:?}: {gaps:?}"
    );
}
