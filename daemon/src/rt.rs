//! Real-time setup of the loop thread: memory locking, SCHED_FIFO, CPU affinity. Each step is
//! taken from the config and degrades to a [`RtWarning`] when the OS does not permit it (an
//! unprivileged user, a container), so the daemon still runs — with a clear message.

use std::fmt;

use crate::config::RealtimeSection;

/// A real-time setting that could not be applied.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RtWarning {
    /// `mlockall` failed.
    LockMemory(String),
    /// SCHED_FIFO could not be set.
    Priority {
        /// The requested priority.
        priority: i32,
        /// The OS error.
        error: String,
    },
    /// The affinity mask could not be set.
    Affinity {
        /// The requested CPUs.
        cpus: Vec<usize>,
        /// The OS error.
        error: String,
    },
}

impl fmt::Display for RtWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RtWarning::LockMemory(e) => write!(
                f,
                "realtime.lock_memory: mlockall failed ({e}); page faults may add latency \
                 (raise LimitMEMLOCK / `ulimit -l`)"
            ),
            RtWarning::Priority { priority, error } => write!(
                f,
                "realtime.priority: SCHED_FIFO {priority} not permitted ({error}); running with \
                 normal scheduling (grant LimitRTPRIO / CAP_SYS_NICE)"
            ),
            RtWarning::Affinity { cpus, error } => {
                write!(f, "realtime.cpu_affinity: cannot pin to CPUs {cpus:?} ({error})")
            }
        }
    }
}

fn last_os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Applies `settings` to the calling thread (and, for memory locking, the process).
pub fn apply(settings: &RealtimeSection) -> Vec<RtWarning> {
    let mut warnings = Vec::new();
    if settings.lock_memory {
        // SAFETY: plain syscall without pointers.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            warnings.push(RtWarning::LockMemory(last_os_error()));
        }
    }
    if settings.priority > 0 {
        let param = libc::sched_param {
            sched_priority: settings.priority,
        };
        // SAFETY: `param` is valid; pthread_self() is the calling thread.
        let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        if rc != 0 {
            warnings.push(RtWarning::Priority {
                priority: settings.priority,
                error: std::io::Error::from_raw_os_error(rc).to_string(),
            });
        }
    }
    if !settings.cpu_affinity.is_empty() {
        // SAFETY: cpu_set_t is plain data; CPU_SET indexes within its fixed size (the config
        // caps indices at 1023, CPU_SETSIZE is 1024).
        let rc = unsafe {
            let mut set: libc::cpu_set_t = core::mem::zeroed();
            for &cpu in &settings.cpu_affinity {
                libc::CPU_SET(cpu, &mut set);
            }
            libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if rc != 0 {
            warnings.push(RtWarning::Affinity {
                cpus: settings.cpu_affinity.clone(),
                error: last_os_error(),
            });
        }
    }
    warnings
}
