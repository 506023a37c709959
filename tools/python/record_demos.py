#!/usr/bin/env python3
"""Scripted demonstrations recorded through the live topics: for each episode, `dgv record`
captures everything on the namespace (joint states, priors, task commands, the expert's
proposals, the plans dgvd executed from them, the applied actions) while the scripted expert
drives robosuite through dgvd (`planner.source = "proposal"`), and the episode's outcome (seed,
success, perturbation) goes into the MCAP metadata. The applied actions, the training labels,
are the expert's decisions: each step's decision chunk from the commanded position towards the
joint target the expert chose (`dgv_sim.driver.chunk_towards`, docs/labels.md), not the motion
dgvd executed from it. Resumable: finished episodes are skipped.

    .venv/bin/python tools/python/record_demos.py --task TwoArmLift --episodes 200 --out data/lift

DAgger (`--model FILE`): dgvd drives with that model (a β-fraction `--mix` of the steps is
executed by the expert) while a shadow expert labels every visited state; the labels are
what the recording's applied actions hold, so `dgv train` learns the expert's correction on
the states the model itself reaches:

    .venv/bin/python tools/python/record_demos.py --model configs/models/dgv_lift.safetensors \
        --mix 0.5 --first-seed 1000 --episodes 100 --out data/lift_dagger1

DART (`--dart-noise-rad SIGMA`): the expert drives, but its joint target is proposed to dgvd
with a correlated joint-space offset (standard deviation SIGMA per joint, correlation time
`--dart-tau-steps`; only on an arm whose gripper is open), and its noise-free step is the label:
the demonstrations show the expert's corrections from states off its own path:

    .venv/bin/python tools/python/record_demos.py --dart-noise-rad 0.02 --episodes 200 --out data/lift_dart
"""
import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

from dgv_sim import env as simenv  # numpy only
from dgv_sim.daemon_config import dgvd_config
from dgv_sim.lifetime import linked, wait_until_said
from dgv_sim.perturb import PERTURBED_TASKS

ROOT = pathlib.Path(__file__).resolve().parents[2]
DGV = ROOT / "target" / "release" / "dgv"


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="TwoArmLift")
    p.add_argument("--layout", default="opposed")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--out", required=True, help="directory for episode_<seed>.mcap files")
    p.add_argument("--no-perturb", action="store_true", help="no target displacement (tasks without one never get it)")
    p.add_argument("--obstacle", action="store_true", help="an obstacle appears on the table mid-episode, then goes")
    p.add_argument("--model", help="DAgger: dgvd drives with this model, the expert labels")
    p.add_argument("--mix", type=float, default=0.5, help="DAgger: fraction of steps the expert executes")
    p.add_argument("--trace", action="store_true",
                   help="also write trace_<seed>.json: each step's expert decision (joint target) and the joint state "
                        "it was taken at, the executed step beside the label")
    p.add_argument("--dart-noise-rad", type=float, default=0.0,
                   help="DART: stationary standard deviation (rad) of the joint offset added to the expert's proposals; "
                        "the label stays the expert's noise-free step")
    p.add_argument("--dart-tau-steps", type=float, default=4.0, help="DART: the offset's correlation time (control steps)")
    p.add_argument("--ray", nargs="?", const="auto", default=None, metavar="ADDRESS",
                   help="record each episode as a Ray task on the cluster at ADDRESS (default: the running local one; "
                        "docs/cluster.md); the recordings come back to --out")
    args = p.parse_args()
    if args.dart_noise_rad < 0.0 or args.dart_noise_rad > 0.2:
        p.error(f"--dart-noise-rad {args.dart_noise_rad} is out of range: allowed 0..=0.2 rad")
    if args.dart_tau_steps < 1.0 or args.dart_tau_steps > 100.0:
        p.error(f"--dart-tau-steps {args.dart_tau_steps} is out of range: allowed 1..=100 control steps")
    if args.dart_noise_rad > 0.0 and args.model:
        p.error("--dart-noise-rad is for expert-driven demonstrations: it cannot be combined with --model")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = [seed for seed in range(args.first_seed, args.first_seed + args.episodes)
             if not (out / f"episode_{seed:05d}.mcap").exists()]
    done, successes = args.episodes - len(seeds), 0
    if args.ray is not None:
        from dgv_sim import cluster

        def finished(seed, value, error):
            nonlocal done, successes
            if error is not None:
                print(f"seed {seed}: not recorded ({error})", file=sys.stderr, flush=True)
                return
            result, files = value
            for name, data in files.items():  # the recording last: its presence marks the episode done
                (out / name).write_bytes(data)
            done += 1
            successes += result["success"]
            print(f"[{done}/{args.episodes}] seed {seed}: {'success' if result['success'] else 'failure'} in "
                  f"{result['steps']} steps", flush=True)
        cluster.run_tasks(args.ray, ray_episode, [(vars(args), seed) for seed in seeds],
                          [dict(seed=seed) for seed in seeds], lambda job, v, e: finished(job["seed"], v, e))
        print(f"{done} episodes in {out} ({successes} new successes this run)")
        return
    namespace = f"demos{os.getpid()}"
    dgvd, config, log = start_dgvd(args, namespace, out)
    import bridge  # robosuite loads here, once for the whole run

    ports = bridge.Ports(namespace, daemon=dgvd)
    for seed in seeds:
        require_dgvd(dgvd, log)
        try:
            result = record_episode(args, seed, ports, out, bridge)
        except bridge.DaemonLost:
            result = None
        require_dgvd(dgvd, log)  # an episode that lost dgvd on the way is not kept
        if result is None:
            continue
        done += 1
        successes += result["success"]
        print(f"[{done}/{args.episodes}] seed {seed}: {'success' if result['success'] else 'failure'} "
              f"in {result['steps']} steps", flush=True)
    dgvd.send_signal(signal.SIGTERM)
    dgvd.wait(timeout=10)
    config.unlink(missing_ok=True)
    log.unlink(missing_ok=True)
    print(f"{done} episodes in {out} ({successes} new successes this run)")


def start_dgvd(args, namespace, directory):
    """dgvd on `namespace`, driving with `args.model` (DAgger) or executing the expert's
    proposals; its config and log in `directory` (one each per run, so runs recording into the
    same directory keep their own dgvd)."""
    config = directory / f".dgvd-{namespace}.toml"
    config.write_text(dgvd_config(namespace, pathlib.Path(args.model).resolve() if args.model else None,
                                  ROOT / "configs" / simenv.robot_urdf(args.task, args.layout),
                                  simenv.safety_config(args.task, ROOT / "configs")))
    log = directory / f".dgvd-{namespace}.log"
    with open(log, "wb") as log_file:
        dgvd = subprocess.Popen(linked([str(DGV.parent / "dgvd"), "--config", str(config)]), stderr=log_file,
                                env=dict(os.environ, DGV_CONFIG_DIR=str(ROOT / "configs")))
    wait_until_said(dgvd, log, "running at", timeout_s=10.0)
    return dgvd, config, log


def require_dgvd(dgvd, log):
    # Without dgvd every step would wait for increments that never come, and the episode
    # would be recorded as the expert's failure.
    if dgvd.poll() is not None:
        sys.exit(f"dgvd exited with status {dgvd.returncode} (its log: {log}); no episode recorded from here on")


def record_episode(args, seed, ports, out, bridge):
    """Records episode `seed` on `ports`' namespace into `out` (episode_<seed>.mcap, and
    trace_<seed>.json with --trace); its result, or None when the bridge failed. Raises
    `bridge.DaemonLost` (nothing kept) when dgvd exits during the episode."""
    planner = "dagger" if args.model else ("expert+dart" if args.dart_noise_rad > 0.0 else "expert")
    path = out / f"episode_{seed:05d}.mcap"
    outcome = out / f".episode_{seed:05d}.json"
    partial = out / f".episode_{seed:05d}.mcap.partial"
    recorder = subprocess.Popen(linked([str(DGV), "-n", ports.namespace, "record", "--out", str(partial), "--meta-file",
                                        str(outcome), "--meta", f"task={args.task}", "--meta", f"layout={args.layout}",
                                        "--meta", f"planner={planner}"]),
                                stderr=subprocess.DEVNULL)
    time.sleep(0.3)
    episode = bridge.episode_args(args.task, args.layout, "dgvd" if args.model else "expert",
                                  perturb=not args.no_perturb and args.task in PERTURBED_TASKS,
                                  obstacle=args.obstacle, label_with_expert=bool(args.model), mix=args.mix,
                                  trace=args.trace, dart_noise_rad=args.dart_noise_rad,
                                  dart_tau_steps=args.dart_tau_steps)
    lost = None
    try:
        result, failure = bridge.run_episode(episode, ports, 0, seed), None
    except bridge.DaemonLost as e:
        result, failure, lost = None, repr(e), e
    except Exception as e:  # noqa: BLE001 — reported per episode, the run goes on
        result, failure = None, repr(e)
    if result is not None:
        if "trace" in result:
            (out / f"trace_{seed:05d}.json").write_text(json.dumps(result.pop("trace")))
        outcome.write_text(json.dumps({"seed": str(seed), "success": str(result["success"]).lower(),
                                       "steps": str(result["steps"]),
                                       "perturbation_m": str(result["perturbation_m"]),
                                       "obstacle": json.dumps(result.get("obstacle"))}))
    time.sleep(0.2)
    recorder.send_signal(signal.SIGINT)
    recorder.wait(timeout=30)
    if result is None:
        print(f"seed {seed}: bridge failed: {failure}", file=sys.stderr)
        partial.unlink(missing_ok=True)
        if lost is not None:
            raise lost
        return None
    partial.rename(path)
    outcome.unlink(missing_ok=True)
    return result


def ray_episode(options, seed):
    """One recording as a Ray task: its own dgvd on a namespace of its own, on the node it runs
    on, stopped by pid; the files (trace, then the recording) go back to the driver. A lost
    dgvd raises, so Ray retries the task once."""
    import bridge  # robosuite: once per Ray worker process
    from dgv_sim import cluster

    cluster.prepare_task()
    args = argparse.Namespace(**options)
    namespace = f"raydemo{seed}_{os.getpid()}_{time.monotonic_ns() % 1_000_000}"
    with tempfile.TemporaryDirectory(prefix=f"{namespace}_") as tmp:
        tmp = pathlib.Path(tmp)
        dgvd, _, log = start_dgvd(args, namespace, tmp)
        try:
            if dgvd.poll() is not None:
                raise bridge.DaemonLost(f"dgvd exited at start-up: {log.read_text()[-500:]}")
            result = record_episode(args, seed, bridge.Ports(namespace, daemon=dgvd), tmp, bridge)
        finally:
            if dgvd.poll() is None:
                dgvd.send_signal(signal.SIGTERM)
                dgvd.wait(timeout=10)
        if result is None:
            raise RuntimeError(f"seed {seed}: the bridge failed (see the task's log)")
        names = [f"trace_{seed:05d}.json", f"episode_{seed:05d}.mcap"]
        return result, {name: (tmp / name).read_bytes() for name in names if (tmp / name).exists()}


if __name__ == "__main__":
    main()
