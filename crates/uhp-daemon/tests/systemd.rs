//! The systemd protocol without systemd: READY once running, WATCHDOG kicks
//! from the loop at half of WATCHDOG_USEC, STOPPING on SIGTERM, STATUS lines.

mod common;
use common::*;
use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::Duration;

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
    let child = Command::new(bin())
        .args(["run", "--config", config.to_str().unwrap()])
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "400000")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut msgs = Vec::new();
    let mut buf = [0u8; 4096];
    while msgs
        .iter()
        .filter(|m: &&String| m.starts_with("WATCHDOG=1"))
        .count()
        < 6
    {
        let n = sock.recv(&mut buf).expect("a notification within 60 s");
        msgs.push(String::from_utf8_lossy(&buf[..n]).to_string());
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
}
