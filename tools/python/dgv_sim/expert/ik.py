"""What every scripted expert shares: damped least-squares IK on MuJoCo's site Jacobians,
the joint-limit margin its targets keep, the hand poses and the orientation helpers."""
import mujoco
import numpy as np

MAX_JOINT_STEP_RAD = 0.08  # per control step (1.6 rad/s at 20 Hz), inside Panda limits
DAMPING = 0.05
# dgvd's safety filter keeps every commanded joint this far inside its URDF range
# (`position_margin_rad` in `dgv schema --json`; test_layout.py checks this copy).
DGVD_POSITION_MARGIN_RAD = 0.01
# The experts' targets stay a further 0.01 rad inside dgvd's margin, so that tracking error
# around a target never makes the safety filter clamp the expert's own plan.
LIMIT_MARGIN_RAD = DGVD_POSITION_MARGIN_RAD + 0.01


def inside_joint_limits(env, q_target):
    """`q_target` (both arms) clipped into the joint ranges less a margin. IK alone would
    command a wrist past its range when a grasp turn asks for it; MuJoCo stops the joint there
    but a demonstration of such a target teaches a policy a command dgvd's safety filter clamps."""
    lo, hi = joint_ranges(env, env.robots)
    return np.clip(q_target, lo + LIMIT_MARGIN_RAD, hi - LIMIT_MARGIN_RAD)


def joint_ranges(env, robots):
    """Lower and upper limits (rad) of the arm joints of `robots`, in order."""
    model = env.sim.model
    ids = [model.joint_name2id(n) for r in robots for n in r.robot_joints]
    return model.jnt_range[ids, 0], model.jnt_range[ids, 1]


def pose_step(model, data, robot, target_pos, target_mat, weight_rot):
    """The damped least-squares joint step moving `robot`'s eef towards a pose, from the
    kinematics in `data` (rotation error weighted by `weight_rot`), with the position error (m)
    and the unweighted rotation error (rad)."""
    site = robot.eef_site_id["right"]
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, jacr, site)
    cols = robot._ref_joint_vel_indexes
    J = np.vstack([jacp[:, cols], weight_rot * jacr[:, cols]])
    err_pos = target_pos - data.site_xpos[site]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, (target_mat @ data.site_xmat[site].reshape(3, 3).T).flatten())
    err_rot = np.zeros(3)
    mujoco.mju_quat2Vel(err_rot, quat, 1.0)
    err = np.concatenate([err_pos, weight_rot * err_rot])
    dq = J.T @ np.linalg.solve(J @ J.T + DAMPING**2 * np.eye(6), err)
    return dq, float(np.linalg.norm(err_pos)), float(np.linalg.norm(err_rot))


def ik_step(env, robot_index, target_pos, target_mat, weight_rot=0.5):
    """Joint increments moving robot `robot_index`'s eef towards a pose."""
    dq, err_pos, _ = pose_step(env.sim.model._model, env.sim.data._data, env.robots[robot_index], target_pos,
                               target_mat, weight_rot)
    scale = max(1.0, np.abs(dq).max() / MAX_JOINT_STEP_RAD)
    return dq / scale, err_pos


def eef_pos(env, i):
    return np.array(env.sim.data.site_xpos[env.robots[i].eef_site_id["right"]])


def eef_mat(env, i):
    return np.array(env.sim.data.site_xmat[env.robots[i].eef_site_id["right"]]).reshape(3, 3)


def fingers_along(mat, direction_xy):
    """`mat` turned about world z by the smaller turn that makes the fingers, which close along
    the eef x axis, close along the horizontal `direction_xy`. The fingers are symmetric, so a
    half turn is never needed."""
    direction = direction_xy / (np.linalg.norm(direction_xy) + 1e-9)
    finger = mat[:2, 0] / (np.linalg.norm(mat[:2, 0]) + 1e-9)
    angle = np.arctan2(finger[0] * direction[1] - finger[1] * direction[0], finger @ direction)
    if angle > np.pi / 2:
        angle -= np.pi
    elif angle < -np.pi / 2:
        angle += np.pi
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ mat


def turned_about_z(mat, from_xy, to_xy):
    """`mat` turned about world z by the angle from horizontal direction `from_xy` to `to_xy`."""
    angle = np.arctan2(from_xy[0] * to_xy[1] - from_xy[1] * to_xy[0], from_xy[0] * to_xy[0] + from_xy[1] * to_xy[1])
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ mat


def leaning_back(mat, towards, angle_rad):
    """`mat` turned by `angle_rad` about the horizontal axis across `towards` (a horizontal unit
    vector), the way that points the hand's approach axis (z, wrist to fingertips) back
    against `towards`: a receiving hand leans back from the hand it takes a part from."""
    axis = np.array([-towards[1], towards[0], 0.0])
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    turns = [np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k) for a in (angle_rad, -angle_rad)]
    return max((r @ mat for r in turns), key=lambda m: -(m[:, 2] @ towards))


def rotation_between(a, b):
    """The smallest rotation taking direction `a` to direction `b`."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v, c = np.cross(a, b), float(a @ b)
    if c < -1.0 + 1e-9:  # opposite: half a turn about any axis across `a`
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def rotation_about(axis, angle_rad):
    """The rotation by `angle_rad` about direction `axis` (Rodrigues)."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * k + (1.0 - np.cos(angle_rad)) * k @ k


def solve_ik(env, robot_index, target_pos, target_mat, q_start, iterations=300):
    """Joint positions of robot `robot_index` (its 7 joints) that put its eef at a pose, by
    damped least squares on a scratch copy of the simulator state (the simulation itself is
    not touched), from `q_start` and kept inside the joint ranges; with the remaining position
    error (m) and rotation error (rad)."""
    model = env.sim.model._model
    data = mujoco.MjData(model)
    data.qpos[:] = env.sim.data.qpos
    robot = env.robots[robot_index]
    lo, hi = joint_ranges(env, [robot])
    lo, hi = lo + LIMIT_MARGIN_RAD, hi - LIMIT_MARGIN_RAD
    q = np.clip(np.array(q_start, dtype=float), lo, hi)
    for _ in range(iterations):
        data.qpos[robot._ref_joint_pos_indexes] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        dq, err_pos, err_rot = pose_step(model, data, robot, target_pos, target_mat, 1.0)
        if err_pos < 1e-4 and err_rot < 1e-3:
            break
        q = np.clip(q + dq / max(1.0, np.abs(dq).max() / 0.2), lo, hi)
    return q, err_pos, err_rot
