"""The simulated driver's setpoint from a dgvd trajectory message (dgv_sim.env.tracking_setpoint)."""
import unittest

import numpy as np

from dgv_sim import env as simenv


class TrackingSetpointTest(unittest.TestCase):
    def test_the_setpoint_is_the_planned_position_at_the_end_of_the_message(self):
        start = np.linspace(-1.0, 1.0, 14)
        increments = np.tile(np.linspace(0.001, 0.002, 14), (100, 1))
        q = simenv.tracking_setpoint(start, increments)
        np.testing.assert_allclose(q, start + 100 * np.linspace(0.001, 0.002, 14))

    def test_an_empty_message_holds_the_start(self):
        start = np.arange(14.0)
        np.testing.assert_array_equal(simenv.tracking_setpoint(start, np.zeros((0, 14))), start)


if __name__ == "__main__":
    unittest.main()
