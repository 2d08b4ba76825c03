"""The simulation backends behind one interface (`Backend`), chosen by name from `REGISTRY`.

"mjx" steps MJX's JAX implementation (differentiable), "warp" MuJoCo Warp through MJX
(CUDA kernels, or CPU ones; not differentiable), "mujoco" C MuJoCo's `mujoco.rollout`
thread pool on the host CPU (docs/backends.md). Every backend runs the same
`rollout.Simulator` (model, controller, sensors), so their episodes compare directly.

`REGISTRY` maps each name to its module of this package, which is imported on first use
(`get`): the command line checks its flags against `NAMES` before jax or MuJoCo loads.
`run` is the one way to run a batch of episodes on a backend.
"""

from __future__ import annotations

import importlib
from typing import Any, NamedTuple, Protocol, runtime_checkable

from mjx_sidewind.validate import check_choice, check_int_range

__all__ = ["AUTO_HELP", "Backend", "Estimate", "GRADIENT", "HOST", "NAMES", "REGISTRY",
           "STARTUP_CPU_S", "auto", "get", "run"]

# Backend name -> its module in mjx_sidewind.backends, which defines BACKEND (a `Backend`).
REGISTRY = {"mjx": "mjx", "warp": "warp", "mujoco": "cpu"}
NAMES = tuple(REGISTRY)
HOST = "mujoco"  # C MuJoCo in float64 on the host: travel offsets, replays, the cross-check
GRADIENT = "mjx"  # the differentiable backend (`tune`'s forward-mode estimator)
AUTO_HELP = ("warp on an NVIDIA GPU where warp-lang is installed, mjx on other "
             "accelerators, CPU MuJoCo otherwise")
# Start-up of a fresh process on the 2-core CPU, s: the simulator's imports took 7.5 s at a
# load of about 1 and 21 s at a load of 8 (benchmarks/startup.py); this rounds the first up
# for the model's build. `Estimate.startup_s` of the backends measured there.
STARTUP_CPU_S = 9.0


class Estimate(NamedTuple):
  """What a job's time estimate (`sweep.job_size`) assumes of a backend here, as measured
  (docs/performance.md): `key` names the figures (e.g. "mjx on cpu")."""

  key: str
  steps_per_s: float  # environment steps per second
  startup_s: float  # s, imports, JAX's backend and the model, from a fresh process
  compile_s: float  # s, per compiled program (one per horizon)


@runtime_checkable
class Backend(Protocol):
  """What every backend offers (the module named in `REGISTRY` holds one as BACKEND)."""

  name: str  # its key in REGISTRY
  label: str  # its name in reports, e.g. "C MuJoCo"
  on_device: bool  # jitted JAX programs on the default JAX device (and sharded over a mesh)
  differentiable: bool  # gradients flow through its episodes
  compaction_levels: int  # halvings decided episodes may be moved into (each one compile)
  peer: str  # the backend a cross-check re-runs this one's sweeps on

  def available(self) -> bool:
    """Whether it can run in this process."""

  def require(self) -> None:
    """Raises a clear error where it cannot run in this process."""

  def estimate(self) -> Estimate:
    """Its throughput, start-up and compile time here (`sweep.job_size`)."""

  def default_batch_size(self, n_episodes: int) -> int:
    """Episodes per batch for this machine, no more than n_episodes need (whole devices)."""

  def device_description(self) -> str:
    """The devices it runs on in this process, as manifests and reports record them."""

  def refuses(self, terrain: str) -> str | None:
    """Why it cannot run episodes on `terrain` (a scene or terrain family), or None."""

  def run(self, sim, gaits, ics, n_samples: int, sample_every: int, physical,
          *, decided_at=None, check_every: int = 1, reduce=None, mesh=None) -> Any:
    """A batch of episodes from their initial conditions, n_samples samples of
    sample_every steps each (arguments as `run`'s, validated there)."""


def get(name: str) -> Backend:
  """The backend called `name` (one of NAMES), its module imported on first use."""
  check_choice("backend", name, NAMES)
  return importlib.import_module(f"{__name__}.{REGISTRY[name]}").BACKEND


def run(sim, name: str, gaits, ics, n_samples: int, sample_every: int, *, physical=None,
        decided_at=None, check_every: int = 1, reduce=None, mesh=None):
  """A batch of episodes (`rollout.Simulator` `sim`; gaits and initial conditions with a
  leading batch axis) on backend `name`, as numpy arrays: each episode's `Trajectory` of
  n_samples samples, one every sample_every physics steps, or `reduce(traj, gait, ic,
  physical, template)` of it (e.g. its metrics; `template` the gait's
  `Simulator.template`; on CPU MuJoCo `traj` comes in JAX's default float without qpos).

  `physical`: per-episode values (leading batch axis), default the simulator's.
  `decided_at(traj, gait, ic, physical)`: a pure, causal per-episode function giving the
  sample from which nothing more is needed (or n_samples), asked every `check_every`
  samples; the episodes it declares decided stop (their later samples are zero): on CPU
  MuJoCo they leave the batch, on the device backends the others move into smaller
  batches (`device.compacting_rollout`). `mesh`: device backends, a 1-D mesh of devices
  to shard the batch over (`device.batch_fn`)."""
  if not all(hasattr(sim, a) for a in ("mj_model", "episode_physical")):
    raise TypeError(f"sim must be a mjx_sidewind.Simulator (e.g. Simulator(terrain='flat')), "
                    f"got {type(sim).__name__} {sim!r:.60}")
  backend = get(name)
  check_int_range("n_samples", n_samples, 1, 10**7)
  check_int_range("sample_every", sample_every, 1, 10**7)
  check_int_range("check_every", check_every, 1, 10**7)
  import jax  # noqa: PLC0415 (this module loads without jax: the command line's flags)
  import numpy as np  # noqa: PLC0415

  physical = sim.episode_physical(physical, int(np.shape(np.asarray(ics.heading))[0]))
  out = backend.run(sim, gaits, ics, n_samples, sample_every, physical,
                    decided_at=decided_at, check_every=check_every, reduce=reduce, mesh=mesh)
  return jax.tree.map(np.asarray, out)


def auto(terrain: str | None = None) -> str:
  """The fastest backend here for sweeps (docs/backends.md) that runs `terrain` (any
  where None): MuJoCo Warp on an NVIDIA GPU (7.8x MJX on the post scene, H100), MJX on
  other accelerators (and on a GPU for what Warp refuses), CPU MuJoCo on CPUs."""
  import jax  # noqa: PLC0415

  if _has_cuda() and get("warp").available() and (
      terrain is None or get("warp").refuses(terrain) is None):
    return "warp"
  return "mjx" if jax.default_backend() in ("gpu", "cuda", "rocm", "tpu") else "mujoco"


def _has_cuda() -> bool:
  import jax  # noqa: PLC0415

  try:
    return bool(jax.devices("cuda"))
  except RuntimeError:  # no CUDA backend in this jaxlib
    return False
