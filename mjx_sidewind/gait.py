"""Gait template, cable geometry and the compliance law (SPEC §2-4). Pure jax.numpy.

All functions are jit-able and differentiable in the gait parameters. Angles
are in rad, lengths in m, time in s. Cable arrays have shape
(..., n_joints, 2) with the last axis ordered (left, right), matching the
actuator order of `mjx_sidewind.model`.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_sidewind.params import HORIZONTAL, VERTICAL, GaitParams, RobotParams
from mjx_sidewind.physics import PhysicalParams


def wave_coordinate(robot: RobotParams, phase_reference: str) -> np.ndarray:
  """Position u in (0, 1] of each joint along its wave, shape (n_joints,).

  "plane_index" (SPEC §2 default): u = j / N for the j-th joint (from 1) of
  its plane. "body_position": u = k / n_joints for the k-th joint of the body,
  so both waves share the body's arc-length coordinate.
  """
  u = np.zeros(robot.n_joints)
  if phase_reference == "plane_index":
    for plane in (HORIZONTAL, VERTICAL):
      ids = robot.plane_joint_ids(plane)
      u[ids] = np.arange(1, len(ids) + 1) / max(len(ids), 1)
  elif phase_reference == "body_position":
    u[:] = np.arange(1, robot.n_joints + 1) / robot.n_joints
  else:
    raise ValueError(f"phase_reference = {phase_reference!r} is not one of "
                     "'plane_index', 'body_position'")
  return u


def _per_joint(robot: RobotParams, horizontal, vertical) -> jax.Array:
  """Broadcasts a (horizontal, vertical) pair of scalars onto the joints."""
  is_h = jnp.asarray([p == HORIZONTAL for p in robot.joint_planes])
  return jnp.where(is_h, horizontal, vertical)


def commanded_angles(t: jax.Array, gait: GaitParams, robot: RobotParams,
                     phase_reference: str) -> jax.Array:
  """Template joint angles alpha(t), shape (n_joints,), rad (SPEC §2)."""
  u = jnp.asarray(wave_coordinate(robot, phase_reference))
  amp = _per_joint(robot, gait.amp_h, gait.amp_v)
  xi = _per_joint(robot, gait.xi_h, gait.xi_v)
  lag = _per_joint(robot, 0.0, math.pi / 2)  # vertical wave a quarter period behind
  return amp * jnp.sin(2 * math.pi * xi * u - 2 * math.pi * gait.omega * t - gait.phase0 - lag)


def geometric_lengths(alpha: jax.Array, physical: PhysicalParams) -> jax.Array:
  """Exact (left, right) cable lengths at joint angle alpha, shape alpha.shape + (2,) (SPEC §3)."""
  r, phi = physical.anchor_radius, jnp.radians(physical.anchor_angle_deg)
  left = 2 * r * jnp.cos(-alpha / 2 + phi)
  right = 2 * r * jnp.cos(alpha / 2 + phi)
  return jnp.stack([left, right], axis=-1)


def compliant_lengths(alpha: jax.Array, amp: jax.Array, G: jax.Array,
                      physical: PhysicalParams) -> jax.Array:
  """Commanded (left, right) cable lengths under compliance G (SPEC §4).

  gamma = (2G - 1) * amp. Below its threshold each cable follows its exact
  length; beyond it, it is loosened at l0 per rad from the exact length at
  min(amp, gamma).
  """
  l0 = physical.loosening_rate
  gamma = (2 * G - 1) * amp
  knee = jnp.minimum(amp, gamma)
  exact = geometric_lengths(alpha, physical)
  left_knee = geometric_lengths(-knee, physical)[..., 0]
  right_knee = geometric_lengths(knee, physical)[..., 1]
  left = jnp.where(alpha <= -gamma, exact[..., 0], left_knee + l0 * (gamma + alpha))
  right = jnp.where(alpha >= gamma, exact[..., 1], right_knee + l0 * (gamma - alpha))
  return jnp.stack([left, right], axis=-1)


def commanded_lengths(t: jax.Array, gait: GaitParams, robot: RobotParams,
                      physical: PhysicalParams, phase_reference: str) -> jax.Array:
  """Commanded cable lengths at time t, shape (n_joints, 2), m."""
  alpha = commanded_angles(t, gait, robot, phase_reference)
  amp = _per_joint(robot, gait.amp_h, gait.amp_v)
  G = _per_joint(robot, gait.G, gait.G_v)
  return compliant_lengths(alpha, amp, G, physical)


def servo_step(spool: jax.Array, target: jax.Array, max_step) -> jax.Array:
  """Moves spool lengths toward target by at most max_step (the reel-speed limit), m."""
  return spool + jnp.clip(target - spool, -max_step, max_step)


def max_cable_rate_per_hz(physical: PhysicalParams, gait: GaitParams) -> float:
  """Upper bound of |dL/dt| over the gait, per Hz of omega, m/s/Hz.

  |dL/dalpha| <= r for an exact cable and = l0 for a loosened one (SPEC §3),
  and |dalpha/dt| <= 2*pi*omega*A; the bound is attained by a loosened cable
  as its joint crosses alpha = 0 (any G >= 0.5).
  """
  slope = max(float(physical.anchor_radius), float(physical.loosening_rate))
  amp = max(float(gait.amp_h), float(gait.amp_v))
  return slope * 2 * math.pi * amp


def trackable_frequency(physical: PhysicalParams, gait: GaitParams, margin: float) -> float:
  """The largest omega (Hz) whose peak cable rate is `margin` x the no-load reel speed.

  For the reference gait: 0.8 * 28.35 mm/s / (41.8 mm * 2*pi * 1.309 rad/Hz) = 0.066 Hz,
  a 15.2 s gait cycle.
  """
  rate = max_cable_rate_per_hz(physical, gait)
  if rate <= 0:
    raise ValueError("the gait's amplitudes amp_h and amp_v are both 0: no cable moves, so no "
                     "trackable frequency follows; give omega")
  return margin * float(physical.reel_speed) / rate
