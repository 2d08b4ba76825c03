"""Episodes: initial state, open-loop cable controller and rollouts in MJX and CPU MuJoCo.

The controller is open loop: the commanded cable lengths depend on time and
the gait only, and each spool follows its command at no more than the no-load
reel speed (`gait.servo_step`). Both backends take their controls from the same
jax function and their observables from the same MuJoCo sensors, so an MJX
`Trajectory` and a CPU MuJoCo `Trajectory` of one episode are directly
comparable.

Backends: "mjx" steps MJX's JAX implementation (differentiable), "warp" steps
MuJoCo Warp through MJX (`mjx.put_model(impl="warp")`: CUDA kernels, or CPU
ones; not differentiable), "mujoco" runs C MuJoCo's `mujoco.rollout` thread
pool. The first two are jitted JAX programs on the default JAX device
(`DEVICE_BACKENDS`).

Batching: `Simulator.rollout` is a pure function of one episode;
`batch_episodes` vmaps it over gait parameters and initial conditions and
`batch_rollout` jit-compiles that once per (horizon, sampling, backend).
Changing any traced value (G, gait, heading, posts) never recompiles.
"""

from __future__ import annotations

import contextlib
import contextvars
import copy
import functools
import io
import math
import os
import platform
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import mujoco.rollout
import numpy as np
from tqdm import tqdm

__all__ = ["TERRAINS", "DEVICE_BACKENDS", "CHUNK_STEPS", "MAX_EPISODES_PER_CALL", "step_progress",
           "on_host", "EpisodeState", "Simulator", "COMPACTION_LEVELS", "compaction_sizes",
           "compacting_rollout", "batch_fn", "per_episode", "host_float", "warp_available",
           "require_warp", "mujoco_initial_states", "mujoco_rollout_inputs", "cable_work_step",
           "speed_squared", "real_dtype", "batch_gait", "flat_initial_conditions", "row_of_posts",
           "default_backend", "device_description", "sample_every_for"]

# MJX's optional Warp backend prints to stdout when warp-lang is absent, which would corrupt
# `--json` output; MJX is imported here first (the only module that imports it), quietly.
with contextlib.redirect_stdout(io.StringIO()):
  from mujoco import mjx

from mjx_sidewind import gait as gait_lib
from mjx_sidewind import geometry
from mjx_sidewind import model as model_lib
from mjx_sidewind import physics
from mjx_sidewind import terrain as terrain_lib
from mjx_sidewind.params import BACKENDS, HORIZONTAL, GaitParams, RobotParams, SimConfig
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.terrain import TerrainLayout
from mjx_sidewind.types import InitialCondition, Trajectory
from mjx_sidewind.validate import check_choice, check_int_range

TERRAINS = ("flat", "posts", *terrain_lib.FAMILIES)
DEVICE_BACKENDS = ("mjx", "warp")  # jitted JAX programs on the default JAX device
_CLEARANCE = 1e-3  # m between the lowest point of the body and the ground at t = 0
# CPU MuJoCo runs an episode in chunks of whole samples of about this many steps, and at
# most this many episodes per `mujoco.rollout` call: host memory stays bounded, and the
# chunk boundaries (where the solver's warm start restarts) never depend on the batch.
CHUNK_STEPS, MAX_EPISODES_PER_CALL = 2000, 256
_STEP_BAR: contextvars.ContextVar = contextvars.ContextVar("step_bar", default=None)


@contextlib.contextmanager
def step_progress(description: str, total: int | None = None, disable: bool = False,
                  leave: bool = True):
  """A progress bar (tqdm, on stderr) of the environment-steps CPU MuJoCo runs inside the
  block: `mujoco_rollout` advances it after every chunk (about CHUNK_STEPS steps of each
  live episode). `total`: the steps expected (None: a count and its rate); decided
  episodes that stop early leave it short of its total. MJX and MuJoCo Warp step in one
  compiled program, so their bar shows the elapsed time only."""
  with tqdm(total=total, desc=description, unit="step", unit_scale=True, disable=disable,
            leave=leave, dynamic_ncols=True) as bar:
    token = _STEP_BAR.set(bar)
    try:
      yield bar
    finally:
      _STEP_BAR.reset(token)


def on_host(fn):
  """Runs fn's JAX work on the host CPU even where an accelerator is the default device:
  the CPU MuJoCo path's controls and metrics feed numpy, and compiling their small scans
  for a GPU would cost more than running them."""
  @functools.wraps(fn)
  def wrapper(*args, **kwargs):
    with jax.default_device(jax.devices("cpu")[0]):
      return fn(*args, **kwargs)
  return wrapper


class EpisodeState(NamedTuple):
  """What carries an MJX or Warp episode from one stretch of samples to the next
  (`Simulator.episode_advance`): MuJoCo's state between steps (time, qpos, qvel, act,
  the solver's warm start, the posts), the markers the slots follow, the spools and
  the running bookkeeping. Add a leading batch axis for batches."""

  time: jax.Array  # () s
  qpos: jax.Array  # (nq,)
  qvel: jax.Array  # (nv,)
  act: jax.Array  # (na,)
  qacc_warmstart: jax.Array  # (nv,)
  mocap_pos: jax.Array  # (n_posts, 3) m
  markers: jax.Array  # (n_markers, 3) m, at the last step's forward pass
  spool: jax.Array  # (n_actuators,) m, the last control
  work_abs: jax.Array  # () J
  work_signed: jax.Array  # () J
  max_speed2: jax.Array  # () m^2/s^2, running maximum
  unstable: jax.Array  # () bool, so far


def _episode_state(d: mjx.Data, markers, spool, work_abs, work_signed, max_speed2, unstable
                   ) -> EpisodeState:
  """The `EpisodeState` of data `d` (MuJoCo's state in it) and the bookkeeping beside it."""
  return EpisodeState(time=d.time, qpos=d.qpos, qvel=d.qvel, act=d.act,
                      qacc_warmstart=d.qacc_warmstart, mocap_pos=d.mocap_pos, markers=markers,
                      spool=spool, work_abs=work_abs, work_signed=work_signed,
                      max_speed2=max_speed2, unstable=unstable)


def _yaw_quat(yaw):
  return jnp.stack([jnp.cos(yaw / 2), 0.0 * yaw, 0.0 * yaw, jnp.sin(yaw / 2)])


class Simulator:
  """The robot in one scene, ready for MJX and CPU MuJoCo.

  Args:
    robot: the robot's structure (static).
    sim: numerical settings (static).
    terrain: "flat", "posts" (a row of `sim.n_posts` mocap posts) or a family of
      `terrain.FAMILIES`: post terrains carry their posts in `InitialCondition.post_xy`
      and the scene `layout.n_slots` mocap posts that follow the body (`terrain`, "Slots");
      ground terrains a height field whose heights each episode brings
      (`InitialCondition.heights`).
    physical: host physical values the model is compiled with (default: the default
      profile); every episode may carry its own (`rollout(..., physical=...)`).
    layout: the terrain's static sizes (terrain families only).
  """

  def __init__(self, robot: RobotParams = RobotParams(), sim: SimConfig = SimConfig(),
               terrain: str = "flat", physical: PhysicalParams | None = None,
               layout: TerrainLayout = TerrainLayout()):
    check_choice("terrain", terrain, TERRAINS)
    physical = physics.validate(physics.profile() if physical is None else physical, robot,
                                sim.dt)
    self.robot, self.sim, self.terrain, self.physical = robot, sim, terrain, physical
    self.terrain_layout = layout
    self.uses_slots = terrain in terrain_lib.POST_FAMILIES
    self.uses_hfield = terrain in terrain_lib.GROUND_FAMILIES
    self.n_posts = (sim.n_posts if terrain == "posts" else layout.n_slots if self.uses_slots
                    else 0)
    self.mj_model = model_lib.build_model(robot, sim, self.n_posts, physical,
                                          layout if self.uses_hfield else None)
    self.index = model_lib.model_index(self.mj_model, robot, physical)
    self.mjx_model = mjx.put_model(self._traced_friction_model(), impl="jax")
    self.layout = model_lib.sensor_layout(robot)
    self.bend_bound = model_lib.self_contact_bend_bound(robot)
    self._module_geoms = np.array([self.mj_model.geom(model_lib.module_name(i)).id
                                   for i in range(robot.n_modules)])
    self._half_cyl = self.mj_model.geom_size[self._module_geoms, 1]
    self._marker_sites = np.array([self.mj_model.site(f"marker_{k}").id
                                   for k in range(robot.n_modules + 1)])

  def _traced_friction_model(self) -> mujoco.MjModel:
    """The model with hinge friction of at least `physics.FRICTION_FLOOR`, so that MJX
    (which decides at put_model which dofs have friction rows) keeps the rows whose
    values episodes set (`physical`)."""
    m = copy.copy(self.mj_model)
    m.dof_frictionloss[self.index.hinge_dof] = np.maximum(
        m.dof_frictionloss[self.index.hinge_dof], physics.FRICTION_FLOOR)
    return m

  def device_model(self, backend: str) -> mjx.Model:
    """The mjx.Model that `backend` ("mjx" or "warp") steps; the Warp one is built once."""
    check_choice("backend", backend, DEVICE_BACKENDS)
    return self.mjx_model if backend == "mjx" else self.warp_model

  @functools.cached_property
  def warp_model(self) -> mjx.Model:
    """The MuJoCo Warp model (`mjx.put_model(impl="warp")`), built on first use: a
    simulator opens without warp-lang."""
    require_warp()
    if self.uses_hfield:
      # MJX passes MuJoCo Warp one hfield_data for every world and drops a batched
      # geom_dataid (docs/terrain.md, "What each backend supports for height fields"):
      # per-episode heights cannot reach it.
      raise ValueError(f"terrain {self.terrain!r} (a per-episode height field) runs on "
                       "backends 'mjx' and 'mujoco', not 'warp'")
    m = mjx.put_model(self._traced_friction_model(), impl="warp")
    # Warp prints a line per step and world when the solver stops at sim.iterations (as
    # designed, like MJX and C MuJoCo) or a buffer overflows; overflows are reported
    # through Trajectory.unstable instead (_warp_overflow).
    opt = m.opt.replace(_impl=m.opt._impl.replace(warn_overflow=0))  # noqa: SLF001
    return m.replace(opt=opt)

  def warp_sizes(self, n_worlds: int) -> dict:
    """MuJoCo Warp's buffer sizes for a batch of n_worlds: contacts (shared by the batch)
    and constraint rows (per environment: joint limits plus every contact's rows)."""
    m, per_env = self.mj_model, self.sim.warp_contacts_per_env
    condim = int(m.pair_dim.max()) if m.npair else 3
    rows_per_contact = condim if self.sim.cone == "elliptic" else 2 * (condim - 1)
    limits = int(m.jnt_limited.sum() + m.tendon_limited.sum())
    return {"naconmax": n_worlds * per_env, "njmax": limits + rows_per_contact * per_env}

  # --- time ---------------------------------------------------------------
  def steps_per_cycle(self, gait: GaitParams) -> int:
    """Whole physics steps in one gait cycle at the (host) gait frequency."""
    return int(round(1.0 / (float(gait.omega) * self.sim.dt)))

  # --- controller ---------------------------------------------------------
  def _physical(self, physical: PhysicalParams | None) -> PhysicalParams:
    return self.physical if physical is None else physical

  def episode_physical(self, physical: PhysicalParams | None, n: int) -> PhysicalParams:
    """Per-episode physical values of a batch of n: `physical`, or the simulator's for
    every episode (host float64 arrays)."""
    return physics.batch(self.physical, n) if physical is None else physical

  def template(self, gait: GaitParams) -> jax.Array:
    """The gait's tabulated template contact (`gait.template_contact_table`), which the
    controller's phased vertical compliance reads; computed once per episode."""
    return gait_lib.template_contact_table(gait, self.robot, self.sim.phase_reference)

  def host_templates(self, gaits: GaitParams) -> np.ndarray:
    """`template` of a batch of host gaits, (batch, TEMPLATE_PHASES, n_modules) bool, by
    one compiled function per process, once per distinct wave shape."""
    shapes = np.stack([np.broadcast_to(np.asarray(getattr(gaits, f), np.float64),
                                       np.shape(gaits.phase0)) for f in _WAVE_SHAPE], axis=-1)
    unique, index = np.unique(shapes.reshape(-1, len(_WAVE_SHAPE)), axis=0, return_inverse=True)
    table = _template_fn(self.robot, self.sim.phase_reference)
    tables = np.stack([np.asarray(table(*np.asarray(row, real_dtype()))) for row in unique])
    return tables[index.reshape(-1)]

  def cable_targets(self, t: jax.Array, gait: GaitParams, physical: PhysicalParams | None,
                    template: jax.Array) -> jax.Array:
    """Commanded cable lengths at time t, flattened in actuator order, m; `template`:
    `Simulator.template(gait)`."""
    return gait_lib.commanded_lengths(t, gait, self.robot, self._physical(physical),
                                      phase_reference=self.sim.phase_reference,
                                      template=template).reshape(-1)

  def spool_update(self, spool: jax.Array, step: jax.Array, gait: GaitParams,
                   physical: PhysicalParams | None, template: jax.Array) -> jax.Array:
    """Spool lengths (the actuators' ctrl) for physics step `step`."""
    physical = self._physical(physical)
    target = self.cable_targets(step * self.sim.dt, gait, physical, template)
    return gait_lib.servo_step(spool, target, physical.reel_speed * self.sim.dt)

  def spool_sequence(self, gait: GaitParams, n_steps: int, spool: jax.Array | None = None,
                     first_step: jax.Array | int = 0,
                     physical: PhysicalParams | None = None,
                     template: jax.Array | None = None) -> jax.Array:
    """Controls of steps first_step.. first_step+n_steps-1, (n_steps, n_actuators).

    `spool` is the spool state before `first_step` (default: the t = 0 command);
    `template` defaults to `Simulator.template(gait)`. This is the CPU MuJoCo path's input.
    """
    template = self.template(gait) if template is None else template

    def body(spool, step):
      spool = self.spool_update(spool, step, gait, physical, template)
      return spool, spool
    spool = self.cable_targets(0.0, gait, physical, template) if spool is None else spool
    _, seq = jax.lax.scan(body, spool, first_step + jnp.arange(n_steps))
    return seq

  # --- initial state ------------------------------------------------------
  def initial_qpos(self, gait: GaitParams, ic: InitialCondition,
                   physical: PhysicalParams | None = None) -> jax.Array:
    """Body in its commanded shape at t = 0 (each joint inside its bend limit), resting
    just above the ground, placed by `ic`."""
    m = self.mjx_model
    physical = self._physical(physical)
    alpha0 = gait_lib.commanded_angles(0.0, gait, self.robot, self.sim.phase_reference)
    limit = jnp.radians(jnp.asarray([
        physical.yaw_limit_deg if plane == HORIZONTAL else physical.pitch_limit_deg
        for plane in self.robot.joint_planes], dtype=alpha0.dtype))
    alpha0 = jnp.clip(alpha0, -limit, limit)
    qpos = jnp.asarray(self.mj_model.qpos0, dtype=alpha0.dtype).at[7:].set(alpha0)
    d = mjx.kinematics(m, mjx.make_data(m).replace(qpos=qpos))
    markers = d.site_xpos[self._marker_sites]
    centre = markers[:, :2].mean(axis=0)
    yaw = ic.heading - geometry.heading(markers)
    rot = jnp.array([[jnp.cos(yaw), -jnp.sin(yaw)], [jnp.sin(yaw), jnp.cos(yaw)]])
    root_xy = rot @ (qpos[:2] - centre) + ic.centre_xy
    # Lowest point of any capsule: segment end nearest the ground minus radius.
    axis_z = jnp.abs(d.geom_xmat[self._module_geoms, 2, 2])
    lowest = jnp.min(d.geom_xpos[self._module_geoms, 2] - self._half_cyl * axis_z)
    z = qpos[2] - lowest + self.robot.module_radius + _CLEARANCE
    return qpos.at[:3].set(jnp.concatenate([root_xy, z[None]])).at[3:7].set(_yaw_quat(yaw))

  def mocap_pos(self, ic: InitialCondition, markers: jax.Array | None = None) -> jax.Array:
    """Post positions (n_posts, 3) with their centres at mid-height; on a post terrain,
    the slots' for the body at `markers` (n_markers, 3) (`terrain.slot_positions`)."""
    if self.uses_slots:
      return terrain_lib.slot_positions(ic.post_xy, markers, self.n_posts,
                                        self.robot.post_height)
    h = jnp.full((self.n_posts, 1), self.robot.post_height / 2, dtype=ic.post_xy.dtype)
    return jnp.concatenate([ic.post_xy, h], axis=1)

  def markers_at(self, qpos: jax.Array) -> jax.Array:
    """Marker positions (n_markers, 3) of the body at `qpos`, m."""
    m = self.mjx_model
    return mjx.kinematics(m, mjx.make_data(m).replace(qpos=qpos)).site_xpos[self._marker_sites]

  def terrain_model(self, m: mjx.Model, ic: InitialCondition) -> mjx.Model:
    """`m` with this episode's ground heights (ground terrains; `m` itself otherwise)."""
    if not self.uses_hfield:
      return m
    data = terrain_lib.hfield_data(ic.heights, self.terrain_layout)
    return m.replace(hfield_data=data.astype(m.hfield_data.dtype))

  def _blank_data(self, m: mjx.Model, n_worlds: int) -> mjx.Data:
    """`mjx.make_data` for model `m`; a Warp model's with buffers for a batch of `n_worlds`
    episodes (`warp_sizes`)."""
    if m.impl == mjx.Impl.WARP:
      return mjx.make_data(self.mj_model, impl="warp", **self.warp_sizes(n_worlds))
    return mjx.make_data(m)

  def initial_data(self, gait: GaitParams, ic: InitialCondition, model: mjx.Model | None = None,
                   n_worlds: int = 1, physical: PhysicalParams | None = None,
                   template: jax.Array | None = None) -> mjx.Data:
    """The episode's state at t = 0 for `model` (default: the JAX one); a Warp model's data
    has buffers for a batch of `n_worlds` episodes (`warp_sizes`)."""
    m = self.mjx_model if model is None else model
    template = self.template(gait) if template is None else template
    d = self._blank_data(m, n_worlds)
    qpos = self.initial_qpos(gait, ic, physical)
    markers = self.markers_at(qpos) if self.uses_slots else None
    d = d.replace(qpos=qpos, mocap_pos=self.mocap_pos(ic, markers),
                  ctrl=self.cable_targets(0.0, gait, physical, template))
    return mjx.forward(m, d)

  # --- MJX rollout ----------------------------------------------------------
  def episode_model(self, ic: InitialCondition, model: mjx.Model | None = None,
                    physical: PhysicalParams | None = None) -> mjx.Model:
    """The mjx.Model an episode steps: `model` (default: the JAX one; `device_model`
    gives the Warp one) with the episode's physical values (`physics.mjx_model_with`) and
    ground heights."""
    return self.terrain_model(physics.mjx_model_with(
        self.mjx_model if model is None else model, self.index, self._physical(physical)), ic)

  def episode_start(self, gait: GaitParams, ic: InitialCondition, model: mjx.Model | None = None,
                    n_worlds: int = 1, physical: PhysicalParams | None = None,
                    template: jax.Array | None = None) -> EpisodeState:
    """The episode's `EpisodeState` at t = 0 (arguments as `rollout`'s). Pure and jit-able."""
    m = self.episode_model(ic, model, physical)
    template = self.template(gait) if template is None else template
    d = self.initial_data(gait, ic, m, n_worlds, physical, template)
    zero = jnp.zeros((), dtype=d.qpos.dtype)
    return _episode_state(d, d.sensordata[self.layout.markers].reshape(-1, 3), d.ctrl, zero,
                          zero, zero, jnp.zeros((), bool))

  def episode_advance(self, state: EpisodeState, gait: GaitParams, ic: InitialCondition,
                      first_sample, n_samples: int, sample_every: int,
                      model: mjx.Model | None = None, n_worlds: int = 1,
                      physical: PhysicalParams | None = None,
                      template: jax.Array | None = None) -> tuple[EpisodeState, Trajectory]:
    """Samples first_sample .. first_sample + n_samples - 1 of an episode from `state`
    (its state after sample first_sample - 1, or `episode_start`'s), and the state after
    them. Pure and jit-able; `first_sample` may be traced. Stepping an episode in several
    stretches gives the floats of one stretch: the state carries everything MuJoCo's
    step reads that the step before wrote."""
    physical = self._physical(physical)
    m = self.episode_model(ic, model, physical)
    lay, nj = self.layout, self.robot.n_joints
    template = self.template(gait) if template is None else template
    d = self._blank_data(m, n_worlds).replace(
        time=state.time, qpos=state.qpos, qvel=state.qvel, act=state.act,
        qacc_warmstart=state.qacc_warmstart, mocap_pos=state.mocap_pos, ctrl=state.spool)
    # The dtypes a step leaves (int64 index fields under jax_enable_x64, int32 from
    # make_data), so the scan's carry keeps its type; the step reads none of those fields.
    d = jax.tree.map(lambda x, like: x.astype(like.dtype), d, jax.eval_shape(mjx.step, m, d))

    def physics_step(carry, step):
      d, spool, work_abs, work_signed, vmax2, bad = carry
      new_spool = self.spool_update(spool, step, gait, physical, template)
      d = mjx.step(m, d.replace(ctrl=new_spool))
      step_abs, step_signed = cable_work_step(-d.sensordata[lay.cable_forces],
                                              new_spool - spool)
      work_abs, work_signed = work_abs + step_abs, work_signed + step_signed
      vmax2 = jnp.maximum(vmax2, speed_squared(d.qvel[:3]))
      bad = (bad | ~jnp.all(jnp.isfinite(d.qpos)) | ~jnp.all(jnp.isfinite(d.qvel))
             | _warp_overflow(d) | jnp.any(jnp.abs(d.qpos[7:]) > self.bend_bound))
      return (d, new_spool, work_abs, work_signed, vmax2, bad), None

    def sample(carry, first_step):
      d, markers, *rest = carry
      if self.uses_slots:  # each control interval: the posts nearest the body
        d = d.replace(mocap_pos=self.mocap_pos(ic, markers).astype(d.mocap_pos.dtype))
      steps = first_step + jnp.arange(sample_every)
      (d, *rest), _ = jax.lax.scan(physics_step, (d, *rest), steps)
      s = d.sensordata
      markers = s[lay.markers].reshape(-1, 3)
      spool, work_abs, work_signed, vmax2, bad = rest
      obs = (d.time - self.sim.dt, markers, s[lay.joint_angles],
             -s[lay.cable_forces].reshape(nj, 2), work_abs, work_signed, jnp.sqrt(vmax2), bad,
             d.qpos)
      return (d, markers, *rest), obs

    carry0 = (d, state.markers, state.spool, state.work_abs, state.work_signed,
              state.max_speed2, state.unstable)
    firsts = (first_sample + jnp.arange(n_samples)) * sample_every
    (d, *rest), obs = jax.lax.scan(sample, carry0, firsts)
    return _episode_state(d, *rest), Trajectory(*obs)

  def rollout(self, gait: GaitParams, ic: InitialCondition, n_samples: int,
              sample_every: int, model: mjx.Model | None = None, n_worlds: int = 1,
              physical: PhysicalParams | None = None,
              template: jax.Array | None = None) -> Trajectory:
    """One episode of n_samples * sample_every steps in MJX. Pure and jit-able.

    `model`: the mjx.Model to step (default: this simulator's JAX one; `device_model`
    gives the Warp one). `physical`: this episode's physical values (traced; default:
    the simulator's), written into the model's fields (`physics.mjx_model_with`).
    `n_worlds`: the size of the batch this episode is vmapped in, for Warp's buffers.
    `template`: the gait's `template` (computed here if not given).
    """
    template = self.template(gait) if template is None else template
    state = self.episode_start(gait, ic, model, n_worlds, physical, template)
    return self.episode_advance(state, gait, ic, 0, n_samples, sample_every, model, n_worlds,
                                physical, template)[1]

  def batch_episodes(self, n_samples: int, sample_every: int, backend: str = "mjx",
                     reduce=None):
    """Un-jitted function of a batch (gaits, ics, physical values; leading batch axis) on
    `backend`: each episode's Trajectory, or `reduce(traj, gait, ic, physical, template)` of
    it (e.g. its metrics; `template` the gait's `template`, computed once per episode),
    vmapped. Each episode steps a model with its own physical values."""
    model = self.device_model(backend)

    def batch(gaits: GaitParams, ics: InitialCondition, physical: PhysicalParams):
      n_worlds = ics.heading.shape[0]

      def one(gait, ic, phys):
        template = self.template(gait)
        traj = self.rollout(gait, ic, n_samples, sample_every, model, n_worlds, phys, template)
        return traj if reduce is None else reduce(traj, gait, ic, phys, template)
      return jax.vmap(one)(gaits, ics, physical)
    return batch

  def batch_rollout(self, n_samples: int, sample_every: int, backend: str = "mjx"):
    """Jitted `batch_episodes` (Trajectories) of (gaits, ics, physical); compiled once per
    (simulator, horizon, sampling, backend) by jax.jit's own cache."""
    self.device_model(backend)  # built here, not inside the trace (put_model makes arrays)
    return functools.partial(_batch_rollout, self, n_samples, sample_every, backend)

  # --- CPU MuJoCo rollout ---------------------------------------------------
  @on_host
  def mujoco_rollout(self, gait: GaitParams, ic: InitialCondition, n_samples: int,
                     sample_every: int, n_threads: int | None = None,
                     physical: PhysicalParams | None = None, decided_at=None,
                     check_every: int = 1) -> Trajectory:
    """The same episodes (leading batch axis) in C MuJoCo on a thread pool; numpy out.

    `physical`: per-episode values (leading batch axis; default: the simulator's), run
    on one MjModel per episode in the same `mujoco.rollout` call. Its controller and
    initial states are jitted for the host CPU (`on_host`). An episode's result does not
    depend on the batch it runs in: chunks and rollout calls split only whole episodes
    at fixed steps (CHUNK_STEPS), and every input is computed per episode.

    `decided_at(traj, gait, ic, physical)`: a pure per-episode function giving
    the sample from which nothing more is needed (or n_samples); asked every
    `check_every` samples, it stops the episodes it declares decided (their later samples
    stay zero). It must be causal: its answer, where below the samples on record, may not
    depend on later samples.
    """
    batch = int(np.shape(np.asarray(ic.heading))[0])
    physical = self.episode_physical(physical, batch)
    parts = []
    for first in range(0, batch, MAX_EPISODES_PER_CALL):
      pick = lambda x, a=first: jax.tree.map(  # noqa: E731
          lambda y: np.asarray(y)[a:a + MAX_EPISODES_PER_CALL], x)
      parts.append(self._mujoco_call(pick(gait), pick(ic), n_samples, sample_every,
                                     n_threads or os.cpu_count() or 1, pick(physical),
                                     decided_at, check_every))
    return Trajectory(*(np.concatenate(x) for x in zip(*parts)))

  def _mujoco_call(self, gait, ic, n_samples, sample_every, n_threads, physical,
                   decided_at, check_every) -> Trajectory:
    """`mujoco_rollout` of at most MAX_EPISODES_PER_CALL episodes."""
    if decided_at is not None and self.uses_slots:
      raise ValueError(f"terrain {self.terrain!r}: its slots follow every episode to the end; "
                       "decided episodes cannot stop")
    n_steps = n_samples * sample_every
    batch = int(np.shape(ic.heading)[0])
    template = self.host_templates(gait)
    qpos, mocap, spool0 = (np.asarray(x, dtype=np.float64)
                           for x in _host_initial_state(self, gait, ic, physical, template))
    models = physics.mj_models_with(self.mj_model, self.physical, self.index, physical)
    if self.uses_hfield:  # every episode its own heights, so its own model
      data = np.asarray(terrain_lib.hfield_data(jnp.asarray(ic.heights), self.terrain_layout),
                        np.float64)
      models = [copy.copy(mm) for mm in models]
      for mm, row in zip(models, data):
        mm.hfield_data[:] = row
    m = self.mj_model
    datas = [mujoco.MjData(m) for _ in range(n_threads)]
    state = mujoco_initial_states(m, qpos)

    lay, nj = self.layout, self.robot.n_joints
    take = np.arange(n_samples) * sample_every + sample_every - 1
    markers = np.zeros((batch, n_samples, self.robot.n_modules + 1, 3))
    angles = np.zeros((batch, n_samples, nj))
    tensions = np.zeros((batch, n_samples, nj, 2))
    work_abs, work_signed = np.zeros((batch, n_samples)), np.zeros((batch, n_samples))
    qpos_out = np.zeros((batch, n_samples, m.nq))
    max_speed, unstable = np.zeros((batch, n_samples)), np.zeros((batch, n_samples), bool)
    done_abs, done_signed = np.zeros(batch), np.zeros(batch)  # cumulative before this chunk
    vmax2, bad = np.zeros(batch), np.zeros(batch, bool)  # running, before this chunk
    # Post terrains refresh their slots every sample (control interval), so a chunk is one.
    chunk = (sample_every if self.uses_slots
             else max(1, round(CHUNK_STEPS / sample_every)) * sample_every)
    qpos_state = slice(1, 1 + m.nq)  # FULLPHYSICS: time, qpos, qvel, ...
    qvel_lin = slice(1 + m.nq, 1 + m.nq + 3)
    prev_spool = spool0
    live = np.arange(batch)  # episodes still stepped
    next_check = check_every
    for start in range(0, n_steps, chunk):
      stop = min(start + chunk, n_steps)
      # Controls (and decisions, below) of every episode of the call, the stopped ones'
      # unused: their jitted functions keep one shape, so the live count compiles nothing.
      controls = np.asarray(_host_controls(self, stop - start, gait,
                                           jnp.asarray(prev_spool, real_dtype()),
                                           jnp.full(batch, start), physical, template),
                            dtype=np.float64)[live]
      inputs, control_spec = mujoco_rollout_inputs(m, controls, mocap[live])
      states, sens = mujoco.rollout.rollout([models[i] for i in live], datas, state[live],
                                            inputs, control_spec=control_spec)
      if _STEP_BAR.get() is not None:
        _STEP_BAR.get().update(len(live) * (stop - start))
      tension = -sens[:, :, lay.cable_forces]
      spools = np.concatenate([prev_spool[live, None], controls], axis=1)
      step_abs, step_signed = cable_work_step(tension, np.diff(spools, axis=1))
      cum_abs = done_abs[live, None] + np.cumsum(step_abs, axis=1)
      cum_signed = done_signed[live, None] + np.cumsum(step_signed, axis=1)
      done_abs[live], done_signed[live] = cum_abs[:, -1], cum_signed[:, -1]
      run_vmax2 = np.maximum(vmax2[live, None], np.maximum.accumulate(
          speed_squared(states[:, :, qvel_lin]), axis=1))
      # C MuJoCo resets the data (time back to 0) when the state blows up.
      clock = np.concatenate([state[live, :1], states[:, :, 0]], axis=1)
      run_bad = bad[live, None] | np.logical_or.accumulate(
          (np.diff(clock, axis=1) <= 0) | ~np.all(np.isfinite(sens), axis=2)
          | np.any(np.abs(states[:, :, 1 + 7:1 + m.nq]) > self.bend_bound, axis=2), axis=1)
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
      if self.uses_slots:  # post terrains run to the end: `live` is every episode
        last = sens[:, -1, lay.markers].reshape(batch, -1, 3)
        mocap = np.asarray(_host_slots(self, ic, jnp.asarray(last, real_dtype())), np.float64)
      filled = int(np.searchsorted(take, stop))  # samples on record
      if decided_at is not None and filled >= next_check and filled < n_samples:
        next_check = filled + check_every
        so_far = Trajectory(time=np.broadcast_to(take * self.sim.dt, (batch, n_samples)),
                            markers=markers, joint_angles=angles, tensions=tensions,
                            cable_work_abs=work_abs, cable_work_signed=work_signed,
                            max_speed=max_speed, unstable=unstable)
        at_sample = np.asarray(_host_decided(decided_at, host_float(so_far), gait, ic,
                                             physical))
        live = live[at_sample[live] >= filled]
        if not len(live):
          break
    time = np.broadcast_to(take * self.sim.dt, (batch, n_samples)).copy()
    return Trajectory(time=time, markers=markers, joint_angles=angles, tensions=tensions,
                      cable_work_abs=work_abs, cable_work_signed=work_signed,
                      max_speed=max_speed, unstable=unstable, qpos=qpos_out)

  def run(self, gait: GaitParams, ic: InitialCondition, n_samples: int, sample_every: int,
          backend: str = "mjx", physical: PhysicalParams | None = None, decided_at=None,
          check_every: int = 1) -> Trajectory:
    """Batched episodes on the chosen backend, as numpy arrays; `physical`: per-episode
    values (leading batch axis), default the simulator's for every episode. With
    `decided_at` (`mujoco_rollout`), decided episodes stop: on CPU MuJoCo they leave the
    batch, on the device backends `compacting_rollout` moves the others into smaller
    batches."""
    check_choice("backend", backend, BACKENDS)
    check_int_range("n_samples", n_samples, 1, 10**7)
    check_int_range("sample_every", sample_every, 1, 10**7)
    check_int_range("check_every", check_every, 1, 10**7)
    physical = self.episode_physical(physical, int(np.shape(np.asarray(ic.heading))[0]))
    if backend == "mujoco":
      return self.mujoco_rollout(gait, ic, n_samples, sample_every, physical=physical,
                                 decided_at=decided_at, check_every=check_every)
    with jax.default_matmul_precision(self.sim.matmul_precision):
      if decided_at is None:
        out = self.batch_rollout(n_samples, sample_every, backend)(gait, ic, physical)
      else:
        out = compacting_rollout(self, backend, n_samples, sample_every, gait, ic, physical,
                                 decided_at, check_every)
    return jax.tree.map(np.asarray, out)


# --- decided episodes on the device backends ------------------------------------------

# Halvings of the batch `compacting_rollout` may move live episodes into, per backend: each
# size compiles its stepping function once, which costs MuJoCo Warp 8-19 s of XLA and MJX's
# JAX implementation 48-60 s on an H100 (benchmarks/README.md, throughput table).
COMPACTION_LEVELS = {"warp": 2, "mjx": 1}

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


def compacting_rollout(sim: Simulator, backend: str, n_samples: int, sample_every: int,
                       gaits: GaitParams, ics: InitialCondition, physical: PhysicalParams,
                       decided_at, check_every: int, sizes: tuple[int, ...] | None = None,
                       mesh=None) -> Trajectory:
  """Trajectories of a device-backend batch whose decided episodes stop stepping.

  The episodes advance `check_every` samples at a time (`Simulator.episode_advance`);
  after each stretch `decided_at` (see `Simulator.mujoco_rollout`) names the decided ones.
  Once the live ones fit the next smaller of `sizes` (default `compaction_sizes` with the
  backend's COMPACTION_LEVELS), their states are gathered into a batch of that size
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
  sizes = (compaction_sizes(batch, n_dev, COMPACTION_LEVELS[backend]) if sizes is None
           else tuple(sizes))
  sim.device_model(backend)  # built outside any trace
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
  model, n_worlds = sim.device_model(backend), ics.heading.shape[0]
  return jax.vmap(lambda g, c, p: sim.episode_start(g, c, model, n_worlds, p))(
      gaits, ics, physical)


def _compact_advance(sim, backend, n_samples, sample_every, state, gaits, ics, physical,
                     first_sample):
  model, n_worlds = sim.device_model(backend), ics.heading.shape[0]
  return jax.vmap(lambda s, g, c, p: sim.episode_advance(
      s, g, c, first_sample, n_samples, sample_every, model, n_worlds, p))(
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


_WAVE_SHAPE = ("amp_h", "xi_h", "amp_v", "xi_v")  # the gait fields a template depends on


@functools.lru_cache(maxsize=None)
def _template_fn(robot: RobotParams, phase_reference: str):
  """Jitted `gait.template_contact_table` of one wave shape (_WAVE_SHAPE), on the host."""
  @on_host
  @jax.jit
  def table(amp_h, xi_h, amp_v, xi_v):
    gait = GaitParams(amp_h=amp_h, xi_h=xi_h, amp_v=amp_v, xi_v=xi_v, omega=1.0, G=0.0, G_v=0.0)
    return gait_lib.template_contact_table(gait, robot, phase_reference)
  return table


def per_episode(fn, *batches):
  """fn mapped over the leading batch axis of its arguments one episode at a time
  (`lax.map`), not vectorized: each episode's floats then do not depend on the batch it
  runs in (a vmapped computation may round differently per batch size, and contact
  dynamics grow a last-bit difference into a different episode: benchmarks/README.md).
  Jit the caller."""
  return jax.lax.map(lambda a: fn(*a), batches)


@functools.partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _batch_rollout(sim: Simulator, n_samples: int, sample_every: int, backend: str, gaits,
                   ics, physical):
  return sim.batch_episodes(n_samples, sample_every, backend)(gaits, ics, physical)


@functools.partial(jax.jit, static_argnums=0)
def _host_initial_state(sim: Simulator, gaits, ics, physical, templates):
  """The CPU path's initial qpos, mocap positions and t = 0 controls, per episode."""
  def one(g, c, p, tm):
    qpos = sim.initial_qpos(g, c, p)
    markers = sim.markers_at(qpos) if sim.uses_slots else None
    return qpos, sim.mocap_pos(c, markers), sim.cable_targets(0.0, g, p, tm)
  return per_episode(one, gaits, ics, physical, templates)


def host_float(traj: Trajectory) -> Trajectory:
  """A CPU MuJoCo trajectory (float64) in JAX's default float, as its metrics read it."""
  dtype = real_dtype()
  return jax.tree.map(lambda x: x.astype(dtype) if x.dtype == np.float64 else x, traj)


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
  return per_episode(lambda g, s, first, p, tm: sim.spool_sequence(g, n_steps, s, first, p, tm),
                     gaits, spools, first_steps, physical, templates)


def warp_available() -> bool:
  """Whether MJX found warp-lang (the "warp" backend's needs)."""
  import mujoco.mjx.warp as mjx_warp  # noqa: PLC0415 (imported quietly with mjx above)
  return bool(mjx_warp.WARP_INSTALLED)


def require_warp() -> None:
  """Raises a clear error where the "warp" backend cannot run; keeps Warp's greeting and
  per-module compile messages off stdout (Warp logs them at INFO)."""
  if not warp_available():
    raise RuntimeError("backend 'warp' needs warp-lang (pip install 'mjx_sidewind[warp]'; "
                       "MJX 3.17 pins warp-lang 1.18.0)")
  if jax.config.jax_enable_x64:
    raise RuntimeError("backend 'warp' runs in float32: unset jax_enable_x64")
  import warp  # noqa: PLC0415

  warp.config.log_level = warp.LOG_WARNING


def _warp_overflow(d: mjx.Data) -> jax.Array:
  """MuJoCo Warp ran out of contact slots (the batch's) or constraint rows (this world's):
  its counters keep counting past the buffers. False for the JAX implementation."""
  if d.impl != mjx.Impl.WARP:
    return jnp.zeros((), bool)
  w = d._impl  # noqa: SLF001 (MJX exposes Warp's counters only here)
  return (w.nacon[0] > w.naconmax) | (w.nefc > w.njmax)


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


def cable_work_step(tension, spool_step):
  """The spools' work over one physics step, (|work|, signed work), J: the sums over the
  cables (last axis) of |T x dspool| and of -T x dspool (reeling in, dspool < 0, under
  tension T > 0 is positive work). Both backends' per-step bookkeeping (numpy or jax)."""
  return (tension * abs(spool_step)).sum(-1), -(tension * spool_step).sum(-1)


def speed_squared(linear_velocity):
  """Squared speed of linear velocities (..., 3), m^2/s^2; the peak speed is the square root
  of its running maximum (squared: the norm's derivative is 0/0 at rest, which would poison
  reverse mode). Both backends' per-step bookkeeping (numpy or jax)."""
  return (linear_velocity * linear_velocity).sum(-1)


def real_dtype():
  """JAX's default float: float32, or float64 under jax_enable_x64."""
  return jnp.result_type(float)


def batch_gait(gait: GaitParams, batch: int) -> GaitParams:
  """Broadcasts every gait field to shape (batch,) in the default float dtype."""
  return GaitParams(*(jnp.broadcast_to(jnp.asarray(x, dtype=real_dtype()), (batch,))
                      for x in gait))


def flat_initial_conditions(headings: np.ndarray, centres: np.ndarray | None = None
                            ) -> InitialCondition:
  """Initial conditions on flat ground: (B,) headings (rad), optional (B, 2) centres (m)."""
  dtype = real_dtype()
  headings = jnp.asarray(headings, dtype=dtype)
  batch = headings.shape[0]
  centres = jnp.zeros((batch, 2), dtype) if centres is None else jnp.asarray(centres, dtype)
  return InitialCondition(centre_xy=centres, heading=headings,
                          post_xy=jnp.zeros((batch, 0, 2), dtype))


def row_of_posts(spacing: float, n_posts: int, offset: float = 0.0, row_y: float = 0.0
                 ) -> np.ndarray:
  """Post centres (n_posts, 2) along the x axis at y = row_y, centred on x = offset, m."""
  x = (np.arange(n_posts) - (n_posts - 1) / 2) * spacing + offset
  return np.stack([x, np.full(n_posts, row_y)], axis=1)


def default_backend() -> str:
  """The fastest backend here for sweeps (docs/backends.md): MuJoCo Warp on an NVIDIA GPU
  (7.8x MJX on the post scene, H100), MJX on other accelerators, CPU MuJoCo on CPUs."""
  if _has_cuda() and warp_available():
    return "warp"
  return "mjx" if jax.default_backend() in ("gpu", "cuda", "rocm", "tpu") else "mujoco"


def _has_cuda() -> bool:
  try:
    return bool(jax.devices("cuda"))
  except RuntimeError:  # no CUDA backend in this jaxlib
    return False


def device_description(backend: str) -> str:
  """The devices a backend runs on in this process, as manifests and reports record them."""
  if backend in DEVICE_BACKENDS:
    return f"{jax.device_count()} x {jax.devices()[0].device_kind}"
  return f"CPU MuJoCo, {os.cpu_count()} threads, {platform.machine()}"


def sample_every_for(sim: SimConfig, interval_s: float) -> int:
  """Steps between samples for a sampling interval (s), at least one."""
  return max(1, int(math.floor(interval_s / sim.dt + 1e-9)))
