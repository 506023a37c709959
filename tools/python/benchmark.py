#!/usr/bin/env python3
"""Task-success benchmark in robosuite with dgvd in the loop (real process, real shared memory).

Each configuration (planner + model) runs `--seeds` seed groups × `--episodes` episodes on a
task; success is robosuite's `_check_success()`. Episodes run in `--workers` parallel worker
processes, each with its own dgvd (own namespace) per model. Every finished episode is appended
to `<out>/episodes.jsonl`, so an interrupted run resumes where it stopped. At the end (or with
`--report-only`) the table is written as `<out>/results.md`, `<out>/results.json` and a bar
chart `<out>/results.png` (mean ± std over seed groups, like the paper's tables).

Episode seeds are 100000 + 1000·group + index: never the demonstration seeds (0…), unless
`--seed-base 0` asks for them (a diagnostic: the learner on the seeds it was trained on).

    .venv/bin/python tools/python/benchmark.py --out results/lift \\
        --config "DGV=configs/models/dgv_lift.safetensors" --config "expert" \\
        --task TwoArmLift --perturb --seeds 5 --episodes 50 --workers 2
"""
import argparse
import json
import multiprocessing as mp
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

from dgv_sim import env as simenv  # numpy only; robosuite loads in the workers
from dgv_sim.daemon_config import dgvd_config
from dgv_sim.lifetime import die_with_parent, linked, wait_until_said

ROOT = pathlib.Path(__file__).resolve().parents[2]
# DGV_BIN_DIR: run dgvd and dgv from a copy (a long run is then not disturbed by a rebuild).
DGVD = pathlib.Path(os.environ.get("DGV_BIN_DIR", ROOT / "target" / "release")) / "dgvd"

MODEL_SETTINGS = {"sampling_seed": int, "ensemble_chunks": int, "ensemble_decay": float}
# Settings of the bridge, not of dgvd: `oracle_gripper=1` runs a shadow expert beside the
# model and commands the grippers as the expert decides (the split test: learned arms with an
# oracle gripper).
BRIDGE_SETTINGS = {"oracle_gripper": int}
ROW_SETTINGS = {**MODEL_SETTINGS, **BRIDGE_SETTINGS}


def parse_config(text):
    """`NAME=MODEL_PATH` (dgvd drives with that model) or `expert` (the scripted expert proposes,
    dgvd executes: the row is named `expert-via-dgvd`). `NAME=MODEL_PATH;sampling_seed=N` adds
    that `[model]` setting to the row's dgvd config (N > 0: dgvd samples the GMM mode instead of
    taking the most likely one); so do `ensemble_chunks=K` and `ensemble_decay=M` (temporal
    ensembling of the last K chunks). `;oracle_gripper=1`: the model drives the arms and a
    shadow expert the grippers. `NAME=lerobot:DIR`: a trained LeRobot policy (DIR its
    `pretrained_model`) proposes through `lerobot_policy.py` and dgvd executes;
    `NAME=lerobot:DIR;execute_steps=K` infers every K periods instead of its `n_action_steps`."""
    if text in ("expert", "expert-via-dgvd"):
        return dict(name="expert-via-dgvd", planner="expert", model=None, settings={})
    name, _, rest = text.partition("=")
    if rest.startswith("lerobot:"):
        directory, *pairs = rest.removeprefix("lerobot:").split(";")
        path = pathlib.Path(directory)
        path = path if path.is_absolute() else ROOT / path
        if not (path / "config.json").is_file():
            raise SystemExit(f"--config {text!r}: {path} is not a LeRobot pretrained_model directory (no config.json)")
        runner = {}
        for pair in pairs:
            k, _, v = pair.partition("=")
            if k != "execute_steps" or not v.isdigit() or int(v) < 1:
                raise SystemExit(f"--config {text!r}: setting {pair!r}: allowed execute_steps=K (K ≥ 1)")
            runner[k] = int(v)
        return dict(name=name, planner="dgvd", model=None, lerobot=str(path), settings={}, runner=runner)
    model, *pairs = rest.split(";")
    if not model:
        raise SystemExit(f"--config {text!r}: expected NAME=MODEL_PATH or expert")
    settings, bridge_settings = {}, {}
    for pair in pairs:
        k, _, v = pair.partition("=")
        if k not in ROW_SETTINGS or not v:
            raise SystemExit(f"--config {text!r}: setting {pair!r}: allowed {', '.join(f'{n}=VALUE' for n in ROW_SETTINGS)}")
        try:
            (settings if k in MODEL_SETTINGS else bridge_settings)[k] = ROW_SETTINGS[k](v)
        except ValueError:
            raise SystemExit(f"--config {text!r}: {k} = {v!r} is not a {ROW_SETTINGS[k].__name__}") from None
    path = pathlib.Path(model)
    if not path.is_absolute():
        path = ROOT / path
    if not path.exists():
        raise SystemExit(f"--config {text!r}: model file {path} does not exist")
    return dict(name=name, planner="dgvd", model=str(path), settings=settings, bridge=bridge_settings)


def key(r):
    return (r["config"], r["task"], r["layout"], bool(r["perturb"]), bool(r.get("obstacle", False)), int(r["seed"]))


def perturbation_label(row):
    """The table's perturbation column: target displacement, the appearing obstacle, both, or none."""
    parts = (["target"] if row["perturbation"] else []) + (["obstacle"] if row.get("obstacle") else [])
    return " + ".join(parts) or "no"


# dgvd's `[inputs]` for a LeRobot row: its chunk may be this old (ms), and come from a joint
# state this much older than the newest. Diffusion Policy's inference takes 0.25 s on one idle
# core here and more beside other episodes, and the runner publishes nothing while it infers;
# dgvd skips the periods elapsed since. (dgvd's defaults, 250 and 300 ms, suit policies that
# answer within a period.)
LEROBOT_INPUTS = dict(proposal_max_age_ms=1000.0, proposal_joint_state_max_age_ms=1000.0)


def start_dgvd(model, namespace, task, layout, settings=None, inputs=None):
    cfg = tempfile.NamedTemporaryFile("w", prefix=f"dgvd_{namespace}_", suffix=".toml", delete=False)
    cfg.write(dgvd_config(namespace, model, ROOT / "configs" / simenv.robot_urdf(task, layout),
                          simenv.safety_config(task, ROOT / "configs"), model_settings=settings, inputs=inputs))
    cfg.close()
    env = dict(os.environ, DGV_CONFIG_DIR=str(ROOT / "configs"))
    log = tempfile.NamedTemporaryFile("w", prefix=f"dgvd_{namespace}_", suffix=".log", delete=False)
    proc = subprocess.Popen(linked([str(DGVD), "--config", cfg.name]), env=env, stdout=subprocess.DEVNULL, stderr=log)
    said = wait_until_said(proc, log.name, "running at", timeout_s=10.0)
    os.unlink(log.name)  # the open file still takes what dgvd writes
    if proc.poll() is not None:
        raise RuntimeError(f"dgvd exited at start-up: {said}")
    return proc, cfg.name


def start_lerobot_policy(policy, namespace, task, layout, execute_steps=None):
    """`lerobot_policy.py` proposing on `namespace`, in the LeRobot environment
    (`DGV_LEROBOT_PYTHON`, default .venv-lerobot); returns once the policy is loaded."""
    python = os.environ.get("DGV_LEROBOT_PYTHON", str(ROOT / ".venv-lerobot" / "bin" / "python"))
    argv = [python, str(ROOT / "tools" / "python" / "lerobot_policy.py"), "--policy", policy, "--namespace", namespace,
            "--urdf", str(ROOT / "configs" / simenv.robot_urdf(task, layout)), "--dgv", str(DGVD.parent / "dgv")]
    if execute_steps:
        argv.append(f"--execute-steps={execute_steps}")
    log = tempfile.NamedTemporaryFile("w", suffix=".log", prefix=f"lerobot_{namespace}_", delete=False)
    proc = subprocess.Popen(linked(argv), stdout=subprocess.DEVNULL, stderr=log)
    said = wait_until_said(proc, log.name, "proposing", timeout_s=120.0)
    os.unlink(log.name)  # the open file still takes what the runner writes
    if "proposing" not in said:
        proc.kill()
        raise RuntimeError(f"lerobot_policy.py did not start: {said}")
    return proc


class RowDaemon:
    """The processes a row's episodes run on, on `namespace`: dgvd with the row's model (none:
    it executes proposals) and, for a `lerobot:` row, the LeRobot runner proposing to it."""

    def __init__(self, bridge, config, task, layout, namespace):
        inputs = LEROBOT_INPUTS if config.get("lerobot") else None
        self.dgvd, self.config_file = start_dgvd(config["model"], namespace, task, layout, config["settings"], inputs)
        self.policy = (start_lerobot_policy(config["lerobot"], namespace, task, layout,
                                            config["runner"].get("execute_steps"))
                       if config.get("lerobot") else None)
        self.ports = bridge.Ports(namespace, daemon=self.dgvd)

    def stop(self):
        """Stops the runner and dgvd by pid."""
        for proc in (self.policy, self.dgvd):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                proc.wait(timeout=10)
        os.unlink(self.config_file)


def run_job(bridge, job, common, daemon, record_dir):
    """One episode of `job` on `daemon`, recorded into `record_dir` (with its Foxglove form when
    `common["foxglove"]`) when given: the episode's row and the files it wrote."""
    c = job["config"]
    oracle_gripper = bool(c.get("bridge", {}).get("oracle_gripper", 0))
    args = bridge.episode_args(job["task"], job["layout"], c["planner"], perturb=job["perturb"],
                               obstacle=job["obstacle"], max_steps=common["max_steps"], noise_m=common["noise_m"],
                               label_with_expert=oracle_gripper, oracle_gripper=oracle_gripper)
    p = daemon.ports
    recorder, files = None, []
    if record_dir:
        # Every topic of the episode, for `dgv check-recording` (safety invariants).
        path = pathlib.Path(record_dir) / f"{c['name']}_{job['task']}_{job['seed']}.mcap"
        path.parent.mkdir(parents=True, exist_ok=True)
        recorder = subprocess.Popen(linked([str(DGVD.parent / "dgv"), "-n", p.namespace, "record", "--out",
                                            str(path), "--meta", f"config={c['name']}",
                                            "--meta", f"seed={job['seed']}"]),
                                    stderr=subprocess.DEVNULL)
        time.sleep(0.3)
    t0 = time.monotonic()
    try:
        r = bridge.run_episode(args, p, job["index"], job["seed"])
    finally:
        if recorder is not None:
            time.sleep(0.2)
            recorder.send_signal(signal.SIGINT)
            recorder.wait(timeout=30)
    if recorder is not None:
        files.append(path)
        if common["foxglove"]:
            # Beside it, the form Foxglove opens (README, "Look at an episode").
            urdf = ROOT / "configs" / simenv.robot_urdf(job["task"], job["layout"])
            export = subprocess.run(linked([str(DGVD.parent / "dgv"), "export", "--urdf", str(urdf), "--foxglove",
                                            str(path), str(path.with_suffix(".foxglove.mcap"))]),
                                    stderr=subprocess.PIPE, text=True)
            if export.returncode != 0:
                print(f"dgv export --foxglove {path}: {export.stderr.strip()}", file=sys.stderr, flush=True)
            else:
                files.append(path.with_suffix(".foxglove.mcap"))
    r.update(config=c["name"], model=c["model"] or c.get("lerobot"), perturb=job["perturb"], obstacle=job["obstacle"],
             group=job["group"], wall_s=time.monotonic() - t0)
    return r, files


def error_row(job, error):
    """The row of an episode that could not run (its dgvd or node lost): not a policy failure."""
    c = job["config"]
    return dict(config=c["name"], model=c["model"] or c.get("lerobot"), task=job["task"], layout=job["layout"],
                perturb=job["perturb"], obstacle=job["obstacle"], group=job["group"], episode=job["index"],
                seed=job["seed"], success=None, error=error)


def worker(jobs, results, worker_id, common):
    # A killed run must not leave this worker taking queued episodes (and recording them).
    die_with_parent(common["parent_pid"])
    import bridge  # robosuite is imported here, once per worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    daemons = {}
    try:
        for job in iter(jobs.get, None):
            c = job["config"]
            # One task and layout per run, so one daemon per model (model None: proposals).
            key_ = (c["model"], c.get("lerobot"), tuple(sorted(c["settings"].items())),
                    tuple(sorted(c.get("runner", {}).items())))
            if key_ not in daemons:
                namespace = f"bench{os.getpid()}_{len(daemons)}"
                daemons[key_] = RowDaemon(bridge, c, job["task"], job["layout"], namespace)
            try:
                r, _ = run_job(bridge, job, common, daemons[key_], common["record"])
            except bridge.DaemonLost as e:
                daemons.pop(key_).stop()  # the next episode of the row starts a new one
                r = error_row(job, str(e))
            r["worker"] = worker_id
            results.put(r)
    finally:
        for daemon in daemons.values():
            daemon.stop()
        results.put(("done", worker_id))


def ray_episode(job, common):
    """An episode as a Ray task: its own dgvd (and runner) on a namespace of its own on the node
    it runs on, stopped by pid at the end; the row and the files it wrote (name → bytes) go
    back to the driver. A lost dgvd raises, so Ray retries the task once."""
    import bridge  # robosuite: once per Ray worker process
    from dgv_sim import cluster

    niceness = cluster.prepare_task()
    namespace = f"ray{job['seed']}_{os.getpid()}_{time.monotonic_ns() % 1_000_000}"
    with tempfile.TemporaryDirectory(prefix=f"{namespace}_") as tmp:
        daemon = RowDaemon(bridge, job["config"], job["task"], job["layout"], namespace)
        try:
            r, files = run_job(bridge, job, common, daemon, tmp if common["record"] else None)
        finally:
            daemon.stop()
        r.update(worker=f"ray:{os.uname().nodename}", worker_niceness=niceness)
        return r, {f.name: f.read_bytes() for f in files}


def run_local(jobs, common, workers, on_row):
    """`jobs` on `workers` local worker processes; `on_row(row)` for each finished episode."""
    ctx = mp.get_context("spawn")
    q_jobs, q_results = ctx.Queue(), ctx.Queue()
    for j in jobs:
        q_jobs.put(j)
    n = max(1, min(workers, len(jobs)))
    for _ in range(n):
        q_jobs.put(None)
    procs = [ctx.Process(target=worker, args=(q_jobs, q_results, k, common)) for k in range(n)]
    for pr in procs:
        pr.start()
    alive = n
    while alive:
        r = q_results.get()
        if isinstance(r, tuple):
            alive -= 1
            continue
        on_row(r)
    for pr in procs:
        pr.join()


def run_on_ray(jobs, common, address, on_row):
    """`jobs` as Ray tasks on the cluster at `address` (docs/cluster.md); the files each task
    wrote are written under `common["record"]` here."""
    from dgv_sim import cluster

    def finished(job, value, error):
        if error is not None:
            on_row(error_row(job, error))
            return
        r, files = value
        for name, data in files.items():
            pathlib.Path(common["record"], name).write_bytes(data)
        on_row(r)
    if common["record"]:
        pathlib.Path(common["record"]).mkdir(parents=True, exist_ok=True)
    cluster.run_tasks(address, ray_episode, [(job, common) for job in jobs], jobs, finished)


def mean_std(xs):
    if not xs:
        return float("nan"), float("nan")
    m = sum(xs) / len(xs)
    var = sum((x - m) ** 2 for x in xs) / (len(xs) - 1) if len(xs) > 1 else 0.0
    return m, var ** 0.5


def row_key(row):
    return (row["config"], row["task"], row["layout"], bool(row["perturbation"]), bool(row.get("obstacle", False)))


def report(out, records, kept_rows=()):
    """The table over `records`, plus the rows of `kept_rows` (an earlier table's) for the
    conditions `records` do not cover. Error rows (an episode whose dgvd or node was lost) are
    no episodes of the policy: they are counted apart, and a rerun of the seed replaces them."""
    ran = {key(r) for r in records if not r.get("error")}
    errors = {}
    for r in records:
        if r.get("error") and key(r) not in ran:
            errors[key(r)[:5]] = errors.get(key(r)[:5], 0) + 1
    records = [r for r in records if not r.get("error")]
    groups = {}
    for r in records:
        groups.setdefault((r["config"], r["task"], r["layout"], bool(r["perturb"]), bool(r.get("obstacle", False))),
                          []).append(r)
    rows = []
    for (config, task, layout, perturb, obstacle), rs in sorted(groups.items()):
        per_group = {}
        for r in rs:
            per_group.setdefault(r["group"], []).append(bool(r["success"]))
        rates = [100.0 * sum(v) / len(v) for _, v in sorted(per_group.items())]
        m, s = mean_std(rates)
        steps = [r["steps"] for r in rs if r["success"]]
        interventions = sum(r.get("safety_interventions", 0) or 0 for r in rs)
        missed = sum(r.get("missed_increments", 0) for r in rs)
        # Recorded since the counter exists (null for older episodes and for the expert).
        replaced = [r["brakes_replaced_by_hold"] for r in rs if "brakes_replaced_by_hold" in r]
        stage_names = simenv.STAGES.get(task, ())
        with_stages = [r for r in rs if r.get("stages_reached")]
        stages_pct = {name: 100.0 * sum(bool(r["stages_reached"].get(name)) for r in with_stages) / len(with_stages)
                      for name in stage_names} if with_stages else {}
        tracked = [r["tracking_error_rad"] for r in rs if r.get("tracking_error_rad")]
        tracking = dict(p50=float(np.median([t["p50"] for t in tracked])), p99=float(np.median([t["p99"] for t in tracked])),
                        max=float(max(t["max"] for t in tracked)),
                        worst_episode_p99=float(max(t["p99"] for t in tracked))) if tracked else None
        rows.append(dict(config=config, task=task, layout=layout, perturbation=perturb, obstacle=obstacle,
                         tracking_error_rad=tracking,
                         seed_groups=len(rates),
                         episodes=len(rs), success_mean_pct=m, success_std_pct=s, per_group_pct=rates,
                         stages_reached_pct=stages_pct, episodes_with_stages=len(with_stages),
                         mean_steps_when_successful=(sum(steps) / len(steps)) if steps else None,
                         safety_interventions=interventions, missed_increments=missed,
                         brakes_replaced_by_hold=sum(replaced) if replaced else None,
                         episodes_not_run=errors.get((config, task, layout, perturb, obstacle), 0)))
    measured = {row_key(r) for r in rows}
    rows = sorted(rows + [r for r in kept_rows if row_key(r) not in measured], key=row_key)
    (out / "results.json").write_text(json.dumps(rows, indent=2))
    lines = ["| config | task | layout | perturbation | seeds × episodes | success % (mean ± std) | steps to success | "
             "safety interventions | missed increments | tracking error p50 / p99 / max (mrad) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        per = r["episodes"] // max(r["seed_groups"], 1)
        steps = f"{r['mean_steps_when_successful']:.0f}" if r["mean_steps_when_successful"] else "–"
        t = r.get("tracking_error_rad")  # rows of tables older than the tracking measurement have none
        tracking = f"{t['p50'] * 1e3:.2f} / {t['p99'] * 1e3:.2f} / {t['max'] * 1e3:.1f}" if t else "–"
        lines.append(f"| {r['config']} | {r['task']} | {r['layout']} | {perturbation_label(r)} | "
                     f"{r['seed_groups']} × {per} | {r['success_mean_pct']:.1f} ± {r['success_std_pct']:.1f} | {steps} | "
                     f"{r['safety_interventions']} | {r['missed_increments']} | {tracking} |")
    not_run = sum(errors.values())
    if not_run:
        lines += ["", f"Not run: {not_run} episodes lost their dgvd or node twice (error rows in episodes.jsonl; "
                      "a rerun of the table runs them)."]
    lines += ["", "Tracking error: measured − commanded position of the simulated driver, the largest joint per "
              "physics substep; p50 and p99 are the medians over episodes of each episode's percentile, max the "
              "largest of any episode."]
    staged = [r for r in rows if r["stages_reached_pct"]]
    if staged:
        lines += ["", "Stages reached at some step (% of episodes; robosuite's grasp checks):", ""]
        for task in sorted({r["task"] for r in staged}):
            names = simenv.STAGES[task]
            lines += ["| config | task | perturbation | episodes | " + " | ".join(names) + " |",
                      "|---|---|---|---|" + "---|" * len(names)]
            for r in (r for r in staged if r["task"] == task):
                lines.append(f"| {r['config']} | {task} | {perturbation_label(r)} | "
                             f"{r['episodes_with_stages']} | "
                             + " | ".join(f"{r['stages_reached_pct'][n]:.0f}" for n in names) + " |")
    (out / "results.md").write_text("\n".join(lines) + "\n")
    bar_chart(out / "results.png", rows)
    print("\n".join(lines))


def bar_chart(path, rows):
    from PIL import Image, ImageDraw
    w, h, left, bottom = max(480, 110 * len(rows) + 100), 420, 60, 340
    img = Image.new("RGB", (w, h), "white")
    d = ImageDraw.Draw(img)
    d.text((left, 10), "task success % (mean ± std over seed groups)", fill="black")
    for pct in range(0, 101, 20):
        y = bottom - int(pct * 3)
        d.line([(left, y), (w - 20, y)], fill=(220, 220, 220))
        d.text((10, y - 6), f"{pct}", fill="black")
    colours = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75)]
    for i, r in enumerate(rows):
        x = left + 20 + i * 110
        m, s = r["success_mean_pct"], r["success_std_pct"]
        d.rectangle([x, bottom - int(m * 3), x + 60, bottom], fill=colours[i % len(colours)])
        d.line([(x + 30, bottom - int((m + s) * 3)), (x + 30, bottom - int(max(m - s, 0) * 3))], fill="black", width=2)
        d.text((x, bottom + 6), r["config"][:14], fill="black")
        d.text((x, bottom + 20), f"{r['task'].replace('TwoArm', '')[:10]}", fill="black")
        d.text((x, bottom + 34), f"{'pert.' if r['perturbation'] or r.get('obstacle') else 'clean'} {m:.0f}%", fill="black")
    img.save(path)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, type=pathlib.Path)
    p.add_argument("--config", action="append", default=[], help="NAME=MODEL_PATH or expert (repeatable)")
    p.add_argument("--task", default="TwoArmLift")
    p.add_argument("--layout", default="opposed")
    p.add_argument("--perturb", action="store_true", help="displace the target 5–15 cm mid-episode")
    p.add_argument("--obstacle", action="store_true", help="an obstacle appears on the table mid-episode, then goes")
    p.add_argument("--seeds", type=int, default=5, help="seed groups")
    p.add_argument("--episodes", type=int, default=50, help="episodes per seed group")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--ray", nargs="?", const="auto", default=None, metavar="ADDRESS",
                   help="run each episode as a Ray task on the cluster at ADDRESS (default: the running local one; "
                        "docs/cluster.md) instead of --workers local processes")
    p.add_argument("--max-steps", type=int, help="control steps per episode (default: the task's)")
    p.add_argument("--noise-m", type=float, default=0.005)
    p.add_argument("--only-seeds", help="comma-separated episode seeds of the table to run (e.g. 103016,104007: "
                                          "rerun single episodes of it)")
    p.add_argument("--seed-base", type=int, default=100000,
                   help="episode seeds are SEED_BASE + 1000·group + index; 0 runs the demonstration seeds "
                        "(a diagnostic: the learner on the seeds it was trained on, never a held-out table)")
    p.add_argument("--report-only", action="store_true")
    p.add_argument("--keep-rows", type=pathlib.Path,
                   help="an earlier results.json: its rows for conditions this table's episodes do not cover are kept "
                        "(rerun one task of a shipped table)")
    p.add_argument("--record", type=pathlib.Path,
                   help="record every dgvd-driven episode (MCAP) here, for `dgv check-recording`")
    p.add_argument("--foxglove", action="store_true",
                   help="with --record: also write each recording's Foxglove form beside it (X.foxglove.mcap)")
    args = p.parse_args()
    if args.foxglove and not args.record:
        p.error("--foxglove writes the Foxglove form of --record's recordings: give --record DIR")
    if args.task not in simenv.TASKS:
        p.error(f"--task {args.task!r}: allowed {', '.join(simenv.TASKS)}")
    args.max_steps = args.max_steps or simenv.DEFAULT_MAX_STEPS[args.task]
    table_seeds = {args.seed_base + 1000 * g + i for g in range(args.seeds) for i in range(args.episodes)}
    only = None
    if args.only_seeds:
        try:
            only = {int(x) for x in args.only_seeds.split(",")}
        except ValueError:
            p.error(f"--only-seeds {args.only_seeds!r}: comma-separated integers")
        if not only <= table_seeds:
            p.error(f"--only-seeds: {sorted(only - table_seeds)} not in this table (seed base + 1000·group + index, "
                    f"group < --seeds {args.seeds}, index < --episodes {args.episodes})")
    kept_rows = []
    if args.keep_rows:
        try:
            kept_rows = json.loads(args.keep_rows.read_text())
            for r in kept_rows:
                row_key(r)
        except (OSError, ValueError, KeyError, TypeError) as e:
            p.error(f"--keep-rows {args.keep_rows}: not a results.json of this benchmark ({e})")
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / "episodes.jsonl"
    records = [json.loads(line) for line in log.read_text().splitlines() if line.strip()] if log.exists() else []
    if not args.report_only:
        configs = [parse_config(c) for c in args.config] or [parse_config("expert")]
        done = {key(r) for r in records if not r.get("error")}
        jobs = []
        for c in configs:
            for g in range(args.seeds):
                for i in range(args.episodes):
                    seed = args.seed_base + 1000 * g + i
                    job = dict(config=c, task=args.task, layout=args.layout, perturb=args.perturb, obstacle=args.obstacle,
                               group=g, index=i, seed=seed)
                    if key(dict(job, config=c["name"])) not in done and (only is None or seed in only):
                        jobs.append(job)
        total = len(jobs)
        print(f"{total} episodes to run ({len(records)} already in {log})", file=sys.stderr, flush=True)
        if total:
            common = dict(max_steps=args.max_steps, noise_m=args.noise_m, record=args.record and str(args.record),
                          foxglove=args.foxglove, parent_pid=os.getpid())
            t0, wins = time.monotonic(), {}
            with log.open("a") as f:
                def on_row(r):
                    f.write(json.dumps(r) + "\n")
                    f.flush()
                    records.append(r)
                    w = wins.setdefault(r["config"], [0, 0])
                    w[0] += bool(r["success"])
                    w[1] += 1
                    finished = sum(v[1] for v in wins.values())
                    eta = (time.monotonic() - t0) / finished * (total - finished)
                    rates = ", ".join(f"{k} {v[0]}/{v[1]}" for k, v in wins.items())
                    outcome = f"error: {r['error']}" if r.get("error") else ("success" if r["success"] else "failure")
                    print(f"[{finished}/{total}] {r['config']} seed {r['seed']}: "
                          f"{outcome} ({rates}; eta {eta / 60:.0f} min)",
                          file=sys.stderr, flush=True)
                if args.ray is not None:
                    run_on_ray(jobs, common, args.ray, on_row)
                else:
                    run_local(jobs, common, args.workers, on_row)
    report(args.out, records, kept_rows)


if __name__ == "__main__":
    main()
