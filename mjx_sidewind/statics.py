"""The body's static stiffness: the template pose held by its cables under a lateral force.

What compliance G means (model §4, after the source): at G = 0 every joint is held both
ways by its two exact cables, so a load deflects it only as far as the servo loop's
stiffness lets the cable that stretches; at G = 0.5 a joint yields to a larger bend (its
outside cable is loosened) but not to a smaller one; at G = 1 it yields both ways, by
amounts that differ with the side. `hold` measures it: CPU MuJoCo, the head module fixed
to the world, no gravity and no contact, every joint set to the template at one phase and
every spool to the cable law's commanded length, brought to rest (the held pose), then a
force (N, world frame) at one module's centre, stepped until the body is at rest again. `servo_deflection` is the prediction
from the servo loop alone: joint k carries the torque tau_k of the force about its axis,
and balances it with its two cables, each pulling kp x its stretch past the commanded
length (up to the tension limit; model §3's lengths, whose slope is the moment arm
r sin(phi -+ alpha/2)), and the skin's joint stiffness; a cable already stretched in the
held pose (holding the skin's torque) resists first. The hinge's dry friction is left out
of both: MuJoCo's friction loss is a soft constraint through which a loaded joint creeps
toward the rest pose of the stiffnesses alone (measured: 0.06 deg in 4 s, 0.4 deg in
12 s), so with it the body never comes to rest within SETTLE_S.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import mujoco
import numpy as np
from scipy.optimize import brentq

from mjx_sidewind import gait as gait_lib
from mjx_sidewind import model as model_lib
from mjx_sidewind import physics
from mjx_sidewind.params import GaitParams, RobotParams, SimConfig, gait_from_values
from mjx_sidewind.physics import PhysicalParams

__all__ = ["Hold", "hold", "lateral_force", "servo_deflection"]

SETTLE_S = 6.0  # s of simulated time to come to rest (measured: joint speeds under 1e-4 rad/s)
# Hinge damping of the static solve, N m s/rad: a joint free to yield (G >= 0.5) swings
# without it for longer than SETTLE_S; damping does not move the rest pose.
STATIC_DAMPING = 0.5


class Hold(NamedTuple):
  """One static load case (numpy, per joint 1..n_joints; angles in rad)."""

  commanded: np.ndarray  # template angles at the phase
  held: np.ndarray  # joint angles at rest without the force (the commanded ones where the
  # bend limit allows them)
  deflection: np.ndarray  # joint angles at rest under the force minus `held`
  torque: np.ndarray  # the force's torque about each joint's axis in the held pose, N m
  lengths: np.ndarray  # commanded (left, right) cable lengths, (n_joints, 2), m
  residual_speed: float  # largest joint speed at the end, rad/s (0 at rest)


@functools.lru_cache(maxsize=8)
def _held_model(robot: RobotParams, sim: SimConfig, physical: PhysicalParams):
  """The robot welded at its head, without gravity or contact, at the episodes' step (its
  lines' impedances for the fixed head: `model.set_lines`); compiled once per values."""
  spec = model_lib.build_spec(robot, sim, 0, physical)
  spec.option.gravity = [0.0, 0.0, 0.0]
  spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
  spec.delete(spec.joint("root"))  # the head fixed to the world (a weld would be soft)
  model_lib.set_lines(spec, robot, sim, physical)
  m = spec.compile()
  hinge = m.jnt_dofadr[m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE]
  m.dof_damping[hinge] += STATIC_DAMPING
  m.dof_frictionloss[:] = 0.0
  return m


@functools.partial(jax.jit, static_argnums=(2, 3))
def _commands(gait: GaitParams, physical: PhysicalParams, robot: RobotParams,
              phase_reference: str):
  """Template angles and commanded cable lengths at t = 0 (one compile per structure)."""
  table = gait_lib.template_contact_table(gait, robot, phase_reference)
  return (gait_lib.commanded_angles(0.0, gait, robot, phase_reference),
          gait_lib.commanded_lengths(0.0, gait, robot, physical, phase_reference=phase_reference,
                                     template=table))


def _hinges(m: mujoco.MjModel, robot: RobotParams) -> np.ndarray:
  """Joint ids of hinges 1..n_joints (their qpos and dof addresses are these ids' too: the
  head is fixed, so the hinges lead every array)."""
  ids = np.array([m.joint(model_lib.joint_name(k)).id for k in range(1, robot.n_modules)])
  assert np.array_equal(m.jnt_qposadr[ids], ids) and np.array_equal(m.jnt_dofadr[ids], ids)
  return ids


def _pose(m: mujoco.MjModel, gait: GaitParams, robot: RobotParams, sim: SimConfig,
          physical: PhysicalParams) -> tuple[mujoco.MjData, np.ndarray, np.ndarray]:
  """Data in the template pose with spools at their commanded lengths; (data, angles, ctrl)."""
  alpha, ctrl = _commands(gait, physical, robot, sim.phase_reference)
  alpha, ctrl = np.asarray(alpha, np.float64), np.asarray(ctrl, np.float64).reshape(-1)
  d = mujoco.MjData(m)
  hinges, spools = _hinges(m, robot), m.jnt_qposadr[m.actuator_trnid[:, 0]]
  d.qpos[hinges] = np.clip(alpha, m.jnt_range[hinges, 0], m.jnt_range[hinges, 1])  # no snap off a stop
  # The spools let out as much line as the commands, or the span where a stop holds a joint
  # short of its command (`rollout.Simulator.initial_spools`).
  span = np.asarray(gait_lib.geometric_lengths(d.qpos[hinges], physical), np.float64).reshape(-1)
  d.qpos[spools] = np.maximum(ctrl, span)
  d.ctrl[:] = ctrl
  mujoco.mj_forward(m, d)
  return d, alpha, ctrl


def lateral_force(m: mujoco.MjModel, d: mujoco.MjData, module: int, magnitude: float
                  ) -> np.ndarray:
  """A horizontal force (3,), N, at right angles to `module`'s axis (its local +y side for
  magnitude > 0)."""
  body = m.body(model_lib.module_name(module)).id
  side = d.xmat[body].reshape(3, 3)[:, 1].copy()
  side[2] = 0.0
  return magnitude * side / np.linalg.norm(side)


def hold(G: float, force: float, module: int = 6, phase: float = 0.0, *,
         physical: PhysicalParams | None = None, robot: RobotParams = RobotParams(),
         sim: SimConfig = SimConfig(), gait: GaitParams | None = None) -> Hold:
  """The template pose at `phase` (rad) of the reference gait (or `gait`) with compliance
  `G`, a lateral force of `force` N (`lateral_force`) at module `module`'s centre; joint
  deflections at rest. `physical` defaults to the default profile."""
  physical = physics.profile() if physical is None else physical
  base = gait_from_values({}, 1.0) if gait is None else gait
  gait = jax.tree.map(float, base._replace(G=G, phase0=phase))
  m = _held_model(robot, sim, physical)
  d, alpha, ctrl = _pose(m, gait, robot, sim, physical)
  steps = int(round(SETTLE_S / m.opt.timestep))
  for _ in range(steps):  # at rest without the force first
    mujoco.mj_step(m, d)
  hinges = _hinges(m, robot)
  held = d.qpos[hinges].copy()
  f = lateral_force(m, d, module, force)
  body = m.body(model_lib.module_name(module)).id
  # Joints 1..module lie between the fixed head and the force; the others carry none.
  torque = np.array([np.cross(d.xipos[body] - d.xanchor[j], f) @ d.xaxis[j]
                     if j < module else 0.0 for j in range(robot.n_joints)])
  d.xfrc_applied[body, :3] = f
  for _ in range(steps):
    mujoco.mj_step(m, d)
  return Hold(commanded=alpha, held=held, deflection=d.qpos[hinges] - held, torque=torque,
              lengths=ctrl.reshape(-1, 2), residual_speed=float(np.max(np.abs(d.qvel[hinges]))))


def _cable_torque(beta: float, lengths: np.ndarray, physical: PhysicalParams) -> float:
  """Torque of a joint's two cables at joint angle beta (rad), N m: each pulls kp x its
  stretch past its commanded length, up to the tension limit, through model §3's geometry."""
  r, phi = float(physical.anchor_radius), math.radians(float(physical.anchor_angle_deg))
  length = np.array([2 * r * math.cos(phi - beta / 2), 2 * r * math.cos(phi + beta / 2)])
  slope = np.array([r * math.sin(phi - beta / 2), -r * math.sin(phi + beta / 2)])
  tension = np.clip(float(physical.cable_stiffness) * (length - lengths), 0.0,
                    float(physical.max_tension))
  return float(-tension @ slope)


def servo_deflection(case: Hold, physical: PhysicalParams | None = None) -> np.ndarray:
  """Each joint's deflection predicted from the servo loop, rad (module docstring): the
  angle where the force's torque, the cables' and the skin's balance, less the angle
  where the cables and the skin alone balance; NaN where they do not balance within 0.3 rad
  of the held pose (a joint on its stop, or one whose cable is loosened)."""
  physical = physics.profile() if physical is None else physical
  skin = float(physical.joint_stiffness)

  def rest(j: int, torque: float) -> float:
    balance = lambda b: torque + _cable_torque(b, case.lengths[j], physical) - skin * b  # noqa: E731
    low, high = case.held[j] - 0.3, case.held[j] + 0.3
    if balance(low) * balance(high) > 0:
      return math.nan
    return brentq(balance, low, high, xtol=1e-12)

  return np.array([rest(j, case.torque[j]) - rest(j, 0.0) for j in range(len(case.held))])
