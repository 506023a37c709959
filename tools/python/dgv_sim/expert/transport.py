"""The TwoArmTransport expert."""
import numpy as np

from .. import env as simenv
from .ik import eef_mat, eef_pos, fingers_along, ik_step, inside_joint_limits, leaning_back, turned_about_z


class TransportExpert:
    """TwoArmTransport: arm 0 takes the lid off the start bin by its handle and puts it down on
    its table beside the bin, then lifts the hammer out of the bin by its handle and carries it
    between the tables with the handle pointing at arm 1; meanwhile arm 1 moves the trash cube
    from the target bin into the trash bin. Arm 1 then takes the other end of the handle (hand
    leaning back, like `HandoverExpert`), arm 0 lets go and backs off, and arm 1 lowers the
    hammer into the target bin and lets go. Every grasp is top-down with the fingers across the
    part, every target read from the live poses, so a dropped part is picked up again."""

    APPROACH_M = 0.08  # above a part before descending onto it
    CLEAR_M = 0.12  # parts are carried this far above the bins' rims
    LID_ASIDE_M = 0.38  # the lid is put down this far from the start bin, away from arm 1's table
    GRASP_OFFSET_M = 0.05  # each hand's grasp on the hammer handle, from the handle centre
    HANDOVER_HEIGHT_M = 0.25  # the handle above the table tops
    RECEIVE_LEAN_RAD = 0.75
    RELEASE_ABOVE_RIM_M = 0.03  # parts are let go this far above a bin's rim
    LOWER_INTO_BIN_M = 0.07  # the hammer handle is let go this far below the target bin's rim
    RETREAT_M = 0.12
    RETREAT_STEPS = 20
    MIN_HELD_WIDTH_M = 0.02  # the hammer handle is 0.03 m thick, the trash cube 0.04 m
    MAX_RETRIES = 3
    # A part on a bin's floor is taken with the fingertips leaning towards the arm's own base:
    # a vertical hand puts the forearm (link 5) on the bin's near wall, within dgvd's 2-cm
    # object margin; leaning moves the wrist in over the bin.
    PICK_LEAN_RAD = 0.4

    def __init__(self, env):
        self.env = env
        t, model = env.transport, env.sim.model
        self.bin_body = {name: model.body_name2id(t.objects[name].root_body)
                         for name in ("start_bin", "target_bin", "trash_bin")}
        self.lid_body = model.body_name2id(t.lid.root_body)
        self.handle_geom = model.geom_name2id("payload_handle")
        self.head_geom = model.geom_name2id("payload_head")
        self.reset()

    def reset(self):
        env = self.env
        self.phase = ["lid_approach", "trash_approach"]
        self.steps = [0, 0]
        self.retries = [0, 0]
        self.rest = [eef_pos(env, 0), eef_pos(env, 1)]
        self.rest_mats = [eef_mat(env, 0), eef_mat(env, 1)]
        self.mats = list(self.rest_mats)
        across = self.rest[1] - self.rest[0]
        across[2] = 0.0
        self.towards_arm1 = across / (np.linalg.norm(across) + 1e-9)
        self.hold_from = [None, None]
        self.errors = [1.0, 1.0]  # each arm's IK position error at the last step (m)
        start = self._bin("start_bin")
        self.lid_goal = start - self.LID_ASIDE_M * self._away_axis(start)
        self.carry_mat = None
        self.bases = [np.array(env.sim.data.body_xpos[env.sim.model.body_name2id(r.robot_model.root_body)])
                      for r in env.robots]

    # --- the scene, live ---
    def _bin(self, name):
        return np.array(self.env.sim.data.body_xpos[self.bin_body[name]])

    def _rim_z(self):
        return self._bin("start_bin")[2] + self.env.bin_size[2] / 2

    def _away_axis(self, start):
        """Horizontal unit vector along the start bin's table, towards the table's far half."""
        table = self.env.table_offsets[0]
        d = np.array([table[0] - start[0], 0.0, 0.0])
        return -d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-3 else np.array([-1.0, 0.0, 0.0])

    def _lid_handle(self):
        """Lid handle centre and the horizontal direction across its bar."""
        sim, t = self.env.sim, self.env.transport
        g = t.lid_handle_geom_ids[0]
        mat = np.array(sim.data.geom_xmat[g]).reshape(3, 3)
        size = sim.model.geom_size[g]
        along = mat[:, int(np.argmax(size[:2]))]
        return np.array(sim.data.geom_xpos[g]), np.array([-along[1], along[0]])

    def _trash(self):
        """Trash cube centre and a horizontal direction across two of its faces."""
        t = self.env.transport
        mat = np.array(self.env.sim.data.body_xmat[t.trash_body_id]).reshape(3, 3)
        face = mat[:2, 0] if np.linalg.norm(mat[:2, 0]) > 0.5 else mat[:2, 1]
        return np.array(t.trash_pos), face

    def _handle(self):
        """Hammer handle centre and the horizontal unit vector along it, signed towards arm 1."""
        data = self.env.sim.data
        centre = np.array(data.geom_xpos[self.handle_geom])
        u = np.array(data.geom_xpos[self.head_geom]) - centre
        u[2] = 0.0
        u /= np.linalg.norm(u) + 1e-9
        return centre, (u if u @ self.towards_arm1 > 0 else -u)

    def _handover_point(self):
        """Where arm 0 brings its grasp: the handle centred between the hands' start points."""
        mid = 0.5 * (self.rest[0] + self.rest[1]) - self.GRASP_OFFSET_M * self.towards_arm1
        return np.array([mid[0], mid[1], self.env.table_offsets[0][2] + self.HANDOVER_HEIGHT_M])

    def _set(self, arm, phase):
        self.phase[arm], self.steps[arm] = phase, 0
        self.hold_from[arm] = None

    def _held(self, arm):
        return simenv.gripper_widths(self.env)[arm] >= self.MIN_HELD_WIDTH_M

    def _dropped(self, arm):
        """Whether arm `arm`, carrying, holds nothing and may try again (the try is counted)."""
        if self._held(arm) or self.retries[arm] >= self.MAX_RETRIES:
            return False
        self.retries[arm] += 1
        return True

    def _pick_mat(self, arm, part, across):
        """The hand over a part on a bin's floor: fingers across it, leaning `PICK_LEAN_RAD`
        with the fingertips towards the arm's base."""
        if not self.PICK_LEAN_RAD or part[2] > self._rim_z():
            return fingers_along(eef_mat(self.env, arm), across)
        out = (part - self.bases[arm])[:2]
        out = np.array([*(out / (np.linalg.norm(out) + 1e-9)), 0.0])
        return leaning_back(fingers_along(self.rest_mats[arm], across), out, self.PICK_LEAN_RAD)

    def _cube_across(self, arm, cube, face):
        """Of a cube's two horizontal face normals, the one across the arm's reach (the axis
        the hand leans about, so the fingers stay on two faces)."""
        out = (cube - self.bases[arm])[:2]
        return (face if abs(face @ out) < 0.7071 * np.linalg.norm(out) * np.linalg.norm(face)
                else np.array([-face[1], face[0]]))

    def _over_part(self, arm, part, across, errors, n, next_phase):
        """Approach of a part in a bin: at carrying height until over it, then down to
        `APPROACH_M` above it; `next_phase` once there."""
        env = self.env
        here, travel_z = eef_pos(env, arm), self._rim_z() + self.CLEAR_M
        self.mats[arm] = self._pick_mat(arm, part, across)
        if np.linalg.norm(here[:2] - part[:2]) < 0.03:
            goal = part + np.array([0.0, 0.0, self.APPROACH_M])
        else:
            goal = np.array([part[0], part[1], travel_z])
        return goal, self.mats[arm], 0.0, (next_phase if (errors < 0.01 and goal[2] < travel_z) or n > 120 else None)

    def _down_onto(self, arm, goal, across, errors, n, max_steps, next_phase):
        """Down onto a grasp point with the fingers open and across the part."""
        self.mats[arm] = self._pick_mat(arm, goal, across)
        return goal, self.mats[arm], 0.0, (next_phase if errors < 0.006 or n > max_steps else None)

    # --- the two arms ---
    def _arm0(self, errors):
        """Target, orientation and gripper of arm 0, and the transition its last errors allow."""
        env, p, n = self.env, self.phase[0], self.steps[0]
        up = np.array([0.0, 0.0, self.APPROACH_M])
        travel_z = self._rim_z() + self.CLEAR_M
        lid, lid_across = self._lid_handle()
        centre, u = self._handle()
        g0 = centre - self.GRASP_OFFSET_M * u
        here = eef_pos(env, 0)
        if p == "lid_approach":
            self.mats[0] = fingers_along(eef_mat(env, 0), lid_across)
            return lid + up, self.mats[0], 0.0, ("lid_descend" if errors < 0.01 or n > 80 else None)
        if p == "lid_descend":
            return self._down_onto(0, lid - np.array([0, 0, 0.005]), lid_across, errors, n, 40, "lid_grasp")
        if p == "lid_grasp":
            return here, self.mats[0], 1.0, ("lid_lift" if n > 8 else None)
        if p in ("lid_lift", "lid_aside"):
            if self._dropped(0):
                return here, self.mats[0], 0.0, "lid_approach"
            if p == "lid_lift":
                goal = np.array([here[0], here[1], travel_z]) if self.hold_from[0] is None else self.hold_from[0]
                self.hold_from[0] = goal
                return goal, self.mats[0], 1.0, ("lid_aside" if abs(here[2] - travel_z) < 0.015 or n > 60 else None)
            goal = np.array([self.lid_goal[0], self.lid_goal[1], travel_z - 0.06])
            return goal, self.mats[0], 1.0, ("lid_release" if errors < 0.015 or n > 80 else None)
        if p == "lid_release":
            return here, self.mats[0], 0.0, ("hammer_approach" if n > 8 else None)
        across = np.array([-u[1], u[0]])
        if p == "hammer_approach":
            return self._over_part(0, g0, across, errors, n, "hammer_descend")
        if p == "hammer_descend":
            return self._down_onto(0, g0, across, errors, n, 50, "hammer_grasp")
        if p == "hammer_grasp":
            if n > 8:
                self.carry_mat = turned_about_z(self.mats[0], u, self.towards_arm1)
            return here, self.mats[0], 1.0, ("hammer_lift" if n > 8 else None)
        if p in ("hammer_lift", "carry", "present"):
            if self._dropped(0):
                return here, self.mats[0], 0.0, "hammer_approach"
            if p == "hammer_lift":
                return (np.array([g0[0], g0[1], travel_z]), self.mats[0], 1.0,
                        "carry" if abs(here[2] - travel_z) < 0.015 or n > 60 else None)
            goal = self._handover_point()
            nxt = "present" if p == "carry" and (errors < 0.012 or n > 120) else None
            if p == "present" and self.phase[1] == "hand_off":
                nxt = "release"
            return goal, self.carry_mat, 1.0, nxt
        if p == "release":
            return here, self.carry_mat, 0.0, ("retreat" if n > 8 else None)
        # retreat: up and back towards arm 0's start
        if self.hold_from[0] is None:
            self.hold_from[0] = here
        k = min(1.0, n / self.RETREAT_STEPS)
        goal = self.hold_from[0] + k * (-self.RETREAT_M * self.towards_arm1 + np.array([0, 0, 0.06]))
        return goal, self.carry_mat, 0.0, None

    def _arm1(self, errors):
        env, p, n = self.env, self.phase[1], self.steps[1]
        up = np.array([0.0, 0.0, self.APPROACH_M])
        travel_z = self._rim_z() + self.CLEAR_M
        here = eef_pos(env, 1)
        trash, trash_across = self._trash()
        trash_across = self._cube_across(1, trash, trash_across)
        centre, u = self._handle()
        g1 = centre + self.GRASP_OFFSET_M * u
        if p == "trash_approach":
            return self._over_part(1, trash, trash_across, errors, n, "trash_descend")
        if p == "trash_descend":
            return self._down_onto(1, trash, trash_across, errors, n, 50, "trash_grasp")
        if p == "trash_grasp":
            return here, self.mats[1], 1.0, ("trash_lift" if n > 8 else None)
        if p in ("trash_lift", "trash_over_bin"):
            if self._dropped(1):
                return here, self.mats[1], 0.0, "trash_approach"
            if p == "trash_lift":
                return (np.array([here[0], here[1], travel_z]), self.mats[1], 1.0,
                        "trash_over_bin" if abs(here[2] - travel_z) < 0.015 or n > 60 else None)
            b = self._bin("trash_bin")
            goal = np.array([b[0], b[1], self._rim_z() + self.RELEASE_ABOVE_RIM_M + 0.04])
            return goal, self.mats[1], 1.0, ("trash_release" if errors < 0.015 or n > 100 else None)
        if p == "trash_release":
            return here, self.mats[1], 0.0, ("wait" if n > 8 else None)
        if p == "wait":
            # Above its own table's edge, out of arm 0's way, until the hammer is presented.
            goal = np.array([self.rest[1][0], self.rest[1][1], travel_z])
            return goal, self.rest_mats[1], 0.0, ("receive_approach" if self.phase[0] == "present" else None)
        across = np.array([-u[1], u[0]])
        if p in ("receive_approach", "receive"):
            self.mats[1] = leaning_back(fingers_along(self.rest_mats[1], across), self.towards_arm1, self.RECEIVE_LEAN_RAD)
            if p == "receive_approach":
                return g1 + up, self.mats[1], 0.0, ("receive" if errors < 0.01 or n > 80 else None)
            return g1 - np.array([0, 0, 0.004]), self.mats[1], 0.0, ("take" if errors < 0.006 or n > 40 else None)
        if p == "take":
            if n > 12 and not self._held(1):
                return here, self.mats[1], 0.0, "receive_approach"
            return here, self.mats[1], 1.0, ("hand_off" if n > 12 else None)
        if p == "hand_off":  # arm 0 lets go and backs off before arm 1 moves the hammer
            backed_off = self.phase[0] == "retreat" and self.steps[0] > self.RETREAT_STEPS
            return here, self.mats[1], 1.0, ("to_target_bin" if backed_off else None)
        b = self._bin("target_bin")
        # The hand where the handle centre comes over the bin's centre, upright again (the lean
        # was for the hand-off; carrying it leaned back to the bin next to arm 1's base runs
        # into the joint limits).
        over = b + (here - centre)
        upright = fingers_along(self.rest_mats[1], across)
        if p == "to_target_bin":
            if not self._held(1):
                return here, self.mats[1], 0.0, "done"
            goal = np.array([over[0], over[1], travel_z])
            return goal, upright, 1.0, ("lower" if errors < 0.015 or n > 120 else None)
        if p == "lower":
            goal = np.array([over[0], over[1], self._rim_z() - self.LOWER_INTO_BIN_M])
            return goal, upright, 1.0, ("drop" if errors < 0.01 or n > 60 else None)
        if p == "drop":
            return here, eef_mat(env, 1), 0.0, ("done" if n > 10 else None)
        # done: back up above the bin
        return np.array([here[0], here[1], travel_z]), eef_mat(env, 1), 0.0, None

    def act(self):
        env = self.env
        q = simenv.joint_positions(env)
        q_target = q.copy()
        grip = np.zeros(2)
        for arm, plan in ((0, self._arm0), (1, self._arm1)):
            self.steps[arm] += 1
            target, mat, grip[arm], nxt = plan(self.errors[arm])
            dq, self.errors[arm] = ik_step(env, arm, target, mat)
            q_target[7 * arm : 7 * arm + 7] += dq
            if nxt is not None:
                self._set(arm, nxt)
                self.errors[arm] = 1.0
        return inside_joint_limits(env, q_target), grip
