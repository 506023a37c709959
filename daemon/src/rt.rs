//! Real-time setup of the loop thread: memory locking, SCHED_FIFO, CPU affinity, and the CPU
//! wake-up latency held through `/dev/cpu_dma_latency` ([`CpuLatencyHold`]). Each step is
//! taken from the config and degrades to a [`RtWarning`] when the OS does not permit it (an
//! unprivileged user, a container), so the daemon still runs — with a clear message.

use std::fmt;

use dgv_core::config::RealtimeSection;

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
    /// `/dev/cpu_dma_latency` could not be opened or written.
    CpuDmaLatency {
        /// The requested latency (µs).
        latency_us: i32,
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
            RtWarning::CpuDmaLatency { latency_us, error } => write!(
                f,
                "realtime.cpu_dma_latency_us: cannot hold {CPU_DMA_LATENCY} at {latency_us} µs \
                 ({error}); deep CPU idle states may add wake-up latency (give the service user \
                 write access to it, as the Debian package's udev rule does for the `dgv` group)"
            ),
        }
    }
}

/// The PM QoS device that bounds the CPUs' wake-up latency while a process holds it open.
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// `/dev/cpu_dma_latency` held open at a latency, as cyclictest does: the kernel keeps the
/// CPUs out of idle states slower to leave than that until the file is closed (on drop, or
/// when the process dies).
#[derive(Debug)]
pub struct CpuLatencyHold {
    _file: std::fs::File,
    latency_us: i32,
}

impl CpuLatencyHold {
    /// Opens [`CPU_DMA_LATENCY`] and writes `latency_us` (the 32-bit binary form the kernel
    /// reads).
    pub fn acquire(latency_us: i32) -> Result<Self, RtWarning> {
        use std::io::Write;
        let warning = |e: std::io::Error| RtWarning::CpuDmaLatency {
            latency_us,
            error: e.to_string(),
        };
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .open(CPU_DMA_LATENCY)
            .map_err(warning)?;
        file.write_all(&latency_us.to_ne_bytes()).map_err(warning)?;
        Ok(Self {
            _file: file,
            latency_us,
        })
    }

    /// The latency held (µs).
    pub fn latency_us(&self) -> i32 {
        self.latency_us
    }
}

/// The hold `settings` ask for (`realtime.cpu_dma_latency_us` ≥ 0), or why there is none.
pub fn hold_cpu_latency(settings: &RealtimeSection) -> Option<Result<CpuLatencyHold, RtWarning>> {
    (settings.cpu_dma_latency_us >= 0).then(|| CpuLatencyHold::acquire(settings.cpu_dma_latency_us))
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
