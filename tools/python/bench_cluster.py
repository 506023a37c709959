#!/usr/bin/env python3
"""Episodes per minute with `benchmark.py --ray` on a local Ray cluster (head only, 127.0.0.1,
`--cpus` CPUs) against `--workers` local workers, in one run: the same episodes (the expert
through dgvd on displaced TwoArmLift, seeds 100000…), local first, then Ray, each from a fresh
output directory. Prints both rates, their ratio (Ray / local) and whether the rows agree.

    .venv/bin/python tools/python/bench_cluster.py --episodes 20
"""
import argparse
import pathlib
import sys
import tempfile

from dgv_sim.local_cluster import LocalCluster, expert_lift_rows


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--cpus", type=int, default=2)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        try:
            local_s, local = expert_lift_rows(tmp / "local", args.episodes, ["--workers", str(args.workers)])
            with LocalCluster(cpus=args.cpus) as cluster:
                ray_s, on_ray = expert_lift_rows(tmp / "ray", args.episodes, ["--ray", cluster.address], env=cluster.env)
        except RuntimeError as e:
            sys.exit(str(e))
    same = all({k: on_ray[s][k] for k in ("success", "steps")} == {k: r[k] for k in ("success", "steps")}
               for s, r in local.items())
    local_rate, ray_rate = 60 * args.episodes / local_s, 60 * args.episodes / ray_s
    print(f"{args.episodes} episodes: --workers {args.workers} {local_s:.1f} s ({local_rate:.2f} episodes/min); "
          f"--ray ({args.cpus} CPUs) {ray_s:.1f} s ({ray_rate:.2f} episodes/min, cluster start excluded); "
          f"ratio {ray_rate / local_rate:.2f}; rows {'equal' if same else 'DIFFER'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
