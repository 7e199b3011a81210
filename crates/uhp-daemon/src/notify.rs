//! systemd notifications (READY, WATCHDOG, STOPPING, STATUS) over
//! $NOTIFY_SOCKET. The socket is connected once, so a watchdog kick from the
//! estimation loop is one send of a constant string: no allocation.

use std::os::unix::net::UnixDatagram;
use std::time::Duration;

pub struct Notifier {
    sock: Option<UnixDatagram>,
    /// Kick interval: half of WATCHDOG_USEC, if systemd asked for a watchdog.
    pub watchdog: Option<Duration>,
}

impl Notifier {
    /// From the environment; without NOTIFY_SOCKET every call is a no-op.
    pub fn from_env() -> Notifier {
        let watchdog = std::env::var("WATCHDOG_USEC")
            .ok()
            .and_then(|v| v.parse::<u64>().ok())
            .filter(|&us| us > 0)
            .filter(|_| {
                std::env::var("WATCHDOG_PID")
                    .ok()
                    .and_then(|p| p.parse::<u32>().ok())
                    .is_none_or(|p| p == std::process::id())
            })
            .map(|us| Duration::from_micros(us / 2));
        let sock = std::env::var_os("NOTIFY_SOCKET").and_then(|path| {
            let s = UnixDatagram::unbound().ok()?;
            let p = path.to_string_lossy().to_string();
            if let Some(abs) = p.strip_prefix('@') {
                use std::os::linux::net::SocketAddrExt;
                let addr =
                    std::os::unix::net::SocketAddr::from_abstract_name(abs.as_bytes()).ok()?;
                s.connect_addr(&addr).ok()?;
            } else {
                s.connect(&p).ok()?;
            }
            Some(s)
        });
        Notifier { sock, watchdog }
    }

    fn send(&self, msg: &str) {
        if let Some(s) = &self.sock {
            // A lost notification is not worth stopping the loop for.
            let _ = s.send(msg.as_bytes());
        }
    }

    pub fn ready(&self) {
        self.send("READY=1\n");
    }
    pub fn watchdog(&self) {
        self.send("WATCHDOG=1\n");
    }
    pub fn stopping(&self) {
        self.send("STOPPING=1\n");
    }
    pub fn status(&self, text: &str) {
        if self.sock.is_some() {
            self.send(&format!("STATUS={text}\n"));
        }
    }
}
