//! Helpers shared by the integration tests: configs in a scratch directory,
//! unique iceoryx2 service names, the daemon binary, reading logs back, and
//! the reference computation (the library's assembler + Estimator::step).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use uhp_daemon::assembly::Cycle;
use uhp_daemon::config::Config;
use uhp_daemon::daemon::Pipeline;
use uhp_daemon::frame::CanFrame;
use uhp_daemon::mcap_read::{log_files, LogReader, Logged};
use uhp_daemon::payload::{estimate_f64_fields, EstimateMessage};
use uhp_dyn::estimator::Estimator;
use uhp_dyn::Estimate;

pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_uhp-daemon"))
}

pub fn dbc_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/uhp.dbc")
}

/// A fresh scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("uhp-daemon-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// An iceoryx2 service name no other test or process uses.
pub fn service(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    format!(
        "uhp-test/{tag}/{}-{}-{nanos}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// Write a config: `source` is the body of the [source] section, `extra`
/// more sections (not [bus] or [outputs]).
pub fn write_config(
    dir: &Path,
    service: &str,
    source: &str,
    outputs: &str,
    extra: &str,
) -> PathBuf {
    // flush_ms 200 unless the test sets its own.
    let flush = if outputs.contains("flush_ms") {
        ""
    } else {
        "flush_ms = 200\n"
    };
    let text = format!(
        "[source]\n{source}\n\n[bus]\ndbc = \"{}\"\n\n[outputs]\nservice = \"{service}\"\nsubscriber_buffer = 16384\nmcap_dir = \"{}\"\n{flush}status_ms = 0\n{outputs}\n\n{extra}\n",
        dbc_path().display(),
        dir.join("logs").display()
    );
    let p = dir.join("uhp.toml");
    std::fs::write(&p, text).unwrap();
    p
}

pub fn spawn(args: &[&str]) -> Child {
    Command::new(bin())
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start uhp-daemon")
}

/// `uhp-daemon run --config CONFIG --duration 1 -q`, to its end.
pub fn run_a_second(config: &Path) -> std::process::Output {
    Command::new(bin())
        .args([
            "run",
            "--config",
            config.to_str().unwrap(),
            "--duration",
            "1",
            "-q",
        ])
        .output()
        .expect("run uhp-daemon")
}

pub fn run_ok(args: &[&str]) -> String {
    let out = Command::new(bin())
        .args(args)
        .output()
        .expect("run uhp-daemon");
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "uhp-daemon {args:?} failed: {stderr}");
    stderr
}

pub fn only_log(dir: &Path) -> PathBuf {
    let files = log_files(&dir.join("logs")).unwrap();
    assert_eq!(
        files.len(),
        1,
        "expected one MCAP file in {}: {files:?}",
        dir.display()
    );
    files[0].clone()
}

/// Everything in a log (cut tails tolerated; `errors` counts the cut).
#[derive(Default)]
pub struct Log {
    pub frames: Vec<CanFrame>,
    pub estimates: Vec<EstimateMessage>,
    pub diagnostics: usize,
    pub errors: usize,
}

pub fn read_log(path: &Path) -> Log {
    let mut log = Log::default();
    for item in LogReader::open(path).unwrap() {
        match item {
            Ok(Logged::Frame(f)) => log.frames.push(f),
            Ok(Logged::Estimate(e)) => log.estimates.push(e),
            Ok(Logged::Diagnostics) => log.diagnostics += 1,
            Err(_) => log.errors += 1,
        }
    }
    log
}

/// The reference: frames through the library's assembler, each cycle
/// estimated by a fresh estimator (`Cycle::estimate`), without the
/// publisher, the logger or the loop.
pub fn reference(config: &Path, frames: &[CanFrame]) -> Vec<(Cycle, Estimate)> {
    let p = Pipeline::new(Config::load(config).unwrap()).unwrap();
    let mut asm = p.assembler();
    let mut est = Estimator::new(
        uhp_kin::Model::new(p.config.params).unwrap(),
        p.config.estimator,
    )
    .unwrap();
    let mut out = Vec::new();
    let mut on = |c: &Cycle| {
        out.push((*c, c.estimate(&mut est)));
    };
    for f in frames {
        asm.on_frame(f, &mut on);
    }
    asm.finish(&mut on);
    out
}

/// Bit-for-bit equality of two estimates (NaN payloads included).
pub fn same_bits(a: &Estimate, b: &Estimate) -> Result<(), String> {
    for ((name, x), (_, y)) in estimate_f64_fields(a).zip(estimate_f64_fields(b)) {
        for (i, (u, v)) in x.iter().zip(y.iter()).enumerate() {
            if u.to_bits() != v.to_bits() {
                return Err(format!("{name}[{i}]: {u:e} != {v:e}"));
            }
        }
    }
    if a.flags != b.flags {
        return Err(format!("flags {:#x} != {:#x}", a.flags, b.flags));
    }
    Ok(())
}

/// Assert that two estimate streams agree bit for bit, cycle by cycle.
pub fn assert_same_estimates(what: &str, got: &[EstimateMessage], want: &[EstimateMessage]) {
    assert_eq!(got.len(), want.len(), "{what}: number of estimates");
    for (g, w) in got.iter().zip(want) {
        assert_eq!(g.header.sequence, w.header.sequence, "{what}: sequence");
        assert_eq!(
            g.header.sync_counter, w.header.sync_counter,
            "{what}: sync counter at {}",
            g.header.sequence
        );
        assert_eq!(
            g.header.t_first_frame_ns, w.header.t_first_frame_ns,
            "{what}: cycle time at {}",
            g.header.sequence
        );
        if let Err(e) = same_bits(&g.estimate, &w.estimate) {
            panic!("{what}: cycle {} differs: {e}", g.header.sequence);
        }
    }
}

/// The counters of the last diagnostics record of a log, by name.
pub fn last_diagnostics(path: &Path) -> std::collections::BTreeMap<&'static str, u64> {
    use uhp_daemon::mcap_schema::{counter_fields, TOPIC_DIAGNOSTICS};
    let bytes = std::fs::read(path).unwrap();
    let mut last = None;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == TOPIC_DIAGNOSTICS {
            last = Some(m.data.into_owned());
        }
    }
    let data = last.expect("a diagnostics record");
    let mut r = uhp_daemon::cdr::Reader::new(&data).unwrap();
    let _t_ns = r.u64().unwrap();
    counter_fields(&Default::default())
        .iter()
        .map(|(name, _)| (*name, r.u64().unwrap()))
        .collect()
}

/// Replace `key = ...` of the config's [outputs] (written by write_config).
pub fn set_output(config: &Path, key: &str, value: &str) {
    let text = std::fs::read_to_string(config).unwrap();
    let mut out = String::new();
    let mut done = false;
    for l in text.lines() {
        if l.starts_with(&format!("{key} =")) {
            out += &format!("{key} = {value}\n");
            done = true;
        } else {
            out += l;
            out += "\n";
        }
    }
    if !done {
        out = out.replacen("[outputs]\n", &format!("[outputs]\n{key} = {value}\n"), 1);
    }
    std::fs::write(config, out).unwrap();
}

/// A subscriber with the QoS of `write_config`'s configurations.
pub fn subscriber(svc: &str) -> uhp_daemon::publish::EstimateSubscriber {
    uhp_daemon::publish::EstimateSubscriber::new(
        svc,
        uhp_daemon::publish::Qos {
            subscriber_buffer: 16384,
            max_subscribers: 8,
        },
    )
    .unwrap()
}

/// Run the daemon with `args` while `sub` collects the sequence number of
/// every estimate, until the daemon has exited and nothing more arrives.
pub fn run_receiving(
    sub: &uhp_daemon::publish::EstimateSubscriber,
    args: &[&str],
) -> (Vec<u64>, std::process::Output) {
    use std::time::{Duration, Instant};
    let mut child = spawn(args);
    let mut got = Vec::new();
    let start = Instant::now();
    let mut exited = false;
    loop {
        let n = sub
            .wait_and_drain(Duration::from_millis(50), &mut |m| {
                got.push(m.header.sequence)
            })
            .unwrap();
        if !exited {
            exited = child.try_wait().unwrap().is_some();
        } else if n == 0 {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(120), "daemon hung");
    }
    (got, child.wait_with_output().unwrap())
}

/// A tmpfs mounted for one test (root only), unmounted on drop.
pub struct Tmpfs(PathBuf);

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Mount a tmpfs of `size` (e.g. "2m") on `dir`. Where that cannot be done
/// the test fails: a test that did not run is no pass. With
/// UHP_TEST_NO_ROOT=1 (a machine without root) it prints NOT CHECKED
/// instead, which tools/test-all.sh counts, and returns None: the test
/// returns at once.
pub fn mount_tmpfs(dir: &Path, size: &str) -> Option<Tmpfs> {
    std::fs::create_dir_all(dir).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
        .arg(dir)
        .output();
    let why = match mounted {
        Ok(o) if o.status.success() => return Some(Tmpfs(dir.to_path_buf())),
        Ok(o) => format!(
            "cannot mount a {size} tmpfs (needs root): {}",
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) => format!("no mount command: {e}"),
    };
    cannot_run(&why);
    None
}

/// Whether this test runs as root; if not, [`cannot_run`].
pub fn is_root(what: &str) -> bool {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        return true;
    }
    cannot_run(&format!("{what} needs root"));
    false
}

/// A test that cannot run here fails, or with UHP_TEST_NO_ROOT=1 (a
/// machine without root) prints NOT CHECKED, which tools/test-all.sh
/// counts; the caller then returns at once.
pub fn cannot_run(why: &str) {
    let test = std::thread::current().name().unwrap_or("test").to_string();
    if std::env::var("UHP_TEST_NO_ROOT").as_deref() == Ok("1") {
        // Straight to stderr: the harness captures eprintln! of a passing test.
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "NOT CHECKED: {test}: {why} (UHP_TEST_NO_ROOT=1)"
        );
    } else {
        panic!(
            "{test} did not run: {why}. Run it as root, or set UHP_TEST_NO_ROOT=1 to have it reported as NOT CHECKED"
        );
    }
}
