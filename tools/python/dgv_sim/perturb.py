"""The paper's perturbations: the target displaced 5–15 cm mid-episode through its free
joint (zero velocity, re-forwarded), before the arms have grasped it."""
import numpy as np


def target_joint(env, task):
    if task == "TwoArmLift":
        return env.pot.joints[0]
    raise ValueError(f"no perturbation defined for {task}")


def displace_target(env, task, rng, min_m=0.05, max_m=0.15):
    """Moves the task target horizontally by a random 5–15 cm; returns the displacement."""
    joint = target_joint(env, task)
    qpos = np.array(env.sim.data.get_joint_qpos(joint))
    distance = rng.uniform(min_m, max_m)
    angle = rng.uniform(0, 2 * np.pi)
    delta = np.array([distance * np.cos(angle), distance * np.sin(angle), 0.0])
    qpos[:3] += delta
    env.sim.data.set_joint_qpos(joint, qpos)
    env.sim.data.set_joint_qvel(joint, np.zeros(6))
    env.sim.forward()
    return delta
