"""The paper's perturbations: the target displaced 5–15 cm mid-episode through its free
joint (zero velocity, re-forwarded), before the arms have grasped it."""
import numpy as np


# Tasks with a target displacement (a free object on the table).
PERTURBED_TASKS = ("TwoArmLift", "TwoArmHandover")


def target_joint(env, task):
    if task == "TwoArmLift":
        return env.pot.joints[0]
    if task == "TwoArmHandover":
        return env.hammer.joints[0]
    raise ValueError(f"--perturb: no perturbation defined for {task} (target displacement needs a free object: "
                     "TwoArmLift's pot, TwoArmHandover's hammer; TwoArmPegInHole's peg and plate are fixed to the hands)")


TABLE_MARGIN_M = 0.04


def table_half_extent(env):
    """Half the usable table top (x, y): TwoArmHandover's real table is narrower than its
    `table_full_size`."""
    size = getattr(env, "table_true_size", None) or env.table_full_size
    return np.array(size[:2]) / 2 - TABLE_MARGIN_M


def displace_target(env, task, rng, min_m=0.05, max_m=0.15):
    """Moves the task target horizontally by a random 5–15 cm in a direction that keeps it on
    the table; returns the displacement."""
    joint = target_joint(env, task)
    qpos = np.array(env.sim.data.get_joint_qpos(joint))
    distance = rng.uniform(min_m, max_m)
    centre, half = np.array(env.table_offset[:2]), table_half_extent(env)
    for _ in range(64):
        angle = rng.uniform(0, 2 * np.pi)
        delta = np.array([distance * np.cos(angle), distance * np.sin(angle), 0.0])
        if np.all(np.abs(qpos[:2] + delta[:2] - centre) <= half):
            break
        distance = max(min_m, 0.9 * distance)
    qpos[:3] += delta
    env.sim.data.set_joint_qpos(joint, qpos)
    env.sim.data.set_joint_qvel(joint, np.zeros(6))
    env.sim.forward()
    return delta
