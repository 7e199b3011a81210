//! SocketCAN, listen-only: a raw socket with kernel receive timestamps
//! (SO_TIMESTAMPNS) and all error frames; the loop waits in ppoll with a
//! nanosecond timeout, never spins, and this module never writes a frame.

use super::{realtime_ns, CanSource, SourceError, SourceEvent};
use crate::frame::CanFrame;
use socketcan::{CanSocket, EmbeddedFrame, Frame, Socket, SocketOptions};
use std::os::fd::AsRawFd;
use std::time::Duration;

pub struct SocketCanSource {
    sock: CanSocket,
    iface: String,
}

impl SocketCanSource {
    pub fn open(iface: &str, rx_buffer_bytes: u32) -> Result<SocketCanSource, SourceError> {
        // The cause once: without AF_CAN the interface lookup fails first
        // (ENODEV), which would hide that no interface can ever open.
        let open_err = |e: std::io::Error| SourceError::Open {
            iface: iface.to_string(),
            reason: match e.raw_os_error() {
                _ if !kernel_has_can() => NO_CAN_SUPPORT.to_string(),
                Some(libc::EAFNOSUPPORT) => NO_CAN_SUPPORT.to_string(),
                Some(libc::ENODEV) => format!("{e}: no such interface"),
                _ => e.to_string(),
            },
        };
        let sock = CanSocket::open(iface).map_err(open_err)?;
        sock.set_recv_timestamp(true).map_err(open_err)?;
        sock.set_error_filter_accept_all().map_err(open_err)?;
        if rx_buffer_bytes > 0 {
            sock.as_raw_socket()
                .set_recv_buffer_size(rx_buffer_bytes as usize)
                .map_err(open_err)?;
        }
        Ok(SocketCanSource {
            sock,
            iface: iface.to_string(),
        })
    }

    /// Wait for readability; false on timeout or signal.
    fn wait(&self, max_wait: Duration) -> Result<bool, SourceError> {
        let mut fds = libc::pollfd {
            fd: self.sock.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        let ts = libc::timespec {
            tv_sec: max_wait.as_secs() as libc::time_t,
            tv_nsec: max_wait.subsec_nanos() as libc::c_long,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let r = unsafe { libc::ppoll(&mut fds, 1, &ts, std::ptr::null()) };
        if r < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                return Ok(false);
            }
            return Err(SourceError::Read {
                iface: self.iface.clone(),
                source: e,
            });
        }
        if fds.revents & (libc::POLLERR | libc::POLLHUP | libc::POLLNVAL) != 0
            && fds.revents & libc::POLLIN == 0
        {
            return Err(SourceError::Read {
                iface: self.iface.clone(),
                source: std::io::Error::other("socket error (interface down?)"),
            });
        }
        Ok(r > 0)
    }
}

/// Why nothing opens on a kernel without AF_CAN.
const NO_CAN_SUPPORT: &str =
    "this kernel has no CAN support (AF_CAN sockets unavailable): load the `can` and `can-raw` modules";

/// Whether AF_CAN raw sockets can be made at all.
pub fn kernel_has_can() -> bool {
    // SAFETY: plain socket syscall; the fd is closed right away.
    let fd = unsafe {
        libc::socket(libc::AF_CAN, libc::SOCK_RAW, 1 /* CAN_RAW */)
    };
    if fd >= 0 {
        unsafe { libc::close(fd) };
    }
    fd >= 0
}

impl CanSource for SocketCanSource {
    fn next(&mut self, max_wait: Duration) -> Result<SourceEvent, SourceError> {
        if !self.wait(max_wait)? {
            return Ok(SourceEvent::Idle);
        }
        let (f, ts) = match self.sock.read_frame_with_timestamp() {
            Ok(x) => x,
            Err(e)
                if e.kind() == std::io::ErrorKind::Interrupted
                    || e.kind() == std::io::ErrorKind::WouldBlock =>
            {
                return Ok(SourceEvent::Idle)
            }
            Err(e) => {
                return Err(SourceError::Read {
                    iface: self.iface.clone(),
                    source: e,
                })
            }
        };
        let t_ns = ts
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or_else(|_| realtime_ns());
        let mut data = [0u8; 8];
        let payload = f.data();
        let n = payload.len().min(8);
        data[..n].copy_from_slice(&payload[..n]);
        Ok(SourceEvent::Frame(CanFrame::from_id_word(
            t_ns,
            f.id_word(),
            f.dlc().min(8) as u8,
            data,
        )))
    }

    fn now_ns(&self) -> Option<u64> {
        Some(realtime_ns())
    }

    fn describe(&self) -> String {
        format!("SocketCAN {} (listen-only)", self.iface)
    }
}
