//! `[system]`: real-time scheduling, locked memory and CPU affinity for the
//! estimation thread. All off by default. A setting that is asked for and
//! refused by the kernel (EPERM without `LimitRTPRIO` / `LimitMEMLOCK` or
//! CAP_SYS_NICE, EINVAL for a CPU the machine does not have) is an error:
//! the daemon does not start, rather than run a robot without the timing
//! it was configured for.

use crate::config::SystemConfig;

#[derive(Debug, thiserror::Error)]
pub enum SystemError {
    #[error(
        "system.lock_memory: mlockall failed: {0} (raise LimitMEMLOCK, e.g. LimitMEMLOCK=infinity)"
    )]
    LockMemory(std::io::Error),
    #[error("system.realtime_priority: SCHED_FIFO {priority} failed: {err} (raise LimitRTPRIO or grant CAP_SYS_NICE)")]
    Realtime { priority: i32, err: std::io::Error },
    #[error("system.cpus: cannot run on CPUs {cpus:?}: {err} (this machine has {online} online)")]
    Affinity {
        cpus: Vec<usize>,
        online: usize,
        err: std::io::Error,
    },
}

/// Refuse what `apply` would certainly refuse, before anything is started:
/// a CPU this process may not run on (not on the machine, or outside its
/// cgroup / affinity).
pub fn check(s: &SystemConfig) -> Result<(), SystemError> {
    if s.cpus.is_empty() {
        return Ok(());
    }
    // SAFETY: cpu_set_t out-parameter of the right size; pid 0 = this thread.
    let allowed = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Ok(()); // unknown: apply() decides
        }
        set
    };
    // SAFETY: indices below CPU_SETSIZE (checked by the configuration).
    let missing: Vec<usize> = s
        .cpus
        .iter()
        .copied()
        .filter(|&c| c >= libc::CPU_SETSIZE as usize || !unsafe { libc::CPU_ISSET(c, &allowed) })
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    Err(SystemError::Affinity {
        cpus: missing,
        online: std::thread::available_parallelism().map_or(0, |n| n.get()),
        err: std::io::Error::from_raw_os_error(libc::EINVAL),
    })
}

/// Apply `s` to the calling thread (scheduling, affinity) and the process
/// (memory). Call it on the estimation thread after the helper threads (the
/// MCAP writer) exist, so that they keep normal scheduling and any CPU.
pub fn apply(s: &SystemConfig) -> Result<(), SystemError> {
    if s.lock_memory {
        // SAFETY: plain syscall with constant flags.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            return Err(SystemError::LockMemory(std::io::Error::last_os_error()));
        }
    }
    if !s.cpus.is_empty() {
        // SAFETY: cpu_set_t is plain data; CPU_SET is given indices below
        // CPU_SETSIZE (checked by the configuration); pid 0 = this thread.
        let r = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for &c in &s.cpus {
                libc::CPU_SET(c, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if r != 0 {
            return Err(SystemError::Affinity {
                cpus: s.cpus.clone(),
                online: std::thread::available_parallelism().map_or(0, |n| n.get()),
                err: std::io::Error::last_os_error(),
            });
        }
    }
    if s.realtime_priority > 0 {
        let p = libc::sched_param {
            sched_priority: s.realtime_priority,
        };
        // SAFETY: valid sched_param; pid 0 = this thread.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) } != 0 {
            return Err(SystemError::Realtime {
                priority: s.realtime_priority,
                err: std::io::Error::last_os_error(),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs on its own thread so that the test harness keeps its scheduling.
    #[test]
    fn pins_and_schedules_the_calling_thread_only() {
        let s = SystemConfig {
            realtime_priority: 0,
            lock_memory: false,
            cpus: vec![0],
        };
        std::thread::spawn(move || {
            apply(&s).unwrap();
            // SAFETY: cpu_set_t out-parameter of the right size.
            let on0 = unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                assert_eq!(
                    libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set),
                    0
                );
                (0..libc::CPU_SETSIZE as usize)
                    .filter(|&c| libc::CPU_ISSET(c, &set))
                    .collect::<Vec<_>>()
            };
            assert_eq!(on0, vec![0]);
        })
        .join()
        .unwrap();
    }

    /// As root (or with LimitRTPRIO) the thread runs SCHED_FIFO; without the
    /// right it is the typed error that names the key.
    #[test]
    fn realtime_priority_is_fifo_or_a_typed_error() {
        let s = SystemConfig {
            realtime_priority: 10,
            lock_memory: false,
            cpus: vec![],
        };
        std::thread::spawn(move || match apply(&s) {
            // SAFETY: plain syscall on this thread.
            Ok(()) => assert_eq!(unsafe { libc::sched_getscheduler(0) }, libc::SCHED_FIFO),
            Err(e) => {
                assert!(
                    matches!(e, SystemError::Realtime { priority: 10, .. }),
                    "{e}"
                );
                assert!(e.to_string().contains("system.realtime_priority"), "{e}");
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn a_cpu_the_machine_lacks_is_a_typed_error() {
        let s = SystemConfig {
            realtime_priority: 0,
            lock_memory: false,
            cpus: vec![1000],
        };
        let e = std::thread::spawn(move || apply(&s).unwrap_err())
            .join()
            .unwrap();
        assert!(
            matches!(&e, SystemError::Affinity { cpus, err, .. }
                if *cpus == [1000] && err.raw_os_error() == Some(libc::EINVAL)),
            "{e}"
        );
        assert!(e.to_string().contains("system.cpus"), "{e}");
    }
}
