"""sim_contacts finds the contacts MuJoCo's own geometry has at a measured state, and none
where the robot stands free.

    .venv/bin/python -m unittest tools/python/tests/test_sim_contacts.py
"""
import unittest

import sim_contacts

# Arm 0 folded down beside its base: the measured state of a DGV TwoArmHandover episode
# (seed 103016, joint state 16277) whose finger touched its own pedestal.
FOLDED = [0.7503, 0.5014, -0.0826, -2.689, -0.2893, 2.1942, -0.8545,
          0.1222, 0.5448, -0.1894, -2.6121, -0.3978, 3.4995, 0.4138]
HOME = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785] * 2


class SimContactsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.probe = sim_contacts.ContactProbe("TwoArmHandover")

    @classmethod
    def tearDownClass(cls):
        cls.probe.close()

    def test_a_finger_folded_onto_its_pedestal_is_a_contact(self):
        contacts = self.probe.contacts(FOLDED, [0.08, 0.08])
        pedestal = {pair: d for pair, d in contacts.items() if "fixed_mount0_pedestal" in pair}
        self.assertTrue(pedestal, contacts)
        self.assertTrue(all("gripper0_right" in a + b for a, b in pedestal), pedestal)
        self.assertLess(min(pedestal.values()), 0.0)

    def test_the_home_pose_touches_nothing(self):
        self.assertEqual(self.probe.contacts(HOME, [0.08, 0.08]), {})


if __name__ == "__main__":
    unittest.main()
