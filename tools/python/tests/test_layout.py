"""The Python mirror has exactly the Rust layout: sizes, alignment, field names, offsets,
element types and array shapes, and the same constants (limits, QoS, codes, flags, dgvd's
gripper width and joint-limit margin), compared with `dgv schema --json`.

    .venv/bin/python -m unittest discover -s tools/python/tests -p 'test_*.py'
"""
import ctypes
import json
import os
import pathlib
import subprocess
import unittest

import dgv_ipc

ROOT = pathlib.Path(__file__).resolve().parents[3]
DGV = os.environ.get("DGV_BIN", str(ROOT / "target" / "release" / "dgv"))

ELEMENTS = {"u8": ctypes.c_uint8, "u32": ctypes.c_uint32, "u64": ctypes.c_uint64, "f64": ctypes.c_double}


def element_and_shape(ctype):
    shape = []
    while hasattr(ctype, "_length_"):
        shape.append(ctype._length_)
        ctype = ctype._type_
    return ctype, shape


class MirrorLayoutTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        out = subprocess.run([DGV, "schema", "--json"], check=True, capture_output=True, text=True)
        cls.schema = json.loads(out.stdout)

    def test_contract_versions_match(self):
        self.assertEqual(self.schema["contract_version"], dgv_ipc.CONTRACT_VERSION)

    def test_every_rust_type_has_a_mirror_of_identical_layout(self):
        mirrors = {m.__name__: m for m in dgv_ipc.MESSAGES}
        self.assertEqual(sorted(mirrors), sorted(t["rust_name"] for t in self.schema["types"]))
        for rust in self.schema["types"]:
            py = mirrors[rust["rust_name"]]
            with self.subTest(type=rust["rust_name"]):
                self.assertEqual(py.type_name(), rust["type_name"])
                self.assertEqual(ctypes.sizeof(py), rust["size"])
                self.assertEqual(ctypes.alignment(py), rust["align"])
                py_fields = [(name, ctype) for name, ctype in py._fields_]
                self.assertEqual([n for n, _ in py_fields], [f["name"] for f in rust["fields"]])
                for (name, ctype), f in zip(py_fields, rust["fields"]):
                    self.assertEqual(getattr(py, name).offset, f["offset"], name)
                    self.assertEqual(getattr(py, name).size, f["size"], name)
                    element, shape = element_and_shape(ctype)
                    self.assertEqual(shape, f["shape"], name)
                    expected = ELEMENTS.get(f["element"]) or mirrors[f["element"]]
                    self.assertIs(element, expected, name)

    def test_every_mirrored_constant_equals_the_schemas(self):
        c = self.schema["constants"]
        for group in ("limits", "qos"):
            for name, value in c[group].items():
                with self.subTest(constant=name):
                    self.assertEqual(getattr(dgv_ipc, name), value)
        codes = c["codes"]
        self.assertEqual(dgv_ipc.PLANNER_STATUS, {v: k for k, v in codes["planner_status"].items()})
        self.assertEqual(dgv_ipc.STATUS_REASON, {v: k for k, v in codes["status_reason"].items()})
        self.assertEqual(dgv_ipc.AFFORDANCES, sorted(codes["affordance"], key=codes["affordance"].get))
        self.assertEqual(
            (dgv_ipc.TASK_START, dgv_ipc.TASK_STOP, dgv_ipc.TASK_HOLD, dgv_ipc.TASK_RESET),
            tuple(codes["task_command"][k] for k in ("start", "stop", "hold", "reset")),
        )
        self.assertEqual((dgv_ipc.ARM_LEFT, dgv_ipc.ARM_RIGHT, dgv_ipc.ARM_BOTH),
                         (c["arms"]["left"], c["arms"]["right"], c["arms"]["both"]))
        self.assertEqual(dgv_ipc.FLAG_PLAN_FROM_MEASURED, c["input_flags"]["plan_from_measured"])
        self.assertEqual(dgv_ipc.GLOBAL_MANAGEMENT_SEGMENT_BYTES, c["management"]["global_segment_bytes"])

    def test_the_simulation_and_tools_copies_equal_the_schemas(self):
        import bridge
        from dgv_sim import env, expert

        c = self.schema["constants"]
        safety = c["codes"]["safety_reason"]
        self.assertEqual(list(bridge.SAFETY_REASONS), sorted(safety, key=safety.get))
        self.assertEqual(env.GRIPPER_OPEN_WIDTH_M, c["dgvd"]["gripper_open_width_m"])
        self.assertEqual(expert.DGVD_POSITION_MARGIN_RAD, c["dgvd"]["position_margin_rad"])
        self.assertGreaterEqual(expert.LIMIT_MARGIN_RAD, c["dgvd"]["position_margin_rad"])


if __name__ == "__main__":
    unittest.main()


class ManagementSegmentTest(unittest.TestCase):
    """dgv_ipc.check_global_management_segment, as ipc/src/management.rs tests the Rust one."""

    def test_a_truncated_segment_is_removed_once_settled_and_others_are_left_alone(self):
        import tempfile
        import time

        with tempfile.TemporaryDirectory() as d:
            damaged = os.path.join(d, "iox2_aa_node.0_10_0.global_mgmt")
            healthy = os.path.join(d, "iox2_bb_node.0_10_0.global_mgmt")
            other = os.path.join(d, "iox2_cc_123.data")
            for path, size in ((damaged, 0), (healthy, 16), (other, 0)):
                with open(path, "wb") as f:
                    f.write(b"\0" * size)
            self.assertEqual(dgv_ipc.check_global_management_segment(d), [], "just created: left alone")
            old = time.time() - 5
            for path in (damaged, healthy, other):
                os.utime(path, (old, old))
            self.assertEqual(dgv_ipc.check_global_management_segment(d), [damaged])
            self.assertFalse(os.path.exists(damaged))
            self.assertTrue(os.path.exists(healthy) and os.path.exists(other))
