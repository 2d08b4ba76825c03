"""Backend "mujoco": C MuJoCo's `mujoco.rollout` thread pool on the host CPU, in float64.

An episode runs in chunks of whole samples of about CHUNK_STEPS physics steps, at most
MAX_EPISODES_PER_CALL episodes per `mujoco.rollout` call: host memory stays bounded, and
the chunk boundaries (where the solver's warm start restarts) never depend on the batch.
Its controls, initial states and decisions come from the same jax functions as the device
backends' (`rollout.Simulator`), jitted for the host CPU (`rollout.on_host`), one episode
at a time (`rollout.per_episode`): an episode's result does not depend on its batch.
"""

from __future__ import annotations

import copy
import functools
import os
import platform

import jax
import jax.numpy as jnp
import mujoco
import mujoco.rollout
import numpy as np

from mjx_sidewind import model as model_lib
from mjx_sidewind import physics
from mjx_sidewind import terrain as terrain_lib
from mjx_sidewind.backends import STARTUP_CPU_S, Estimate
from mjx_sidewind.rollout import (Simulator, advance_step_progress, cable_work_step, host_float,
                                  on_host, per_episode, real_dtype, speed_squared)
from mjx_sidewind.types import Trajectory

__all__ = ["BACKEND", "CHUNK_STEPS", "MAX_EPISODES_PER_CALL", "PER_THREAD", "CpuMujoco",
           "episode_models", "host_reduce", "mujoco_initial_states", "mujoco_rollout_inputs",
           "rollout"]

CHUNK_STEPS, MAX_EPISODES_PER_CALL = 2000, 256
# Episodes per thread when the batch size is not given: each thread gets a few.
PER_THREAD = 4


class CpuMujoco:
  """C MuJoCo on a thread pool of every CPU core (`rollout`); float64, not differentiable."""

  name, label, peer = "mujoco", "C MuJoCo", "mjx"
  on_device, differentiable = False, False
  compaction_levels = 0  # decided episodes leave the batch instead

  def available(self) -> bool:
    """Always: MuJoCo is a dependency."""
    return True

  def require(self) -> None:
    """Nothing to check (`available`)."""

  def estimate(self) -> Estimate:
    """On a 2-core CPU (batches of 4-16, docs/performance.md): 4e4 steps/s; 12 s per
    horizon for the host-jitted controller, initial state and metrics (a CI post-row
    sweep's batch of 8 took 16.2 s, 4.5 s of it stepping, at a load of 3)."""
    return Estimate("mujoco", 4e4, STARTUP_CPU_S, 12.0)

  def refuses(self, terrain: str) -> str | None:
    """None: every scene and terrain family runs here."""
    return None

  def default_batch_size(self, n_episodes: int) -> int:
    """PER_THREAD episodes per CPU thread, no more than n_episodes."""
    return min(PER_THREAD * (os.cpu_count() or 1), n_episodes)

  def device_description(self) -> str:
    """The thread pool and the machine, e.g. "CPU MuJoCo, 16 threads, x86_64"."""
    return f"CPU MuJoCo, {os.cpu_count()} threads, {platform.machine()}"

  @on_host
  def run(self, sim: Simulator, gaits, ics, n_samples: int, sample_every: int, physical,
          *, decided_at=None, check_every: int = 1, reduce=None, mesh=None):
    """`backends.run` on this backend (`rollout`; then `host_reduce` where `reduce` is
    given); `mesh` is for the device backends and is not used."""
    del mesh
    traj = rollout(sim, gaits, ics, n_samples, sample_every, physical=physical,
                   decided_at=decided_at, check_every=check_every)
    return traj if reduce is None else host_reduce(sim, reduce, traj, gaits, ics, physical)


BACKEND = CpuMujoco()


@on_host
def rollout(sim: Simulator, gaits, ics, n_samples: int, sample_every: int, *,
            n_threads: int | None = None, physical=None, decided_at=None,
            check_every: int = 1) -> Trajectory:
  """The episodes (leading batch axis) of `sim` in C MuJoCo on a thread pool of
  `n_threads` (default: every core); numpy out, qpos recorded.

  `physical`: per-episode values (leading batch axis; default: the simulator's), run
  on one MjModel per episode in the same `mujoco.rollout` call. An episode's result does
  not depend on the batch it runs in: chunks and rollout calls split only whole episodes
  at fixed steps (CHUNK_STEPS), and every input is computed per episode.

  `decided_at(traj, gait, ic, physical)`: a pure per-episode function giving
  the sample from which nothing more is needed (or n_samples); asked every
  `check_every` samples, it stops the episodes it declares decided (their later samples
  stay zero). It must be causal: its answer, where below the samples on record, may not
  depend on later samples.
  """
  batch = int(np.shape(np.asarray(ics.heading))[0])
  physical = sim.episode_physical(physical, batch)
  parts = []
  for first in range(0, batch, MAX_EPISODES_PER_CALL):
    pick = lambda x, a=first: jax.tree.map(  # noqa: E731
        lambda y: np.asarray(y)[a:a + MAX_EPISODES_PER_CALL], x)
    parts.append(_call(sim, pick(gaits), pick(ics), n_samples, sample_every,
                       n_threads or os.cpu_count() or 1, pick(physical), decided_at,
                       check_every))
  return Trajectory(*(np.concatenate(x) for x in zip(*parts)))


def episode_models(sim: Simulator, ic, physical) -> list[mujoco.MjModel]:
  """Each episode's MjModel: its physical values (host float64, leading episode axis) and,
  on uneven ground, its heights (every episode its own height field)."""
  models = physics.mj_models_with(sim.mj_model, sim.physical, sim.index, physical)
  if sim.uses_hfield:
    data = np.asarray(terrain_lib.hfield_data(jnp.asarray(ic.heights), sim.terrain_layout),
                      np.float64)
    models = [copy.copy(mm) for mm in models]
    for mm, row in zip(models, data):
      mm.hfield_data[:] = row
  return models


def _call(sim: Simulator, gait, ic, n_samples, sample_every, n_threads, physical,
          decided_at, check_every) -> Trajectory:
  """`rollout` of at most MAX_EPISODES_PER_CALL episodes."""
  if decided_at is not None and sim.uses_slots:
    raise ValueError(f"terrain {sim.terrain!r}: its slots follow every episode to the end; "
                     "decided episodes cannot stop")
  n_steps = n_samples * sample_every
  batch = int(np.shape(ic.heading)[0])
  template = sim.host_templates(gait)
  qpos, mocap, spool0 = (np.asarray(x, dtype=np.float64)
                         for x in _host_initial_state(sim, gait, ic, physical, template))
  models = episode_models(sim, ic, physical)
  m = sim.mj_model
  datas = [mujoco.MjData(m) for _ in range(n_threads)]
  state = mujoco_initial_states(m, qpos)

  lay, nj = sim.layout, sim.robot.n_joints
  take = np.arange(n_samples) * sample_every + sample_every - 1
  markers = np.zeros((batch, n_samples, sim.robot.n_modules + 1, 3))
  angles = np.zeros((batch, n_samples, nj))
  tensions = np.zeros((batch, n_samples, nj, 2))
  work_abs, work_signed = np.zeros((batch, n_samples)), np.zeros((batch, n_samples))
  qpos_out = np.zeros((batch, n_samples, m.nq))
  max_speed, unstable = np.zeros((batch, n_samples)), np.zeros((batch, n_samples), bool)
  done_abs, done_signed = np.zeros(batch), np.zeros(batch)  # cumulative before this chunk
  vmax2, bad = np.zeros(batch), np.zeros(batch, bool)  # running, before this chunk
  # Post terrains refresh their slots every sample (control interval), so a chunk is one.
  chunk = (sample_every if sim.uses_slots
           else max(1, round(CHUNK_STEPS / sample_every)) * sample_every)
  qpos_state = slice(1, 1 + m.nq)  # FULLPHYSICS: time, qpos, qvel, ...
  hinge_state = slice(1 + sim.hinge_qpos.start, 1 + sim.hinge_qpos.stop)
  qvel_lin = slice(1 + m.nq, 1 + m.nq + 3)
  spool_qvel = slice(1 + m.nq + sim.spool_qvel.start, 1 + m.nq + sim.spool_qvel.stop)
  back_emf = np.asarray(physics.back_emf_damping(physical), np.float64)[:, None, None]
  spool_mass = np.asarray(sim.spool_mass(physical), np.float64)[:, None, None]
  prev_spool = spool0
  live = np.arange(batch)  # episodes still stepped
  next_check = check_every
  for start in range(0, n_steps, chunk):
    stop = min(start + chunk, n_steps)
    # Controls (and decisions, below) of every episode of the call, the stopped ones'
    # unused: their jitted functions keep one shape, so the live count compiles nothing.
    controls = np.asarray(_host_controls(sim, stop - start, gait,
                                         jnp.asarray(prev_spool, real_dtype()),
                                         jnp.full(batch, start), physical, template),
                          dtype=np.float64)[live]
    inputs, control_spec = mujoco_rollout_inputs(m, controls, mocap[live])
    states, sens = mujoco.rollout.rollout([models[i] for i in live], datas, state[live],
                                          inputs, control_spec=control_spec)
    advance_step_progress(len(live) * (stop - start))
    speed_after = states[:, :, spool_qvel]
    tension = model_lib.cable_tensions(sens, speed_after, lay, spool_mass[live], back_emf[live],
                                       sim.sim.dt)
    step_abs, step_signed = cable_work_step(tension, speed_after * sim.sim.dt)
    cum_abs = done_abs[live, None] + np.cumsum(step_abs, axis=1)
    cum_signed = done_signed[live, None] + np.cumsum(step_signed, axis=1)
    done_abs[live], done_signed[live] = cum_abs[:, -1], cum_signed[:, -1]
    run_vmax2 = np.maximum(vmax2[live, None], np.maximum.accumulate(
        speed_squared(states[:, :, qvel_lin]), axis=1))
    # C MuJoCo resets the data (time back to 0) when the state blows up.
    clock = np.concatenate([state[live, :1], states[:, :, 0]], axis=1)
    run_bad = bad[live, None] | np.logical_or.accumulate(
        (np.diff(clock, axis=1) <= 0) | ~np.all(np.isfinite(sens), axis=2)
        | np.any(np.abs(states[:, :, hinge_state]) > sim.bend_bound, axis=2), axis=1)
    vmax2[live], bad[live] = run_vmax2[:, -1], run_bad[:, -1]
    sel = take[(take >= start) & (take < stop)]
    idx = np.searchsorted(take, sel)
    at = np.ix_(live, idx)
    markers[at] = sens[:, sel - start, lay.markers].reshape(len(live), len(sel), -1, 3)
    angles[at] = sens[:, sel - start, lay.joint_angles]
    tensions[at] = tension[:, sel - start].reshape(len(live), len(sel), nj, 2)
    work_abs[at], work_signed[at] = cum_abs[:, sel - start], cum_signed[:, sel - start]
    max_speed[at], unstable[at] = np.sqrt(run_vmax2[:, sel - start]), run_bad[:, sel - start]
    qpos_out[at] = states[:, sel - start, qpos_state]
    state[live], prev_spool[live] = states[:, -1], controls[:, -1]
    if sim.uses_slots:  # post terrains run to the end: `live` is every episode
      last = sens[:, -1, lay.markers].reshape(batch, -1, 3)
      mocap = np.asarray(_host_slots(sim, ic, jnp.asarray(last, real_dtype())), np.float64)
    filled = int(np.searchsorted(take, stop))  # samples on record
    if decided_at is not None and filled >= next_check and filled < n_samples:
      next_check = filled + check_every
      so_far = Trajectory(time=np.broadcast_to(take * sim.sim.dt, (batch, n_samples)),
                          markers=markers, joint_angles=angles, tensions=tensions,
                          cable_work_abs=work_abs, cable_work_signed=work_signed,
                          max_speed=max_speed, unstable=unstable)
      at_sample = np.asarray(_host_decided(decided_at, host_float(so_far), gait, ic,
                                           physical))
      live = live[at_sample[live] >= filled]
      if not len(live):
        break
  time = np.broadcast_to(take * sim.sim.dt, (batch, n_samples)).copy()
  return Trajectory(time=time, markers=markers, joint_angles=angles, tensions=tensions,
                    cable_work_abs=work_abs, cable_work_signed=work_signed,
                    max_speed=max_speed, unstable=unstable, qpos=qpos_out)


@functools.partial(jax.jit, static_argnums=0)
def _host_initial_state(sim: Simulator, gaits, ics, physical, templates):
  """The CPU path's initial qpos, mocap positions and t = 0 controls, per episode."""
  def one(g, c, p, tm):
    qpos = sim.initial_qpos(g, c, p, tm)
    return qpos, sim.start_mocap_pos(c, qpos), sim.cable_targets(0.0, g, p, tm)
  return per_episode(one, gaits, ics, physical, templates)


@functools.partial(jax.jit, static_argnums=0)
def _host_decided(decided_at, traj, gaits, ics, physical):
  """The CPU path's `decided_at` of `host_float` trajectories, one episode at a time."""
  return per_episode(decided_at, traj, gaits, ics, physical)


@functools.partial(jax.jit, static_argnums=0)
def _host_slots(sim: Simulator, ics, markers):
  """The CPU path's slot positions (a post terrain's) for the bodies at `markers`."""
  return per_episode(sim.mocap_pos, ics, markers)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _host_controls(sim: Simulator, n_steps: int, gaits, spools, first_steps, physical,
                   templates):
  """The CPU path's controls of n_steps steps from `first_steps`, per episode."""
  return per_episode(lambda g, s, first, p, tm: sim.spool_sequence(g, n_steps, s, first,
                                                                   physical=p, template=tm),
                     gaits, spools, first_steps, physical, templates)


def mujoco_initial_states(m: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
  """mjSTATE_FULLPHYSICS states (B, nstate): the reset state with each qpos (B, nq)."""
  spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
  d = mujoco.MjData(m)
  states = np.zeros((len(qpos), mujoco.mj_stateSize(m, spec)))
  for b, q in enumerate(qpos):
    mujoco.mj_resetData(m, d)
    d.qpos[:] = q
    mujoco.mj_getState(m, d, states[b], spec)
  return states


def mujoco_rollout_inputs(m: mujoco.MjModel, controls: np.ndarray, mocap: np.ndarray
                          ) -> tuple[np.ndarray, int]:
  """`mujoco.rollout`'s per-step inputs and their mjtState spec: controls (B, T, nu) and,
  where the model has mocap bodies, each episode's mocap positions (B, nmocap, 3).

  The initial state (FULLPHYSICS) leaves out mocap_pos, and a thread's MjData holds the
  model's defaults, so each episode's posts travel with its controls.
  """
  if not m.nmocap:
    return controls, mujoco.mjtState.mjSTATE_CTRL
  batch, n_steps = controls.shape[:2]
  mocap = np.broadcast_to(np.reshape(mocap, (batch, 1, -1)), (batch, n_steps, 3 * m.nmocap))
  return (np.concatenate([controls, mocap], axis=2),
          mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS)


@on_host
def host_reduce(sim: Simulator, reduce, traj: Trajectory, gaits, ics, physical):
  """`reduce(traj, gait, ic, physical, template)` of each of a batch of host (CPU MuJoCo)
  trajectories, as `run` computes it: in JAX's default float (`rollout.host_float`), without
  qpos, one episode at a time (`rollout.per_episode`)."""
  traj = host_float(traj._replace(qpos=None))
  return _host_reduce(reduce, traj, ics, gaits, physical, sim.host_templates(gaits))


@functools.partial(jax.jit, static_argnums=0)
def _host_reduce(reduce, traj, ics, gaits, physical, templates):
  """`host_reduce`'s jitted part: `reduce` mapped over the episodes."""
  return per_episode(lambda t, c, g, p, tm: reduce(t, g, c, p, tm),
                     traj, ics, gaits, physical, templates)
