"""Scripted experts with privileged simulator state. They output what dgvd outputs — joint
targets (from damped least-squares IK on MuJoCo's site Jacobians) and gripper commands — and
they read object poses live, so they react to perturbations and re-grasp after a miss."""
import mujoco
import numpy as np

from . import env as simenv

MAX_JOINT_STEP_RAD = 0.08  # per control step (1.6 rad/s at 20 Hz), inside Panda limits
DAMPING = 0.05


def ik_step(env, robot_index, target_pos, target_mat, weight_rot=0.5):
    """Joint increments moving robot `robot_index`'s eef towards a pose."""
    robot = env.robots[robot_index]
    model, data = env.sim.model._model, env.sim.data._data
    site = robot.eef_site_id["right"]
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, jacr, site)
    cols = robot._ref_joint_vel_indexes
    J = np.vstack([jacp[:, cols], weight_rot * jacr[:, cols]])
    pos = data.site_xpos[site]
    mat = data.site_xmat[site].reshape(3, 3)
    err_pos = target_pos - pos
    rot_err_mat = target_mat @ mat.T
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rot_err_mat.flatten())
    err_rot = np.zeros(3)
    mujoco.mju_quat2Vel(err_rot, quat, 1.0)
    err = np.concatenate([err_pos, weight_rot * err_rot])
    dq = J.T @ np.linalg.solve(J @ J.T + DAMPING**2 * np.eye(6), err)
    scale = max(1.0, np.abs(dq).max() / MAX_JOINT_STEP_RAD)
    return dq / scale, float(np.linalg.norm(err_pos))


def eef_pos(env, i):
    return np.array(env.sim.data.site_xpos[env.robots[i].eef_site_id["right"]])


def eef_mat(env, i):
    return np.array(env.sim.data.site_xmat[env.robots[i].eef_site_id["right"]]).reshape(3, 3)


class LiftExpert:
    """TwoArmLift: each arm takes the pot handle on its side, both lift together."""

    APPROACH_HEIGHT = 0.08
    LIFT_HEIGHT = 0.25

    def __init__(self, env):
        self.env = env
        self.reset()

    def reset(self):
        self.phase = "approach"
        self.phase_steps = 0
        self.grasp_mats = [eef_mat(self.env, 0), eef_mat(self.env, 1)]
        self.lift_base = None
        self.regrasps = 0

    def handles(self):
        return [np.array(self.env._handle0_xpos), np.array(self.env._handle1_xpos)]

    def grasp_orientation(self, i, handle):
        """Keep the eef's current tilt and turn it about world z so the fingers, which close
        along the eef x axis, close along the pot-centre → handle direction (across the handle
        bar). The fingers are symmetric, so the smaller of the two turns is used."""
        centre = np.array(self.env.sim.data.site_xpos[self.env.pot_center_id])
        radial = handle[:2] - centre[:2]
        radial /= np.linalg.norm(radial) + 1e-9
        mat = eef_mat(self.env, i)
        finger = mat[:2, 0] / (np.linalg.norm(mat[:2, 0]) + 1e-9)
        angle = np.arctan2(finger[0] * radial[1] - finger[1] * radial[0], finger @ radial)
        if angle > np.pi / 2:
            angle -= np.pi
        elif angle < -np.pi / 2:
            angle += np.pi
        c, s = np.cos(angle), np.sin(angle)
        rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        return rz @ mat

    def _set(self, phase):
        self.phase, self.phase_steps = phase, 0

    def act(self):
        env = self.env
        q = simenv.joint_positions(env)
        handles = self.handles()
        self.phase_steps += 1
        if self.phase == "approach":
            targets = [h + np.array([0, 0, self.APPROACH_HEIGHT]) for h in handles]
            grip = [0.0, 0.0]
        elif self.phase == "descend":
            targets = [h + np.array([0, 0, -0.005]) for h in handles]
            grip = [0.0, 0.0]
        elif self.phase == "grasp":
            targets = [eef_pos(env, i) for i in range(2)]
            grip = [1.0, 1.0]
        else:  # lift
            if self.lift_base is None:
                self.lift_base = [eef_pos(env, i) for i in range(2)]
            rise = min(self.LIFT_HEIGHT, 0.01 * self.phase_steps)
            targets = [b + np.array([0, 0, rise]) for b in self.lift_base]
            grip = [1.0, 1.0]
        if self.phase in ("approach", "descend"):
            self.grasp_mats = [self.grasp_orientation(i, handles[i]) for i in range(2)]
        q_target = q.copy()
        errors = []
        for i in range(2):
            dq, e = ik_step(env, i, targets[i], self.grasp_mats[i])
            q_target[7 * i : 7 * i + 7] += dq
            errors.append(e)
        # Phase transitions (privileged checks).
        if self.phase == "approach" and (max(errors) < 0.01 or self.phase_steps > 80):
            self._set("descend")
        elif self.phase == "descend" and (max(errors) < 0.008 or self.phase_steps > 40):
            self._set("grasp")
        elif self.phase == "grasp" and self.phase_steps > 8:
            self._set("lift")
            self.lift_base = None
        elif self.phase == "lift":
            slipped = any(np.linalg.norm(eef_pos(env, i) - handles[i]) > 0.06 for i in range(2))
            if slipped and self.regrasps < 3:
                self.regrasps += 1
                self._set("approach")
        return q_target, np.array(grip)
