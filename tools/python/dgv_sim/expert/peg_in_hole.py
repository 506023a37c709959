"""The TwoArmPegInHole expert."""
import numpy as np

from .. import env as simenv
from .ik import eef_mat, eef_pos, ik_step, inside_joint_limits, joint_ranges, rotation_about, rotation_between, solve_ik


class PegInHoleExpert:
    """TwoArmPegInHole: the peg is fixed to arm 0's hand, the plate with the hole to arm 1's.
    Arm 1 turns the plate to face arm 0 and presents it between the arms; arm 0 turns the peg
    (which hangs down at the start) to point through the hole. Both first move in joint space
    to a presentation pose solved once per episode (the peg's 90° turn is too far for
    step-wise IK, which runs arm 0's wrist into its joint limit), then arm 0 lines the peg up
    in front of the plate on the hole's live axis and pushes it in until robosuite's check
    holds. A peg that drifts off the hole's line while pushing is backed out and lined up
    again."""

    PRESENT_OFFSET_M = 0.2  # the hole's centre this far from the hands' midpoint, towards arm 1
    PRESENT_RAISE_M = 0.0  # and this much higher
    STANDOFF_M = 0.05  # peg tip this far in front of the plate before pushing
    INSERT_T_M = 0.07  # pushed until the hole's centre is this far ahead of the peg's centre
    PEG_ROLLS_RAD = (0.0, np.pi, np.pi / 2, -np.pi / 2)  # turns of the peg about its axis, tried in order
    PRESENT_LEAD_RAD = 0.15  # joint-space target lead of the leading joint while presenting
    PRESENT_RAMP_STEPS = 10
    ALIGN_TOLERANCE_M = 0.006
    OFF_LINE_M = 0.02  # while pushing: back out beyond this distance of the hole's centre
    # Starting points for the presentation pose's IK (arm joints 2, 4, 6; joints 3 and 5 at
    # 0, joints 1 and 7 from the arm's current configuration).
    IK_STARTS = [(a, b, c) for a in (-0.5, 0.0, 0.5, 1.0) for b in (-1.2, -1.8, -2.4) for c in (0.3, 1.0, 1.8)]

    def __init__(self, env):
        self.env = env
        self.reset()

    def _peg(self):
        """The peg's centre and axis."""
        pos, mat = simenv.peg_frame(self.env)
        return pos, mat[:, 2]

    def _hole(self):
        """The hole's centre and the plate's normal."""
        pos, mat = simenv.plate_frame(self.env)
        return pos, mat[:, 2]

    def reset(self):
        env = self.env
        self.phase, self.phase_steps, self.retries = "present", 0, 0
        sites = [eef_pos(env, 0), eef_pos(env, 1)]
        mats = [eef_mat(env, 0), eef_mat(env, 1)]
        # Rigid offsets of the peg and the hole in their hands' eef frames.
        peg_pos, peg_axis = self._peg()
        hole_pos, hole_normal = self._hole()
        self.peg_offset = mats[0].T @ (peg_pos - sites[0])
        self.hole_offset = mats[1].T @ (hole_pos - sites[1])
        self.half_length = float(env.peg.size[1])
        across = sites[1] - sites[0]
        across[2] = 0.0
        self.towards_arm1 = across / np.linalg.norm(across)
        # The plate faces arm 0 (its normal along the line between the hands, the sign that
        # needs the smaller turn); the peg points at arm 1.
        normal_goal = self.towards_arm1 if hole_normal @ self.towards_arm1 >= 0 else -self.towards_arm1
        self.mat_goal = [rotation_between(peg_axis, self.towards_arm1) @ mats[0],
                         rotation_between(hole_normal, normal_goal) @ mats[1]]
        self.hole_goal = (0.5 * (sites[0] + sites[1]) + self.PRESENT_OFFSET_M * self.towards_arm1
                          + np.array([0.0, 0.0, self.PRESENT_RAISE_M]))
        peg_goal = self.hole_goal - (self.half_length + self.STANDOFF_M) * self.towards_arm1
        q = simenv.joint_positions(env)
        self.q_present = q.copy()
        self.q_present[7:], _ = self._present_solution(1, self.hole_goal - self.mat_goal[1] @ self.hole_offset,
                                                       self.mat_goal[1], q[7:])
        # The peg is a cylinder: turned about its own axis it enters the hole the same way. The
        # smallest turn comes first; another roll only where that one has no solution.
        smallest = self.mat_goal[0]
        for roll in self.PEG_ROLLS_RAD:
            mat_goal = rotation_about(self.towards_arm1, roll) @ smallest
            q_arm0, reached = self._present_solution(0, peg_goal - mat_goal @ self.peg_offset, mat_goal, q[:7])
            if reached or roll == 0.0:
                self.q_present[:7], self.mat_goal[0] = q_arm0, mat_goal
            if reached:
                break

    def _present_solution(self, robot_index, site_goal, mat_goal, own):
        """Arm `robot_index`'s joint positions that put its eef at the pose, from several IK
        starts: the reached one nearest `own` and away from the joint limits (else the closest
        miss), and whether it was reached."""
        starts = [own] + [np.array([own[0], a, 0.0, b, 0.0, c, own[6]]) for a, b, c in self.IK_STARTS]
        solutions = [solve_ik(self.env, robot_index, site_goal, mat_goal, s) for s in starts]
        reached = [r for r in solutions if r[1] < 0.003 and r[2] < 0.02]
        if reached:
            best = min(reached, key=lambda r: np.abs(r[0] - own).sum() + 2.0 * self._limit_penalty(robot_index, r[0]))
            return best[0], True
        return min(solutions, key=lambda r: r[1] + 0.1 * r[2])[0], False

    def _limit_penalty(self, robot_index, q):
        """How far `q` reaches into the 0.3 rad next to each joint limit (rad, summed)."""
        lo, hi = joint_ranges(self.env, [self.env.robots[robot_index]])
        return float(np.sum(np.maximum(0.0, 0.3 - (q - lo)) + np.maximum(0.0, 0.3 - (hi - q))))

    def _set(self, phase):
        self.phase, self.phase_steps = phase, 0

    def act(self):
        env = self.env
        q = simenv.joint_positions(env)
        self.phase_steps += 1
        hole_pos, hole_normal = self._hole()
        peg_pos, peg_axis = self._peg()
        # The hole's live axis, oriented from arm 0's side to arm 1's.
        axis = hole_normal if hole_normal @ self.towards_arm1 >= 0 else -hole_normal
        if self.phase == "present":
            # One straight joint-space move: every joint's target the same fraction of its way
            # ahead, the leading one PRESENT_LEAD_RAD (the chunk's kp-150 response then moves
            # it at about 1.5 rad/s; a 0.08-rad lead crawls at 0.5 rad/s and a 3-rad wrist turn
            # does not finish in the phase's 100 steps).
            # The lead ramps up over PRESENT_RAMP_STEPS: a full lead from rest asks joint 7, which
            # carries the peg, for more torque than it has (the tracking error's worst steps).
            error = self.q_present - q
            lead = self.PRESENT_LEAD_RAD * min(1.0, self.phase_steps / self.PRESENT_RAMP_STEPS)
            q_target = q + error * min(1.0, lead / max(np.abs(error).max(), 1e-9))
            if np.abs(error).max() < 0.02 or self.phase_steps > 100:
                self._set("align")
            return inside_joint_limits(env, q_target), np.zeros(2)
        if self.phase == "align":
            peg_goal = hole_pos - (self.half_length + self.STANDOFF_M) * axis
        else:  # insert
            peg_goal = hole_pos - self.INSERT_T_M * axis
        site_goals = [peg_goal - self.mat_goal[0] @ self.peg_offset,
                      self.hole_goal - self.mat_goal[1] @ self.hole_offset]
        q_target = q.copy()
        for i in range(2):
            dq, _ = ik_step(env, i, site_goals[i], self.mat_goal[i])
            q_target[7 * i : 7 * i + 7] += dq
        # How far the peg's line passes from the hole's centre, and how parallel it is.
        off_line = float(np.linalg.norm(np.cross(peg_axis, hole_pos - peg_pos)))
        parallel = abs(float(peg_axis @ hole_normal))
        if self.phase == "align" and (
            (off_line < self.ALIGN_TOLERANCE_M and parallel > 0.995 and np.linalg.norm(peg_pos - peg_goal) < 0.01)
            or self.phase_steps > 60):
            self._set("insert")
        elif self.phase == "insert" and off_line > self.OFF_LINE_M and self.retries < 3:
            self.retries += 1
            self._set("align")
        return inside_joint_limits(env, q_target), np.zeros(2)
