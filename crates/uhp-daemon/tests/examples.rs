//! The examples run against a daemon on the simulated robot (config/sim.toml).

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Kills the child if the test ends early.
struct Running(Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The example built by the cargo that runs this test, into the same target
/// directory (next to this test's own `deps/`).
fn build_example(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().and_then(Path::parent).unwrap();
    let target_dir = profile_dir.parent().unwrap();
    let mut cargo = Command::new(env!("CARGO"));
    cargo.args(["build", "--quiet", "-p", "uhp-daemon", "--example", name]);
    cargo.arg("--target-dir").arg(target_dir);
    if profile_dir.file_name().is_some_and(|n| n == "release") {
        cargo.arg("--release");
    }
    let out = cargo.output().expect("run cargo");
    assert!(
        out.status.success(),
        "cargo build --example {name}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    profile_dir.join("examples").join(name)
}

#[test]
fn the_subscriber_example_receives_continuous_finite_estimates() {
    let example = build_example("subscriber");
    let svc = service("example-subscriber");
    let count = 500;
    let mut sub = Command::new(&example)
        .args([svc.as_str(), &count.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    // Read while it runs: its output is more than a pipe holds.
    let mut stdout = sub.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut s).map(|_| s)
    });
    let mut sub = Running(sub);
    let sim = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim.toml");
    let mut daemon = Running(spawn(&[
        "run",
        "--config",
        sim.to_str().unwrap(),
        "--service",
        &svc,
        "--duration",
        "4",
        "--no-mcap",
        "-q",
    ]));
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(s) = sub.0.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "the example did not finish");
        std::thread::sleep(Duration::from_millis(50));
    };
    let text = reader.join().unwrap().unwrap();
    assert!(status.success(), "{text}");
    assert!(daemon.0.wait().unwrap().success());

    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], format!("waiting for estimates on `{svc}`"));
    let estimates = &lines[1..];
    assert_eq!(estimates.len(), count, "{text}");
    // "#<seq> t <t> s  x_cn (x, y, z) m  F_Cn (x, y, z) N  flags ..."; a lost
    // cycle would be a "(n cycles lost)" line between them.
    let mut last = None;
    for l in estimates {
        let seq: u64 = l
            .strip_prefix('#')
            .and_then(|r| r.split_whitespace().next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("not an estimate line: {l}"));
        if let Some(p) = last {
            assert_eq!(seq, p + 1, "{l}");
        }
        last = Some(seq);
        // The numbers in parentheses: x_cn and F_Cn.
        let values: Vec<f64> = l
            .split('(')
            .skip(1)
            .filter_map(|g| g.split_once(')'))
            .flat_map(|(g, _)| g.split(','))
            .map(|v| v.trim().parse().unwrap())
            .collect();
        assert_eq!(values.len(), 6, "{l}");
        assert!(values.iter().all(|v| v.is_finite()), "{l}");
    }
}
