"""Episodes as Ray tasks (docs/cluster.md): `benchmark.py --ray` and `record_demos.py --ray` hand
each episode to a Ray cluster instead of local worker processes.

Each task asks for 1 CPU, so a node never runs more episodes than it has cores, and is retried
once when it dies (its node lost, its dgvd killed: the task raises); a task that dies twice is
reported as an error, never dropped. Every node runs the same checkout at the same path as the
driver (the built binaries, `.venv`): the tasks import `bridge` and start `target/release/dgvd`
from there.
"""
import os
import pathlib
import signal
import sys

TOOLS_PYTHON = pathlib.Path(__file__).resolve().parents[1]
# A task that dies is run once more, then reported.
RETRIES = 1


def prepare_task():
    """Makes a Ray worker fit to run an episode; returns its niceness. Ray starts its workers at
    nice 15 unless the node was started with `RAY_worker_niceness=0` (a niced episode falls
    behind its 20 Hz loop on a busy node), and with SIGINT blocked, which the recorder (stopped
    by SIGINT) would inherit."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    if os.nice(0) > 0:
        try:
            os.setpriority(os.PRIO_PROCESS, 0, 0)
        except PermissionError:
            pass
    return os.nice(0)


def connect(address):
    """Joins the Ray cluster at `address` ("auto": the one `ray start` runs on this machine)."""
    import ray

    if not ray.is_initialized():
        python_path = os.pathsep.join([str(TOOLS_PYTHON), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        ray.init(address=address, log_to_driver=False,
                 runtime_env={"env_vars": {"PYTHONPATH": python_path}})
    return ray


def run_tasks(address, fn, arguments, jobs, finished):
    """Runs `fn(*arguments[i])` as Ray tasks (1 CPU each, one retry) on the cluster at `address`
    and calls `finished(jobs[i], value, None)` as each one returns, or `finished(jobs[i], None,
    error)` (a string) for one that failed twice."""
    ray = connect(address)
    task = ray.remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=True)(fn)
    pending = {task.remote(*a): job for a, job in zip(arguments, jobs)}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            job = pending.pop(ref)
            try:
                value = ray.get(ref)
            except Exception as e:  # noqa: BLE001 — RayTaskError, WorkerCrashedError, NodeDiedError …
                print(f"ray: task for seed {job.get('seed')} failed {RETRIES + 1} times: {type(e).__name__}",
                      file=sys.stderr, flush=True)
                finished(job, None, f"{type(e).__name__}: {str(e).splitlines()[-1] if str(e) else ''}"[:500])
                continue
            finished(job, value, None)
