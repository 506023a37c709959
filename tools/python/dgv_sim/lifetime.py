"""Processes that end with their parent (Linux `prctl(PR_SET_PDEATHSIG)`): a benchmark or
recording run that is killed must not leave workers behind that keep taking queued episodes,
nor daemons and recorders that keep writing into its output directories. And a started
process waited for until it says it is ready (`wait_until_said`)."""
import ctypes
import os
import pathlib
import signal
import time

PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid, sig=signal.SIGTERM):
    """Asks the kernel to send `sig` to this process when its parent dies; if `parent_pid`
    already died (between fork and this call), sends it now."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG)")
    if os.getppid() != parent_pid:
        os.kill(os.getpid(), sig)


def linked(argv, sig="TERM"):
    """`argv` run so that it gets `sig` when the calling process dies: through util-linux's
    `setpriv --pdeathsig`, which sets the same flag and execs `argv` (a `preexec_fn` would
    run Python between fork and exec, which can deadlock in a threaded parent)."""
    return ["setpriv", "--pdeathsig", sig, "--", *argv]


def wait_until_said(proc, log, text, timeout_s):
    """Waits until `proc` has written `text` into its log file `log` (dgvd: "running at" once
    its loop runs; the LeRobot runner: "proposing" once its policy is loaded), until it exits,
    or for `timeout_s`; returns what the log holds then."""
    deadline = time.monotonic() + timeout_s
    while True:
        said = pathlib.Path(log).read_text(errors="replace")
        if text in said or proc.poll() is not None or time.monotonic() > deadline:
            return said
        time.sleep(0.02)
