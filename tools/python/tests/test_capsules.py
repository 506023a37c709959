"""The robot models' collision capsules contain the Panda collision meshes robosuite simulates
(their convex hulls, which is what MuJoCo collides), their mount boxes the mount each Panda
stands on, and the shipped URDFs are what the generator writes from those tables.

    .venv/bin/python -m unittest tools/python/tests/test_capsules.py
"""
import pathlib
import sys
import unittest

ROOT = pathlib.Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "tools" / "robot"))
import fit_capsules  # noqa: E402
import make_dual_panda_urdf  # noqa: E402


def mount_points(task, layout):
    """Surface points of robosuite's mount collision geoms (`fixed_mount*_pedestal_col`, a
    cylinder, and `fixed_mount*_controller_box_col`, a box), in each arm's base frame:
    {(robot, geom): N×3}."""
    import numpy as np

    from dgv_sim.env import make_env

    env = make_env(task, layout=layout)
    env.reset()
    m, d = env.sim.model, env.sim.data
    out = {}
    for r in (0, 1):
        base = m.body_name2id(f"robot{r}_base")
        rot, pos = d.xmat[base].reshape(3, 3), d.xpos[base]
        for geom in ("pedestal_col", "controller_box_col"):
            g = m.geom_name2id(f"fixed_mount{r}_{geom}")
            size = m.geom_size[g]
            if geom == "pedestal_col":  # cylinder: radius, half height
                a = np.linspace(0, 2 * np.pi, 73)
                local = np.array([[size[0] * np.cos(t), size[0] * np.sin(t), z * size[1]]
                                  for t in a for z in (-1, 1)])
            else:
                local = np.array([[sx * size[0], sy * size[1], sz * size[2]]
                                  for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
            world = d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T
            out[(r, geom)] = (world - pos) @ rot
    env.close()
    return out


def outside_mount_m(points, cylinders, boxes):
    """How far the point furthest outside every mount shape lies outside it (m): z-axis
    cylinders (name, centre, radius, half height) and boxes (name, centre, half extents)."""
    import numpy as np

    def outside_cylinder(p, c, r, h):
        d = np.asarray(p) - c
        return max(float(np.hypot(d[0], d[1])) - r, abs(float(d[2])) - h)

    def outside_box(p, c, half):
        return float(np.max(np.abs(np.asarray(p) - c) - np.asarray(half)))

    worst = 0.0
    for p in points:
        best = min([outside_cylinder(p, c, r, h) for _, c, r, h in cylinders]
                   + [outside_box(p, c, half) for _, c, half in boxes])
        worst = max(worst, best)
    return worst


def simulated_finger_points(widths_m):
    """The vertices of robosuite's finger collision geoms (meshes and pads) of both arms with
    the gripper opened to each of `widths_m`, in each arm's hand frame (robot*_right_hand), as
    MuJoCo places them: {(width, robot): N×3}."""
    import mujoco
    import numpy as np

    from dgv_sim.env import make_env

    env = make_env("TwoArmHandover", layout="opposed")
    env.reset()
    m, d = env.sim.model._model, env.sim.data._data
    out = {}
    for width in widths_m:
        for robot in env.robots:
            d.qpos[robot._ref_gripper_joint_pos_indexes["right"]] = [width / 2, -width / 2]
        mujoco.mj_forward(m, d)
        for r in (0, 1):
            hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"robot{r}_right_hand")
            rot, pos = d.xmat[hand].reshape(3, 3), d.xpos[hand]
            points = []
            for g in range(m.ngeom):
                name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
                if not (name.startswith(f"gripper{r}_right_finger") and name.endswith("collision")):
                    continue
                if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
                    first, n = m.mesh_vertadr[m.geom_dataid[g]], m.mesh_vertnum[m.geom_dataid[g]]
                    local = m.mesh_vert[first : first + n]
                else:  # a pad box
                    local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * m.geom_size[g]
                world = d.geom_xpos[g] + local @ d.geom_xmat[g].reshape(3, 3).T
                points.append((world - pos) @ rot)
            out[(width, r)] = np.concatenate(points)
    env.close()
    return out


class CapsuleCoverageTest(unittest.TestCase):
    def test_the_finger_capsules_contain_the_simulated_fingers_at_every_opening(self):
        # An independent check of how fit_capsules reads panda_gripper.xml (finger placement,
        # travel, mirrored finger 2): MuJoCo's own finger geoms, closed, half and fully open.
        for (width, robot), points in simulated_finger_points((0.0, 0.04, 0.08)).items():
            with self.subTest(width=width, robot=robot):
                self.assertGreaterEqual(len(points), 40)
                self.assertLessEqual(fit_capsules.outside_m(points, make_dual_panda_urdf.CAPSULES["fingers"]),
                                     fit_capsules.TOLERANCE_M)


    def test_every_links_capsules_contain_its_collision_hull(self):
        for name, capsules in make_dual_panda_urdf.CAPSULES.items():
            with self.subTest(link=name):
                points = fit_capsules.link_vertices(name)
                self.assertGreater(len(points), 1000)
                self.assertLessEqual(fit_capsules.outside_m(points, capsules), fit_capsules.TOLERANCE_M)

    def test_a_capsule_a_centimetre_too_thin_is_reported(self):
        (a, b, r), = make_dual_panda_urdf.CAPSULES["link6"]
        points = fit_capsules.link_vertices("link6")
        self.assertGreater(fit_capsules.outside_m(points, [(a, b, r - 0.01)]), 0.005)

    def test_the_mount_boxes_contain_the_mount_robosuite_stands_each_arm_on(self):
        for task, layout in (("TwoArmLift", "opposed"), ("TwoArmHandover", "parallel")):
            points = mount_points(task, layout)
            for (robot, geom), p in points.items():
                with self.subTest(task=task, layout=layout, robot=robot, geom=geom):
                    self.assertLessEqual(outside_mount_m(p, make_dual_panda_urdf.MOUNT_CYLINDERS,
                                                         make_dual_panda_urdf.MOUNT_BOXES), 1e-6)

    def test_a_pedestal_a_centimetre_too_narrow_is_reported(self):
        points = mount_points("TwoArmLift", "opposed")[(0, "pedestal_col")]
        (name, centre, r, h), = make_dual_panda_urdf.MOUNT_CYLINDERS
        self.assertGreater(outside_mount_m(points, [(name, centre, r - 0.01, h)], make_dual_panda_urdf.MOUNT_BOXES), 0.005)

    def test_the_shipped_urdfs_are_the_generators_output(self):
        for stem in make_dual_panda_urdf.LAYOUTS:
            with self.subTest(urdf=stem):
                shipped = (ROOT / "configs" / "robots" / f"{stem}.urdf").read_text()
                self.assertEqual(shipped, make_dual_panda_urdf.urdf(stem))


if __name__ == "__main__":
    unittest.main()
