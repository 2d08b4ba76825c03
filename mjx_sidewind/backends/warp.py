"""Backend "warp": MuJoCo Warp through MJX (`mjx.put_model(impl="warp")`).

CUDA kernels on an NVIDIA GPU (CPU kernels elsewhere, slow); float32 only, not
differentiable. Warp holds contacts in fixed buffers (`SimConfig.warp_contacts_per_env`
per environment, pooled over the batch); an episode that overflows them comes back
`unstable` rather than silently wrong.
"""

from __future__ import annotations

import functools

import jax
from mujoco import mjx

from mjx_sidewind import terrain_params
from mjx_sidewind.backends import Estimate
from mjx_sidewind.backends.device import DeviceBackend
from mjx_sidewind.rollout import DeviceModel, Simulator

__all__ = ["BACKEND", "Warp", "buffer_sizes"]


class Warp(DeviceBackend):
  """MuJoCo Warp: one world per episode, buffers sized for the batch (`buffer_sizes`)."""

  name, label = "warp", "MuJoCo Warp"
  differentiable = False
  # Two halvings for decided episodes: each batch size compiles its stepping function once,
  # 8-19 s of XLA on an H100 (benchmarks/README.md, throughput table).
  compaction_levels = 2
  # The post scene ran at 3.2 M steps/s at 4096 episodes and 5.6 M at 16384 on an H100
  # (benchmarks/results/throughput_H100_posts_warp.json).
  per_accelerator = 16384

  def available(self) -> bool:
    """Whether MJX found warp-lang."""
    import mujoco.mjx.warp as mjx_warp  # noqa: PLC0415 (imported quietly with mjx, `rollout`)
    return bool(mjx_warp.WARP_INSTALLED)

  def require(self) -> None:
    """Raises a clear error where this backend cannot run; keeps Warp's greeting and
    per-module compile messages off stdout (Warp logs them at INFO)."""
    if not self.available():
      raise RuntimeError("backend 'warp' needs warp-lang (pip install 'mjx_sidewind[warp]'; "
                         "MJX 3.17 pins warp-lang 1.18.0)")
    if jax.config.jax_enable_x64:
      raise RuntimeError("backend 'warp' runs in float32: unset jax_enable_x64")
    import warp  # noqa: PLC0415

    warp.config.log_level = warp.LOG_WARNING

  def refuses(self, terrain: str) -> str | None:
    """Uneven ground: MJX passes MuJoCo Warp one hfield_data for every world and drops a
    batched geom_dataid (docs/terrain.md, "What each backend supports for height fields"),
    so per-episode heights cannot reach it."""
    if terrain in terrain_params.GROUND_FAMILIES:
      return (f"terrain {terrain!r} (a per-episode height field) runs on backends 'mjx' and "
              "'mujoco', not 'warp'")
    return None

  def estimate(self) -> Estimate:
    """On an H100 (batches of 16384, docs/performance.md): 5.6e6 steps/s, start-up 5.7 s +
    2.7 s (startup_H100.json), 15 s per compiled rollout with its metrics (8-19 s, its
    CUDA kernels compiled once before)."""
    return Estimate("warp", 5.6e6, 8.4, 15.0)

  def model(self, sim: Simulator) -> mjx.Model:
    """The MuJoCo Warp model of `sim`, built once, on first use: a simulator opens without
    warp-lang."""
    return _model(sim)

  def step_model(self, sim: Simulator, n_worlds: int) -> DeviceModel:
    """The Warp model, its data with buffers for a batch of n_worlds (`buffer_sizes`) and
    its overflow check."""
    return DeviceModel(self.model(sim), functools.partial(_blank_data, sim, n_worlds),
                       _overflow)


BACKEND = Warp()


def buffer_sizes(sim: Simulator, n_worlds: int) -> dict:
  """MuJoCo Warp's buffer sizes for a batch of n_worlds: contacts (shared by the batch)
  and constraint rows (per environment: joint limits plus every contact's rows)."""
  m, per_env = sim.mj_model, sim.sim.warp_contacts_per_env
  condim = int(m.pair_dim.max()) if m.npair else 3
  rows_per_contact = condim if sim.sim.cone == "elliptic" else 2 * (condim - 1)
  limits = int(m.jnt_limited.sum() + m.tendon_limited.sum())
  return {"naconmax": n_worlds * per_env, "njmax": limits + rows_per_contact * per_env}


@functools.lru_cache(maxsize=None)
def _model(sim: Simulator) -> mjx.Model:
  BACKEND.require()
  reason = BACKEND.refuses(sim.terrain)
  if reason:
    raise ValueError(reason)
  m = mjx.put_model(sim.traced_friction_model(), impl="warp")
  # Warp prints a line per step and world when the solver stops at sim.iterations (as
  # designed, like MJX and C MuJoCo) or a buffer overflows; overflows are reported
  # through Trajectory.unstable instead (_overflow).
  opt = m.opt.replace(_impl=m.opt._impl.replace(warn_overflow=0))  # noqa: SLF001
  return m.replace(opt=opt)


def _blank_data(sim: Simulator, n_worlds: int, m: mjx.Model) -> mjx.Data:
  """Warp data for episode model `m` (sized by `sim`'s model) in a batch of n_worlds."""
  del m
  return mjx.make_data(sim.mj_model, impl="warp", **buffer_sizes(sim, n_worlds))


def _overflow(d: mjx.Data) -> jax.Array:
  """MuJoCo Warp ran out of contact slots (the batch's) or constraint rows (this world's):
  its counters keep counting past the buffers."""
  w = d._impl  # noqa: SLF001 (MJX exposes Warp's counters only here)
  return (w.nacon[0] > w.naconmax) | (w.nefc > w.njmax)
