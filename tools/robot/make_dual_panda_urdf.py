#!/usr/bin/env python3
"""Writes configs/robots/dual_panda*.urdf: two Franka Panda arms from Franka's published
modified-DH kinematics (Craig) and joint limits, with capsule collision geometry per link, the
hand and a grasp frame.

Base placements are robosuite 1.5.2's layouts (read off env.sim for env_configuration
"opposed" and "parallel"): robot0 / robot1 base position and yaw. Each task has its own pair,
except that TwoArmTransport's equal TwoArmHandover's (`dgv_sim.env.robot_urdf` maps a task and
layout to its file; `tools/python/tests/test_robot_placement.py` checks every one against robosuite).
The hands carry the gripper's "fingers" capsules (two per finger, covering it over its travel;
dgvd checks them against the arm itself, the mounts and the other arm, not against objects).
TwoArmPegInHole's Pandas carry no gripper (the peg and the plate are fixed to the hands): no
finger capsules there; the hand capsule and grasp frame are kept, so the model covers the peg's root.

    python3 tools/robot/make_dual_panda_urdf.py   # rewrites every file
"""
import math
import pathlib

# a_{i-1}, d_i, alpha_{i-1} per joint (m, m, rad) — Franka documentation, modified DH.
DH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -math.pi / 2),
    (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2),
    (-0.0825, 0.384, -math.pi / 2),
    (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
]
FLANGE_D = 0.107
Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
VEL = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
ACC = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
JERK = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
EFFORT = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
# Franka hand: mounted on the flange rotated -45° about z; grasp point 0.1034 m along its z.
HAND_YAW = -math.pi / 4
GRASP_Z = 0.1034

# Collision capsules per link, in the link frame: [(start xyz, end xyz, radius)] in m, fitted
# by tools/robot/fit_capsules.py to contain the convex hulls of the Panda collision meshes
# robosuite simulates (the hand's covers the hand body; "fingers" both fingers, two capsules each,
# over their travel, in the hand frame); `fit_capsules.py --check` verifies it.
CAPSULES = {
    "link0": [((-0.0567, -0.0001, 0.0149), (-0.0000, 0.0000, 0.0514), 0.1059)],
    "link1": [((0.0008, -0.0004, -0.1402), (-0.0000, -0.0532, -0.0000), 0.0778)],
    "link2": [((-0.0000, 0.0031, 0.0539), (-0.0024, -0.1450, 0.0016), 0.0775)],
    "link3": [((-0.0000, 0.0019, -0.0819), (0.0829, 0.0426, 0.0004), 0.0708)],
    "link4": [((-0.0817, 0.0829, 0.0003), (-0.0001, -0.0000, 0.0424), 0.0710)],
    "link5": [((0.0002, 0.0103, -0.2432), (0.0000, 0.0639, 0.0028), 0.0689)],
    "link6": [((0.0236, 0.0032, 0.0040), (0.0872, 0.0091, -0.0003), 0.0768)],
    "link7": [((-0.0050, -0.0049, 0.0739), (0.0346, 0.0341, 0.0767), 0.0508)],
    "hand": [((-0.0001, -0.0758, 0.0212), (-0.0001, 0.0600, 0.0315), 0.0508)],
    "fingers": [
        ((-0.0001, 0.0607, 0.0665), (-0.0001, 0.0070, 0.0669), 0.0218),
        ((-0.0003, 0.0022, 0.0936), (-0.0003, 0.0515, 0.0937), 0.0176),
        ((0.0001, -0.0607, 0.0665), (0.0001, -0.0070, 0.0669), 0.0218),
        ((0.0003, -0.0022, 0.0936), (0.0003, -0.0515, 0.0937), 0.0176),
    ],
}

# The fixed mount robosuite stands every Panda on, in link0's (the base's) frame, as robosuite
# collides it (read off env.sim; the same for every task, layout and arm):
# `fixed_mount*_pedestal_col`, a cylinder (centre xyz, radius, half height) whose top is 3 cm
# above the base frame, and `fixed_mount*_controller_box_col`, a box (centre xyz, half
# extents) behind and below the arm. A hand folded down beside the base meets the pedestal top
# (it did, measured, in DGV Handover and Lift episodes).
MOUNT_CYLINDERS = [("pedestal", (-0.02, 0.0, -0.28), 0.18, 0.31)]
MOUNT_BOXES = [("controller_box", (-0.325, 0.0, -0.37), (0.11, 0.2, 0.265))]

LAYOUTS = {
    # file stem: {arm prefix: (x, y, z, yaw)}
    "dual_panda": {"arm0": (0.0, -0.56, 0.912, math.pi / 2), "arm1": (0.0, 0.56, 0.912, -math.pi / 2)},
    "dual_panda_parallel": {"arm0": (-0.56, -0.25, 0.912, 0.0), "arm1": (-0.56, 0.25, 0.912, 0.0)},
    "dual_panda_handover": {"arm0": (0.0, -0.81, 0.912, math.pi / 2), "arm1": (0.0, 0.81, 0.912, -math.pi / 2)},
    "dual_panda_handover_parallel": {"arm0": (-0.56, -0.6, 0.912, 0.0), "arm1": (-0.56, 0.6, 0.912, 0.0)},
    "dual_panda_peg_in_hole": {"arm0": (0.0, -0.6, 0.912, math.pi / 2), "arm1": (0.0, 0.6, 0.912, -math.pi / 2)},
    "dual_panda_peg_in_hole_parallel": {"arm0": (-0.6, -0.25, 0.912, 0.0), "arm1": (-0.6, 0.25, 0.912, 0.0)},
}

# The first two files predate the Handover layouts; their robot names stay as they were.
ROBOT_NAMES = {"dual_panda": "dual_panda_opposed", "dual_panda_parallel": "dual_panda_parallel"}


def f(x):
    return f"{x:.10g}"


def capsule_geometry(start, end, radius, name=None):
    """URDF <collision> for a capsule between two points: origin at the midpoint, z along the
    segment (urdf-rs reads <capsule radius length>)."""
    mid = [(s + e) / 2 for s, e in zip(start, end)]
    d = [e - s for s, e in zip(start, end)]
    length = math.sqrt(sum(c * c for c in d))
    # Rotation taking z to d: pitch about y, then yaw about z (rpy = 0, pitch, yaw).
    yaw = math.atan2(d[1], d[0])
    pitch = math.atan2(math.hypot(d[0], d[1]), d[2])
    named = f' name="{name}"' if name else ""
    return (
        f'    <collision{named}>\n      <origin xyz="{f(mid[0])} {f(mid[1])} {f(mid[2])}" '
        f'rpy="0 {f(pitch)} {f(yaw)}"/>\n'
        f'      <geometry><capsule radius="{f(radius)}" length="{f(length)}"/></geometry>\n'
        f"    </collision>\n"
    )


def fixed_geometry(name, centre, shape):
    """URDF <collision> for a shape the planner keeps fixed in its link (axis-aligned)."""
    return (
        f'    <collision name="{name}">\n      <origin xyz="{f(centre[0])} {f(centre[1])} {f(centre[2])}" rpy="0 0 0"/>\n'
        f"      <geometry>{shape}</geometry>\n"
        f"    </collision>\n"
    )


def mount_geometry():
    cylinders = [fixed_geometry(n, c, f'<cylinder radius="{f(r)}" length="{f(2 * h)}"/>')
                 for n, c, r, h in MOUNT_CYLINDERS]
    boxes = [fixed_geometry(n, c, f'<box size="{f(2 * x)} {f(2 * y)} {f(2 * z)}"/>') for n, c, (x, y, z) in MOUNT_BOXES]
    return "".join(cylinders + boxes)


def link(name, capsule_key=None, fixed=""):
    body = "".join(capsule_geometry(*c) for c in CAPSULES[capsule_key]) if capsule_key else ""
    body += fixed
    return f'  <link name="{name}">\n{body}  </link>\n'


def arm(prefix, base, grippers):
    x, y, z, yaw = base
    out = [link(f"{prefix}_link0", "link0", mount_geometry())]
    out.append(
        f'  <joint name="{prefix}_base_joint" type="fixed">\n'
        f'    <parent link="world"/><child link="{prefix}_link0"/>\n'
        f'    <origin xyz="{f(x)} {f(y)} {f(z)}" rpy="0 0 {f(yaw)}"/>\n  </joint>\n'
    )
    for i, (a, d, alpha) in enumerate(DH):
        n = i + 1
        out.append(link(f"{prefix}_link{n}", f"link{n}"))
        out.append(
            f'  <joint name="{prefix}_joint{n}" type="revolute">\n'
            f'    <parent link="{prefix}_link{n - 1}"/><child link="{prefix}_link{n}"/>\n'
            f'    <origin xyz="{f(a)} {f(-d * math.sin(alpha))} {f(d * math.cos(alpha))}" '
            f'rpy="{f(alpha)} 0 0"/>\n'
            f'    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{f(Q_MIN[i])}" upper="{f(Q_MAX[i])}" effort="{f(EFFORT[i])}" '
            f'velocity="{f(VEL[i])}" acceleration="{f(ACC[i])}" jerk="{f(JERK[i])}"/>\n'
            f"  </joint>\n"
        )
    out.append(link(f"{prefix}_flange"))
    out.append(
        f'  <joint name="{prefix}_flange_joint" type="fixed">\n'
        f'    <parent link="{prefix}_link7"/><child link="{prefix}_flange"/>\n'
        f'    <origin xyz="0 0 {f(FLANGE_D)}" rpy="0 0 0"/>\n  </joint>\n'
    )
    # After the hand's own capsule (the graph's joint node reads a link's first capsule).
    fingers = "".join(capsule_geometry(*c, name="fingers") for c in CAPSULES["fingers"]) if grippers else ""
    out.append(link(f"{prefix}_hand", "hand", fingers))
    out.append(
        f'  <joint name="{prefix}_hand_joint" type="fixed">\n'
        f'    <parent link="{prefix}_flange"/><child link="{prefix}_hand"/>\n'
        f'    <origin xyz="0 0 0" rpy="0 0 {f(HAND_YAW)}"/>\n  </joint>\n'
    )
    out.append(link(f"{prefix}_grasp"))
    out.append(
        f'  <joint name="{prefix}_grasp_joint" type="fixed">\n'
        f'    <parent link="{prefix}_hand"/><child link="{prefix}_grasp"/>\n'
        f'    <origin xyz="0 0 {f(GRASP_Z)}" rpy="0 0 0"/>\n  </joint>\n'
    )
    return "".join(out)


def urdf(stem):
    bases = LAYOUTS[stem]
    grippers = "peg_in_hole" not in stem
    return (
        '<?xml version="1.0"?>\n'
        "<!-- Generated by tools/robot/make_dual_panda_urdf.py; do not edit by hand. -->\n"
        f'<robot name="{ROBOT_NAMES.get(stem, stem)}" version="1.2">\n'
        '  <link name="world"/>\n' + arm("arm0", bases["arm0"], grippers) + arm("arm1", bases["arm1"], grippers)
        + "</robot>\n"
    )


def main():
    out_dir = pathlib.Path(__file__).resolve().parents[2] / "configs" / "robots"
    out_dir.mkdir(parents=True, exist_ok=True)
    for stem in LAYOUTS:
        (out_dir / f"{stem}.urdf").write_text(urdf(stem))


if __name__ == "__main__":
    main()
