"""Scripted experts with privileged simulator state. They output what dgvd outputs — joint
targets (from damped least-squares IK on MuJoCo's site Jacobians) and gripper commands — and
they read object poses live, so they react to perturbations and re-grasp after a miss."""
from .handover import HandoverExpert
from .ik import DGVD_POSITION_MARGIN_RAD, LIMIT_MARGIN_RAD, eef_mat, eef_pos, ik_step, joint_ranges
from .lift import LiftExpert
from .peg_in_hole import PegInHoleExpert
from .transport import TransportExpert

__all__ = [
    "DGVD_POSITION_MARGIN_RAD", "LIMIT_MARGIN_RAD", "HandoverExpert", "LiftExpert", "PegInHoleExpert", "TransportExpert",
    "eef_mat", "eef_pos", "ik_step", "joint_ranges",
]
