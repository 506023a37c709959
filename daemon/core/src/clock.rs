//! The loop clock: absolute deadlines on `CLOCK_MONOTONIC`, slept to with
//! `clock_nanosleep(TIMER_ABSTIME)`, so that sleeping never accumulates drift. An overrun is
//! counted and the next deadline is the next *aligned* period in the future: the loop never
//! runs a burst of late cycles to catch up.
//!
//! ```
//! use dgv_core::clock::{LoopClock, monotonic_ns};
//! let mut clock = LoopClock::new(1_000_000, monotonic_ns()); // 1 kHz
//! let wake = clock.wait();
//! assert!(wake.actual_ns >= wake.scheduled_ns);
//! let overrun = clock.finish(wake.scheduled_ns + 3_500_000); // the cycle took 3.5 periods
//! assert!(overrun.missed_deadline);
//! assert_eq!(overrun.skipped_periods, 3);
//! ```

/// Current `CLOCK_MONOTONIC` time (ns).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC`. Returns early (`false`) when a signal
/// interrupted the sleep.
pub fn sleep_until_ns(deadline_ns: u64) -> bool {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be null with
        // TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        match rc {
            0 => return true,
            libc::EINTR => return false,
            _ => continue,
        }
    }
}

/// One wake-up of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wakeup {
    /// The deadline slept to (ns).
    pub scheduled_ns: u64,
    /// When the thread ran again (ns).
    pub actual_ns: u64,
    /// `false` when a signal cut the sleep short (the cycle still runs).
    pub slept_fully: bool,
}

/// What [`LoopClock::finish`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Overrun {
    /// The cycle ended after the next deadline.
    pub missed_deadline: bool,
    /// Periods dropped to re-align the next deadline.
    pub skipped_periods: u64,
}

/// A fixed-period clock on absolute deadlines.
#[derive(Debug, Clone)]
pub struct LoopClock {
    period_ns: u64,
    next_deadline_ns: u64,
}

impl LoopClock {
    /// A clock whose first deadline is one period after `start_ns`.
    pub fn new(period_ns: u64, start_ns: u64) -> Self {
        assert!(period_ns > 0, "period must be positive");
        Self {
            period_ns,
            next_deadline_ns: start_ns + period_ns,
        }
    }

    /// The period (ns).
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The deadline the next [`wait`](Self::wait) sleeps to (ns).
    pub fn next_deadline_ns(&self) -> u64 {
        self.next_deadline_ns
    }

    /// Sleeps to the next deadline.
    pub fn wait(&mut self) -> Wakeup {
        let scheduled_ns = self.next_deadline_ns;
        let slept_fully = sleep_until_ns(scheduled_ns);
        Wakeup {
            scheduled_ns,
            actual_ns: monotonic_ns(),
            slept_fully,
        }
    }

    /// Ends the cycle that woke at the current deadline, at `end_ns`: advances to the next
    /// deadline, or — when `end_ns` is already past it — to the first aligned deadline after
    /// `end_ns`, reporting the periods skipped.
    pub fn finish(&mut self, end_ns: u64) -> Overrun {
        let next = self.next_deadline_ns + self.period_ns;
        if end_ns < next {
            self.next_deadline_ns = next;
            return Overrun::default();
        }
        let late_periods = (end_ns - next) / self.period_ns + 1;
        self.next_deadline_ns = next + late_periods * self.period_ns;
        Overrun {
            missed_deadline: true,
            skipped_periods: late_periods,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_on_time_cycle_advances_by_exactly_one_period() {
        let mut clock = LoopClock::new(50_000_000, 1_000);
        assert_eq!(clock.next_deadline_ns(), 50_001_000);
        assert_eq!(clock.finish(50_001_000 + 10_000_000), Overrun::default());
        assert_eq!(clock.next_deadline_ns(), 100_001_000);
    }

    #[test]
    fn an_overrun_skips_to_the_next_aligned_period_instead_of_bursting() {
        let mut clock = LoopClock::new(10, 0);
        // Woke at 10; the cycle ended at 45: deadlines 20, 30, 40 are gone, next is 50.
        let o = clock.finish(45);
        assert_eq!(
            o,
            Overrun {
                missed_deadline: true,
                skipped_periods: 3
            }
        );
        assert_eq!(clock.next_deadline_ns(), 50);
        // Ending exactly on a deadline counts as missing it.
        let o = clock.finish(60);
        assert_eq!(o.skipped_periods, 1);
        assert_eq!(clock.next_deadline_ns(), 70);
    }

    #[test]
    fn deadlines_stay_aligned_to_the_start_after_any_overrun() {
        let mut clock = LoopClock::new(7, 3);
        for end in [12, 40, 41, 100, 101] {
            clock.finish(end);
            assert_eq!((clock.next_deadline_ns() - 3) % 7, 0);
            assert!(clock.next_deadline_ns() > end);
        }
    }
}
