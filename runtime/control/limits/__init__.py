"""QP inequality rows over x = ddq."""

from runtime.control.limits.joint_position import JointPositionLimit
from runtime.control.limits.joint_velocity import JointVelocityLimit
from runtime.control.limits.limit import Limit
from runtime.control.limits.torque import TorqueLimit
from runtime.control.limits.torque_rate import TorqueRateLimit

__all__ = ["JointPositionLimit", "JointVelocityLimit", "Limit", "TorqueLimit", "TorqueRateLimit"]
