"""Backend "mjx": MJX's JAX implementation on the default JAX device; differentiable."""

from __future__ import annotations

import jax
from mujoco import mjx

from mjx_sidewind.backends import STARTUP_CPU_S, Estimate
from mjx_sidewind.backends.device import DeviceBackend
from mjx_sidewind.rollout import Simulator

__all__ = ["BACKEND", "Mjx"]


class Mjx(DeviceBackend):
  """MJX's JAX implementation (`Simulator.mjx_model`), on any JAX device."""

  name, label = "mjx", "MJX"
  differentiable = True
  # One halving for decided episodes: each batch size compiles its stepping function once,
  # 48-60 s of XLA on an H100 (benchmarks/README.md, throughput table).
  compaction_levels = 1
  per_accelerator = 2048

  def estimate(self) -> Estimate:
    """On an H100 (batches of 4096, docs/performance.md): 7e5 steps/s, start-up 5.7 s + 2.7 s
    (startup_H100.json), 60 s per compiled rollout with its metrics (45-71 s); on the
    2-core CPU 3e3 steps/s and about 50 s per compile (docs/numerics.md)."""
    if jax.default_backend() == "cpu":
      return Estimate("mjx on cpu", 3e3, STARTUP_CPU_S, 50.0)
    return Estimate("mjx", 7e5, 8.4, 60.0)

  def model(self, sim: Simulator) -> mjx.Model:
    """`sim.mjx_model`."""
    return sim.mjx_model


BACKEND = Mjx()
