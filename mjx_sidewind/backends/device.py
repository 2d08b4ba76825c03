"""What the device backends ("mjx", "warp") share: jitted batches on the default JAX device.

A device backend steps `rollout.Simulator.episode_advance` (vmapped over a batch) as
one jitted program (`batch_fn`), sharded over a 1-D mesh of devices where given; its
subclass of `DeviceBackend` gives the model it steps (`step_model`) and its figures. With
`decided_at`, `compacting_rollout` steps the batch in stretches and moves the live
episodes into smaller batches (`compaction_sizes`).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjx_sidewind.backends import HOST, Estimate
from mjx_sidewind.params import GaitParams
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.rollout import DeviceModel, Simulator
from mjx_sidewind.types import InitialCondition, Trajectory

__all__ = ["CPU_PER_DEVICE", "DeviceBackend", "batch_fn", "compacting_rollout",
           "compaction_sizes"]

# Episodes per device when the batch size is not given and JAX runs on the CPU: MJX there
# peaks near 4 (docs/performance.md, throughput on this CPU).
CPU_PER_DEVICE = 4


class DeviceBackend:
  """A backend whose episodes are jitted JAX programs on the default JAX device.

  A subclass names itself (`Backend`'s attributes), gives its model (`model`, `step_model`)
  and its figures: `per_accelerator` episodes per accelerator device by default,
  `estimate`."""

  on_device = True
  peer = HOST  # cross-checked against C MuJoCo
  per_accelerator: int  # episodes per accelerator device when no batch size is given

  def available(self) -> bool:
    """Whether it can run in this process."""
    return True

  def require(self) -> None:
    """Raises a clear error where it cannot run in this process (`available`)."""

  def estimate(self) -> Estimate:
    """Its throughput, start-up and compile time here (`sweep.job_size`)."""
    raise NotImplementedError

  def model(self, sim: Simulator) -> mjx.Model:
    """The mjx.Model it steps for `sim`, built outside any trace (put_model makes arrays)."""
    raise NotImplementedError

  def step_model(self, sim: Simulator, n_worlds: int) -> DeviceModel:
    """What an episode's step takes from this backend (`rollout.DeviceModel`) in a batch of
    n_worlds episodes."""
    return DeviceModel(self.model(sim))

  def refuses(self, terrain: str) -> str | None:
    """None: every scene and terrain family runs here (Warp overrides it)."""
    return None

  def default_batch_size(self, n_episodes: int) -> int:
    """Episodes per batch: CPU_PER_DEVICE or `per_accelerator` per device, whole devices,
    no more than n_episodes need."""
    n_dev = jax.device_count()
    per = CPU_PER_DEVICE if jax.default_backend() == "cpu" else self.per_accelerator
    return n_dev * min(per, -(-n_episodes // n_dev))

  def device_description(self) -> str:
    """The JAX devices, e.g. "1 x NVIDIA H100 80GB HBM3"."""
    return f"{jax.device_count()} x {jax.devices()[0].device_kind}"

  def run(self, sim: Simulator, gaits, ics, n_samples: int, sample_every: int, physical,
          *, decided_at=None, check_every: int = 1, reduce=None, mesh=None):
    """`backends.run` on this backend: one program of the whole batch (`batch_episodes`),
    or with `decided_at`, `compacting_rollout` and then `reduce`, vmapped."""
    self.model(sim)
    with jax.default_matmul_precision(sim.sim.matmul_precision):
      if decided_at is None:
        return batch_fn(_batch, mesh, (sim, self, n_samples, sample_every, reduce))(
            gaits, ics, physical)
      traj = compacting_rollout(sim, self, n_samples, sample_every, gaits, ics, physical,
                                decided_at=decided_at, check_every=check_every, mesh=mesh)
      if reduce is None:
        return traj
      return batch_fn(_reduce_batch, mesh, (reduce,))(traj, gaits, ics, physical)

  def batch_episodes(self, sim: Simulator, n_samples: int, sample_every: int, reduce=None):
    """The jitted function of a batch (gaits, ics, physical values; leading batch axis)
    that `run` calls without `decided_at`: each episode's Trajectory, or `reduce(traj,
    gait, ic, physical, template)` of it, vmapped; compiled once per (simulator, horizon,
    sampling, backend, reduce) and input shape. Each episode steps a model with its own
    physical values."""
    self.model(sim)
    return batch_fn(_batch, None, (sim, self, n_samples, sample_every, reduce))


def _batch(sim, backend, n_samples, sample_every, reduce, gaits, ics, physical):
  """`DeviceBackend.batch_episodes`'s batch (`batch_fn` jits it)."""
  device = backend.step_model(sim, ics.heading.shape[0])

  def one(gait, ic, phys):
    template = sim.template(gait)
    traj = sim.rollout(gait, ic, n_samples, sample_every, device=device, physical=phys,
                       template=template)
    return traj if reduce is None else reduce(traj, gait, ic, phys, template)
  return jax.vmap(one)(gaits, ics, physical)


def _reduce_batch(reduce, traj, gaits, ics, physical):
  """`reduce` of a batch of device trajectories (vmapped; the template computed inside)."""
  return jax.vmap(reduce)(traj, gaits, ics, physical)


def compaction_sizes(batch: int, n_devices: int = 1, levels: int = 2) -> tuple[int, ...]:
  """Batch sizes `compacting_rollout` moves live episodes into: `batch`, then halvings
  (multiples of `n_devices`, at least one episode per device), `levels` of them at most:
  each size compiles its own stepping function once."""
  sizes = [batch]
  while len(sizes) <= levels:
    half = sizes[-1] // 2 // n_devices * n_devices
    if half < n_devices or half == sizes[-1]:
      break
    sizes.append(half)
  return tuple(sizes)


def compacting_rollout(sim: Simulator, backend: DeviceBackend, n_samples: int,
                       sample_every: int, gaits: GaitParams, ics: InitialCondition,
                       physical: PhysicalParams, *,
                       decided_at, check_every: int, sizes: tuple[int, ...] | None = None,
                       mesh=None) -> Trajectory:
  """Trajectories of a device-backend batch whose decided episodes stop stepping.

  The episodes advance `check_every` samples at a time (`Simulator.episode_advance`);
  after each stretch `decided_at` (see `backends.run`) names the decided ones.
  Once the live ones fit the next smaller of `sizes` (default `compaction_sizes` with the
  backend's `compaction_levels`), their states are gathered into a batch of that size
  (padded by repeating one) and stepping goes on there; every size compiles once.
  Samples of an episode after it stopped are zero. `mesh`: a 1-D device mesh to shard
  each batch over (`batch_fn`); every size must be a multiple of its size.

  An episode's floats do not depend on its stretches (`episode_advance`). MuJoCo Warp
  runs every world alone, so a moved episode is the same too; under MJX's JAX
  implementation XLA compiles another float32 program for another batch size, so a
  moved episode may differ in its last bits (as in another batch), and contact dynamics
  can grow that.
  """
  batch = int(ics.heading.shape[0])
  n_dev = 1 if mesh is None else mesh.size
  sizes = (compaction_sizes(batch, n_dev, backend.compaction_levels) if sizes is None
           else tuple(sizes))
  backend.model(sim)  # built outside any trace
  inputs = (gaits, ics, physical)
  state = batch_fn(_compact_start, mesh, (sim, backend))(*inputs)
  traj = None
  live = np.arange(batch)  # the episode of each row of `state`
  real = np.ones(batch, bool)  # rows that are not padding
  for first in range(0, n_samples, check_every):
    n = min(check_every, n_samples - first)
    rows = _take(inputs, jnp.asarray(live)) if len(live) < batch else inputs
    state, obs = batch_fn(_compact_advance, mesh, (sim, backend, n, sample_every), 1)(
        state, *rows, jnp.asarray(first, jnp.int32))
    if traj is None:
      traj = _empty_trajectory(obs, batch + 1, n_samples)  # row `batch`: padding's sink
    traj = _record(traj, obs, jnp.asarray(np.where(real, live, batch)),
                   jnp.asarray(first, jnp.int32))
    if first + n >= n_samples:
      break
    at = np.asarray(batch_fn(_compact_decided, mesh, (decided_at,))(
        _take(traj, jnp.asarray(live)), *rows))
    real &= at >= first + n
    if not real.any():
      break
    smaller = [size for size in sizes if size >= real.sum()]
    if min(smaller) < len(live):
      keep = np.flatnonzero(real)
      pick = np.concatenate([keep, np.full(min(smaller) - len(keep), keep[-1])])
      state, live = _take(state, jnp.asarray(pick)), live[pick]
      real = np.arange(len(pick)) < len(keep)
  return jax.tree.map(lambda x: x[:batch], traj)


def batch_fn(fn, mesh, static: tuple = (), n_replicated: int = 0):
  """jit(fn) of a batch, with `static` leading arguments (hashable: jit's cache and this
  one key on them), compiled once per input shape. Over `mesh`, a 1-D device mesh, each
  device's slice runs alone (`jax.shard_map`: under plain jit the vmapped solver loops
  of mjx.step would all-reduce their stop condition across devices at every iteration);
  every argument is then split along its leading axis but the last `n_replicated`."""
  return _jitted_batch_fn(fn, mesh, tuple(static), n_replicated)


@functools.lru_cache(maxsize=None)
def _jitted_batch_fn(fn, mesh, static, n_replicated):
  local = functools.partial(fn, *static)
  if mesh is None:
    return jax.jit(local)
  from jax.sharding import PartitionSpec  # noqa: PLC0415

  spec = PartitionSpec(mesh.axis_names[0])
  # check_vma=False: MJX's scans start from constants that shard_map's varying-axis type
  # check rejects; every value here is per episode anyway.
  def sharded(*args):
    n = len(args) - n_replicated
    return jax.shard_map(local, mesh=mesh, in_specs=(spec,) * n + (PartitionSpec(),) * (
        len(args) - n), out_specs=spec, check_vma=False)(*args)
  return jax.jit(sharded)


def _compact_start(sim, backend, gaits, ics, physical):
  device = backend.step_model(sim, ics.heading.shape[0])
  return jax.vmap(lambda g, c, p: sim.episode_start(g, c, device, p))(gaits, ics, physical)


def _compact_advance(sim, backend, n_samples, sample_every, state, gaits, ics, physical,
                     first_sample):
  device = backend.step_model(sim, ics.heading.shape[0])
  return jax.vmap(lambda s, g, c, p: sim.episode_advance(
      s, g, c, first_sample, n_samples, sample_every, device=device, physical=p))(
          state, gaits, ics, physical)


def _compact_decided(decided_at, traj, gaits, ics, physical):
  return jax.vmap(decided_at)(traj, gaits, ics, physical)


@jax.jit
def _take(tree, rows):
  return jax.tree.map(lambda x: jnp.take(x, rows, axis=0), tree)


def _empty_trajectory(stretch: Trajectory, batch: int, n_samples: int) -> Trajectory:
  """Zero trajectories of `batch` episodes and n_samples samples, laid out as `stretch`."""
  return jax.tree.map(lambda x: jnp.zeros((batch, n_samples, *x.shape[2:]), x.dtype), stretch)


@functools.partial(jax.jit, donate_argnums=0)
def _record(traj: Trajectory, stretch: Trajectory, rows, first_sample) -> Trajectory:
  """`traj` with `stretch` (a batch of samples from first_sample) written into `rows`."""
  def put(x, y):
    start = (0, first_sample) + (0,) * (x.ndim - 2)
    block = jax.lax.dynamic_slice(x, start, (x.shape[0], y.shape[1], *x.shape[2:]))
    return jax.lax.dynamic_update_slice(x, block.at[rows].set(y), start)
  return jax.tree.map(put, traj, stretch)

