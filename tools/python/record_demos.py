#!/usr/bin/env python3
"""Scripted demonstrations recorded through the live topics: for each episode, `dgv record`
captures everything the bridge publishes (joint states, priors, task commands, the applied
actions) while the scripted expert drives robosuite, and the episode's outcome (seed,
success, perturbation) goes into the MCAP metadata. Resumable: finished episodes are skipped.

    .venv/bin/python tools/python/record_demos.py --task TwoArmLift --episodes 200 --out data/lift
"""
import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]
DGV = ROOT / "target" / "release" / "dgv"


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="TwoArmLift")
    p.add_argument("--layout", default="opposed")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--out", required=True, help="directory for episode_<seed>.mcap files")
    p.add_argument("--no-perturb", action="store_true")
    args = p.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    namespace = f"demos{os.getpid()}"
    done = successes = 0
    for seed in range(args.first_seed, args.first_seed + args.episodes):
        path = out / f"episode_{seed:05d}.mcap"
        if path.exists():
            done += 1
            continue
        outcome = out / f".episode_{seed:05d}.json"
        partial = out / f".episode_{seed:05d}.mcap.partial"
        recorder = subprocess.Popen([str(DGV), "-n", namespace, "record", "--out", str(partial), "--meta-file", str(outcome),
                                     "--meta", f"task={args.task}", "--meta", f"layout={args.layout}", "--meta", "driver=expert"],
                                    stderr=subprocess.DEVNULL)
        time.sleep(0.3)
        cmd = [sys.executable, str(ROOT / "tools/python/bridge.py"), "--driver", "expert", "--namespace", namespace,
               "--task", args.task, "--layout", args.layout, "--seed", str(seed)]
        if not args.no_perturb:
            cmd.append("--perturb")
        run = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT / "tools/python")
        result = next((json.loads(l) for l in run.stdout.splitlines() if l.startswith("{")), None)
        if result is not None:
            outcome.write_text(json.dumps({"seed": str(seed), "success": str(result["success"]).lower(), "steps": str(result["steps"]),
                                           "perturbation_m": str(result["perturbation_m"])}))
        time.sleep(0.2)
        recorder.send_signal(signal.SIGINT)
        recorder.wait(timeout=30)
        if result is None:
            print(f"seed {seed}: bridge failed: {run.stderr[-500:]}", file=sys.stderr)
            partial.unlink(missing_ok=True)
            continue
        partial.rename(path)
        outcome.unlink(missing_ok=True)
        done += 1
        successes += result["success"]
        print(f"[{done}/{args.episodes}] seed {seed}: {'success' if result['success'] else 'failure'} in {result['steps']} steps", flush=True)
    print(f"{done} episodes in {out} ({successes} new successes this run)")


if __name__ == "__main__":
    main()
