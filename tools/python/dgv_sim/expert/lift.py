"""The TwoArmLift expert."""
import numpy as np

from .. import env as simenv
from .ik import eef_mat, eef_pos, fingers_along, ik_step, inside_joint_limits


class LiftExpert:
    """TwoArmLift: each arm takes the pot handle on its side, both lift together."""

    APPROACH_HEIGHT = 0.08
    LIFT_HEIGHT = 0.25
    # A handle moved this far (m, horizontally) while the hands descend: they go back up to
    # line up above it.
    REALIGN_M = 0.02

    def __init__(self, env):
        self.env = env
        self.reset()

    def reset(self):
        self.phase = "approach"
        self.phase_steps = 0
        self.grasp_mats = [eef_mat(self.env, 0), eef_mat(self.env, 1)]
        self.lift_base = None
        self.regrasps = 0
        self.descend_from = None

    def handles(self):
        return [np.array(self.env._handle0_xpos), np.array(self.env._handle1_xpos)]

    def grasp_orientation(self, i, handle):
        """Keep the eef's current tilt and turn it about world z so the fingers, which close
        along the eef x axis, close along the pot-centre → handle direction (across the handle
        bar). The fingers are symmetric, so the smaller of the two turns is used."""
        centre = np.array(self.env.sim.data.site_xpos[self.env.pot_center_id])
        return fingers_along(eef_mat(self.env, i), handle[:2] - centre[:2])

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
            self.descend_from = handles
        elif self.phase == "descend" and max(np.linalg.norm(h[:2] - h0[:2])
                                             for h, h0 in zip(handles, self.descend_from)) > self.REALIGN_M:
            # The pot moved under the descending hands (a displacement): going on down would
            # put a finger on its rim, so line up above the handles again.
            self._set("approach")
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
        return inside_joint_limits(env, q_target), np.array(grip)
