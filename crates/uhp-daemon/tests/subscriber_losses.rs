//! A slow subscriber's losses reach the daemon's diagnostics: the daemon on
//! the simulated robot (config/sim.toml, real time) publishes 1,000
//! estimates a second into a 16-sample subscriber buffer; a subscriber that
//! reads every 100 ms keeps 16 of each 100 and reports the gaps in
//! `header.sequence`, which the daemon counts as `subscriber_lost`. A
//! subscriber that keeps up (woken by each estimate's notification, with
//! sim.toml's 1,024-sample buffer) loses nothing and the count stays 0.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use uhp_daemon::ipc_root::Iceoryx2Root;
use uhp_daemon::mcap_read::read_contents;
use uhp_daemon::mcap_schema::counter_fields;
use uhp_daemon::publish::{EstimateSubscriber, Qos};

const SECONDS: u64 = 4;

/// config/sim.toml with this test's service, log directory and buffer
/// (and private iceoryx2 root, if any).
fn sim_config(dir: &Path, svc: &str, buffer: usize, root: &Iceoryx2Root) -> PathBuf {
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
    let mut text = std::fs::read_to_string(configs.join("sim.toml")).unwrap();
    for (from, to) in [
        (
            "service = \"uhp/estimate\"",
            format!("service = \"{svc}\"\nsubscriber_buffer = {buffer}\nmax_subscribers = 8"),
        ),
        (
            "dbc = \"uhp.dbc\"",
            format!("dbc = \"{}\"", dbc_path().display()),
        ),
        (
            "mcap_dir = \"logs\"",
            format!("mcap_dir = \"{}\"", dir.join("logs").display()),
        ),
        ("status_ms = 1000", "status_ms = 0".to_string()),
    ] {
        assert!(text.contains(from), "config/sim.toml has no `{from}`");
        text = text.replace(from, &to);
    }
    if let Iceoryx2Root::Private(r) = root {
        text = text.replace(
            "[outputs]\n",
            &format!("[outputs]\niceoryx2_root = \"{}\"\n", r.display()),
        );
    }
    let p = dir.join("sim.toml");
    std::fs::write(&p, text).unwrap();
    p
}

struct Run {
    /// `subscriber_lost` of each diagnostics record.
    reported: Vec<u64>,
    published: u64,
    received: u64,
    /// What the subscriber counted itself.
    lost_by_subscriber: u64,
}

/// Run the daemon for SECONDS while a subscriber with a `buffer`-sample
/// buffer reads every `period` (None: waits for each notification and
/// reads at once). In the shared root the subscriber opens the service
/// before the daemon starts; in a private one (`private`) it can only
/// open it once the daemon has created it.
fn run(tag: &str, period: Option<Duration>, buffer: usize, private: bool) -> Run {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch(tag);
    let svc = service(tag);
    let root = if private {
        let r = dir.join("iceoryx2");
        std::fs::create_dir(&r).unwrap();
        std::fs::set_permissions(&r, std::fs::Permissions::from_mode(0o700)).unwrap();
        Iceoryx2Root::Private(r)
    } else {
        Iceoryx2Root::Shared
    };
    let config = sim_config(&dir, &svc, buffer, &root);
    let qos = Qos {
        subscriber_buffer: buffer,
        max_subscribers: 8,
    };
    let open = || match period {
        Some(_) => EstimateSubscriber::polling(&svc, qos, &root),
        None => EstimateSubscriber::in_root(&svc, qos, &root),
    };
    let early = (!private).then(|| open().unwrap());
    let mut child = spawn(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--duration",
        &SECONDS.to_string(),
        "-q",
    ]);
    let start = Instant::now();
    let sub = match early {
        Some(s) => s,
        None => loop {
            match open() {
                Ok(s) => break s,
                Err(e) => {
                    assert!(
                        start.elapsed() < Duration::from_secs(20),
                        "cannot subscribe in the private root: {e}"
                    );
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
        },
    };
    let mut received = 0u64;
    let mut count = |_: &_| received += 1;
    loop {
        let exited = child.try_wait().unwrap().is_some();
        match period {
            Some(p) => {
                std::thread::sleep(p);
                sub.poll(&mut count).unwrap();
            }
            None => {
                sub.wait_and_drain(Duration::from_millis(10), &mut count)
                    .unwrap();
            }
        }
        if exited {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "daemon hung");
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "daemon failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let log = read_contents(&only_log(&dir)).unwrap();
    let names = counter_fields(&Default::default());
    let at = |n: &str| names.iter().position(|(k, _)| *k == n).unwrap();
    let reported: Vec<u64> = log
        .diagnostics
        .iter()
        .map(|d| d.counters[at("subscriber_lost")])
        .collect();
    let published = log.diagnostics.last().unwrap().counters[at("published")];
    Run {
        reported,
        published,
        received,
        lost_by_subscriber: sub.lost(),
    }
}

#[test]
fn a_slow_subscribers_losses_are_counted_and_a_fast_ones_are_none() {
    let slow = run("loss-slow", Some(Duration::from_millis(100)), 16, false);
    let total = *slow.reported.last().unwrap();
    let per_second = total as f64 / (slow.published as f64 / 1000.0);
    eprintln!(
        "slow: published {}, received {}, lost by its own count {}, reported {:?} ({per_second:.0}/s)",
        slow.published, slow.received, slow.lost_by_subscriber, slow.reported
    );
    assert!(slow.published >= 1000 * (SECONDS - 1), "{}", slow.published);
    assert!(total > 0, "no loss reported: {:?}", slow.reported);
    // Reading 16 of each 100: about 840 a second (more when the machine
    // delays the reads, never more than what was published).
    assert!(
        (500.0..=1000.0).contains(&per_second),
        "{per_second:.0} lost per second"
    );
    // Never more than the subscriber counted; less only by what it
    // reported after the daemon's last diagnostics record.
    assert!(total <= slow.lost_by_subscriber);
    assert!(
        slow.lost_by_subscriber - total <= 300,
        "reported {total}, lost {}",
        slow.lost_by_subscriber
    );
    // Received and lost are the estimates published while it listened.
    assert!(slow.received + slow.lost_by_subscriber <= slow.published);
    assert!(slow.received + slow.lost_by_subscriber + 300 >= slow.published);
    // The count grows every second while the subscriber lags.
    let mid = &slow.reported[1..slow.reported.len() - 1];
    assert!(
        mid.windows(2).all(|w| w[1] > w[0]),
        "per second: {:?}",
        slow.reported
    );

    // In a private root only the daemon creates services: the subscriber
    // opens the report service the daemon made.
    let private = run("loss-private", Some(Duration::from_millis(100)), 16, true);
    let total = *private.reported.last().unwrap();
    eprintln!(
        "private root: published {}, lost {}, reported {:?}",
        private.published, private.lost_by_subscriber, private.reported
    );
    assert!(total > 0 && total <= private.lost_by_subscriber);
    assert!(private.lost_by_subscriber - total <= 300);

    let fast = run("loss-fast", None, 1024, false);
    eprintln!(
        "fast: published {}, received {}, lost {}, reported {:?}",
        fast.published, fast.received, fast.lost_by_subscriber, fast.reported
    );
    assert_eq!(fast.lost_by_subscriber, 0);
    assert!(fast.received + 300 >= fast.published);
    assert!(fast.reported.iter().all(|&n| n == 0), "{:?}", fast.reported);
}
