"""QP cost terms over x = ddq."""

from runtime.control.tasks.cartesian import CartesianImpedanceTask
from runtime.control.tasks.posture import PostureTask
from runtime.control.tasks.regularization import RegularizationTask
from runtime.control.tasks.task import Task

__all__ = ["CartesianImpedanceTask", "PostureTask", "RegularizationTask", "Task"]
