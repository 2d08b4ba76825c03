"""Vertical compliance strategies (rules of the cable law) and the contact-pattern metrics."""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import mjx_sidewind as ms
from mjx_sidewind import experiments as ex
from mjx_sidewind import gait as gl
from mjx_sidewind import metrics, physics, vertical
from mjx_sidewind.params import VERTICAL_STRATEGIES, vertical_strategy
from mjx_sidewind.types import ExperimentConfig, InitialCondition, Trajectory

ROBOT = ms.RobotParams()
PHYS = physics.profile()
AMP_V = math.radians(25)
ALPHAS = jnp.linspace(-AMP_V, AMP_V, 100)  # excludes 0, where no cable is inside


def _vertical_lengths(strategy, G_v, alpha=ALPHAS, droop_ratio=0.75):
  """Lengths of one vertical joint's cables (left, right) at angles alpha under a strategy
  (not phased: the gate is the phased rule's, tested apart)."""
  ratio = vertical_strategy(strategy, droop_ratio)["droop_ratio"]
  return gl.compliant_lengths(alpha, AMP_V, G_v, PHYS, G_v * ratio)


def _inside_outside(lengths, alpha):
  """(inside, outside) cable of each bend: left is outside for alpha > 0."""
  left, right = lengths[..., 0], lengths[..., 1]
  return jnp.where(alpha > 0, right, left), jnp.where(alpha > 0, left, right)


@pytest.mark.parametrize("strategy", tuple(VERTICAL_STRATEGIES))
def test_every_rule_is_exact_at_zero_looseness(strategy):
  np.testing.assert_array_equal(_vertical_lengths(strategy, 0.0),
                                gl.compliant_lengths(ALPHAS, AMP_V, 0.0, PHYS))
  np.testing.assert_allclose(_vertical_lengths(strategy, 0.0), gl.geometric_lengths(ALPHAS, PHYS),
                             atol=1e-7)


def test_source_rule_is_spec_law_bit_for_bit():
  for G in (0.25, 0.5, 1.0, 1.5):
    np.testing.assert_array_equal(_vertical_lengths("source", G),
                                  gl.compliant_lengths(ALPHAS, AMP_V, G, PHYS))


@pytest.mark.parametrize("G_v", [0.25, 0.5, 1.0, 2.0])
def test_one_sided_never_lets_a_joint_flatten(G_v):
  """The inside cable (the one that stops flattening) stays exact; the outside one is
  loosened wherever the source's law loosens it."""
  lengths = _vertical_lengths("one_sided", G_v)
  inside, outside = _inside_outside(lengths, ALPHAS)
  exact_in, exact_out = _inside_outside(gl.geometric_lengths(ALPHAS, PHYS), ALPHAS)
  np.testing.assert_allclose(inside, exact_in, atol=1e-7)
  _, source_out = _inside_outside(_vertical_lengths("source", G_v), ALPHAS)
  np.testing.assert_array_equal(outside, source_out)
  assert np.all(outside >= exact_out - 1e-7) and np.any(outside > exact_out + 1e-4)


def test_asymmetric_interpolates_between_one_sided_and_source():
  G_v = 1.0
  inside = lambda r: _inside_outside(_vertical_lengths("asymmetric", G_v, droop_ratio=r),  # noqa: E731
                                     ALPHAS)[0]
  np.testing.assert_array_equal(inside(1.0), _inside_outside(_vertical_lengths("source", G_v),
                                                             ALPHAS)[0])
  np.testing.assert_array_equal(inside(0.0), _inside_outside(_vertical_lengths("one_sided", G_v),
                                                             ALPHAS)[0])
  assert np.all(inside(0.5) <= inside(1.0) + 1e-9) and np.all(inside(0.5) >= inside(0.0) - 1e-9)


def test_unknown_strategy_is_refused():
  with pytest.raises(ValueError, match="'one-sided' is not one of 'source', 'one_sided'"):
    vertical_strategy("one-sided")


def test_body_points_match_mujoco_kinematics():
  sim = ms.Simulator()
  m, d = sim.mj_model, mujoco.MjData(sim.mj_model)
  angles = np.random.default_rng(1).uniform(-0.8, 0.8, ROBOT.n_joints)
  d.qpos[sim.hinge_qpos] = angles
  mujoco.mj_kinematics(m, d)
  world = np.array([d.site(f"marker_{k}").xpos for k in range(ROBOT.n_modules + 1)])
  head = world - d.xpos[1]
  points, ups = gl.body_points(jnp.asarray(angles), ROBOT)
  np.testing.assert_allclose(head @ d.xmat[1].reshape(3, 3), points, atol=1e-6)
  module_5_in_head = d.xmat[1].reshape(3, 3).T @ d.xmat[6].reshape(3, 3)  # body 1 is module 0
  np.testing.assert_allclose(ups[5], module_5_in_head[:, 2], atol=1e-6)


def _arc(pitch_angles):
  """A body bent into a horizontal arc, with the given angles at the three pitch joints."""
  alpha = np.full(ROBOT.n_joints, 0.25)
  alpha[ROBOT.plane_joint_ids("pitch")] = pitch_angles
  return jnp.asarray(alpha)


def test_template_rests_a_flat_body_everywhere():
  assert bool(jnp.all(gl.template_contact(_arc([0.0, 0.0, 0.0]), ROBOT, 0.005)))


def test_template_lifts_a_ridge_and_rests_a_valley():
  # Joint 6 (pitch, between modules 5 and 6) bent as a ridge: each half rests on the
  # ground and the modules at the ridge are lifted; as a valley: the modules at the
  # valley rest, the halves rise from it (the curled ends tip back down onto the ground).
  ridge = np.asarray(gl.template_contact(_arc([0.0, -0.4, 0.0]), ROBOT, 0.005))
  valley = np.asarray(gl.template_contact(_arc([0.0, 0.4, 0.0]), ROBOT, 0.005))
  assert not ridge[5] and not ridge[6] and ridge[:5].any() and ridge[7:].any()
  assert valley[5] and valley[6] and not valley[2:5].any() and not valley[7:10].any()


def test_phased_gate_stiffens_only_lifted_vertical_joints():
  gait = ms.reference_gait(PHYS)._replace(G_v=1.0, **vertical_strategy("phased"))
  rests = jnp.asarray([True] * 6 + [False] * 6)  # modules 6.. lifted
  gate = np.asarray(gl.vertical_gate(rests, gait))
  np.testing.assert_array_equal(gate, [1.0] * 5 + [0.0] * 6)  # joint k joins modules k, k+1
  table = gl.template_contact_table(gait, ROBOT, "plane_index")
  assert table.shape == (gl.TEMPLATE_PHASES, ROBOT.n_modules)
  assert 0 < float(jnp.mean(table)) < 1  # the reference gait lifts some modules, rests others


def test_strategies_share_one_compiled_controller():
  sim = ms.Simulator()
  base = ms.reference_gait(sim.physical)._replace(G_v=1.0)
  seq = jax.jit(lambda g: sim.spool_sequence(g, 50))
  outs = [seq(jax.tree.map(jnp.float32, base._replace(**vertical_strategy(s))))
          for s in VERTICAL_STRATEGIES]
  assert seq._cache_size() == 1
  assert not np.allclose(outs[0], outs[1])  # one-sided differs from the source's law


def test_ground_clearance_of_a_resting_and_a_tilted_module():
  r, half, pitch = ROBOT.module_radius, ROBOT.capsule_half_length, ROBOT.pitch
  flat = np.array([[[0.0, 0, r], [-pitch, 0, r]]])  # one module lying on the ground
  np.testing.assert_allclose(metrics.ground_clearance(flat, pitch, half, r), [[0.0]], atol=1e-12)
  theta = 0.3  # tilted about its lower end: the lowest cap lies half * sin(theta) below the centre
  lower = np.array([0.0, 0, r + 0.01])
  upper = lower + pitch * np.array([-math.cos(theta), 0, math.sin(theta)])
  expected = r + 0.01 + pitch / 2 * math.sin(theta) - half * math.sin(theta) - r
  np.testing.assert_allclose(metrics.ground_clearance(np.stack([[lower, upper]]), pitch, half, r),
                             [[expected]], atol=1e-12)


def test_contact_patches_and_slip_speed_on_handmade_contacts():
  contact = np.array([[1, 1, 0, 0, 1, 0], [0, 0, 0, 0, 0, 0], [1, 1, 1, 1, 1, 1]], bool)
  np.testing.assert_array_equal(metrics.contact_patches(contact), [2, 0, 1])
  # Three samples 0.5 s apart; module 0 (markers 0, 1) slides 0.1 m along x per sample.
  time = np.array([0.0, 0.5, 1.0])
  markers = np.zeros((3, 3, 3))
  markers[:, :, 0] = np.array([0.0, 0.1, 0.2])[:, None]
  markers[:, 2, 0] += 5.0  # module 1 jumps too, but it is never in contact twice running
  markers[1, 2, 0] += 1.0
  contact = np.array([[1, 1], [1, 0], [1, 1]], bool)
  window = np.ones(3, bool)
  np.testing.assert_allclose(metrics.slip_speed(time, markers, contact, window), 0.2)
  assert np.isnan(metrics.slip_speed(time, markers, np.zeros((3, 2), bool), window))


def test_pareto_front_and_strategy_names():
  points = np.array([[0.30, 5.0], [0.40, 4.0], [0.35, 3.0], [0.20, 6.0], [0.40, 4.5]])
  np.testing.assert_array_equal(vertical.pareto_front(points), [1, 2])
  assert [vertical.strategy_name(r, p) for r, p in
          [(1.0, 0.0), (0.0, 0.0), (0.5, 0.0), (1.0, 1.0)]] == list(VERTICAL_STRATEGIES)


def test_best_setting_needs_lower_cost_and_no_speed_loss():
  def row(G_v, speed, cot):  # values [mean, low, high] and changes from G_v = 0
    return {"strategy": "one_sided", "G": 0.0, "G_v": G_v, "cost_of_transport": [cot, 0, 0],
            "cost_of_transport_change": [cot - 5.0, cot - 5.5, cot - 4.5],
            "speed_bl_per_cycle_change": [speed - 0.3, speed - 0.32, speed - 0.28]}
  best = vertical.best_settings([row(0.0, 0.30, 5.0), row(0.5, 0.31, 4.0), row(1.0, 0.2, 3.0)])
  assert best[0]["G_v"] == 1.0 and not best[0]["saves_energy_keeps_speed"]  # slower
  best = vertical.best_settings([row(0.0, 0.30, 5.0), row(0.5, 0.31, 4.0)])
  assert best[0]["G_v"] == 0.5 and best[0]["saves_energy_keeps_speed"]


def test_contact_pattern_error_of_handmade_trajectories(flat_sim):
  """A straight body lying on the ground against a template that rests it everywhere (no
  vertical wave): no error; the same body lifted 0.1 m: every module-sample differs."""
  gait = ms.reference_gait()._replace(amp_v=0.0, omega=0.1)
  n, pitch = 3 * 20, ROBOT.pitch
  x = (np.arange(ROBOT.n_modules + 1)[::-1] - 6) * pitch
  lying = np.stack([x, np.zeros_like(x), np.full_like(x, ROBOT.module_radius)], axis=1)
  cfg = ExperimentConfig(terrain="flat", n_cycles=3)
  ic = InitialCondition(centre_xy=jnp.zeros(2), heading=jnp.zeros(()),
                        post_xy=jnp.zeros((0, 2)))
  for lift, error, share in ((0.0, 0.0, 1.0), (0.1, 1.0, 0.0)):
    markers = np.broadcast_to(lying + [0.0, 0.0, lift], (n, *lying.shape))
    time = (np.arange(n) + 1) / (20 * gait.omega)
    traj = Trajectory(time=jnp.asarray(time, jnp.float32),
                      markers=jnp.asarray(markers, jnp.float32),
                      joint_angles=jnp.zeros((n, 11)), tensions=jnp.zeros((n, 11, 2)),
                      cable_work_abs=jnp.asarray(time, jnp.float32),
                      cable_work_signed=jnp.asarray(time, jnp.float32),
                      max_speed=jnp.full(n, 0.01, jnp.float32), unstable=jnp.zeros(n, bool))
    m = ex.episode_metrics(traj, ic, gait, flat_sim, cfg, physical=flat_sim.physical)
    np.testing.assert_allclose(m.template_contact_fraction, 1.0, atol=1e-6)  # float32 sums
    np.testing.assert_allclose(m.ground_contact_fraction, share, atol=1e-6)
    np.testing.assert_allclose(m.contact_pattern_error, error, atol=1e-6)
    assert float(m.contact_patches) == (1.0 if lift == 0.0 else 0.0)
