"""Episodes: initial state, open-loop cable controller and the pure MJX episode functions.

The controller is open loop: the commanded cable lengths depend on time and
the gait only, and each spool follows its command at no more than the no-load
reel speed (`gait.servo_step`). Every backend (`backends`) takes its controls from the
same jax function and its observables from the same MuJoCo sensors, so the
`Trajectory`s of one episode on two backends are directly comparable.

`Simulator` holds the model and the controller. `Simulator.rollout` is a pure
function of one episode on an mjx.Model (MJX's JAX implementation, or MuJoCo Warp's
through MJX: `DeviceModel` is what the step takes from the backend); the backends batch
it (`backends.device`) or run its CPU MuJoCo twin (`backends.cpu`). Changing any traced
value (G, gait, heading, posts) never recompiles.
"""

from __future__ import annotations

import contextlib
import contextvars
import copy
import dataclasses
import functools
import io
import math
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from tqdm import tqdm

__all__ = ["TERRAINS", "step_progress", "on_host", "EpisodeState", "Simulator", "per_episode",
           "host_float", "cable_work_step", "speed_squared", "real_dtype", "batch_gait",
           "flat_initial_conditions", "row_of_posts", "sample_every_for"]

# MJX's optional Warp backend prints to stdout when warp-lang is absent, which would corrupt
# `--json` output; MJX is imported here first (the only module that imports it), quietly.
with contextlib.redirect_stdout(io.StringIO()):
  from mujoco import mjx

from mjx_sidewind import gait as gait_lib
from mjx_sidewind import geometry
from mjx_sidewind import model as model_lib
from mjx_sidewind import physics
from mjx_sidewind import terrain as terrain_lib
from mjx_sidewind.params import HORIZONTAL, GaitParams, RobotParams, SimConfig
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.terrain import TerrainLayout
from mjx_sidewind.types import InitialCondition, Trajectory
from mjx_sidewind.validate import check_array, check_choice, check_instance, check_int_range

TERRAINS = ("flat", "posts", *terrain_lib.FAMILIES)
_CLEARANCE = 1e-3  # m between the lowest point of the body and the ground at t = 0
_STEP_BAR: contextvars.ContextVar = contextvars.ContextVar("step_bar", default=None)


@contextlib.contextmanager
def step_progress(description: str, total: int | None = None, disable: bool = False,
                  leave: bool = True):
  """A progress bar (tqdm, on stderr) of the environment-steps CPU MuJoCo runs inside the
  block: `backends.cpu.rollout` advances it after every chunk (about CHUNK_STEPS steps of
  each live episode; `advance_step_progress`). `total`: the steps expected (None: a count
  and its rate); decided episodes that stop early leave it short of its total. MJX and
  MuJoCo Warp step in one compiled program, so their bar shows the elapsed time only."""
  with tqdm(total=total, desc=description, unit="step", unit_scale=True, disable=disable,
            leave=leave, dynamic_ncols=True) as bar:
    token = _STEP_BAR.set(bar)
    try:
      yield bar
    finally:
      _STEP_BAR.reset(token)


def advance_step_progress(n_steps: int) -> None:
  """Adds n_steps environment steps to the enclosing `step_progress` bar, if any."""
  if _STEP_BAR.get() is not None:
    _STEP_BAR.get().update(n_steps)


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


def _no_overflow(d: mjx.Data) -> jax.Array:
  """MJX's JAX implementation has no fixed buffers to overflow."""
  return jnp.zeros((), bool)


@dataclasses.dataclass(frozen=True, eq=False)
class DeviceModel:
  """What an episode's MJX step takes from the backend stepping it (`backends`): the
  mjx.Model (before the episode's physical values), the blank data of an episode model
  (MuJoCo Warp's has buffers sized for its batch) and whether a step overflowed them."""

  model: mjx.Model
  make_data: Callable[[mjx.Model], mjx.Data] = mjx.make_data
  overflow: Callable[[mjx.Data], jax.Array] = _no_overflow


class Simulator:
  """The robot in one scene, ready for every backend: the model and the controller.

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
    self.mjx_model = mjx.put_model(self.traced_friction_model(), impl="jax")
    self.layout = model_lib.sensor_layout(robot)
    self.bend_bound = model_lib.self_contact_bend_bound(robot)
    self._module_geoms = np.array([self.mj_model.geom(model_lib.module_name(i)).id
                                   for i in range(robot.n_modules)])
    self._half_cyl = self.mj_model.geom_size[self._module_geoms, 1]
    self._marker_sites = np.array([self.mj_model.site(f"marker_{k}").id
                                   for k in range(robot.n_modules + 1)])
    m = self.mj_model
    hinges = [m.jnt_qposadr[m.joint(model_lib.joint_name(k)).id] for k in range(1, robot.n_modules)]
    spools = [m.jnt_qposadr[m.joint(model_lib.spool_name(k, side)).id]
              for k in range(1, robot.n_modules) for side in model_lib.SIDES]
    # The hinges' and the spools' coordinates, each a run of qpos in actuator order, and the
    # spools' velocities, a run of qvel.
    self.hinge_qpos = slice(hinges[0], hinges[-1] + 1)
    self.spool_qpos = slice(spools[0], spools[-1] + 1)
    assert list(range(m.nq))[self.hinge_qpos] == hinges
    assert list(range(m.nq))[self.spool_qpos] == spools
    spool_dofs = m.jnt_dofadr[m.actuator_trnid[:, 0]]
    self.spool_qvel = slice(spool_dofs[0], spool_dofs[-1] + 1)
    assert list(range(m.nv))[self.spool_qvel] == list(spool_dofs)

  def traced_friction_model(self) -> mujoco.MjModel:
    """The model with hinge friction of at least `physics.FRICTION_FLOOR`, so that MJX
    (which decides at put_model which dofs have friction rows) keeps the rows whose
    values episodes set (`physical`)."""
    m = copy.copy(self.mj_model)
    m.dof_frictionloss[self.index.hinge_dof] = np.maximum(
        m.dof_frictionloss[self.index.hinge_dof], physics.FRICTION_FLOOR)
    return m

  # --- time ---------------------------------------------------------------
  def steps_per_cycle(self, gait: GaitParams) -> int:
    """Whole physics steps in one gait cycle at the (host) gait frequency."""
    return int(round(1.0 / (float(gait.omega) * self.sim.dt)))

  # --- controller ---------------------------------------------------------
  def _physical(self, physical: PhysicalParams | None) -> PhysicalParams:
    return self.physical if physical is None else physical

  @staticmethod
  def spool_mass(physical: PhysicalParams):
    """A spool's inertia at the line, kg: its joint's armature and its body (numpy or jax)."""
    return physical.spool_inertia + physics.SPOOL_BODY_MASS_KG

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
                     first_step: jax.Array | int = 0, *,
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
  def initial_spools(self, alpha: jax.Array, gait: GaitParams, physical: PhysicalParams | None,
                     template: jax.Array) -> jax.Array:
    """Line let out at t = 0, m, in actuator order, with the joints at `alpha` (rad): each
    spool at its command, or where the span at `alpha` is longer (a joint its bend limit
    keeps from its commanded angle), there: every line starts taut or slack, never
    stretched, and the servo loop pulls by its position error from the first step."""
    span = gait_lib.geometric_lengths(alpha, self._physical(physical)).reshape(-1)
    return jnp.maximum(self.cable_targets(0.0, gait, physical, template), span)

  def initial_qpos(self, gait: GaitParams, ic: InitialCondition,
                   physical: PhysicalParams | None = None,
                   template: jax.Array | None = None) -> jax.Array:
    """Body in its commanded shape at t = 0 (each joint inside its bend limit), resting
    just above the ground, placed by `ic`; the spools as `initial_spools` lets them out."""
    m = self.mjx_model
    physical = self._physical(physical)
    template = self.template(gait) if template is None else template
    alpha0 = gait_lib.commanded_angles(0.0, gait, self.robot, self.sim.phase_reference)
    limit = jnp.radians(jnp.asarray([
        physical.yaw_limit_deg if plane == HORIZONTAL else physical.pitch_limit_deg
        for plane in self.robot.joint_planes], dtype=alpha0.dtype))
    alpha0 = jnp.clip(alpha0, -limit, limit)
    qpos = (jnp.asarray(self.mj_model.qpos0, dtype=alpha0.dtype).at[self.hinge_qpos].set(alpha0)
            .at[self.spool_qpos].set(self.initial_spools(alpha0, gait, physical, template)))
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

  def start_mocap_pos(self, ic: InitialCondition, qpos: jax.Array) -> jax.Array:
    """`mocap_pos` at an episode's start, the body at `qpos` (a post terrain's slots are
    placed around it)."""
    return self.mocap_pos(ic, self.markers_at(qpos) if self.uses_slots else None)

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

  def _device(self, device: DeviceModel | None) -> DeviceModel:
    return DeviceModel(self.mjx_model) if device is None else device

  def initial_data(self, gait: GaitParams, ic: InitialCondition,
                   device: DeviceModel | None = None, physical: PhysicalParams | None = None,
                   template: jax.Array | None = None) -> mjx.Data:
    """The episode's state at t = 0 on `device.model` as given (default: the JAX one)."""
    device = self._device(device)
    template = self.template(gait) if template is None else template
    d = device.make_data(device.model)
    d = d.replace(qpos=self.initial_qpos(gait, ic, physical, template),
                  ctrl=self.cable_targets(0.0, gait, physical, template))
    d = d.replace(mocap_pos=self.start_mocap_pos(ic, d.qpos))
    return mjx.forward(device.model, d)

  # --- MJX rollout ----------------------------------------------------------
  def episode_model(self, ic: InitialCondition, model: mjx.Model | None = None,
                    physical: PhysicalParams | None = None) -> mjx.Model:
    """The mjx.Model an episode steps: `model` (default: the JAX one; a backend's
    `DeviceModel.model`) with the episode's physical values (`physics.mjx_model_with`) and
    ground heights."""
    return self.terrain_model(physics.mjx_model_with(
        self.mjx_model if model is None else model, self.index, self._physical(physical)), ic)

  def episode_start(self, gait: GaitParams, ic: InitialCondition,
                    device: DeviceModel | None = None, physical: PhysicalParams | None = None,
                    template: jax.Array | None = None) -> EpisodeState:
    """The episode's `EpisodeState` at t = 0 (arguments as `rollout`'s). Pure and jit-able."""
    device = self._device(device)
    m = self.episode_model(ic, device.model, physical)
    template = self.template(gait) if template is None else template
    d = self.initial_data(gait, ic, dataclasses.replace(device, model=m), physical, template)
    zero = jnp.zeros((), dtype=d.qpos.dtype)
    return _episode_state(d, d.sensordata[self.layout.markers].reshape(-1, 3), d.ctrl, zero,
                          zero, zero, jnp.zeros((), bool))

  def episode_advance(self, state: EpisodeState, gait: GaitParams, ic: InitialCondition,
                      first_sample, n_samples: int, sample_every: int, *,
                      device: DeviceModel | None = None,
                      physical: PhysicalParams | None = None,
                      template: jax.Array | None = None) -> tuple[EpisodeState, Trajectory]:
    """Samples first_sample .. first_sample + n_samples - 1 of an episode from `state`
    (its state after sample first_sample - 1, or `episode_start`'s), and the state after
    them. Pure and jit-able; `first_sample` may be traced. Stepping an episode in several
    stretches gives the floats of one stretch: the state carries everything MuJoCo's
    step reads that the step before wrote."""
    device = self._device(device)
    physical = self._physical(physical)
    m = self.episode_model(ic, device.model, physical)
    lay, nj = self.layout, self.robot.n_joints
    template = self.template(gait) if template is None else template
    d = device.make_data(m).replace(
        time=state.time, qpos=state.qpos, qvel=state.qvel, act=state.act,
        qacc_warmstart=state.qacc_warmstart, mocap_pos=state.mocap_pos, ctrl=state.spool)
    # The dtypes a step leaves (int64 index fields under jax_enable_x64, int32 from
    # make_data), so the scan's carry keeps its type; the step reads none of those fields.
    d = jax.tree.map(lambda x, like: x.astype(like.dtype), d, jax.eval_shape(mjx.step, m, d))

    dt = self.sim.dt
    # The episode's spool inertia and back-EMF, once (the step's loop invariants).
    spool_mass, back_emf = self.spool_mass(physical), physics.back_emf_damping(physical)

    def tensions(d):  # the lines' over the step just taken
      return model_lib.cable_tensions(d.sensordata, d.qvel[self.spool_qvel], lay, spool_mass,
                                      back_emf, dt)

    def physics_step(carry, step):
      d, spool, work_abs, work_signed, vmax2, bad = carry
      new_spool = self.spool_update(spool, step, gait, physical, template)
      d = mjx.step(m, d.replace(ctrl=new_spool))
      step_abs, step_signed = cable_work_step(tensions(d), d.qvel[self.spool_qvel] * dt)
      work_abs, work_signed = work_abs + step_abs, work_signed + step_signed
      vmax2 = jnp.maximum(vmax2, speed_squared(d.qvel[:3]))
      bad = (bad | ~jnp.all(jnp.isfinite(d.qpos)) | ~jnp.all(jnp.isfinite(d.qvel))
             | device.overflow(d) | jnp.any(jnp.abs(d.qpos[self.hinge_qpos]) > self.bend_bound))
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
             tensions(d).reshape(nj, 2), work_abs, work_signed, jnp.sqrt(vmax2), bad,
             d.qpos)
      return (d, markers, *rest), obs

    carry0 = (d, state.markers, state.spool, state.work_abs, state.work_signed,
              state.max_speed2, state.unstable)
    firsts = (first_sample + jnp.arange(n_samples)) * sample_every
    (d, *rest), obs = jax.lax.scan(sample, carry0, firsts)
    return _episode_state(d, *rest), Trajectory(*obs)

  def rollout(self, gait: GaitParams, ic: InitialCondition, n_samples: int,
              sample_every: int, *, device: DeviceModel | None = None,
              physical: PhysicalParams | None = None,
              template: jax.Array | None = None) -> Trajectory:
    """One episode of n_samples * sample_every steps in MJX. Pure and jit-able.

    `device`: what the step takes from its backend (default: this simulator's JAX model;
    the backends' `step_model` gives theirs, e.g. MuJoCo Warp's with buffers for its
    batch). `physical`: this episode's physical values (traced; default: the
    simulator's), written into the model's fields (`physics.mjx_model_with`).
    `template`: the gait's `template` (computed here if not given).
    """
    template = self.template(gait) if template is None else template
    state = self.episode_start(gait, ic, device, physical, template)
    return self.episode_advance(state, gait, ic, 0, n_samples, sample_every, device=device,
                                physical=physical, template=template)[1]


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


def host_float(traj: Trajectory) -> Trajectory:
  """A CPU MuJoCo trajectory (float64) in JAX's default float, as its metrics read it."""
  dtype = real_dtype()
  return jax.tree.map(lambda x: x.astype(dtype) if x.dtype == np.float64 else x, traj)



def cable_work_step(tension, spool_step):
  """The spools' work over one physics step, (|work|, signed work), J: the sums over the
  cables (last axis) of |T x dspool| and of -T x dspool (reeling in, dspool < 0, under
  tension T > 0 is positive work), T the line's tension over the step and dspool the line
  let out (the spool's speed after the step times dt, as the integrator moves it). Both
  backends' per-step bookkeeping (numpy or jax)."""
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
  check_instance("gait", gait, GaitParams, "e.g. mjx_sidewind.reference_gait()")
  check_int_range("batch", batch, 1, 10**9)
  return GaitParams(*(jnp.broadcast_to(jnp.asarray(x, dtype=real_dtype()), (batch,))
                      for x in gait))


def flat_initial_conditions(headings: np.ndarray, centres: np.ndarray | None = None
                            ) -> InitialCondition:
  """Initial conditions on flat ground: (B,) headings (rad), optional (B, 2) centres (m)."""
  dtype = real_dtype()
  headings = jnp.asarray(check_array("headings", headings, (None,),
                                     "one heading per episode, rad"), dtype=dtype)
  batch = headings.shape[0]
  centres = jnp.zeros((batch, 2), dtype) if centres is None else jnp.asarray(check_array(
      "centres", centres, (batch, 2), "one (x, y) per heading, m"), dtype)
  return InitialCondition(centre_xy=centres, heading=headings,
                          post_xy=jnp.zeros((batch, 0, 2), dtype))


def row_of_posts(spacing: float, n_posts: int, offset: float = 0.0, row_y: float = 0.0
                 ) -> np.ndarray:
  """Post centres (n_posts, 2) along the x axis at y = row_y, centred on x = offset, m."""
  x = (np.arange(n_posts) - (n_posts - 1) / 2) * spacing + offset
  return np.stack([x, np.full(n_posts, row_y)], axis=1)


def sample_every_for(sim: SimConfig, interval_s: float) -> int:
  """Steps between samples for a sampling interval (s), at least one."""
  return max(1, int(math.floor(interval_s / sim.dt + 1e-9)))
