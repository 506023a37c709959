"""Python mirror of the dgv wire contract (ipc/ in the Rust workspace).

One ``ctypes.Structure`` per message, with the same field names, order and iceoryx2 type
names (``dgv.v1.*``) as the Rust types, plus helpers that open services with the contract's
quality of service. ``tools/python/tests/test_layout.py`` checks every size and offset against
``dgv schema --json`` so the two cannot drift apart.

    import dgv_ipc
    node = dgv_ipc.node()
    pub = dgv_ipc.publisher(node, "dgv", dgv_ipc.JointState)
"""
import ctypes
import os
import sys
import time

CONTRACT_VERSION = 1

ARM_COUNT = 2
JOINTS_PER_ARM = 7
JOINT_COUNT = ARM_COUNT * JOINTS_PER_ARM
MAX_OBJECTS = 64
AFFORDANCE_COUNT = 8
MAX_INCREMENT_SAMPLES = 200
MAX_PROPOSAL_STEPS = 32
INSTRUCTION_CAPACITY = 256
STAGE_COUNT = 8
REJECT_REASON_COUNT = 16
SAFETY_REASON_COUNT = 8

# Quality of service of every dgv service (ipc/src/services.rs, `qos`).
MAX_PUBLISHERS = 4
MAX_SUBSCRIBERS = 16
MAX_NODES = 32
HISTORY_SIZE = 1
SUBSCRIBER_BUFFER_SIZE = 4

# Codes (ipc/src/codes.rs).
PLANNER_STATUS = {0: "hold", 1: "planning", 2: "brake", 3: "fault"}
STATUS_REASON = {
    0: "none", 1: "no_task", 2: "no_model", 3: "joint_state_missing", 4: "joint_state_stale",
    5: "joint_state_rejected", 6: "operator_hold", 7: "shutdown", 8: "priors_stale",
    9: "safety_hold", 10: "arm_invalid", 11: "proposal_missing", 12: "proposal_stale", 13: "proposal_outdated",
}
# InputFlags bits (ipc/src/codes.rs).
FLAG_PLAN_FROM_MEASURED = 1 << 5
TASK_START, TASK_STOP, TASK_HOLD, TASK_RESET = 1, 2, 3, 4
ARM_LEFT, ARM_RIGHT, ARM_BOTH = 1, 2, 3
AFFORDANCES = ["graspable", "liftable", "pushable", "hand_over", "insertable", "receptacle", "support", "obstacle"]

F64 = ctypes.c_double
U64 = ctypes.c_uint64
U32 = ctypes.c_uint32
U8 = ctypes.c_uint8


class _Message(ctypes.Structure):
    @classmethod
    def type_name(cls) -> str:
        return f"dgv.v{CONTRACT_VERSION}.{cls.__name__}"


class JointState(_Message):
    """Measured state of both arms (joint j of arm a at index a*7+j), with the trajectory
    point the driver was commanding (commanded_valid 1 per arm when it tracks one)."""

    _fields_ = [
        ("sequence", U64),
        ("timestamp_ns", U64),
        ("position_rad", F64 * JOINT_COUNT),
        ("velocity_rad_s", F64 * JOINT_COUNT),
        ("gripper_width_m", F64 * ARM_COUNT),
        ("commanded_position_rad", F64 * JOINT_COUNT),
        ("commanded_velocity_rad_s", F64 * JOINT_COUNT),
        ("commanded_acceleration_rad_s2", F64 * JOINT_COUNT),
        ("arm_valid", U8 * ARM_COUNT),
        ("commanded_valid", U8 * ARM_COUNT),
        ("reserved", U8 * 4),
    ]


class ObjectPrior(_Message):
    """One VLM object: pose [x y z qx qy qz qw], box [min xyz, max xyz] in the object frame."""

    _fields_ = [
        ("id", U32),
        ("class_id", U32),
        ("pose", F64 * 7),
        ("box_m", F64 * 6),
        ("affordance", F64 * AFFORDANCE_COUNT),
        ("alignment", F64),
        ("confidence", F64),
        ("target", U8),
        ("held_by", U8),  # 0 free, 1 + the index of the arm whose hand holds it
        ("reserved", U8 * 6),
    ]


class PerceptionPriors(_Message):
    _fields_ = [
        ("sequence", U64),
        ("timestamp_ns", U64),
        ("object_count", U32),
        ("reserved", U32),
        ("objects", ObjectPrior * MAX_OBJECTS),
    ]


class TaskCommand(_Message):
    _fields_ = [
        ("sequence", U64),
        ("timestamp_ns", U64),
        ("task_id", U64),
        ("command", U32),
        ("arms", U32),
        ("instruction_len", U32),
        ("reserved", U32),
        ("instruction", U8 * INSTRUCTION_CAPACITY),
    ]

    def set_instruction(self, text: str) -> None:
        data = text.encode("utf-8")
        if len(data) > INSTRUCTION_CAPACITY:
            raise ValueError(f"instruction is {len(data)} bytes; at most {INSTRUCTION_CAPACITY} fit")
        ctypes.memset(ctypes.addressof(self.instruction), 0, INSTRUCTION_CAPACITY)
        ctypes.memmove(ctypes.addressof(self.instruction), data, len(data))
        self.instruction_len = len(data)


class ActionIncrements(_Message):
    """Sample k is due at t0_ns + (k+1)*sample_period_ns; its position is
    start_position_rad + sum of position_increment_rad[0..=k]. The plan passes through the ΔΠ
    chunk's positions at each planning period, then brakes (ipc/src/messages.rs)."""

    _fields_ = [
        ("cycle_sequence", U64),
        ("joint_state_sequence", U64),
        ("priors_sequence", U64),
        ("task_id", U64),
        ("t0_ns", U64),
        ("sample_period_ns", U64),
        ("sample_count", U32),
        ("status", U32),
        ("reason", U32),
        ("input_flags", U32),
        ("start_position_rad", F64 * JOINT_COUNT),
        ("gripper_command", F64 * ARM_COUNT),
        ("position_increment_rad", (F64 * JOINT_COUNT) * MAX_INCREMENT_SAMPLES),
        ("velocity_rad_s", (F64 * JOINT_COUNT) * MAX_INCREMENT_SAMPLES),
    ]


class ActionProposal(_Message):
    """A ΔΠ chunk from a policy outside dgvd: step k is the change of the planned joint
    position over the k-th planning period after joint state `joint_state_sequence`, relative
    to that state's plan start (its commanded position)."""

    _fields_ = [
        ("sequence", U64),
        ("timestamp_ns", U64),
        ("joint_state_sequence", U64),
        ("source_id", U64),
        ("step_period_ns", U64),
        ("horizon", U32),
        ("reserved", U32),
        ("gripper_command", F64 * ARM_COUNT),
        ("position_increment_rad", (F64 * JOINT_COUNT) * MAX_PROPOSAL_STEPS),
    ]

    def set_steps(self, steps) -> None:
        """Writes the ΔΠ steps (an H × 14 array-like, H ≤ MAX_PROPOSAL_STEPS) and the horizon."""
        if len(steps) > MAX_PROPOSAL_STEPS:
            raise ValueError(f"{len(steps)} steps; at most {MAX_PROPOSAL_STEPS} fit")
        for k, step in enumerate(steps):
            for j in range(JOINT_COUNT):
                self.position_increment_rad[k][j] = float(step[j])
        self.horizon = len(steps)


class Diagnostics(_Message):
    _fields_ = [
        ("cycle_sequence", U64),
        ("scheduled_wakeup_ns", U64),
        ("actual_wakeup_ns", U64),
        ("cycle_compute_ns", U64),
        ("stage_compute_ns", U64 * STAGE_COUNT),
        ("deadline_misses_total", U64),
        ("skipped_periods_total", U64),
        ("stale_joint_state_total", U64),
        ("stale_priors_total", U64),
        ("joint_states_received_total", U64),
        ("priors_received_total", U64),
        ("task_commands_received_total", U64),
        ("sequence_gaps_total", U64),
        ("rejected_total", U64 * REJECT_REASON_COUNT),
        ("safety_interventions_total", U64 * SAFETY_REASON_COUNT),
        ("perturbed_node_count", U32),
        ("object_count", U32),
        ("status", U32),
        ("reason", U32),
        ("input_flags", U32),
        ("brakes_replaced_by_hold_total", U32),
    ]


MESSAGES = [JointState, ObjectPrior, PerceptionPriors, TaskCommand, ActionIncrements, ActionProposal, Diagnostics]
TOPICS = {
    "joint_state": JointState,
    "perception_priors": PerceptionPriors,
    "task_command": TaskCommand,
    "action_increments": ActionIncrements,
    "diagnostics": Diagnostics,
    "applied_actions": ActionIncrements,
    "action_proposal": ActionProposal,
}


# iceoryx2 0.10's global management segment (ipc/src/management.rs): a 16-byte node counter in
# /dev/shm that every local user may write. Truncated, it makes every later node creation wait
# for it forever.
GLOBAL_MANAGEMENT_SEGMENT_BYTES = 16


def check_global_management_segment(directory="/dev/shm", prefix="iox2_"):
    """What ``dgv_ipc::check_global_management_segment`` does before dgvd and ``dgv`` create a
    node: a damaged segment (size not 16 bytes, older than 1 s so as not to race its creator)
    this process may remove is removed; one it may not is a ``PermissionError`` naming it.
    Returns the paths removed."""
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        if not (entry.name.startswith(prefix) and entry.name.endswith(".global_mgmt")):
            continue
        try:
            st = entry.stat(follow_symlinks=False)
        except FileNotFoundError:
            continue
        if st.st_size == GLOBAL_MANAGEMENT_SEGMENT_BYTES or time.time() - st.st_mtime < 1.0:
            continue
        try:
            os.remove(entry.path)
            removed.append(entry.path)
        except FileNotFoundError:
            pass
        except PermissionError as e:
            raise PermissionError(
                f"iceoryx2's global management segment {entry.path} is {st.st_size} bytes instead of "
                f"{GLOBAL_MANAGEMENT_SEGMENT_BYTES} (owner uid {st.st_uid}), so every new iceoryx2 node would "
                f"wait for it forever; remove it as its owner or as root (rm {entry.path}) and start again") from e
    return removed


def node():
    """An iceoryx2 IPC node, created after :func:`check_global_management_segment`."""
    import iceoryx2 as iox

    for path in check_global_management_segment():
        print(f"dgv_ipc: warning: removed iceoryx2's damaged global management segment {path}", file=sys.stderr)
    return iox.NodeBuilder.new().create(iox.ServiceType.Ipc)


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC, the clock of every timestamp in the contract."""
    return time.monotonic_ns()


def _service(node, namespace: str, message_type, topic=None):
    import iceoryx2 as iox

    topic = topic or next(name for name, t in TOPICS.items() if t is message_type)
    if TOPICS[topic] is not message_type:
        raise TypeError(f"topic {topic} carries {TOPICS[topic].__name__}, not {message_type.__name__}")
    name = iox.ServiceName.new(f"{namespace}/{topic}")
    return (
        node.service_builder(name)
        .publish_subscribe(message_type)
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_NODES)
        .history_size(HISTORY_SIZE)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER_SIZE)
        .enable_safe_overflow(True)
        .open_or_create()
    )


def publisher(node, namespace: str, message_type, topic=None):
    """A publisher of ``message_type`` on ``<namespace>/<topic>`` (the type's topic unless
    given), with the contract's QoS."""
    return _service(node, namespace, message_type, topic).publisher_builder().create()


def subscriber(node, namespace: str, message_type, topic=None):
    """A subscriber of ``message_type`` on ``<namespace>/<topic>``, with the contract's QoS."""
    return _service(node, namespace, message_type, topic).subscriber_builder().create()


MCAP_MAGIC = b"\x89MCAP0\r\n"


def recorded_messages(path, topics=None, warn=True):
    """`(topic, log_time_ns, data)` of each message of a recording (`dgv record`), in file
    order, optionally only of `topics`. A file that lost its end (a killed recorder) is read up
    to its last complete chunk — never a torn record — and says so on stderr."""
    import sys

    from mcap.reader import NonSeekingReader

    with open(path, "rb") as f:
        f.seek(0, 2)
        size = f.tell()
        f.seek(max(0, size - len(MCAP_MAGIC)))
        complete = size >= 2 * len(MCAP_MAGIC) and f.read() == MCAP_MAGIC
        f.seek(0)
        salvaged = 0
        try:
            for _, channel, message in NonSeekingReader(f, validate_crcs=True).iter_messages(
                    topics=topics, log_time_order=False):
                salvaged += 1
                yield channel.topic, message.log_time, message.data
        except Exception as e:  # the mcap reader's errors for a file that ends mid-record
            if complete:
                raise
            if warn:
                print(f"{path}: the recording was truncated ({size} bytes, no end): salvaged {salvaged} "
                      f"messages, up to its last complete chunk ({type(e).__name__})", file=sys.stderr)
