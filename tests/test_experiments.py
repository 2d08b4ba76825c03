"""Experiment metrics on hand-made trajectories with known answers, the IC sampler, and small
CPU runs of the three model §5 experiments."""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from scipy import stats

import mjx_sidewind as ms
from mjx_sidewind import experiments as ex
from mjx_sidewind import geometry, metrics, physics
from mjx_sidewind.stats import wilson_interval
from mjx_sidewind.types import (ExperimentConfig, InitialCondition, InitialConditionRanges,
                                Trajectory)

SPC = ex.SAMPLES_PER_CYCLE
PERIOD = 15.0  # s, for the hand-made trajectories
PITCH = 1.31 / 12


def straight_body(centre, heading):
  """13 markers of a straight body (tail-to-head along `heading`) around `centre`."""
  s = (np.arange(13)[::-1] - 6) * PITCH  # head first
  return np.stack([centre[0] + s * np.cos(heading), centre[1] + s * np.sin(heading),
                   np.full(13, 0.0375)], axis=1)


def sine_body(wavelength):
  """13 markers of a body along x (head at +0.6 m) bent into a 0.05 m sine of `wavelength` m."""
  x = np.linspace(0.6, -0.6, 13)
  return np.stack([x, 0.05 * np.sin(2 * np.pi * x / wavelength), np.full(13, 0.0375)], axis=1)

def trajectory(markers, power=1.0):
  """Trajectory with the given (S, 13, 3) markers, sampled 20 times per PERIOD."""
  n = markers.shape[0]
  time = (np.arange(n) + 1) * PERIOD / SPC
  return Trajectory(time=jnp.asarray(time, jnp.float32), markers=jnp.asarray(markers, jnp.float32),
                    joint_angles=jnp.zeros((n, 11)), tensions=jnp.zeros((n, 11, 2)),
                    cable_work_abs=jnp.asarray(power * time, jnp.float32),
                    cable_work_signed=jnp.asarray(0.5 * power * time, jnp.float32),
                    max_speed=jnp.full(n, 0.01, jnp.float32), unstable=jnp.zeros(n, bool))


def gait():
  return ms.reference_gait()._replace(omega=1 / PERIOD)


def posts_ic(post_xy):
  return InitialCondition(centre_xy=jnp.zeros(2), heading=jnp.zeros(()),
                          post_xy=jnp.asarray(post_xy, jnp.float32))


FAR_POSTS = np.array([[10.0, 0.0], [11.0, 0.0]])


def episode_metrics(traj, ic, gait, sim, cfg, physical=None):
  """ex.episode_metrics with the simulator's physical values unless others are given."""
  return ex.episode_metrics(traj, ic, gait, sim, cfg,
                            physical=sim.physical if physical is None else physical)


def test_translated_body_speed_and_cost_of_transport(flat_sim):
  v = 0.01  # m/s
  n = 4 * SPC
  t = (np.arange(n) + 1) * PERIOD / SPC
  markers = np.stack([straight_body((0.0, v * ti), 0.0) for ti in t])
  cfg = ExperimentConfig(terrain="flat", n_cycles=4)
  m = episode_metrics(trajectory(markers), posts_ic(np.zeros((0, 2))), gait(), flat_sim, cfg)
  assert float(m.speed_m_per_cycle) == pytest.approx(v * PERIOD, rel=1e-4)
  assert float(m.speed_bl_per_cycle) == pytest.approx(v * PERIOD / 1.31, rel=1e-4)
  mass = flat_sim.physical.total_mass(flat_sim.robot)
  assert float(m.cost_of_transport) == pytest.approx(1.0 / (mass * 9.81 * v), rel=1e-3)
  # The episode's own physical values give the mass: twice the module mass, half the c_mt.
  heavy = flat_sim.physical._replace(module_mass=2 * flat_sim.physical.module_mass)
  m2 = episode_metrics(trajectory(markers), posts_ic(np.zeros((0, 2))), gait(), flat_sim, cfg,
                       physical=heavy)
  assert float(m2.cost_of_transport) == pytest.approx(0.5 * float(m.cost_of_transport), rel=1e-5)
  signed = episode_metrics(trajectory(markers), posts_ic(np.zeros((0, 2))), gait(), flat_sim,
                           ExperimentConfig(terrain="flat", n_cycles=4, work="signed"))
  assert float(signed.cost_of_transport) == pytest.approx(0.5 * float(m.cost_of_transport), rel=1e-3)
  np.testing.assert_allclose(m.per_cycle_displacement_m, v * PERIOD, rtol=1e-3)


def test_body_beyond_line_crosses_at_the_right_cycle(posts_sim):
  v = 0.01
  n = 10 * SPC
  t = (np.arange(n) + 1) * PERIOD / SPC
  y0 = -0.6
  markers = np.stack([straight_body((0.0, y0 + v * ti), 0.0) for ti in t])
  cfg = ExperimentConfig(terrain="posts")
  m = episode_metrics(trajectory(markers), posts_ic(FAR_POSTS), gait(), posts_sim, cfg)
  first = t[np.argmax(y0 + v * t > 0)]
  assert bool(m.crossed) and bool(m.success) and not bool(m.jammed)
  assert float(m.cycles_to_traverse) == pytest.approx(first / PERIOD, rel=1e-5)
  assert float(m.reorientation_deg) == pytest.approx(0.0, abs=1e-3)


def test_body_that_never_reaches_the_line_fails(posts_sim):
  markers = np.stack([straight_body((0.0, -0.6), 0.0)] * (10 * SPC))
  m = episode_metrics(trajectory(markers), posts_ic(FAR_POSTS), gait(), posts_sim,
                      ExperimentConfig(terrain="posts"))
  assert not bool(m.crossed) and not bool(m.success) and math.isnan(float(m.cycles_to_traverse))
  assert not bool(m.jammed)  # stalled, but touching nothing
  assert math.isnan(float(m.reorientation_deg))


def test_body_stalled_against_a_post_is_jammed(posts_sim):
  robot = posts_sim.robot
  touch_y = -(robot.module_radius + robot.post_diameter / 2)  # centre line just touching
  n = 10 * SPC
  t = (np.arange(n) + 1) * PERIOD / SPC
  y = np.minimum(-0.5 + 0.01 * t, touch_y)  # moves in, then stalls against the post at x = 0
  markers = np.stack([straight_body((0.0, yi), 0.0) for yi in y])
  m = episode_metrics(trajectory(markers), posts_ic([[0.0, 0.0], [0.7, 0.0]]), gait(),
                      posts_sim, ExperimentConfig(terrain="posts"))
  assert bool(m.jammed) and not bool(m.crossed) and not bool(m.success)


def test_speed_window_shorter_than_a_cycle_is_nan(posts_sim):
  """A post touched half way through cycle 2 leaves half a cycle of steady window: speed and
  c_mt are NaN, not a fraction of the gait's wobble; with the post far away, they are not."""
  v, n = 0.01, 10 * SPC
  t = (np.arange(n) + 1) * PERIOD / SPC
  markers = np.stack([straight_body((0.0, -0.6 + v * ti), 0.0) for ti in t])
  y_touch = -0.6 + v * t[SPC + SPC // 2]  # centre line at 1.5 cycles
  near = posts_ic([[0.0, y_touch + posts_sim.robot.module_radius], [5.0, 0.0]])
  cfg = ExperimentConfig(terrain="posts")
  m = episode_metrics(trajectory(markers), near, gait(), posts_sim, cfg)
  assert math.isnan(float(m.speed_m_per_cycle)) and math.isnan(float(m.cost_of_transport))
  far = episode_metrics(trajectory(markers), posts_ic(FAR_POSTS), gait(), posts_sim, cfg)
  assert float(far.speed_m_per_cycle) == pytest.approx(v * PERIOD, rel=1e-4)


def test_rotated_body_gives_its_reorientation(posts_sim):
  v = 0.01
  n = 10 * SPC
  t = (np.arange(n) + 1) * PERIOD / SPC
  y = -0.6 + v * t
  turn = math.radians(30)  # heading 0 until the body is beyond the line, 30 deg after
  markers = np.stack([straight_body((0.0, yi), 0.0 if yi <= 0 else turn) for yi in y])
  m = episode_metrics(trajectory(markers), posts_ic(FAR_POSTS), gait(), posts_sim,
                      ExperimentConfig(terrain="posts"))
  assert bool(m.crossed)
  assert float(m.reorientation_deg) == pytest.approx(30.0, abs=0.1)


@pytest.mark.parametrize("wavelength", [0.45, 0.6, 0.9])
def test_sine_shaped_body_gives_its_wavelength(wavelength):
  x = np.linspace(0.6, -0.6, 13)  # head first
  body = np.stack([x, 0.05 * np.sin(2 * np.pi * x / wavelength), np.zeros(13)], axis=1)
  markers = jnp.asarray(np.stack([body] * 5), jnp.float32)
  assert float(metrics.wavelength(markers, jnp.ones(5, bool))) == pytest.approx(wavelength,
                                                                     rel=0.04)


def test_episode_wavelength_and_its_working_memory(posts_sim):
  """A sine-shaped body sliding for 10 cycles: episode_metrics finds its wavelength, and
  XLA's working memory for the episode's metrics stays under 1 MiB (the wavelength fit
  over all 200 samples at once took 23 MiB here, and a GPU batch of 15,360 episodes ran
  out of memory)."""
  wavelength, n = 0.6, 10 * SPC
  body = sine_body(wavelength)
  markers = np.stack([body + [0.0, -3.0 + 1e-3 * k, 0.0] for k in range(n)])
  ic, cfg = posts_ic(FAR_POSTS), ExperimentConfig(terrain="posts")
  m = episode_metrics(trajectory(markers), ic, gait(), posts_sim, cfg)
  assert float(m.wavelength_m) == pytest.approx(wavelength, rel=0.04)
  batch = 8
  trajs = jax.tree.map(lambda a: jnp.broadcast_to(a, (batch, *a.shape)), trajectory(markers))
  metrics_fn = jax.jit(jax.vmap(lambda t: episode_metrics(t, ic, gait(), posts_sim, cfg)))
  memory = metrics_fn.lower(trajs).compile().memory_analysis()
  if memory is None:
    pytest.skip("this XLA backend gives no memory analysis")
  assert memory.temp_size_in_bytes / batch < 2**20


def test_body_axis_is_the_principal_direction_without_an_eigensolver(posts_sim):
  """The closed-form major axis equals numpy's eigenvector on random bodies (sign: toward
  the head), and the episode metrics lower to no batched eigensolver (cuSolver rejected the
  3.1 M matrices of a GPU batch of 15,360 episodes x 200 samples)."""
  rng = np.random.default_rng(3)
  markers = rng.normal(size=(400, 13, 3)) * [2.0, 0.7, 0.1]
  axis = np.asarray(geometry.body_axis(jnp.asarray(markers)))
  xy = markers[..., :2] - markers[..., :2].mean(axis=-2, keepdims=True)
  ref = np.linalg.eigh(np.einsum("sni,snj->sij", xy, xy))[1][..., -1]
  ref *= np.where(np.sum(ref * (markers[:, 0, :2] - markers[:, -1, :2]), axis=-1) < 0,
                  -1.0, 1.0)[:, None]
  np.testing.assert_allclose(axis, ref, atol=1e-5)
  traj = trajectory(np.broadcast_to(sine_body(0.6), (10 * SPC, 13, 3)))
  ic, cfg = posts_ic(FAR_POSTS), ExperimentConfig(terrain="posts")
  jaxpr = jax.make_jaxpr(lambda t: episode_metrics(t, ic, gait(), posts_sim, cfg))(traj)
  assert "eigh" not in str(jaxpr)


@pytest.mark.parametrize("k, n", [(0, 10), (5, 10), (8, 8), (3, 64), (61, 64), (1, 1)])
@pytest.mark.parametrize("confidence", [0.95, 0.99])
def test_wilson_interval_equals_scipy(k, n, confidence):
  """Against scipy.stats.binomtest(...).proportion_ci(method="wilson")."""
  ci = stats.binomtest(k, n).proportion_ci(confidence, method="wilson")
  low, high = wilson_interval(k, n, confidence)
  assert (float(low), float(high)) == pytest.approx((ci.low, ci.high), abs=1e-12)


def test_wilson_interval_known_values():
  low, high = wilson_interval(0, 10)
  assert (float(low), float(high)) == pytest.approx((0.0, 0.2775), abs=1e-4)
  assert tuple(map(float, wilson_interval(0, 0))) == (0.0, 1.0)
  # The interval holds the proportion exactly at its ends (a figure's error bars are
  # p - low and high - p): 0 of 3 gave a low end of 5.6e-17 before.
  for k, n in ((0, 3), (3, 3), (0, 1), (7, 7), (0, 64)):
    low, high = map(float, wilson_interval(k, n))
    assert low <= k / n <= high, (k, n)
  with pytest.raises(ValueError, match="confidence"):
    wilson_interval(1, 2, confidence=1.0)


def test_sampler_is_reproducible_and_starts_clear_of_posts(posts_sim):
  ic1, ph1, d1 = ex.sample_initial_conditions(7, 64, 0.6, posts_sim.n_posts, -1.0)
  ic2, ph2, _ = ex.sample_initial_conditions(7, 64, 0.6, posts_sim.n_posts, -1.0)
  np.testing.assert_array_equal(ic1.heading, ic2.heading)
  np.testing.assert_array_equal(ic1.post_xy, ic2.post_xy)
  np.testing.assert_array_equal(ph1, ph2)
  ic3, _, _ = ex.sample_initial_conditions(8, 64, 0.6, posts_sim.n_posts, -1.0)
  assert not np.allclose(ic1.heading, ic3.heading)
  lo, hi = InitialConditionRanges().distance
  assert np.all((d1["distance"] >= lo) & (d1["distance"] <= hi))
  # Place the bodies (jitted: op by op, placement and MJX's kinematics took twice as long) and
  # measure the clearance to the posts with C MuJoCo's kinematics.
  gaits = ex.gait_batch(ms.reference_gait(), ph1)
  qpos = np.asarray(jax.jit(jax.vmap(posts_sim.initial_qpos))(gaits, ic1), np.float64)
  m = posts_sim.mj_model
  d = mujoco.MjData(m)
  markers = []
  for q in qpos:
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    markers.append(d.site_xpos[posts_sim._marker_sites].copy())
  markers = jnp.asarray(np.stack(markers)[:, None], jnp.float32)
  gap = geometry.distance_to_posts(markers, ic1.post_xy)[:, 0].min(axis=-1)
  robot = posts_sim.robot
  assert float(gap.min()) > robot.module_radius + robot.post_diameter / 2 + 0.05
  np.testing.assert_allclose(geometry.wrap_angle(geometry.heading(markers[:, 0]) - ic1.heading), 0,
                             atol=1e-3)


def test_bad_experiment_config():
  with pytest.raises(ValueError, match="n_cycles"):
    ExperimentConfig(n_cycles=1)
  with pytest.raises(ValueError, match="work"):
    ExperimentConfig(work="net")
  with pytest.raises(ValueError, match="attack_angle_deg"):
    InitialConditionRanges(attack_angle_deg=(-120.0, 0.0))
  with pytest.raises(ValueError, match="terrain"):
    ex.Experiment(ms.Simulator(terrain="flat"), ExperimentConfig(terrain="posts"))


def _plausible(summary, terrain):
  assert summary["n_unstable"] == 0
  assert 0.02 < summary["speed_bl_per_cycle"] < 1.0  # the robot moves, but not absurdly
  assert 0.1 < summary["cost_of_transport"] < 50
  assert 0.3 < summary["wavelength_m"] < 1.31  # shorter than the body
  if terrain == "posts":
    assert 0.0 <= summary["traverse_probability"] <= 1.0
    lo, hi = summary["traverse_probability_ci"]
    assert lo <= summary["traverse_probability"] <= hi


def test_flat_experiment_small_batch(flat_sim):
  exp = ex.Experiment(flat_sim, ExperimentConfig(terrain="flat", n_cycles=3))
  for G in (0.0, 1.0):
    gait = ms.reference_gait(G=G)
    ic, phase0, _ = ex.sample_initial_conditions(0, 2, 1.0, 0)
    m = exp.run(ex.gait_batch(gait, phase0), ic, "mujoco", exp.horizon(gait))
    _plausible(ex.summarize(m, "flat"), "flat")
    # The body touches the ground where its commanded shape would rest (0.15 of
    # module-samples differ for the reference gait at G = 0, 2 ms, calibrated profile),
    # in a few separate patches; modules in contact slide at about the body's speed
    # (0.036 m/s against 0.024 m/s), never at the 0.5 m/s of a body that skates.
    assert np.all(m.contact_pattern_error < 0.3), m.contact_pattern_error
    assert np.all((m.contact_patches >= 1.5) & (m.contact_patches <= 4)), m.contact_patches
    assert np.all((m.template_contact_fraction > 0) & (m.template_contact_fraction < 1))
    assert np.all((m.slip_speed_m_per_s > 0) & (m.slip_speed_m_per_s < 0.5))


@pytest.mark.parametrize("amp_deg, xi", [(75.0, 1.0), (82.5, 1.1)])
def test_post_row_experiment_small_batch(posts_sim, amp_deg, xi):
  """model §5.2 (reference gait) and one §5.3 wavelength variant, 4 ICs, 6 cycles."""
  exp = ex.Experiment(posts_sim, ExperimentConfig(terrain="posts", n_cycles=6))
  gait = ms.reference_gait()._replace(amp_h=math.radians(amp_deg), xi_h=xi)
  ic, phase0, _ = ex.sample_initial_conditions(1, 4, 0.7, posts_sim.n_posts,
                                               exp.travel_offset(gait))
  m = exp.run(ex.gait_batch(gait, phase0), ic, "mujoco", exp.horizon(gait))
  summary = ex.summarize(m, "posts")
  _plausible(summary, "posts")
  assert np.all(np.isfinite(m.reorientation_deg[m.crossed]))
  assert np.all((m.cycles_to_traverse[m.crossed] > 0) & (m.cycles_to_traverse[m.crossed] <= 6))


@pytest.mark.slow  # MJX on CPU: its compile, about 4 min on 2 cores
def test_travel_offsets_in_one_device_batch_match_cpu_mujoco(flat_sim):
  """A sweep on a device backend measures its cells' travel directions there, all in one
  batch (`Experiment.travel_offsets`): per (gait, physical values), within 1 deg of CPU
  MuJoCo's one run each (MJX computes in float32; measured 0.14-0.26 deg apart)."""
  exp = ex.Experiment(flat_sim, ExperimentConfig(terrain="flat"))
  base = physics.profile()
  points = [(ms.reference_gait(G=G), base._replace(yaw_limit_deg=limit))
            for G in (0.0, 1.0) for limit in (57.6, 45.0)]
  host = np.degrees(exp.travel_offsets(points, "mujoco"))
  device = np.degrees(exp.travel_offsets(points, "mjx"))
  np.testing.assert_allclose(device, host, atol=1.0)
  assert np.ptp(host) > 5  # the points differ, so a mix-up of their order would show


def test_travel_offset_is_to_the_right_of_the_heading(flat_sim):
  exp = ex.Experiment(flat_sim, ExperimentConfig(terrain="flat"))
  # Measured on the calibrated profile: -80.7 deg at G = 0, -81.7 deg at G = 1 (the
  # uncalibrated one: about -55 and -120).
  for G, (lo, hi) in ((0.0, (-95, -65)), (1.0, (-95, -65))):
    offset = math.degrees(exp.travel_offset(ms.reference_gait(G=G)))
    assert lo < offset < hi, (G, offset)
