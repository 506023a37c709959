"""A Ray cluster of this machine alone (head only, bound to 127.0.0.1), for the cluster test and
benchmark (docs/cluster.md): its own token file and temp directory, workers at nice 0. And the
table both run on it and on local workers: the expert through dgvd on displaced TwoArmLift."""
import json
import os
import pathlib
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time

TOOLS_PYTHON = pathlib.Path(__file__).resolve().parents[1]
RAY = TOOLS_PYTHON.parents[1] / ".venv" / "bin" / "ray"


def expert_lift_rows(out, episodes, extra, env=None, timeout_s=None):
    """`benchmark.py` on the expert through dgvd, displaced TwoArmLift, one seed group of
    `episodes` into `out`, with the further arguments `extra` (`--workers N` or `--ray ADDRESS`):
    its wall time (s) and its rows by seed (the newest row of a seed where a resumed run added
    one)."""
    t0 = time.monotonic()
    run = subprocess.run([sys.executable, str(TOOLS_PYTHON / "benchmark.py"), "--out", str(out), "--config", "expert",
                          "--task", "TwoArmLift", "--perturb", "--seeds", "1", "--episodes", str(episodes), *extra],
                         capture_output=True, text=True, timeout=timeout_s, env=env)
    wall_s = time.monotonic() - t0
    if run.returncode != 0:
        raise RuntimeError(f"benchmark.py {' '.join(extra)} failed: {run.stderr[-3000:]}")
    rows = [json.loads(line) for line in (pathlib.Path(out) / "episodes.jsonl").read_text().splitlines()]
    return wall_s, {r["seed"]: r for r in rows}


class LocalCluster:
    """`with LocalCluster(cpus=2) as c:` — `c.address` to pass to `--ray`, `c.env` the
    environment the clients need (the token file)."""

    def __init__(self, cpus=2):
        self.cpus = cpus
        self.dir = pathlib.Path(tempfile.mkdtemp(prefix="dgv_ray_"))
        token = self.dir / "auth_token"
        token.write_text(secrets.token_hex(32))
        token.chmod(0o600)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.address = f"127.0.0.1:{self.port}"
        self.env = dict(os.environ, RAY_AUTH_TOKEN_PATH=str(token))

    def __enter__(self):
        run = subprocess.run([str(RAY), "start", "--head", "--node-ip-address=127.0.0.1", f"--port={self.port}",
                              f"--num-cpus={self.cpus}", "--include-dashboard=false", "--disable-usage-stats",
                              f"--temp-dir={self.dir / 'ray'}"],
                             env=dict(self.env, RAY_worker_niceness="0"), capture_output=True, text=True, timeout=120)
        if run.returncode != 0:
            raise RuntimeError(f"ray start failed: {run.stderr[-2000:]}")
        return self

    def __exit__(self, *exc):
        subprocess.run([str(RAY), "stop", "--force"], env=self.env, capture_output=True, timeout=120)
        shutil.rmtree(self.dir, ignore_errors=True)
