"""The paper's perturbations: the target displaced 5–15 cm mid-episode through its free
joint (zero velocity, re-forwarded), before the arms have grasped it."""
import numpy as np

# The free object on the table each task's target displacement moves.
_TARGETS = {"TwoArmLift": lambda env: env.pot, "TwoArmHandover": lambda env: env.hammer}
# Tasks with a target displacement.
PERTURBED_TASKS = tuple(_TARGETS)
# Horizontal distance (m) an appearing obstacle keeps from the target, and a displaced target
# from a standing obstacle.
OBSTACLE_TARGET_CLEARANCE_M = 0.2


def target_joint(env, task):
    """The free joint of `task`'s target object."""
    if task in _TARGETS:
        return _TARGETS[task](env).joints[0]
    raise ValueError(f"--perturb: no perturbation defined for {task} (target displacement needs a free object: "
                     "TwoArmLift's pot, TwoArmHandover's hammer; TwoArmPegInHole's peg and plate are fixed to the hands)")


TABLE_MARGIN_M = 0.04


def table_half_extent(env):
    """Half the usable table top (x, y): TwoArmHandover's real table is narrower than its
    `table_full_size`."""
    size = getattr(env, "table_true_size", None) or env.table_full_size
    return np.array(size[:2]) / 2 - TABLE_MARGIN_M


def displace_target(env, task, rng, min_m=0.05, max_m=0.15, keep_clear_of=None,
                    clearance_m=OBSTACLE_TARGET_CLEARANCE_M):
    """Moves the task target horizontally by a random 5–15 cm in a direction that keeps it on
    the table, off the arms (it never lands on a hand) and, given `keep_clear_of`, an
    obstacle's xy at least `clearance_m` from it; returns the displacement (zero when no draw
    in 256 finds such a place)."""
    joint = target_joint(env, task)
    start = np.array(env.sim.data.get_joint_qpos(joint))
    distance = rng.uniform(min_m, max_m)
    centre, half = np.array(env.table_offset[:2]), table_half_extent(env)
    for attempt in range(256):
        if attempt >= 64:  # the shrinking distance found no room: fresh distances
            distance = rng.uniform(min_m, max_m)
        angle = rng.uniform(0, 2 * np.pi)
        delta = np.array([distance * np.cos(angle), distance * np.sin(angle), 0.0])
        moved = start[:2] + delta[:2]
        clear = keep_clear_of is None or np.linalg.norm(moved - np.asarray(keep_clear_of)[:2]) >= clearance_m
        # A target put down inside a hand is not a displacement a person makes: the contact
        # impulse knocks the arm off its trajectory (up to 23 mrad of tracking error).
        if (np.all(np.abs(moved - centre) <= half) and clear and _rests_on_table(env, joint, start, delta, centre, half)
                and not _lands_on_robot(env, joint, start, delta)):
            break
        distance = max(min_m, 0.9 * distance)
    else:
        delta = np.zeros(3)  # nowhere to put it: not displaced (the episode reports 0 m)
    _place(env, joint, start, delta)
    return delta


def _place(env, joint, start, delta):
    qpos = start.copy()
    qpos[:3] += delta
    env.sim.data.set_joint_qpos(joint, qpos)
    env.sim.data.set_joint_qvel(joint, np.zeros(6))
    env.sim.forward()


def _rests_on_table(env, joint, start, delta, centre, half):
    """Whether every part of the target moved by `delta` has its centre over the table: a
    long target (a hammer) moved near an edge by its centre alone hangs over it and falls
    off. The target is put back either way."""
    model, data = env.sim.model._model, env.sim.data._data
    root = model.body_rootid[model.jnt_bodyid[model.joint(env.sim.model.joint_name2id(joint)).id]]
    _place(env, joint, start, delta)
    parts = [g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] == root]
    on_table = all(np.all(np.abs(data.geom_xpos[g][:2] - centre) <= half) for g in parts)
    _place(env, joint, start, np.zeros(3))
    return on_table


def _lands_on_robot(env, joint, start, delta):
    """Whether the target moved by `delta` from `start` touches anything but the table and
    the floor (an arm, a gripper); the target is put back either way."""
    model, data = env.sim.model._model, env.sim.data._data
    body = model.jnt_bodyid[model.joint(env.sim.model.joint_name2id(joint)).id]
    root = model.body_rootid[body]
    _place(env, joint, start, delta)
    touching = False
    for c in data.contact[: data.ncon]:
        roots = {model.body_rootid[model.geom_bodyid[c.geom1]], model.body_rootid[model.geom_bodyid[c.geom2]]}
        if root in roots:
            other = (roots - {root}).pop() if len(roots) > 1 else root
            name = model.body(other).name
            if other != 0 and "table" not in name:
                touching = True
                break
    _place(env, joint, start, np.zeros(3))
    return touching


class ObstacleEvents:
    """The paper's appearing and disappearing obstacle: a box put upright on the table at a
    random step (10–30), beside the target rather than on it, and taken away again 40–80 steps
    later. It is placed where the table leaves room: at least `TARGET_CLEARANCE_M` (horizontally)
    from the target's centre and `HAND_CLEARANCE_M` from each hand, inside the usable table
    top; if no such place is found in 200 draws it does not appear (reported)."""

    TARGET_CLEARANCE_M = OBSTACLE_TARGET_CLEARANCE_M
    HAND_CLEARANCE_M = 0.15

    def __init__(self, env, task, rng):
        from . import env as simenv

        if task not in simenv.OBSTACLE_TASKS:
            raise ValueError(f"--obstacle: {task} has no table to put one on (allowed: {', '.join(simenv.OBSTACLE_TASKS)})")
        self.env, self.task, self.rng = env, task, rng
        self.appear_step = int(rng.integers(10, 31))
        self.vanish_step = self.appear_step + int(rng.integers(40, 81))
        self.position = None
        self.appeared = False

    def place(self):
        """Where the obstacle's centre goes now, or None when the table has no room."""
        from . import env as simenv
        from .expert import eef_pos

        env = self.env
        target = np.array(env.sim.data.get_joint_qpos(target_joint(env, self.task))[:2])
        hands = [eef_pos(env, i)[:2] for i in range(2)]
        centre, half = np.array(env.table_offset[:2]), table_half_extent(env) - np.array(simenv.OBSTACLE_HALF_M[:2])
        top = env.sim.data.site_xpos[env.table_top_id][2]
        for _ in range(200):
            xy = centre + self.rng.uniform(-half, half)
            if np.linalg.norm(xy - target) < self.TARGET_CLEARANCE_M:
                continue
            if min(np.linalg.norm(xy - h) for h in hands) < self.HAND_CLEARANCE_M:
                continue
            return np.array([xy[0], xy[1], top + simenv.OBSTACLE_HALF_M[2] + 0.001])
        return None

    def step(self, step):
        """Applies this step's event: returns "appeared", "vanished", "no room" or None."""
        from . import env as simenv

        if step == self.appear_step:
            self.position = self.place()
            if self.position is None:
                return "no room"
            simenv.set_obstacle_pose(self.env, self.position)
            self.appeared = True
            return "appeared"
        if step == self.vanish_step and self.appeared:
            simenv.park_obstacle(self.env)
            return "vanished"
        return None
