"""The perception emulator: plays the VLM's role (paper §4.1) from privileged simulator state.
Ground-truth poses and boxes with configurable noise, dropout, latency and false detections;
affordances, target flag and alignment α derived from the task instruction."""
from collections import deque
from dataclasses import dataclass

import mujoco
import numpy as np

import dgv_ipc

from . import env as simenv

AFF = {name: i for i, name in enumerate(dgv_ipc.AFFORDANCES)}
# TwoArmTransport: the object ids of the bins' floors and walls (five per bin, bin b from
# BIN_PART_IDS + 5·b).
BIN_PART_IDS = 30
# A grasp robosuite's contact check saw this many control steps ago still counts: finger
# contacts flicker while a part is carried, and a VLM's "in the hand" does not.
HELD_GRACE_STEPS = 5
INSTRUCTIONS = {
    "TwoArmLift": "lift the pot with both arms by its handles",
    "TwoArmHandover": "hand the hammer over from one arm to the other",
    "TwoArmPegInHole": "insert the peg into the hole",
    "TwoArmTransport": "carry the payload to the target bin",
}


@dataclass
class PerceptionSettings:
    position_noise_m: float = 0.005
    dropout: float = 0.02
    latency_steps: int = 1
    false_detection_rate: float = 0.01


def _quat_xyzw(wxyz):
    w, x, y, z = wxyz
    return [x, y, z, w]


def _mat_quat_xyzw(xmat):
    import mujoco

    wxyz = np.zeros(4)
    mujoco.mju_mat2Quat(wxyz, np.asarray(xmat, dtype=np.float64).flatten())
    return _quat_xyzw(wxyz)


def bin_parts(sim, body):
    """The colliding boxes of a TwoArmTransport bin (its floor and walls): geoms of the bin's
    body or of a body directly under it."""
    model = sim.model
    return [g for g in range(model.ngeom)
            if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX and model.geom_contype[g] != 0
            and (model.geom_bodyid[g] == body or model.body_parentid[model.geom_bodyid[g]] == body)]


class PerceptionEmulator:
    def __init__(self, env, task, settings=None, seed=0):
        self.env = env
        self.task = task
        self.settings = settings or PerceptionSettings()
        self.rng = np.random.default_rng(seed)
        self.history = deque(maxlen=self.settings.latency_steps + 1)
        self.sequence = 0
        self.grasp_seen = {}  # (part, arm) → the last sequence at which the arm grasped it

    def _held_by(self, part, geoms):
        """`ObjectPrior.held_by` of a part: 1 + the arm whose fingers grasp `geoms` (robosuite's
        `_check_grasp`, with `HELD_GRACE_STEPS` of grace), the later arm when both do; 0 if free."""
        held = 0
        for arm, robot in enumerate(self.env.robots):
            if self.env._check_grasp(gripper=robot.gripper, object_geoms=geoms):
                self.grasp_seen[part, arm] = self.sequence
            if self.sequence - self.grasp_seen.get((part, arm), -HELD_GRACE_STEPS - 1) <= HELD_GRACE_STEPS:
                held = arm + 1
        return held

    def instruction(self):
        return INSTRUCTIONS[self.task]

    def _ground_truth(self):
        env, sim = self.env, self.env.sim
        objects = []
        if self.task == "TwoArmLift":
            pot_pos = np.array(sim.data.body_xpos[env.pot_body_id])
            pot_quat = _quat_xyzw(sim.data.body_xquat[env.pot_body_id])
            h = env.pot.body_half_size
            objects.append(dict(id=1, class_id=1, pos=pot_pos, quat=pot_quat, half=h, target=1, alpha=0.9,
                                aff={"liftable": 0.95, "graspable": 0.3, "support": 0.2}))
            for i, handle in enumerate([env._handle0_xpos, env._handle1_xpos]):
                objects.append(dict(id=2 + i, class_id=2, pos=np.array(handle), quat=pot_quat,
                                    half=np.array([0.045, 0.012, 0.012]),
                                    target=1, alpha=0.85, aff={"graspable": 0.95, "liftable": 0.6}))
        elif self.task == "TwoArmHandover":
            objects += self._handover(env, sim)
        elif self.task == "TwoArmPegInHole":
            # The peg (a cylinder along its body z, fixed to arm 0's hand) and the plate with the
            # hole (fixed to arm 1's hand; one box over its four bars, centred on the hole), each
            # reported as held by its hand.
            peg_pos, peg_mat = simenv.peg_frame(env)
            radius, half_length = env.peg.size
            objects.append(dict(id=2, class_id=4, pos=peg_pos,
                                quat=_mat_quat_xyzw(peg_mat), half=np.array([radius, radius, half_length]),
                                target=1, held_by=1, alpha=0.9, aff={"insertable": 0.95, "graspable": 0.2}))
            plate_pos, plate_mat = simenv.plate_frame(env)
            objects.append(dict(id=3, class_id=5, pos=plate_pos, quat=_mat_quat_xyzw(plate_mat),
                                half=np.array([0.17, 0.17, 0.01]), target=1, held_by=2, alpha=0.85,
                                aff={"receptacle": 0.9, "support": 0.3}))
        elif self.task == "TwoArmTransport":
            objects += self._transport(env, sim)
        if simenv.obstacle_present(env):
            # The appearing obstacle (dgv_sim.perturb.ObstacleEvents), where it stands now.
            objects.append(dict(id=20, class_id=20, pos=np.array(sim.data.body_xpos[env.obstacle_body_id]),
                                quat=_quat_xyzw(sim.data.body_xquat[env.obstacle_body_id]),
                                half=np.array(simenv.OBSTACLE_HALF_M), target=0, alpha=0.05,
                                aff={"obstacle": 0.95, "pushable": 0.3}))
        if not hasattr(env, "table_top_id"):
            return objects  # TwoArmPegInHole's empty arena; TwoArmTransport's two tables are above
        table_pos = np.array(sim.data.site_xpos[env.table_top_id])
        table_size = getattr(env, "table_true_size", None) or env.table_full_size
        objects.append(dict(id=10, class_id=10, pos=table_pos - np.array([0, 0, 0.025]), quat=[0, 0, 0, 1],
                            half=np.array([table_size[0] / 2, table_size[1] / 2, 0.025]), target=0, alpha=0.05,
                            aff={"support": 1.0, "obstacle": 0.3}))
        return objects

    def _handover(self, env, sim):
        """TwoArmHandover: the hammer's handle as its two halves (ids 2 and 4), each graspable,
        so that the part nearest each arm's base is the end the expert has it take, and the
        head (id 3). Every part is reported held by the
        hand whose fingers grasp the handle, the receiving arm while both do."""
        held = self._held_by("hammer", env.hammer.handle_geoms)
        g = sim.model.geom_name2id("hammer_handle")
        centre, mat = np.array(sim.data.geom_xpos[g]), np.array(sim.data.geom_xmat[g]).reshape(3, 3)
        radius, _, half_length = sim.model.geom_size[g]
        quat = _mat_quat_xyzw(mat)
        half = np.array([radius, radius, half_length / 2])
        handle = dict(target=1, alpha=0.9, held_by=held, aff={"graspable": 0.95, "hand_over": 0.9, "liftable": 0.5})
        objects = [dict(id=oid, class_id=3, pos=centre + sign * (half_length / 2) * mat[:, 2], quat=quat, half=half,
                        **handle) for oid, sign in ((2, -1.0), (4, 1.0))]
        h = sim.model.geom_name2id("hammer_head")
        head = dict(id=3, class_id=4, pos=np.array(sim.data.geom_xpos[h]), quat=_mat_quat_xyzw(sim.data.geom_xmat[h]),
                    half=np.array(sim.model.geom_size[h]), target=1, alpha=0.6, held_by=held,
                    aff={"graspable": 0.4, "hand_over": 0.5})
        objects.insert(1, head)
        return objects

    def _transport(self, env, sim):
        """TwoArmTransport: the hammer (payload) in the start bin under its lid on arm 0's table,
        the trash cube in the target bin and the trash bin on arm 1's, and the two tables. What
        a hand must reach into or grasp is a target (the bins too: a hand reaches into them).
        The hammer, the lid and the trash cube are reported held by the hand that grasps them."""
        t = env.transport
        objects = []
        hammer = dict(target=1, alpha=0.9, held_by=self._held_by("payload", t.payload),
                      aff={"graspable": 0.95, "hand_over": 0.9, "liftable": 0.5})
        for oid, geom in ((2, "payload_handle"), (3, "payload_head")):
            g = sim.model.geom_name2id(geom)
            objects.append(dict(id=oid, class_id=oid + 1, pos=np.array(sim.data.geom_xpos[g]),
                                quat=_mat_quat_xyzw(sim.data.geom_xmat[g]), half=np.array(sim.model.geom_size[g]),
                                **hammer))
        bin_half = np.array(env.bin_size) / 2  # the lid covers the bin
        lid_held = self._held_by("lid", t.lid)
        lid = sim.model.body_name2id(t.lid.root_body)
        objects.append(dict(id=4, class_id=6, pos=np.array(sim.data.body_xpos[lid]),
                            quat=_quat_xyzw(sim.data.body_xquat[lid]),
                            half=np.array([bin_half[0], bin_half[1], 0.005]), target=1, alpha=0.7, held_by=lid_held,
                            aff={"liftable": 0.8, "obstacle": 0.4}))
        handle = t.lid_handle_geom_ids[0]
        objects.append(dict(id=5, class_id=7, pos=np.array(sim.data.geom_xpos[handle]),
                            quat=_mat_quat_xyzw(sim.data.geom_xmat[handle]), half=np.array(sim.model.geom_size[handle]),
                            target=1, alpha=0.8, held_by=lid_held, aff={"graspable": 0.95, "liftable": 0.6}))
        objects.append(dict(id=6, class_id=8, pos=np.array(t.trash_pos),
                            quat=_quat_xyzw(sim.data.body_xquat[t.trash_body_id]),
                            half=np.array([0.02, 0.02, 0.02]), target=1, alpha=0.8, held_by=self._held_by("trash", t.trash),
                            aff={"graspable": 0.9, "pushable": 0.5}))
        # A bin is its floor and four walls (the colliding boxes MuJoCo has), not one solid box:
        # a hand reaches into it, and dgvd keeps the arm's other links clear of the walls only.
        for b, (name, alpha) in enumerate((("start_bin", 0.5), ("target_bin", 0.9), ("trash_bin", 0.8))):
            body = sim.model.body_name2id(t.objects[name].root_body)
            parts = bin_parts(sim, body)
            for w, g in enumerate(parts):
                objects.append(dict(id=BIN_PART_IDS + 5 * b + w, class_id=9, pos=np.array(sim.data.geom_xpos[g]),
                                    quat=_mat_quat_xyzw(sim.data.geom_xmat[g]), half=np.array(sim.model.geom_size[g]),
                                    target=1, alpha=alpha, aff={"receptacle": 0.95, "support": 0.5}))
        size = env.table_full_size
        for oid, offset in ((10, env.table_offsets[0]), (11, env.table_offsets[1])):
            objects.append(dict(id=oid, class_id=10, pos=np.array(offset) - np.array([0, 0, size[2] / 2]), quat=[0, 0, 0, 1],
                                half=np.array(size) / 2, target=0, alpha=0.05, aff={"support": 1.0, "obstacle": 0.3}))
        return objects

    def observe(self):
        """A PerceptionPriors message for this control step (observed `latency_steps` ago)."""
        s = self.settings
        now = dgv_ipc.monotonic_ns()
        detections = []
        for o in self._ground_truth():
            if self.rng.random() < s.dropout:
                continue
            pos = o["pos"] + self.rng.normal(0, s.position_noise_m, 3)
            detections.append(dict(o, pos=pos, confidence=float(np.clip(0.9 + self.rng.normal(0, 0.03), 0, 1))))
        if self.rng.random() < s.false_detection_rate:
            pos = np.array([self.rng.uniform(-0.4, 0.4), self.rng.uniform(-0.4, 0.4), 0.85])
            detections.append(dict(id=int(100 + self.rng.integers(0, 100)), class_id=99, pos=pos, quat=[0, 0, 0, 1],
                                   half=np.array([0.02, 0.02, 0.02]), target=0, alpha=0.05, aff={"obstacle": 0.5},
                                   confidence=float(self.rng.uniform(0.2, 0.5))))
        self.history.append((now, detections))
        captured_ns, seen = self.history[0]
        msg = dgv_ipc.PerceptionPriors()
        self.sequence += 1
        msg.sequence, msg.timestamp_ns = self.sequence, captured_ns
        msg.object_count = min(len(seen), dgv_ipc.MAX_OBJECTS)
        for slot, o in zip(msg.objects, seen):
            slot.id, slot.class_id = o["id"], o["class_id"]
            for k, v in enumerate(list(o["pos"]) + list(o["quat"])):
                slot.pose[k] = float(v)
            for k, v in enumerate(list(-o["half"]) + list(o["half"])):
                slot.box_m[k] = float(v)
            for name, score in o["aff"].items():
                slot.affordance[AFF[name]] = score
            slot.alignment, slot.confidence, slot.target = o["alpha"], o["confidence"], o["target"]
            slot.held_by = o.get("held_by", 0)
        return msg
