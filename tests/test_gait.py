"""Gait template and cable law (model §2-4) as pure functions."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_sidewind as ms
from mjx_sidewind import gait as gl
from mjx_sidewind import physics

ROBOT = ms.RobotParams()
PHYS = physics.profile()
ALPHAS = jnp.linspace(-math.radians(82), math.radians(82), 165)


def test_straight_joint_cables_are_2L2():
  lengths = gl.geometric_lengths(jnp.zeros(()), PHYS)
  np.testing.assert_allclose(lengths, 2 * PHYS.cable_axial_offset, rtol=1e-6)


def test_left_lengthens_with_positive_angle():
  lengths = gl.geometric_lengths(ALPHAS, PHYS)
  assert np.all(np.diff(lengths[:, 0]) > 0) and np.all(np.diff(lengths[:, 1]) < 0)


def test_G0_is_exact_over_the_commanded_range():
  amp = math.radians(75)
  alpha = ALPHAS[jnp.abs(ALPHAS) <= amp]
  cmd = gl.compliant_lengths(alpha, amp, 0.0, PHYS)
  np.testing.assert_allclose(cmd, gl.geometric_lengths(alpha, PHYS), atol=1e-7)


@pytest.mark.parametrize("G", [0.25, 0.5, 0.75, 1.0, 1.5])
def test_commanded_never_shorter_than_exact(G):
  """Loosening only ever adds slack: a cable is never commanded shorter than its exact length."""
  amp = math.radians(75)
  alpha = ALPHAS[jnp.abs(ALPHAS) <= amp]
  cmd = gl.compliant_lengths(alpha, amp, G, PHYS)
  assert np.all(cmd >= gl.geometric_lengths(alpha, PHYS) - 1e-7)


def test_G_half_loosens_only_the_outside_cable():
  amp = math.radians(75)
  alpha = jnp.linspace(0.05, amp, 20)  # positive bends: left is outside
  cmd = gl.compliant_lengths(alpha, amp, 0.5, PHYS)
  exact = gl.geometric_lengths(alpha, PHYS)
  assert np.all(cmd[:, 0] > exact[:, 0] + 1e-5)  # outside slack: larger bend allowed
  np.testing.assert_allclose(cmd[:, 1], exact[:, 1], atol=1e-7)  # inside exact


def test_G_one_loosens_both_cables():
  amp = math.radians(75)
  alpha = jnp.linspace(-amp + 0.2, amp - 0.2, 30)  # at +-amp the inside cable is exact
  cmd = gl.compliant_lengths(alpha, amp, 1.0, PHYS)
  assert np.all(cmd > gl.geometric_lengths(alpha, PHYS) + 1e-5)


def test_vertical_wave_lags_a_quarter_period():
  gait = ms.reference_gait(PHYS)._replace(xi_v=1.0, xi_h=1.0)
  u = gl.wave_coordinate(ROBOT, "body_position")
  t = jnp.linspace(0, 1 / gait.omega, 400)
  angles = jax.vmap(lambda s: gl.commanded_angles(s, gait, ROBOT, "body_position"))(t)
  k_v = ROBOT.plane_joint_ids("pitch")[0]
  expected = gait.amp_v * jnp.sin(2 * math.pi * u[k_v] - 2 * math.pi * gait.omega * t - math.pi / 2)
  np.testing.assert_allclose(angles[:, k_v], expected, atol=1e-6)


def test_plane_index_counts_within_each_plane():
  u = gl.wave_coordinate(ROBOT, "plane_index")
  np.testing.assert_allclose(u[ROBOT.plane_joint_ids("yaw")], np.arange(1, 9) / 8)
  np.testing.assert_allclose(u[ROBOT.plane_joint_ids("pitch")], np.arange(1, 4) / 3)


def test_lengths_differentiable_in_amplitude_and_G():
  template = gl.template_contact_table(ms.reference_gait(PHYS), ROBOT, "body_position")

  def total(amp, G):
    gait = ms.reference_gait(PHYS)._replace(amp_h=amp, G=G)
    return jnp.sum(gl.commanded_lengths(2.3, gait, ROBOT, PHYS, phase_reference="body_position",
                                        template=template))

  amp, G, eps = math.radians(60), 0.8, 1e-3
  grad = jax.grad(total, argnums=(0, 1))(amp, G)
  fd_amp = (total(amp + eps, G) - total(amp - eps, G)) / (2 * eps)
  fd_G = (total(amp, G + eps) - total(amp, G - eps)) / (2 * eps)
  np.testing.assert_allclose(grad, (fd_amp, fd_G), rtol=2e-2, atol=1e-4)
  assert abs(float(grad[1])) > 1e-3  # G actually moves the lengths


def test_servo_respects_reel_speed():
  sim = ms.Simulator()
  fast = ms.reference_gait()._replace(omega=0.5, G=1.0)  # 6x faster than the servo can follow
  seq = np.asarray(sim.spool_sequence(fast, 2000))
  max_step = sim.physical.reel_speed * sim.sim.dt
  assert np.abs(np.diff(seq, axis=0)).max() <= max_step * (1 + 1e-3)  # float32 rounding
  slow = ms.reference_gait()
  seq = np.asarray(sim.spool_sequence(slow, 500))
  template = sim.template(slow)
  targets = np.asarray(jax.vmap(lambda n: sim.cable_targets(n * sim.sim.dt, slow, None, template))(
      jnp.arange(500)))
  np.testing.assert_allclose(seq, targets, atol=1e-6)  # trackable gait is followed exactly
