"""DART (Laskey et al., 2017): demonstrations recorded with noise injected into the expert's
execution, labelled with the expert's noise-free action, so that they hold its corrections from
the states next to its path that a learner's small errors lead to."""
import numpy as np

from .expert import LIMIT_MARGIN_RAD


class DartNoise:
    """DART's execution noise: a joint-space Ornstein–Uhlenbeck offset (stationary standard
    deviation `sigma_rad` per joint, correlation time `tau_steps` control steps) added to the
    expert's joint target before it is proposed to dgvd, while the expert's own, noise-free
    step is the training label. Correlated noise pushes the arms off the expert's path for a
    few steps, so the demonstrations hold the expert's corrections from states near it
    (independent per-step noise would mostly average out in the driver). Only an arm whose
    gripper the expert holds open is pushed: a closing or holding hand is left alone, so the
    noise does not shake a grasped pot loose. The noise comes in bursts: it is driven for
    `BURST_STEPS` steps, then left to decay for as many, in which the expert brings the hands
    back (its phase checks — a hand within 1 cm above its handle, 8 mm at it — need a quiet
    hand, or they end on their time-outs with the hand off the handle)."""

    BURST_STEPS = 8

    def __init__(self, lower_rad, upper_rad, sigma_rad, tau_steps, rng):
        self.sigma_rad = sigma_rad
        self.decay = float(np.exp(-1.0 / tau_steps))
        self.rng = rng
        self.offset_rad = np.zeros(14)
        self.steps = 0
        self.lo, self.hi = np.asarray(lower_rad) + LIMIT_MARGIN_RAD, np.asarray(upper_rad) - LIMIT_MARGIN_RAD

    def perturbed(self, q_target, gripper):
        """`q_target` with this step's offset on the arms whose gripper is open, inside the
        joint ranges less the experts' margin."""
        kick = self.rng.normal(0.0, self.sigma_rad * np.sqrt(1.0 - self.decay**2), 14)
        driven = (self.steps // self.BURST_STEPS) % 2 == 0
        self.steps += 1
        self.offset_rad = self.decay * self.offset_rad + (kick if driven else 0.0)
        offset = self.offset_rad.copy()
        for arm in range(2):
            if gripper[arm] > 0.5:
                offset[7 * arm:7 * arm + 7] = 0.0
        return np.clip(q_target + offset, self.lo, self.hi)
