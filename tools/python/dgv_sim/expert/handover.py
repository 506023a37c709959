"""The TwoArmHandover expert."""
import numpy as np

from .. import env as simenv
from .ik import eef_mat, eef_pos, fingers_along, ik_step, inside_joint_limits, leaning_back, turned_about_z


class HandoverExpert:
    """TwoArmHandover: arm 0 picks the hammer up by the handle, at the half nearer its base,
    carries it to a point between the arms while turning it so the handle points at arm 1,
    arm 1 takes the other end of the handle (its hand leaning back, so the wrists stay outside
    dgvd's inter-arm margin), arm 0 lets go and backs off. Both grasps are
    top-down with the fingers across the handle; every target is read from the live hammer
    pose, so a displaced hammer is followed and a dropped one re-grasped."""

    APPROACH_HEIGHT = 0.08
    GRASP_OFFSET_M = 0.055  # each grasp's distance from the handle centre, along the handle
    # ... at most: robosuite draws handles 0.10–0.25 m long, and a finger pad needs this much
    # handle between its centre and the handle's end.
    HANDLE_END_CLEARANCE_M = 0.012
    # With the head at arm 1's end of the handle, arm 1's grasp point keeps this much handle
    # between itself and the head: its hand leans back towards the head (RECEIVE_LEAN_RAD),
    # and with 0.015 m its fingers stalled 0.071 m apart (the handle is 0.037 m thick): on the
    # head, not the handle ...
    HEAD_CLEARANCE_M = 0.035
    # ... as long as the grasp points stay this far apart (a short handle gets less).
    MIN_GRASP_SPACING_M = 0.08
    HANDOVER_HEIGHT_M = 0.22  # handle above the table top
    RETREAT_M = 0.12
    # Fingers that closed this much narrower than the handle (robosuite draws it 0.03–0.04 m
    # thick) caught an edge or nothing.
    HELD_WIDTH_SLACK_M = 0.008
    # Arm 1 takes the handle with its hand leaning back towards itself by this much (about
    # the horizontal axis across the handle): top-down grasps 0.11 m apart would put the two
    # wrists side by side, inside dgvd's inter-arm margin.
    RECEIVE_LEAN_RAD = 0.75
    # Arm 0's grasp point above the handle's centre line (m): keeps its hand 0.02 m (dgvd's
    # object margin) clear of the table it picks the hammer from.
    GRASP_HEIGHT_M = 0.006
    # A grasp point closer than NEAR_BASE_M (horizontally) to arm 0's base puts the hand
    # beside its own pedestal (0.18 m radius, 0.13 m above the table top): the hand leans its
    # fingertips towards the base, by up to NEAR_BASE_LEAN_RAD, which moves the hand body away.
    NEAR_BASE_M = 0.30
    NEAR_BASE_SPAN_M = 0.08  # the full lean this much closer
    NEAR_BASE_LEAN_RAD = 0.65
    # While arm 0 carries the hammer in, arm 1 waits this much further back (towards its own
    # side) above its grasp point, and comes in once arm 0's hand is within CARRY_SETTLED_M of
    # the handover point: arms moving in together stall at dgvd's inter-arm margin.
    CARRY_STANDOFF_M = 0.12
    CARRY_SETTLED_M = 0.03
    # Arm 0 lets go once arm 1's fingers have closed onto the handle (its width within this
    # much of the handle's thickness), and backs off once its own fingers are open within
    # OPENED_SLACK_M: both are states a policy sees, where a step count was not (a learner saw
    # the same still scene labelled "hold" and "let go").
    CLOSED_SLACK_M = 0.004
    OPENED_SLACK_M = 0.01
    TAKE_TIMEOUT_STEPS = 30
    RELEASE_TIMEOUT_STEPS = 20

    def __init__(self, env):
        self.env = env
        self.head_geom = env.sim.model.geom_name2id("hammer_head")
        self.grasp_offset_m = min(self.GRASP_OFFSET_M, env.hammer.handle_length / 2 - self.HANDLE_END_CLEARANCE_M)
        self.min_held_width_m = 2 * env.hammer.handle_radius - self.HELD_WIDTH_SLACK_M
        self.reset()

    def reset(self):
        self.phase = "approach"
        self.phase_steps = 0
        self.mats = [eef_mat(self.env, 0), eef_mat(self.env, 1)]
        self.rest_mat0, self.rest_mat1 = self.mats
        base = self.env.sim.model.body_name2id(self.env.robots[0].robot_model.root_body)
        self.base0 = np.array(self.env.sim.data.body_xpos[base])
        self.rest = [eef_pos(self.env, 0), eef_pos(self.env, 1)]
        across = self.rest[1] - self.rest[0]
        across[2] = 0.0
        self.towards_arm1 = across / (np.linalg.norm(across) + 1e-9)
        self.regrasps = 0
        self.retreat_from = None
        self.carry_mat = None
        self.near_base_shift_m = 0.0
        self.arm0_settled = False
        self.head_sign = 1.0

    def handle_frame(self):
        """Handle centre, the unit vector along the handle and its horizontal part (unit),
        both signed to point from arm 0's end of the handle to arm 1's, and whether the head
        is at arm 1's end. Arm 0's end is the handle half whose centre is nearer arm 0's base,
        decided until the grasp and then kept: the part the perception reports and a policy's
        hand geometry points arm 0 at (`dgv_core::dgv::graph::hand_geometry`)."""
        centre = np.array(self.env._handle_xpos)
        head = np.array(self.env.sim.data.geom_xpos[self.head_geom])
        axis = head - centre
        axis /= np.linalg.norm(axis) + 1e-9
        u = np.array([axis[0], axis[1], 0.0])
        u /= np.linalg.norm(u) + 1e-9
        if self.phase in ("approach", "descend", "grasp"):
            self.head_sign = 1.0 if (self.base0 - centre) @ axis < 0 else -1.0
        sign = self.head_sign
        return centre, sign * axis, sign * u, sign > 0

    def grasp_points(self):
        """Both grasp points, on the handle's axis (a carried hammer hangs tilted in arm 0's
        hand), and the handle's horizontal direction. With the head at arm 1's end, arm 1's
        moves towards the centre, away from the head (HEAD_CLEARANCE_M)."""
        centre, axis, u, head_at_arm1 = self.handle_frame()
        offset0 = offset1 = self.grasp_offset_m
        half = self.env.hammer.handle_length / 2
        if head_at_arm1:
            clear_of_head = half - self.HEAD_CLEARANCE_M
            offset1 = min(offset1, max(clear_of_head, self.MIN_GRASP_SPACING_M - offset0))
        # Arm 0's grasp point beside its own pedestal: both move along the handle, away from
        # the base, as far as arm 1's end leaves room (decided before the grasp, then kept).
        if self.phase in ("approach", "descend", "grasp"):
            g0 = centre - offset0 * axis
            from_base = (g0 - self.base0)[:2]
            distance = float(np.linalg.norm(from_base))
            outwards = float(from_base @ u[:2]) / (distance + 1e-9)
            wanted = (self.NEAR_BASE_M - distance) / max(outwards, 0.3)
            end1 = half - (self.HEAD_CLEARANCE_M if head_at_arm1 else self.HANDLE_END_CLEARANCE_M)
            room = end1 - self.MIN_GRASP_SPACING_M + offset0
            self.near_base_shift_m = float(np.clip(wanted, 0.0, max(room, 0.0))) if outwards > 0 else 0.0
        shift = self.near_base_shift_m
        if shift > 0.0:
            offset0 -= shift
            offset1 = max(offset1, self.MIN_GRASP_SPACING_M - offset0)
        return centre - offset0 * axis, centre + offset1 * axis, u

    def grasp_orientation(self, g0, across):
        """Arm 0's hand at grasp point `g0`: fingers closing along `across`, keeping the hand's
        current tilt, or leaning its fingertips towards arm 0's base when `g0` is near it
        (NEAR_BASE_M). Also sets `upright`, the same without the lean, which the hand
        carries the hammer in."""
        from_base = (g0 - self.base0)[:2]
        distance = float(np.linalg.norm(from_base))
        lean = self.NEAR_BASE_LEAN_RAD * float(np.clip((self.NEAR_BASE_M - distance) / self.NEAR_BASE_SPAN_M, 0.0, 1.0))
        if lean == 0.0:
            self.upright = fingers_along(eef_mat(self.env, 0), across)
            return self.upright
        self.upright = fingers_along(self.rest_mat0, across)
        return leaning_back(self.upright, np.array([*(from_base / distance), 0.0]), lean)

    def holds(self, arm):
        """Arm `arm`'s fingers closed on the handle (not past it) with its hand at the handle."""
        centre = np.array(self.env._handle_xpos)
        near = np.linalg.norm(eef_pos(self.env, arm) - centre) < self.env.hammer.handle_length / 2 + 0.03
        return near and simenv.gripper_widths(self.env)[arm] >= self.min_held_width_m

    def closed_on_handle(self, arm):
        """Arm `arm`'s fingers have closed as far as the handle lets them (or past it)."""
        return simenv.gripper_widths(self.env)[arm] <= 2 * self.env.hammer.handle_radius + self.CLOSED_SLACK_M

    def handover_point(self):
        """Where arm 0 brings its grasp point: the handle centred between the arms."""
        table_z = self.env.sim.data.site_xpos[self.env.table_top_id][2]
        offset0 = self.grasp_offset_m - self.near_base_shift_m  # where arm 0 holds it (grasp_points)
        mid = 0.5 * (self.rest[0] + self.rest[1]) - offset0 * self.towards_arm1
        return np.array([mid[0], mid[1], table_z + self.HANDOVER_HEIGHT_M])

    def _set(self, phase):
        self.phase, self.phase_steps = phase, 0

    def act(self):
        env = self.env
        q = simenv.joint_positions(env)
        g0, g1, u = self.grasp_points()
        up = np.array([0, 0, self.APPROACH_HEIGHT])
        self.phase_steps += 1
        p = self.phase
        targets = [eef_pos(env, 0), self.rest[1]]
        grip = [0.0, 0.0]
        mats = list(self.mats)
        if p == "approach":
            targets[0] = g0 + up
        elif p == "descend":
            targets[0] = g0 + np.array([0, 0, self.GRASP_HEIGHT_M])
        elif p == "grasp":
            grip[0] = 1.0
        elif p == "carry":
            targets[0] = self.handover_point()
            targets[1] = g1 + up
            if not self.arm0_settled:
                targets[1] = targets[1] + self.CARRY_STANDOFF_M * self.towards_arm1
            mats[0] = self.carry_mat
            grip[0] = 1.0
        elif p == "receive":
            targets[0] = self.handover_point()
            targets[1] = g1 + np.array([0, 0, -0.006])
            mats[0] = self.carry_mat
            grip[0] = 1.0
        elif p == "take":
            targets = [self.handover_point(), eef_pos(env, 1)]
            mats[0] = self.carry_mat
            grip = [1.0, 1.0]
        elif p == "release":
            targets = [eef_pos(env, 0), eef_pos(env, 1)]
            mats[0] = self.carry_mat
            grip = [0.0, 1.0]
        else:  # retreat: arm 0 up and back, arm 1 lifts a little
            if self.retreat_from is None:
                self.retreat_from = [eef_pos(env, 0), eef_pos(env, 1)]
            k = min(1.0, self.phase_steps / 20)
            back = -self.RETREAT_M * self.towards_arm1
            targets = [self.retreat_from[0] + k * (back + np.array([0, 0, 0.06])),
                       self.retreat_from[1] + k * np.array([0, 0, 0.05])]
            mats[0] = self.carry_mat
            grip = [0.0, 1.0]
        across = np.array([-u[1], u[0]])
        if p in ("approach", "descend"):
            self.mats[0] = mats[0] = self.grasp_orientation(g0, across)
        if p in ("carry", "receive"):
            self.mats[1] = mats[1] = leaning_back(fingers_along(self.rest_mat1, across), self.towards_arm1,
                                                  self.RECEIVE_LEAN_RAD)
        q_target = q.copy()
        errors = []
        for i in range(2):
            dq, e = ik_step(env, i, targets[i], mats[i])
            q_target[7 * i : 7 * i + 7] += dq
            errors.append(e)
        held = self.holds(0)
        settled_now = errors[0] < self.CARRY_SETTLED_M
        self.arm0_settled = p in ("carry", "receive", "take") and (self.arm0_settled or settled_now)
        if p == "approach" and (errors[0] < 0.01 or self.phase_steps > 80):
            self._set("descend")
        elif p == "descend" and (errors[0] < 0.008 or self.phase_steps > 40):
            self._set("grasp")
        elif p == "grasp" and self.phase_steps > 8:
            self._set("carry")
            self.carry_mat = turned_about_z(self.upright, u, self.towards_arm1)
        elif p in ("carry", "receive") and not held and self.regrasps < 3:
            self.regrasps += 1
            self._set("approach")
        elif p == "carry" and ((max(errors) < 0.012 and self.phase_steps > 10) or self.phase_steps > 120):
            self._set("receive")
        elif p == "receive" and (errors[1] < 0.008 or self.phase_steps > 40):
            self._set("take")
        elif p == "take" and (self.closed_on_handle(1) or self.phase_steps > self.TAKE_TIMEOUT_STEPS):
            # Fingers that closed well below the handle's width caught an edge or nothing:
            # open and take it again rather than let arm 0 drop the hammer.
            missed = not self.holds(1)
            self._set("carry" if missed and self.regrasps < 3 else "release")
            self.regrasps += int(missed)
        elif p == "release" and (simenv.gripper_widths(env)[0] >= simenv.GRIPPER_OPEN_WIDTH_M - self.OPENED_SLACK_M
                                 or self.phase_steps > self.RELEASE_TIMEOUT_STEPS):
            self._set("retreat")
            self.retreat_from = None
        return inside_joint_limits(env, q_target), np.array(grip)
