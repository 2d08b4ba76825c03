"""Gait template, cable geometry and the compliance law (model §2-4). Pure jax.numpy.

All functions are jit-able and differentiable in the gait parameters. Angles
are in rad, lengths in m, time in s. Cable arrays have shape
(..., n_joints, 2) with the last axis ordered (left, right), matching the
actuator order of `mjx_sidewind.model`.

Vertical compliance (`params.VERTICAL_STRATEGIES`) generalizes model §4 per cable:
the cable outside a vertical joint's commanded bend (it stops the joint bending
further: lifting its lifted segments higher) follows model §4's rule with G_v, the
inside one (it stops the joint flattening: drooping) with droop_ratio x G_v, and
both looseness values are scaled by 1 - vertical_phased while the template lifts
one of the joint's two modules (`template_contact`, the commanded shape resting on
flat ground). Each rule at G_v = 0 gives the exact lengths.
"""

from __future__ import annotations

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_sidewind import physics
from mjx_sidewind.params import (GAIT_PARAMETERS, HORIZONTAL, REEL_SPEED_MARGIN, VERTICAL,
                                  GaitParams, RobotParams, gait_from_values)
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.validate import check_instance, check_range

__all__ = ["TEMPLATE_CONTACT_MARGIN", "TEMPLATE_PHASES", "wave_coordinate", "commanded_angles",
           "geometric_lengths", "compliant_lengths", "body_points", "template_contact",
           "template_contact_table", "template_contact_at", "vertical_gate", "commanded_lengths",
           "servo_step", "max_cable_rate_per_hz", "trackable_frequency", "reference_gait"]


# float32 rounding of positions of order 1 m: coplanar points within this of a face's
# plane are on it (m), and triangles of smaller doubled area are degenerate (m^2).
_HEIGHT_TOLERANCE, _AREA_TOLERANCE = 1e-6, 1e-8
TEMPLATE_CONTACT_MARGIN = 0.005  # m, as types.ExperimentConfig.ground_margin
# Phases per gait cycle at which the template's contact is tabulated: a 0.23 s step of
# the 15 s reference cycle, fine beside the seconds a spool takes to take up slack.
TEMPLATE_PHASES = 64


def wave_coordinate(robot: RobotParams, phase_reference: str) -> np.ndarray:
  """Position u in (0, 1] of each joint along its wave, shape (n_joints,).

  "plane_index" (model §2 default): u = j / N for the j-th joint (from 1) of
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
  """Template joint angles alpha(t), shape (n_joints,), rad (model §2)."""
  u = jnp.asarray(wave_coordinate(robot, phase_reference))
  amp = _per_joint(robot, gait.amp_h, gait.amp_v)
  xi = _per_joint(robot, gait.xi_h, gait.xi_v)
  lag = _per_joint(robot, 0.0, math.pi / 2)  # vertical wave a quarter period behind
  return amp * jnp.sin(2 * math.pi * xi * u - 2 * math.pi * gait.omega * t - gait.phase0 - lag)


def geometric_lengths(alpha: jax.Array, physical: PhysicalParams) -> jax.Array:
  """Exact (left, right) cable lengths at joint angle alpha, shape alpha.shape + (2,) (model §3)."""
  r, phi = physical.anchor_radius, jnp.radians(physical.anchor_angle_deg)
  left = 2 * r * jnp.cos(-alpha / 2 + phi)
  right = 2 * r * jnp.cos(alpha / 2 + phi)
  return jnp.stack([left, right], axis=-1)


def compliant_lengths(alpha: jax.Array, amp: jax.Array, G: jax.Array,
                      physical: PhysicalParams, G_flatten: jax.Array | None = None) -> jax.Array:
  """Commanded (left, right) cable lengths under compliance G (model §4).

  gamma = (2G - 1) * amp. Below its threshold each cable follows its exact
  length; beyond it, it is loosened at l0 per rad from the exact length at
  min(amp, gamma). `G_flatten` (default G, the source's law) replaces G for the
  cable on the inside of the commanded bend, the one that stops the joint from
  flattening; G stays for the outside one, which stops it from bending further (at
  alpha = 0 both are outside: any move is a larger bend).
  Either at 0 keeps its cable exact over the commanded range |alpha| <= amp. Both lengths
  are `physical.cable_slack` longer than the law's (free play; 0 in every profile).
  """
  l0 = physical.loosening_rate
  G_left, G_right = G, G
  if G_flatten is not None:  # left is outside for alpha > 0, right for alpha < 0, both at 0
    G_left, G_right = jnp.where(alpha >= 0, G, G_flatten), jnp.where(alpha <= 0, G, G_flatten)
  gamma_left, gamma_right = (2 * G_left - 1) * amp, (2 * G_right - 1) * amp
  exact = geometric_lengths(alpha, physical)
  left_knee = geometric_lengths(-jnp.minimum(amp, gamma_left), physical)[..., 0]
  right_knee = geometric_lengths(jnp.minimum(amp, gamma_right), physical)[..., 1]
  left = jnp.where(alpha <= -gamma_left, exact[..., 0], left_knee + l0 * (gamma_left + alpha))
  right = jnp.where(alpha >= gamma_right, exact[..., 1], right_knee + l0 * (gamma_right - alpha))
  return jnp.stack([left, right], axis=-1) + physical.cable_slack


def _rotation(axis: str, angle: jax.Array) -> jax.Array:
  """Rotation matrix (3, 3) by `angle` (rad) about the body's local z ("yaw") or y ("pitch")."""
  c, s = jnp.cos(angle), jnp.sin(angle)
  one, zero = jnp.ones_like(angle), jnp.zeros_like(angle)
  if axis == HORIZONTAL:
    rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
  else:
    rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
  return jnp.stack([jnp.stack(r) for r in rows])


def body_points(alpha: jax.Array, robot: RobotParams) -> tuple[jax.Array, jax.Array]:
  """The body at joint angles alpha in the head module's frame: its n_modules + 1 hinge
  points (head tip, hinges, tail tip; the markers of `mjx_sidewind.model`), (n + 1, 3),
  m, and each module's up axis (local z), (n, 3)."""
  rotation = jnp.eye(3, dtype=alpha.dtype)
  step = jnp.asarray([-robot.pitch, 0.0, 0.0], alpha.dtype)
  points = [-0.5 * step, 0.5 * step]
  ups = [rotation[:, 2]]
  for j, plane in enumerate(robot.joint_planes):  # joint j + 1 turns module j + 1
    rotation = rotation @ _rotation(plane, alpha[j])
    points.append(points[-1] + rotation @ step)
    ups.append(rotation[:, 2])
  return jnp.stack(points), jnp.stack(ups)


def template_contact(alpha: jax.Array, robot: RobotParams, margin: float) -> jax.Array:
  """Modules the template rests on flat ground at joint angles alpha, (n_modules,) bool.

  The body in its commanded shape (`body_points`), rigid, resting under gravity: it
  stands on the face of its convex hull through which its centre of mass (equal
  module masses) falls, the one facing most nearly down from the body's mean up axis
  where several do. The hull of the capsules is that of their axis segments grown by
  the radius, so faces come from the segments' end points; where the centre of mass
  falls through none (the body tips over an edge), the face most nearly down is used.
  A module rests if one of
  its two end points lies within `margin` (m) of that face's plane, as
  `metrics.ground_clearance` measures a simulated one.
  """
  hinges, ups = body_points(alpha, robot)
  up = jnp.mean(ups, axis=0)
  centres = 0.5 * (hinges[:-1] + hinges[1:])
  half_axis = (hinges[:-1] - hinges[1:]) * (robot.capsule_half_length / robot.pitch)
  points = jnp.concatenate([centres + half_axis, centres - half_axis])  # (2 n_modules, 3)
  com = jnp.mean(centres, axis=0)
  i, j, k = (jnp.asarray(x) for x in np.array(list(
      itertools.combinations(range(2 * robot.n_modules), 3))).T)
  a, b, c = points[i], points[j], points[k]
  normal = jnp.cross(b - a, c - a)
  norm = jnp.linalg.norm(normal, axis=-1)
  normal = normal / jnp.maximum(norm, 1e-12)[:, None]
  normal = normal * jnp.where(normal @ up < 0, -1.0, 1.0)[:, None]  # from the ground up
  height = points @ normal.T - jnp.sum(normal * a, -1)  # (points, faces)
  # The centre of mass falls inside triangle abc: its barycentric coordinates are >= 0.
  p = com - normal * jnp.sum(normal * (com - a), -1)[:, None]
  area = lambda u, v, w: jnp.sum(jnp.cross(v - u, w - u) * normal, -1)  # noqa: E731
  inside = ((area(a, b, p) >= -_AREA_TOLERANCE) & (area(b, c, p) >= -_AREA_TOLERANCE)
            & (area(c, a, p) >= -_AREA_TOLERANCE))
  on_hull = (norm > _AREA_TOLERANCE) & jnp.all(height >= -_HEIGHT_TOLERANCE, axis=0)
  # A stable face first; if none (the body tips over an edge), the hull face facing down.
  score = jnp.where(on_hull, normal @ up + jnp.where(inside, 2.0, 0.0), -jnp.inf)
  face = jnp.argmax(score)
  near = height[:, face] <= margin
  return near[:robot.n_modules] | near[robot.n_modules:]


def template_contact_table(gait: GaitParams, robot: RobotParams,
                           phase_reference: str) -> jax.Array:
  """`template_contact` at TEMPLATE_PHASES evenly spaced phases of one gait cycle,
  (TEMPLATE_PHASES, n_modules) bool; row k is phase k / TEMPLATE_PHASES of a cycle.
  It depends on the gait's wave shape only (amplitudes and waves per body)."""
  one_hz = gait._replace(omega=jnp.ones_like(gait.omega), phase0=jnp.zeros_like(gait.phase0))
  times = jnp.arange(TEMPLATE_PHASES, dtype=jnp.result_type(gait.amp_h)) / TEMPLATE_PHASES
  return jax.lax.map(lambda t: template_contact(
      commanded_angles(t, one_hz, robot, phase_reference), robot, TEMPLATE_CONTACT_MARGIN),
      times)


def template_contact_at(table: jax.Array, t: jax.Array, gait: GaitParams) -> jax.Array:
  """The row of `template_contact_table` nearest the gait's phase at time t (s)."""
  cycles = gait.omega * t + gait.phase0 / (2 * math.pi)
  row = jnp.round(jnp.mod(cycles, 1.0) * TEMPLATE_PHASES).astype(jnp.int32)
  return table[jnp.mod(row, TEMPLATE_PHASES)]


def vertical_gate(rests: jax.Array, gait: GaitParams) -> jax.Array:
  """Factor (n_joints,) on each vertical joint's compliance (`commanded_lengths` applies
  it to those only) where the template rests modules `rests` on the ground:
  1 - vertical_phased where it lifts one of the joint's two modules, else 1."""
  lifted = ~(rests[:-1] & rests[1:])  # joint k joins modules k and k + 1 (0-based)
  return jnp.where(lifted, 1.0 - gait.vertical_phased, 1.0)


def commanded_lengths(t: jax.Array, gait: GaitParams, robot: RobotParams,
                      physical: PhysicalParams, *, phase_reference: str,
                      template: jax.Array) -> jax.Array:
  """Commanded cable lengths at time t, shape (n_joints, 2), m.

  Horizontal joints follow model §4 with G. Vertical joints: G_v toward a larger bend
  and droop_ratio x G_v toward a flatter one (`compliant_lengths`), both times
  `vertical_gate` of the template's contact (`template`: `template_contact_table`).
  """
  alpha = commanded_angles(t, gait, robot, phase_reference)
  amp = _per_joint(robot, gait.amp_h, gait.amp_v)
  gate = vertical_gate(template_contact_at(template, t, gait), gait)
  G = _per_joint(robot, gait.G, gait.G_v * gate)
  G_flatten = _per_joint(robot, gait.G, gait.G_v * gait.droop_ratio * gate)
  return compliant_lengths(alpha, amp, G, physical, G_flatten)


def servo_step(spool: jax.Array, target: jax.Array, max_step) -> jax.Array:
  """Moves spool lengths toward target by at most max_step (the reel-speed limit), m."""
  return spool + jnp.clip(target - spool, -max_step, max_step)


def max_cable_rate_per_hz(physical: PhysicalParams, gait: GaitParams) -> float:
  """Upper bound of |dL/dt| over the gait, per Hz of omega, m/s/Hz.

  |dL/dalpha| <= r for an exact cable and = l0 for a loosened one (model §3),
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


def reference_gait(physical: PhysicalParams | None = None, G: float = 0.0, G_v: float = 0.0,
                   phase0: float = 0.0) -> GaitParams:
  """model §2 reference gait (params.GAIT_PARAMETERS's defaults) at the frequency the servo
  can track with `physical`'s anchors and reel speed (default: the default profile's)."""
  physical = physics.profile() if physical is None else check_instance(
      "physical", physical, PhysicalParams, "e.g. mjx_sidewind.physics.profile()")
  values = {name: GAIT_PARAMETERS[name].check(name, value)
            for name, value in (("G", G), ("G_v", G_v))}
  gait = gait_from_values(values, 1.0, check_range("phase0", phase0, -1e6, 1e6))
  return gait._replace(omega=trackable_frequency(physical, gait, REEL_SPEED_MARGIN))
