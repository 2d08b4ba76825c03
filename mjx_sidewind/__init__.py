"""mjx_sidewind: a differentiable, batched simulator of a cable-driven sidewinding robot.

The names below are imported on first use, so that `import mjx_sidewind` (and the command
line's `--help`) starts without jax, MuJoCo or matplotlib.
"""

import importlib

from mjx_sidewind import _startup  # noqa: F401  (XLA flags before jax starts a backend)

# The public API (docs/library.md): name -> the module that defines it.
_EXPORTS = {
    # The simulator: parameters, the gait, one batch of episodes and its records.
    "GaitParams": "params", "RobotParams": "params", "SimConfig": "params",
    "PhysicalParams": "physics", "reference_gait": "gait", "Simulator": "rollout",
    "run": "backends",
    "batch_gait": "rollout", "flat_initial_conditions": "rollout",
    "InitialCondition": "types", "Trajectory": "types",
    # An experiment's episodes and their metrics.
    "Experiment": "experiments", "ExperimentConfig": "types",
    "EpisodeMetrics": "types", "sample_initial_conditions": "experiments",
    "gait_batch": "experiments", "summarize": "experiments",
    # A sweep from Python: parsed, run (resumable) into a directory, its dataset.
    "parse_sweep": "sweep_file", "load_sweep": "sweep_file", "SweepOptions": "sweep",
    "SweepRun": "sweep", "open_run": "sweep", "run_sweep": "sweep", "run_ray": "cluster",
    "load_results": "dataset", "cell_table": "dataset",
}
__all__ = sorted(_EXPORTS)
__version__ = "0.1.0"


def __getattr__(name: str):
  if name in _EXPORTS:
    return getattr(importlib.import_module(f"mjx_sidewind.{_EXPORTS[name]}"), name)
  raise AttributeError(f"module 'mjx_sidewind' has no attribute {name!r}")


def __dir__():
  return sorted([*globals(), *_EXPORTS])
