"""robosuite environments as dgv drives them: two Pandas, headless, 20 Hz. robosuite's
absolute JOINT_POSITION controller (kp 150) is configured, but the arms are driven by
`dgv_sim.driver.TrajectoryDriver`, which replaces its torques at every substep; the
controller's gripper part still runs the grippers."""
import numpy as np

TASKS = ("TwoArmLift", "TwoArmHandover", "TwoArmPegInHole", "TwoArmTransport")
LAYOUTS = ("opposed", "parallel")
CONTROL_FREQ = 20
KP = 150.0
DAMPING_RATIO = 1.0
GRIPPER_OPEN_WIDTH_M = 0.08


def joint_position_controller():
    """Composite controller config: both arms absolute joint targets, GRIP grippers."""
    from robosuite.controllers import load_composite_controller_config

    cfg = load_composite_controller_config(controller="BASIC", robot="Panda")
    cfg["body_parts"]["right"] = {
        "type": "JOINT_POSITION",
        "input_type": "absolute",
        "kp": KP,
        "damping_ratio": DAMPING_RATIO,
        "impedance_mode": "fixed",
        "input_max": 10,
        "input_min": -10,
        "output_max": 10,
        "output_min": -10,
        "interpolation": None,
        "ramp_ratio": 0.2,
        "qpos_limits": None,
        "kp_limits": [0, 300],
        "damping_ratio_limits": [0, 10],
        "gripper": {"type": "GRIP"},
    }
    return cfg


# The URDF stem (configs/robots/) per task: robosuite places the bases differently per task;
# TwoArmTransport's placements equal TwoArmHandover's.
URDF_STEMS = {
    "TwoArmLift": "dual_panda",
    "TwoArmHandover": "dual_panda_handover",
    "TwoArmPegInHole": "dual_panda_peg_in_hole",
    "TwoArmTransport": "dual_panda_handover",
}


# dgvd's config per task (configs/), merged over the embedded default (TwoArmLift's).
TASK_CONFIGS = {
    "TwoArmHandover": "handover.toml",
    "TwoArmPegInHole": "peg_in_hole.toml",
    "TwoArmTransport": "transport.toml",
}


def safety_config(task, configs_dir):
    """The `[safety]` keys of the task's dgvd config (`configs/<task>.toml`): the margins the
    tools' dgvd keeps for this task, the ones `dgv check-recording --config` checks."""
    import tomllib

    name = TASK_CONFIGS.get(task)
    if name is None:
        return {}
    with open(f"{configs_dir}/{name}", "rb") as f:
        return tomllib.load(f).get("safety", {})


def robot_urdf(task, layout):
    """dgvd's `robot.urdf` (relative to configs/) with the arm bases where robosuite puts them
    for this task and layout (tools/robot/make_dual_panda_urdf.py)."""
    return f"robots/{URDF_STEMS[task]}{'_parallel' if layout == 'parallel' else ''}.urdf"


# Tasks whose table leaves room for an obstacle beside the target (`make_env(obstacle=True)`).
OBSTACLE_TASKS = ("TwoArmLift", "TwoArmHandover")
# The obstacle: a box (half extents, m) parked on the floor away from the robots until it is
# put on the table (dgv_sim.perturb.ObstacleEvents).
OBSTACLE_HALF_M = (0.03, 0.03, 0.06)
OBSTACLE_PARK = (1.6, 1.6)
_OBSTACLE_ENVS = {}


def _obstacle_env_class(task):
    """`task`'s robosuite environment with one more free box, the obstacle."""
    if task in _OBSTACLE_ENVS:
        return _OBSTACLE_ENVS[task]
    from robosuite.environments.base import REGISTERED_ENVS
    from robosuite.models.objects import BoxObject

    base = REGISTERED_ENVS[task]

    def _load_model(self):
        base._load_model(self)
        self.obstacle = BoxObject(name="dgv_obstacle", size=list(OBSTACLE_HALF_M), rgba=[0.9, 0.5, 0.1, 1.0])
        self.model.merge_objects([self.obstacle])

    def _setup_references(self):
        base._setup_references(self)
        self.obstacle_body_id = self.sim.model.body_name2id(self.obstacle.root_body)

    def _reset_internal(self):
        base._reset_internal(self)
        park_obstacle(self)

    cls = type(f"{task}WithObstacle", (base,), dict(_load_model=_load_model, _setup_references=_setup_references,
                                                   _reset_internal=_reset_internal))
    _OBSTACLE_ENVS[task] = cls
    return cls


def park_obstacle(env):
    """Puts the obstacle back on the floor, out of every arm's reach."""
    set_obstacle_pose(env, [OBSTACLE_PARK[0], OBSTACLE_PARK[1], OBSTACLE_HALF_M[2]])


def set_obstacle_pose(env, position):
    qpos = np.concatenate([position, [1.0, 0.0, 0.0, 0.0]])
    env.sim.data.set_joint_qpos(env.obstacle.joints[0], qpos)
    env.sim.data.set_joint_qvel(env.obstacle.joints[0], np.zeros(6))
    env.sim.forward()


def obstacle_present(env):
    """Whether the environment has an obstacle and it stands in the workspace (not parked)."""
    if not hasattr(env, "obstacle_body_id"):
        return False
    xy = env.sim.data.body_xpos[env.obstacle_body_id][:2]
    return bool(np.linalg.norm(xy - np.array(OBSTACLE_PARK)) > 0.5)


def make_env(task="TwoArmLift", layout="opposed", seed=0, horizon=400, obstacle=False):
    """robosuite's `task` as dgv drives it; with `obstacle`, plus a box that
    `dgv_sim.perturb.ObstacleEvents` puts on the table and takes away mid-episode."""
    import robosuite as suite

    if task not in TASKS:
        raise ValueError(f"task {task!r}: allowed {', '.join(TASKS)}")
    if layout not in LAYOUTS:
        raise ValueError(f"layout {layout!r}: allowed {', '.join(LAYOUTS)}")
    if obstacle and task not in OBSTACLE_TASKS:
        raise ValueError(f"obstacle: {task} has no table to put one on (allowed: {', '.join(OBSTACLE_TASKS)})")
    kwargs = {}
    if task in ("TwoArmLift", "TwoArmHandover", "TwoArmPegInHole", "TwoArmTransport"):
        kwargs["env_configuration"] = layout
    common = dict(
        robots=["Panda", "Panda"],
        controller_configs=joint_position_controller(),
        has_renderer=False,
        has_offscreen_renderer=False,
        use_camera_obs=False,
        control_freq=CONTROL_FREQ,
        horizon=horizon,
        seed=seed,
        **kwargs,
    )
    return _obstacle_env_class(task)(**common) if obstacle else suite.make(task, **common)


def joint_positions(env):
    return np.concatenate([env.sim.data.qpos[r._ref_joint_pos_indexes] for r in env.robots])


def joint_velocities(env):
    return np.concatenate([env.sim.data.qvel[r._ref_joint_vel_indexes] for r in env.robots])


def has_grippers(env):
    """Whether the arms carry grippers (TwoArmPegInHole's do not: the peg and the plate are
    fixed to the hands)."""
    return all(r._ref_gripper_joint_pos_indexes["right"] is not None for r in env.robots)


def gripper_widths(env):
    """Finger opening per arm (m); 0 for an arm without a gripper."""
    widths = []
    for r in env.robots:
        idx = r._ref_gripper_joint_pos_indexes["right"]
        if idx is None:
            widths.append(0.0)
            continue
        q = env.sim.data.qpos[idx]
        widths.append(float(np.clip(abs(q[0] - q[1]), 0.0, GRIPPER_OPEN_WIDTH_M)))
    return np.array(widths)


def step_joint_targets(env, q_target, gripper_command):
    """One env step with 14 joint targets (rad) for robosuite's controller and 2 gripper
    commands in [0, 1] (1 = closed; ignored where the arms carry no gripper). The driver calls
    it with its own point and then overrides the arm torques."""
    if not has_grippers(env):
        return env.step(np.asarray(q_target, dtype=float))
    g = [2.0 * float(np.clip(c, 0.0, 1.0)) - 1.0 for c in gripper_command]
    action = np.concatenate([q_target[:7], [g[0]], q_target[7:], [g[1]]])
    return env.step(action)


# Control steps an episode gets unless told otherwise (20 Hz): TwoArmTransport's four parts
# (lid, trash, hammer hand-off, hammer into its bin) take the scripted expert 560–750 steps.
DEFAULT_MAX_STEPS = {"TwoArmLift": 250, "TwoArmHandover": 250, "TwoArmPegInHole": 250, "TwoArmTransport": 900}


# Stages of each task, in order, as `task_stages` reports them.
STAGES = {
    "TwoArmLift": ("arm0_grasped_handle", "arm1_grasped_handle", "both_grasped", "pot_raised_5cm"),
    "TwoArmHandover": ("arm0_grasped_hammer", "hammer_raised", "arm1_grasped_handle", "arm1_holds_alone"),
    "TwoArmPegInHole": ("peg_aligned", "peg_line_through_hole", "peg_in_hole"),
    "TwoArmTransport": ("lid_off_start_bin", "payload_out_of_start_bin", "trash_in_trash_bin", "payload_in_target_bin"),
}


def peg_frame(env):
    """TwoArmPegInHole: the peg's centre and rotation (its axis is the rotation's z)."""
    data = env.sim.data
    return np.array(data.body_xpos[env.peg_body_id]), np.array(data.body_xmat[env.peg_body_id]).reshape(3, 3)


def plate_frame(env):
    """TwoArmPegInHole: the centre of the hole and the plate's rotation (normal: z). The plate's
    four bars span x -0.06…0.28, y ±0.17, z ±0.01 in its body frame; the 10 cm hole is centred at
    x 0.11 (robosuite's own success check takes 0.1)."""
    data = env.sim.data
    mat = np.array(data.body_xmat[env.hole_body_id]).reshape(3, 3)
    return np.array(data.body_xpos[env.hole_body_id]) + mat @ np.array([0.11, 0.0, 0.0]), mat


def task_stages(env, task):
    """Which stages of the task hold now (robosuite's own grasp checks), for reporting how far
    a failed episode got. Tasks without stages give {}."""
    if task == "TwoArmLift":
        g0 = env._check_grasp(gripper=env.robots[0].gripper, object_geoms=env.pot.handle0_geoms)
        g1 = env._check_grasp(gripper=env.robots[1].gripper, object_geoms=env.pot.handle1_geoms)
        bottom = env.sim.data.site_xpos[env.pot_center_id][2] - env.pot.top_offset[2]
        table = env.sim.data.site_xpos[env.table_top_id][2]
        return dict(arm0_grasped_handle=g0, arm1_grasped_handle=g1, both_grasped=g0 and g1,
                    pot_raised_5cm=bool(bottom > table + 0.05))
    if task == "TwoArmHandover":
        arm0_any, arm1_handle, hammer_z, table_z = env._get_task_info()
        raised = bool(hammer_z - table_z > env.height_threshold)
        return dict(arm0_grasped_hammer=arm0_any, hammer_raised=raised and arm0_any,
                    arm1_grasped_handle=arm1_handle, arm1_holds_alone=arm1_handle and not arm0_any and raised)
    if task == "TwoArmTransport":
        t, sim = env.transport, env.sim
        start = np.array(sim.data.body_xpos[sim.model.body_name2id(t.objects["start_bin"].root_body)])
        lid = np.array(sim.data.body_xpos[sim.model.body_name2id(t.lid.root_body)])
        bin_top = start[2] + env.bin_size[2] / 2
        return dict(lid_off_start_bin=bool(np.linalg.norm(lid[:2] - start[:2]) > env.bin_size[0] / 2),
                    payload_out_of_start_bin=bool(t.payload_pos[2] > bin_top + 0.02),
                    trash_in_trash_bin=bool(t.trash_in_trash_bin), payload_in_target_bin=bool(t.payload_in_target_bin))
    if task == "TwoArmPegInHole":
        # robosuite's own terms (`_compute_orientation`): t along the peg from its centre to
        # the hole's, d from the hole's centre to the peg's line, cos of peg axis to hole normal.
        t, d, cos = env._compute_orientation()
        aligned = bool(cos > 0.95)
        return dict(peg_aligned=aligned, peg_line_through_hole=aligned and bool(d < 0.06),
                    peg_in_hole=bool(env._check_success()))
    return {}
