"""Scripted experts with privileged simulator state. They output what dgvd outputs — joint
targets (from damped least-squares IK on MuJoCo's site Jacobians) and gripper commands — and
they read object poses live, so they react to perturbations and re-grasp after a miss."""
import mujoco
import numpy as np

from . import env as simenv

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


class HandoverExpert:
    """TwoArmHandover: arm 0 picks the hammer up by the handle, at the end nearer to itself,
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

    def handle_frame(self):
        """Handle centre, the unit vector along the handle and its horizontal part (unit),
        both signed to point from arm 0's end of the handle to arm 1's, and whether the head
        is at arm 1's end."""
        centre = np.array(self.env._handle_xpos)
        head = np.array(self.env.sim.data.geom_xpos[self.head_geom])
        axis = head - centre
        axis /= np.linalg.norm(axis) + 1e-9
        u = np.array([axis[0], axis[1], 0.0])
        u /= np.linalg.norm(u) + 1e-9
        sign = 1.0 if u @ self.towards_arm1 > 0 else -1.0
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
        elif p == "take" and self.phase_steps > 14:
            # Fingers that closed well below the handle's width caught an edge or nothing:
            # open and take it again rather than let arm 0 drop the hammer.
            missed = not self.holds(1)
            self._set("carry" if missed and self.regrasps < 3 else "release")
            self.regrasps += int(missed)
        elif p == "release" and self.phase_steps > 8:
            self._set("retreat")
            self.retreat_from = None
        return inside_joint_limits(env, q_target), np.array(grip)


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
