"""mjx_sidewind: a differentiable, batched simulator of a cable-driven sidewinding robot."""

from mjx_sidewind import _startup  # noqa: F401  (before jax starts a backend)
from mjx_sidewind.params import GaitParams, RobotParams, SimConfig, reference_gait
from mjx_sidewind.rollout import InitialCondition, Simulator, Trajectory

__all__ = ["GaitParams", "InitialCondition", "RobotParams", "SimConfig", "Simulator",
           "Trajectory", "reference_gait"]
__version__ = "0.1.0"
