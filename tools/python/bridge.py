#!/usr/bin/env python3
"""The robosuite ↔ dgvd bridge: each 20 Hz control step it publishes JointState (measured, and
the point the simulated driver commands) and the perception emulator's PerceptionPriors over
iceoryx2, takes the ActionIncrements dgvd computed from that very joint state (matched by
sequence number) and executes them with the simulated arm driver (dgv_sim.driver: the 1 kHz
trajectory tracked at every physics substep with computed torque). `--planner expert` lets the
scripted expert plan instead: it publishes each step's ΔΠ chunk as an ActionProposal, and dgvd
(started with `planner.source = "proposal"`) executes it through the same safety filter and
ruckig as its own model's output — the demonstrations are what dgvd executed.

    .venv/bin/python tools/python/bridge.py --planner dgvd --episodes 1 --perturb
    .venv/bin/python tools/python/bridge.py --planner expert --episodes 5 --json results.jsonl

Success is robosuite's own `_check_success()`. Missed or late increments are counted (the
driver then goes on through the last message, which ends in a brake), never hidden; the
driver's tracking error (measured − commanded position) is reported per episode.
"""
import argparse
import json
import sys
import time
import types

import numpy as np

import dgv_ipc
from dgv_sim import env as simenv
from dgv_sim.dart import DartNoise
from dgv_sim.driver import TrajectoryDriver, chunk_towards, expert_step, local_message
from dgv_sim.expert import HandoverExpert, LiftExpert, PegInHoleExpert, TransportExpert, eef_pos, joint_ranges
from dgv_sim.perception import PerceptionEmulator, PerceptionSettings
from dgv_sim.perturb import ObstacleEvents, displace_target, target_joint

EXPERTS = {"TwoArmLift": LiftExpert, "TwoArmHandover": HandoverExpert, "TwoArmPegInHole": PegInHoleExpert,
           "TwoArmTransport": TransportExpert}
# Steps of the ΔΠ chunk an expert proposes (0.4 s at 20 Hz; dgvd executes the first ones).
PROPOSAL_HORIZON = 8
# ActionProposal.source_id of the scripted experts.
EXPERT_SOURCE_ID = 1
PERIOD_S = 1.0 / simenv.CONTROL_FREQ


class DaemonLost(RuntimeError):
    """The dgvd of an episode exited while the episode ran: the episode says nothing about
    the policy (a benchmark reports it as an error, never as the policy's failure)."""


class Ports:
    def __init__(self, namespace, daemon=None):
        """The bridge's ports on `namespace`; `daemon` (a `subprocess.Popen` of its dgvd, if
        the caller started it) makes a missed increment end the episode with
        :class:`DaemonLost` once that dgvd has exited."""
        import iceoryx2 as iox

        self.namespace = namespace
        self.daemon = daemon
        iox.set_log_level_from_env_or(iox.LogLevel.Error)
        self.node = dgv_ipc.node()
        self.joint_state = dgv_ipc.publisher(self.node, namespace, dgv_ipc.JointState)
        self.priors = dgv_ipc.publisher(self.node, namespace, dgv_ipc.PerceptionPriors)
        self.task = dgv_ipc.publisher(self.node, namespace, dgv_ipc.TaskCommand)
        self.proposal = dgv_ipc.publisher(self.node, namespace, dgv_ipc.ActionProposal)
        self.proposal_sequence = 0
        self.increments = dgv_ipc.subscriber(self.node, namespace, dgv_ipc.ActionIncrements)
        self.diagnostics = dgv_ipc.subscriber(self.node, namespace, dgv_ipc.Diagnostics)
        self.applied = dgv_ipc.publisher(self.node, namespace, dgv_ipc.ActionIncrements, "applied_actions")
        self.applied_sequence = 0
        self.task_sequence = 0
        self.last_diagnostics = None

    def send_task(self, command, task_id, instruction):
        msg = dgv_ipc.TaskCommand()
        self.task_sequence += 1
        msg.sequence, msg.timestamp_ns, msg.task_id = self.task_sequence, dgv_ipc.monotonic_ns(), task_id
        msg.command, msg.arms = command, dgv_ipc.ARM_BOTH
        msg.set_instruction(instruction)
        self.task.send_copy(msg)

    def send_proposal(self, joint_sequence, steps, gripper):
        """A ΔΠ chunk computed from joint state `joint_sequence` (published before that state,
        so dgvd never sees the state without it)."""
        m = dgv_ipc.ActionProposal()
        self.proposal_sequence += 1
        m.sequence, m.timestamp_ns, m.joint_state_sequence = self.proposal_sequence, dgv_ipc.monotonic_ns(), joint_sequence
        m.source_id, m.step_period_ns = EXPERT_SOURCE_ID, int(round(PERIOD_S * 1e9))
        m.set_steps(steps)
        for a in range(2):
            m.gripper_command[a] = float(np.clip(gripper[a], 0.0, 1.0))
        self.proposal.send_copy(m)

    def publish_applied(self, joint_sequence, start, steps, gripper, task_id):
        """This control step's training label from the commanded position `start` at the
        period's start: `steps` (k × 14 ΔΠ, one row per period) is the expert's decision chunk
        on a demonstration or a DAgger / DART step (k = the proposal horizon), or the one step
        the driver executed when no expert labels (k = 1)."""
        steps = np.atleast_2d(np.asarray(steps, dtype=float))
        m = dgv_ipc.ActionIncrements()
        self.applied_sequence += 1
        m.cycle_sequence, m.joint_state_sequence, m.task_id = self.applied_sequence, joint_sequence, task_id
        m.t0_ns = dgv_ipc.monotonic_ns()
        m.sample_period_ns = int(1e9 / simenv.CONTROL_FREQ)
        m.sample_count, m.status = len(steps), 1  # planning
        for j in range(14):
            m.start_position_rad[j] = float(start[j])
        for k, row in enumerate(steps):
            for j in range(14):
                m.position_increment_rad[k][j] = float(row[j])
        for a in range(2):
            m.gripper_command[a] = float(np.clip(gripper[a], 0.0, 1.0))
        self.applied.send_copy(m)

    def drain_diagnostics(self):
        while True:
            s = self.diagnostics.receive()
            if s is None:
                return self.last_diagnostics
            d = s.payload().contents
            self.last_diagnostics = dict(
                cycle=d.cycle_sequence,
                wake_latency_us=(d.actual_wakeup_ns - d.scheduled_wakeup_ns) / 1e3,
                compute_us=d.cycle_compute_ns / 1e3,
                misses=d.deadline_misses_total,
                safety=[int(x) for x in d.safety_interventions_total],
                brakes_replaced=int(d.brakes_replaced_by_hold_total),
                rejected=int(sum(d.rejected_total)),
            )
            self.wake_latencies.append(self.last_diagnostics["wake_latency_us"])
            self.computes.append(self.last_diagnostics["compute_us"])

    def wait_increments(self, joint_sequence, timeout_s):
        """The first ActionIncrements computed from joint state `joint_sequence`, or None."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            s = self.increments.receive()
            if s is None:
                time.sleep(0.0005)
                continue
            m = s.payload().contents
            if m.joint_state_sequence == joint_sequence:
                n = int(m.sample_count)
                return dict(
                    status=dgv_ipc.PLANNER_STATUS.get(m.status, m.status),
                    reason=dgv_ipc.STATUS_REASON.get(m.reason, m.reason),
                    start=np.array(m.start_position_rad[:]),
                    increments=np.array([m.position_increment_rad[k][:] for k in range(n)]) if n else np.zeros((0, 14)),
                    velocities=np.array([m.velocity_rad_s[k][:] for k in range(n)]) if n else np.zeros((0, 14)),
                    period_ns=int(m.sample_period_ns),
                    flags=int(m.input_flags),
                    gripper=np.array(m.gripper_command[:]),
                )
        return None


def joint_state_message(env, sequence, commanded=None):
    """The measured state, and the driver's commanded point (p, v, a) when it has one."""
    msg = dgv_ipc.JointState()
    msg.sequence, msg.timestamp_ns = sequence, dgv_ipc.monotonic_ns()
    for i, v in enumerate(simenv.joint_positions(env)):
        msg.position_rad[i] = float(v)
    for i, v in enumerate(simenv.joint_velocities(env)):
        msg.velocity_rad_s[i] = float(v)
    for i, v in enumerate(simenv.gripper_widths(env)):
        msg.gripper_width_m[i] = float(v)
    msg.arm_valid[0] = msg.arm_valid[1] = 1
    if commanded is not None:
        for field, values in zip(("commanded_position_rad", "commanded_velocity_rad_s", "commanded_acceleration_rad_s2"),
                                 commanded):
            target = getattr(msg, field)
            for i, v in enumerate(values):
                target[i] = float(v)
        msg.commanded_valid[0] = msg.commanded_valid[1] = 1
    return msg


# Diagnostics.safety_interventions_total's order (`codes.safety_reason` in `dgv schema --json`).
SAFETY_REASONS = ("position_limit", "velocity_limit", "acceleration_limit", "jerk_limit", "self_collision",
                  "inter_arm_collision", "object_collision", "non_finite_output")


def episode_args(task, layout, planner, perturb=False, obstacle=False, max_steps=None, noise_m=0.005,
                 label_with_expert=False, mix=0.0, increment_timeout_s=0.5, trace=False, dart_noise_rad=0.0,
                 dart_tau_steps=4.0, oracle_gripper=False):
    """The settings `run_episode` reads (what this script's command line gives it), for tools
    that run episodes in their own process (benchmark.py, record_demos.py)."""
    return types.SimpleNamespace(task=task, layout=layout, planner=planner, perturb=perturb, obstacle=obstacle,
                                 max_steps=max_steps or simenv.DEFAULT_MAX_STEPS[task], noise_m=noise_m,
                                 label_with_expert=label_with_expert, mix=mix, increment_timeout_s=increment_timeout_s,
                                 trace=trace, dart_noise_rad=dart_noise_rad, dart_tau_steps=dart_tau_steps,
                                 oracle_gripper=oracle_gripper)


def run_episode(args, ports, episode, seed):
    rng = np.random.default_rng(seed)
    with_obstacle = getattr(args, "obstacle", False)
    env = simenv.make_env(args.task, args.layout, seed=seed, horizon=args.max_steps + 10, obstacle=with_obstacle)
    env.reset()
    if args.perturb:
        target_joint(env, args.task)  # refuses a task without a perturbation, before the episode
    # Its own generator: episodes without the obstacle draw what they drew before it existed.
    obstacle = ObstacleEvents(env, args.task, np.random.default_rng([seed, 1])) if with_obstacle else None
    perception = PerceptionEmulator(env, args.task, PerceptionSettings(position_noise_m=args.noise_m), seed=seed)
    expert = EXPERTS[args.task](env) if args.planner == "expert" else None
    # DAgger labelling: a shadow expert follows the states dgvd drives the arms into; its ΔΠ
    # step is what gets published as the applied action (the training label). With `mix` > 0
    # its chunk is executed instead on that fraction of the steps (β-mixture).
    labeller = EXPERTS[args.task](env) if getattr(args, "label_with_expert", False) else None
    mix = getattr(args, "mix", 0.0)
    # DART: the expert's target is proposed with noise, its noise-free step is the label. Its own
    # generator, so the displacement and the perception noise draw what they draw without it.
    dart_sigma = getattr(args, "dart_noise_rad", 0.0)
    dart = (DartNoise(*joint_ranges(env, env.robots), dart_sigma, getattr(args, "dart_tau_steps", 4.0),
                      np.random.default_rng([seed, 2]))
            if expert is not None and dart_sigma > 0.0 else None)
    perturb_at = int(rng.integers(15, 35)) if args.perturb else -1
    task_id = seed + 1
    if ports:
        ports.wake_latencies, ports.computes = [], []
        ports.send_task(dgv_ipc.TASK_START, task_id, perception.instruction())
        ports.drain_diagnostics()
        safety_before = (ports.last_diagnostics or {}).get("safety", [0] * 8)
        brakes_before = (ports.last_diagnostics or {}).get("brakes_replaced", 0)
    stats = dict(episode=episode, seed=seed, task=args.task, layout=args.layout, planner=args.planner, success=False,
                 steps=0, perturbation_m=None, missed_increments=0, statuses={}, step_ms=[], planned_from_measured=0)
    if obstacle is not None:
        stats["obstacle"] = dict(appear_step=obstacle.appear_step, vanish_step=obstacle.vanish_step, events={})
    driver = TrajectoryDriver(env)
    q_start = simenv.joint_positions(env)
    gripper = np.zeros(2)
    joint_sequence = 1000 * episode
    stages = {}  # task stage → reached at some step
    for step in range(args.max_steps):
        t_step = time.monotonic()
        if step == perturb_at:
            standing = obstacle.position if obstacle is not None and obstacle.appeared else None
            stats["perturbation_m"] = float(np.linalg.norm(displace_target(env, args.task, rng, keep_clear_of=standing)))
        if obstacle is not None and (event := obstacle.step(step)) is not None:
            stats["obstacle"]["events"][event] = step
            if obstacle.position is not None:
                stats["obstacle"]["position_m"] = [float(v) for v in obstacle.position]
        joint_sequence += 1
        start = driver.commanded
        label = None
        if ports is None:
            # --no-ipc: the expert's chunk executed without dgvd (developing an expert).
            expert_step(driver, expert, PROPOSAL_HORIZON, PERIOD_S)
        else:
            if expert is not None:
                decision, expert_gripper = expert.act()
                label = decision_label(decision, expert_gripper, start)
                # The proposal is the label, unless DART proposes a noisy target instead.
                proposal = label[0] if dart is None else chunk_towards(
                    dart.perturbed(decision, expert_gripper), start[0], PROPOSAL_HORIZON, PERIOD_S)
                ports.send_proposal(joint_sequence, proposal, expert_gripper)
            elif labeller is not None:
                decision, label_gripper = labeller.act()
                label = decision_label(decision, label_gripper, start)
            ports.joint_state.send_copy(joint_state_message(env, joint_sequence, start))
            ports.priors.send_copy(perception.observe())
            inc = ports.wait_increments(joint_sequence, args.increment_timeout_s)
            if labeller is not None and rng.random() < mix:
                driver.accept(start[0], *local_message(start, label[0], PERIOD_S), 0.001)
                gripper = label[1]
                stats["expert_steps"] = stats.get("expert_steps", 0) + 1
            elif inc is None:
                if ports.daemon is not None and ports.daemon.poll() is not None:
                    raise DaemonLost(f"dgvd on {ports.namespace} exited with status {ports.daemon.returncode} "
                                     f"at step {step}")
                stats["missed_increments"] += 1
            else:
                key = f"{inc['status']}/{inc['reason']}"
                stats["statuses"][key] = stats["statuses"].get(key, 0) + 1
                stats["planned_from_measured"] += bool(inc["flags"] & dgv_ipc.FLAG_PLAN_FROM_MEASURED)
                driver.accept(inc["start"], inc["increments"], inc["velocities"], inc["period_ns"] * 1e-9)
                # The split test's oracle gripper: the shadow expert's decision, not dgvd's.
                gripper = label[1] if getattr(args, "oracle_gripper", False) and label is not None else inc["gripper"]
            driver.step(gripper)
            if label is not None:
                ports.publish_applied(joint_sequence, start[0], label[0], label[1], task_id)
            else:
                ports.publish_applied(joint_sequence, start[0], driver.commanded[0] - start[0], gripper, task_id)
            ports.drain_diagnostics()
        stages_now = simenv.task_stages(env, args.task)
        for stage, now in stages_now.items():
            stages[stage] = stages.get(stage, False) or bool(now)
        if label is not None and getattr(args, "trace", False):
            stats.setdefault("trace", []).append(trace_row(env, step, labeller or expert, start, label, driver, gripper,
                                                           stages_now, decision, joint_sequence))
        stats["steps"] = step + 1
        stats["step_ms"].append((time.monotonic() - t_step) * 1e3)
        if env._check_success():
            stats["success"] = True
            break
    stats["tracking_error_rad"] = driver.tracking_error()
    stats["torque_saturated_substeps"] = driver.saturated_substeps
    if ports:
        ports.send_task(dgv_ipc.TASK_STOP, task_id, "")
        ports.drain_diagnostics()
        d = ports.last_diagnostics or {}
        after = d.get("safety", [0] * 8)
        stats["safety_interventions"] = int(sum(after) - sum(safety_before))
        stats["safety_by_reason"] = {name: int(a - b) for name, a, b in zip(SAFETY_REASONS, after, safety_before) if a != b}
        stats["brakes_replaced_by_hold"] = int(d.get("brakes_replaced", 0) - brakes_before)
        lat = sorted(ports.wake_latencies)
        comp = sorted(ports.computes)
        def pct(xs, p):
            return float(xs[int(round((len(xs) - 1) * p))]) if xs else float("nan")
        stats["dgvd_wake_latency_us"] = dict(p50=pct(lat, 0.5), p99=pct(lat, 0.99), max=lat[-1] if lat else float("nan"))
        stats["dgvd_cycle_compute_us"] = dict(p50=pct(comp, 0.5), p99=pct(comp, 0.99))
        stats["dgvd_deadline_misses_total"] = d.get("misses")
    stats["stages_reached"] = stages
    stats["joint_travel_rad"] = float(np.abs(simenv.joint_positions(env) - q_start).sum())
    steps_ms = sorted(stats.pop("step_ms"))
    stats["sim_step_ms_p50"] = float(steps_ms[len(steps_ms) // 2]) if steps_ms else None
    env.close()
    return stats


def decision_label(q_target, gripper, commanded):
    """The training label of an expert's decision (joint target `q_target`, gripper command)
    taken at the driver's commanded point `commanded` = (position, velocity, acceleration): the
    decision chunk from the commanded position, and the gripper command. Only the position
    enters, never the velocity of whoever drives (docs/labels.md)."""
    return chunk_towards(q_target, commanded[0], PROPOSAL_HORIZON, PERIOD_S), np.asarray(gripper, dtype=float)


def trace_row(env, step, labeller, start, label, driver, gripper, stages_now, decision, joint_sequence):
    """One step on the driven path beside the expert's label (DAgger's and DART's diagnostic,
    and the record a label is reproduced from): the expert's phase and decision (joint target),
    the joint state it was taken at, each arm's executed ΔΠ step against the label's first step
    (norms, cosine), both gripper commands, the task's stages now, and (Lift) each hand's
    offset from its handle."""
    executed = driver.commanded[0] - start[0]
    labelled = np.asarray(label[0][0])
    row = dict(step=step, phase=getattr(labeller, "phase", None), gripper=[float(g) for g in gripper],
               label_gripper=[float(g) for g in label[1]], arms=[], joint_state_sequence=joint_sequence,
               decision_rad=[float(v) for v in decision],
               stages={k: bool(v) for k, v in stages_now.items()})
    for arm in range(2):
        e, lab = executed[7 * arm:7 * arm + 7], labelled[7 * arm:7 * arm + 7]
        ne, nl = float(np.linalg.norm(e)), float(np.linalg.norm(lab))
        row["arms"].append(dict(step_rad=ne, label_rad=nl, cosine=float(e @ lab / (ne * nl)) if ne * nl > 0 else None))
    if isinstance(labeller, LiftExpert):
        row["hand_to_handle_m"] = [[float(v) for v in eef_pos(env, i) - handle]
                                   for i, handle in enumerate(labeller.handles())]
    return row


def summary(r):
    lines = [f"{r['task']} ({r['layout']}), planner {r['planner']}, seed {r['seed']}: "
             f"{'SUCCESS' if r['success'] else 'failure'} after {r['steps']} steps (robosuite _check_success)"]
    if r.get("stages_reached"):
        lines.append("  stages reached: " + ", ".join(f"{k} {'yes' if v else 'no'}" for k, v in r["stages_reached"].items()))
    if r["perturbation_m"] is not None:
        lines.append(f"  perturbation: target displaced {r['perturbation_m'] * 100:.1f} cm mid-episode")
    if r.get("obstacle"):
        lines.append(f"  obstacle: {r['obstacle']['events'] or 'not reached'}")
    if r.get("tracking_error_rad"):
        t = r["tracking_error_rad"]
        lines.append(f"  driver tracking error (measured − commanded): p50 {t['p50'] * 1e3:.2f} mrad, "
                     f"p99 {t['p99'] * 1e3:.2f} mrad, max {t['max'] * 1e3:.2f} mrad; "
                     f"torque-saturated substeps {r.get('torque_saturated_substeps', 0)}")
    if "dgvd_wake_latency_us" in r:
        w, c = r["dgvd_wake_latency_us"], r["dgvd_cycle_compute_us"]
        lines.append(f"  dgvd cycle: wake-up latency p50 {w['p50']:.0f} us, p99 {w['p99']:.0f} us, "
                     f"max {w['max']:.0f} us; "
                     f"compute p50 {c['p50']:.0f} us, p99 {c['p99']:.0f} us; "
                     f"deadline misses {r['dgvd_deadline_misses_total']}")
        lines.append(f"  safety interventions: {r['safety_interventions']} {r.get('safety_by_reason') or ''} "
                     f"(brakes replaced by a hold: {r.get('brakes_replaced_by_hold', 0)}); "
                     f"missed increments: {r['missed_increments']}; "
                     f"statuses {r['statuses'] or '(expert drove)'}")
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--planner", choices=["dgvd", "expert"], default="dgvd",
                   help="who plans: dgvd (its model) or the scripted expert (its proposals, executed by dgvd)")
    p.add_argument("--task", choices=simenv.TASKS, default="TwoArmLift")
    p.add_argument("--layout", choices=simenv.LAYOUTS, default="opposed")
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-steps", type=int, help="control steps per episode (default: the task's, "
                   + ", ".join(f"{t} {n}" for t, n in simenv.DEFAULT_MAX_STEPS.items()) + ")")
    p.add_argument("--perturb", action="store_true", help="displace the target 5–15 cm mid-episode")
    p.add_argument("--obstacle", action="store_true",
                   help="an obstacle appears on the table beside the target mid-episode and is taken away later")
    p.add_argument("--noise-m", type=float, default=0.005, help="perception position noise (m)")
    p.add_argument("--namespace", default="dgv")
    p.add_argument("--no-ipc", action="store_true",
                   help="expert only, without dgvd (its chunks executed directly, no safety filter): "
                        "for developing an expert")
    p.add_argument("--increment-timeout-s", type=float, default=0.5)
    p.add_argument("--label-with-expert", action="store_true",
                   help="DAgger: publish a shadow expert's action as applied_actions (the training label)")
    p.add_argument("--mix", type=float, default=0.0, help="with --label-with-expert: fraction of steps the expert executes")
    p.add_argument("--json", help="append one JSON line per episode to this file")
    p.add_argument("--summary", action="store_true", help="print a readable summary per episode instead of JSON")
    args = p.parse_args()
    args.max_steps = args.max_steps or simenv.DEFAULT_MAX_STEPS[args.task]
    if args.planner == "dgvd" and args.no_ipc:
        p.error("--planner dgvd needs shared memory")
    ports = None if args.no_ipc else Ports(args.namespace)
    results = []
    for e in range(args.episodes):
        r = run_episode(args, ports, e, args.seed + e)
        results.append(r)
        print(summary(r) if args.summary else json.dumps(r), flush=True)
        if args.json:
            with open(args.json, "a") as f:
                f.write(json.dumps(r) + "\n")
    wins = sum(r["success"] for r in results)
    print(f"{args.planner} on {args.task}/{args.layout}: {wins}/{len(results)} successful", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
