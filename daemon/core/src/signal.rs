//! Process signals: the flag that ends a run on SIGINT or SIGTERM (dgvd's loop, `dgv record`,
//! `dgv foxglove`).

use std::sync::atomic::{AtomicBool, Ordering};

/// A flag set by SIGINT or SIGTERM.
pub fn termination_flag() -> &'static AtomicBool {
    static STOP: AtomicBool = AtomicBool::new(false);
    extern "C" fn on_signal(_: libc::c_int) {
        STOP.store(true, Ordering::SeqCst);
    }
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe; sa_flags
    // without SA_RESTART so the loop's sleep returns EINTR.
    unsafe {
        let mut action: libc::sigaction = core::mem::zeroed();
        action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
        libc::sigemptyset(&mut action.sa_mask);
        libc::sigaction(libc::SIGINT, &action, core::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &action, core::ptr::null_mut());
    }
    &STOP
}
