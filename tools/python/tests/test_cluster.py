"""Benchmark episodes as Ray tasks (docs/cluster.md), on a local Ray cluster bound to 127.0.0.1
(head only, 2 CPUs): the same seeds give the same rows as the local workers, and a task whose
dgvd is killed mid-episode is retried once, then reported as an error row, never counted as a
failure of the policy."""
import json
import os
import pathlib
import signal
import tempfile
import threading
import time
import unittest

from dgv_sim.local_cluster import LocalCluster, expert_lift_rows

COMPARED = ("success", "steps", "stages_reached")


def benchmark(out, *extra, env=None, episodes=4):
    return expert_lift_rows(out, episodes, extra, env=env, timeout_s=900)[1]


def dgvd_pids(seed):
    """The dgvd processes of the Ray tasks of episode `seed` (config dgvd_ray<seed>_…)."""
    pids = []
    for proc in pathlib.Path("/proc").iterdir():
        try:
            argv = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if argv and argv[0].endswith(b"/dgvd") and any(f"dgvd_ray{seed}_".encode() in a for a in argv):
            pids.append(int(proc.name))
    return pids


class Killer(threading.Thread):
    """Kills the dgvd of each of the first `times` attempts of episode `seed`, 2 s into it."""

    def __init__(self, seed, times):
        super().__init__(daemon=True)
        self.seed, self.times, self.killed, self.stop = seed, times, [], threading.Event()

    def run(self):
        first_seen = {}
        while not self.stop.is_set() and len(self.killed) < self.times:
            for pid in dgvd_pids(self.seed):
                first_seen.setdefault(pid, time.monotonic())
                if pid not in self.killed and time.monotonic() - first_seen[pid] > 2.0:
                    os.kill(pid, signal.SIGKILL)
                    self.killed.append(pid)
            time.sleep(0.05)


class RayEpisodesTest(unittest.TestCase):
    def test_ray_tasks_give_the_local_workers_rows_and_a_lost_dgvd_is_retried_then_reported(self):
        with tempfile.TemporaryDirectory() as tmp, LocalCluster(cpus=2) as cluster:
            tmp = pathlib.Path(tmp)
            local = benchmark(tmp / "local", "--workers", "2")
            on_ray = benchmark(tmp / "ray", "--ray", cluster.address, env=cluster.env)
            self.assertEqual(sorted(on_ray), sorted(local))
            for seed, row in local.items():
                self.assertTrue(on_ray[seed]["worker"].startswith("ray:"))
                self.assertEqual({k: on_ray[seed][k] for k in COMPARED}, {k: row[k] for k in COMPARED}, f"seed {seed}")

            # Seed 100000's dgvd dies once: the retry gives the same row. Seed 100001's dies
            # on both attempts: an error row, which the table leaves out.
            killers = [Killer(100000, 1), Killer(100001, 2)]
            for k in killers:
                k.start()
            killed = benchmark(tmp / "killed", "--ray", cluster.address, env=cluster.env, episodes=2)
            for k in killers:
                k.stop.set()
                k.join()
            self.assertEqual([len(k.killed) for k in killers], [1, 2])
            self.assertEqual({k: killed[100000][k] for k in COMPARED}, {k: local[100000][k] for k in COMPARED})
            self.assertIsNone(killed[100001]["success"])
            self.assertIn("DaemonLost", killed[100001]["error"])
            table = json.loads((tmp / "killed" / "results.json").read_text())
            self.assertEqual([(r["episodes"], r["episodes_not_run"]) for r in table], [(1, 1)])
            # Resuming runs the lost episode again, and only that one.
            resumed = benchmark(tmp / "killed", "--ray", cluster.address, env=cluster.env, episodes=2)
            self.assertEqual({k: resumed[100001][k] for k in COMPARED}, {k: local[100001][k] for k in COMPARED})
            table = json.loads((tmp / "killed" / "results.json").read_text())
            self.assertEqual([(r["episodes"], r["episodes_not_run"]) for r in table], [(2, 0)])


if __name__ == "__main__":
    unittest.main()
