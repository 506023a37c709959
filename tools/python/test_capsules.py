"""The robot models' collision capsules contain the Panda collision meshes robosuite simulates
(their convex hulls, which is what MuJoCo collides), and the shipped URDFs are what the
generator writes from that capsule table.

    .venv/bin/python -m unittest tools/python/test_capsules.py
"""
import pathlib
import sys
import unittest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools" / "robot"))
import fit_capsules  # noqa: E402
import make_dual_panda_urdf  # noqa: E402


class CapsuleCoverageTest(unittest.TestCase):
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

    def test_the_shipped_urdfs_are_the_generators_output(self):
        for stem in make_dual_panda_urdf.LAYOUTS:
            with self.subTest(urdf=stem):
                shipped = (ROOT / "configs" / "robots" / f"{stem}.urdf").read_text()
                self.assertEqual(shipped, make_dual_panda_urdf.urdf(stem))


if __name__ == "__main__":
    unittest.main()
