//! What another local user can reach of a running daemon: its shared
//! memory in a private iceoryx2 root (nothing group- or world-accessible,
//! nothing left behind by a start, a SIGKILL included) and its log files
//! (0640 whatever the umask).

mod common;
use common::*;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// /dev/shm entries whose names start with `prefix`: (name, mode).
fn shm_entries(prefix: &str) -> Vec<(String, u32)> {
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| {
            let e = e.ok()?;
            let name = e.file_name().to_string_lossy().into_owned();
            let md = e.metadata().ok()?;
            name.starts_with(prefix)
                .then_some((name, md.mode() & 0o7777))
        })
        .collect()
}

/// The prefix the daemon wrote to `<root>/iceoryx2.toml`.
/// `uhp-daemon run` on `cfg` for `seconds`, quiet, its stderr kept.
fn spawn_run(cfg: &Path, seconds: &str) -> std::process::Child {
    Command::new(bin())
        .args([
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--duration",
            seconds,
            "-q",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn prefix_of(root: &Path) -> Option<String> {
    let text = std::fs::read_to_string(root.join("iceoryx2.toml")).ok()?;
    let line = text.lines().find(|l| l.starts_with("prefix = "))?;
    Some(
        line.trim_start_matches("prefix = ")
            .trim_matches('"')
            .to_string(),
    )
}

#[test]
fn ten_starts_in_a_private_root_leave_no_shared_memory_and_none_is_open_to_others() {
    let dir = scratch("shm-starts");
    // A short root: iceoryx2's event sockets live there, and a Unix socket
    // path has at most 107 bytes.
    let root = std::env::temp_dir().join(format!("uhp-shm-starts-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let svc = service("shm-starts");
    let cfg = write_config(
        &dir,
        &svc,
        "kind = \"sim\"",
        &format!("iceoryx2_root = \"{}\"", root.display()),
        "",
    );
    let total_before = std::fs::read_dir("/dev/shm").unwrap().count();
    let mut prefixes: Vec<String> = Vec::new();
    for start in 0..10 {
        let mut child = spawn_run(&cfg, "1");
        // Wait for this start's prefix and its publisher's shared memory.
        let t0 = Instant::now();
        let prefix = loop {
            if let Some(p) = prefix_of(&root).filter(|p| !prefixes.contains(p)) {
                if shm_entries(&p).len() >= 3 {
                    break p;
                }
            }
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "start {start}: no shared memory under a new prefix"
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        let open_to_others: Vec<_> = shm_entries(&prefix)
            .into_iter()
            .filter(|(_, mode)| mode & 0o077 != 0)
            .collect();
        assert!(
            open_to_others.is_empty(),
            "start {start}: shared memory open to group or others: {open_to_others:?}"
        );
        if start == 3 {
            // A subscriber (same user) still opens the daemon's service.
            let out = Command::new(bin())
                .args(["echo", "--config", cfg.to_str().unwrap(), "-n", "3"])
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "echo: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        if start == 5 {
            child.kill().unwrap(); // SIGKILL: the next start cleans up
            child.wait().unwrap();
        } else {
            let out = child.wait_with_output().unwrap();
            assert!(
                out.status.success(),
                "start {start}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        prefixes.push(prefix);
    }
    let left: Vec<_> = prefixes.iter().flat_map(|p| shm_entries(p)).collect();
    let total_after = std::fs::read_dir("/dev/shm").unwrap().count();
    eprintln!(
        "/dev/shm: {total_before} entries before the 10 starts, {total_after} after (other processes included); \
         {} under the daemon's 10 prefixes",
        left.len()
    );
    let _ = std::fs::remove_dir_all(&root);
    assert!(
        left.is_empty(),
        "left in /dev/shm after 10 starts: {left:?}"
    );
}

/// Which of `paths` the user `uid` can open for reading, and for writing
/// (a shell as that user; `uid` 0 is the positive control).
fn opened_as(uid: u32, paths: &[String]) -> Vec<String> {
    let script = r#"for f; do
  if [ -d "$f" ]; then ls "$f" >/dev/null 2>&1 && echo "listed $f"; continue; fi
  (exec 3<"$f") 2>/dev/null && echo "read $f"
  (exec 3>>"$f") 2>/dev/null && echo "wrote $f"
done; true"#;
    let out = Command::new("sh")
        .args(["-c", script, "sh"])
        .args(paths)
        .uid(uid)
        .gid(uid)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(str::to_string)
        .collect()
}

#[test]
fn another_user_can_open_none_of_the_daemons_shared_memory_nor_its_root() {
    if !is_root("a second user (nobody) to open the daemon's files") {
        return;
    }
    let dir = scratch("shm-nobody");
    let root = dir.join("iceoryx2");
    let cfg = write_config(
        &dir,
        &service("shm-nobody"),
        "kind = \"sim\"",
        &format!("iceoryx2_root = \"{}\"", root.display()),
        "",
    );
    let child = spawn_run(&cfg, "3");
    let t0 = Instant::now();
    let prefix = loop {
        if let Some(p) = prefix_of(&root).filter(|p| shm_entries(p).len() >= 3) {
            break p;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "no shared memory in the private root"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut paths: Vec<String> = shm_entries(&prefix)
        .into_iter()
        .map(|(n, _)| format!("/dev/shm/{n}"))
        .collect();
    assert!(
        paths.iter().any(|p| p.ends_with(".global_mgmt")),
        "no management segment: {paths:?}"
    );
    paths.push(root.display().to_string());
    paths.push(root.join("iceoryx2.toml").display().to_string());
    let by_owner = opened_as(0, &paths);
    let by_nobody = opened_as(65534, &paths);
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!(
        "{} objects of the daemon (shared memory, its root, iceoryx2.toml): the owner opened {}, nobody {}",
        paths.len(),
        by_owner.len(),
        by_nobody.len()
    );
    // Every file read and written, the root listed: the check itself works.
    assert_eq!(by_owner.len(), 2 * (paths.len() - 1) + 1, "{by_owner:?}");
    assert!(by_nobody.is_empty(), "the user nobody could: {by_nobody:?}");
}

/// `cmd` to run under `umask`.
fn under_umask(cmd: &mut Command, umask: libc::mode_t) -> &mut Command {
    // SAFETY: umask is async-signal-safe.
    unsafe {
        cmd.pre_exec(move || {
            libc::umask(umask);
            Ok(())
        })
    }
}

/// Run the daemon for a short while under `umask`, its logs in `logs`.
fn run_under_umask(dir: &Path, umask: libc::mode_t) {
    let cfg = write_config(dir, &service("log-mode"), "kind = \"sim\"", "", "");
    let mut cmd = Command::new(bin());
    cmd.args([
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "0.3",
        "-q",
    ]);
    let out = under_umask(&mut cmd, umask).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn log_files_are_0640_and_their_directory_0750_whatever_the_umask() {
    for umask in [0o022, 0o000, 0o077] {
        let dir = scratch(&format!("log-mode-{umask:o}"));
        run_under_umask(&dir, umask);
        let logs = dir.join("logs");
        let dir_mode = std::fs::metadata(&logs).unwrap().permissions().mode() & 0o7777;
        assert_eq!(dir_mode, 0o750, "umask {umask:03o}: {}", logs.display());
        let log = only_log(&dir);
        let mode = std::fs::metadata(&log).unwrap().permissions().mode() & 0o7777;
        assert_eq!(mode, 0o640, "umask {umask:03o}: {}", log.display());
        // `recover` writes a log too.
        let out = dir.join("recovered.mcap");
        let mut cmd = Command::new(bin());
        cmd.args(["recover", log.to_str().unwrap(), out.to_str().unwrap()]);
        let o = under_umask(&mut cmd, umask).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let mode = std::fs::metadata(&out).unwrap().permissions().mode() & 0o7777;
        assert_eq!(
            mode,
            0o640,
            "umask {umask:03o}: recovered {}",
            out.display()
        );
    }
}
