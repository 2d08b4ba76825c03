"""MJX against CPU MuJoCo on the same model, and compile-once batching.

Tolerances. MJX runs in float32, C MuJoCo in float64, and both solve the
contact problem iteratively with the same settings (Newton, 8 iterations, 4
line-search steps), so agreement is limited by float32 round-off amplified by
stiff cables (228 kN/m) and contacts:
  * one step from the same state: velocities to 2e-3 (m/s or rad/s: constraint
    impulses of a stiff system solved in float32), so positions to 1e-5 (that
    velocity error over one 2 ms step, plus float32 rounding of ~1 m
    coordinates); cable forces to 0.5 N of up to 295 N;
  * 200 steps (0.4 s) step by step: marker positions within 1 mm;
  * a 1.5 s episode at G = 0 through both rollout paths (controller included):
    markers within 2 cm, cable work within 10 %. The episode starts with the
    body settling from its initial pose (most of it lifted by the vertical
    wave), a contact-rich drop that amplifies float32 round-off: measured 4 mm
    and 11 mm for two choices of heading, and 4 % on work (which sums |tension
    x spool step|, so float32 tension chatter adds up). A controller wiring
    error (wrong phase or heading) shows as decimetres.
    With slack cables (G = 1) the body flops while settling from its initial
    pose and the paths part by 2.5 cm within 0.25 s (measured); such episodes,
    like any beyond a few seconds, compare by statistics (issue 6).
The one-step and posts tests run the uncalibrated profile, whose joints never reach
their stops: on the calibrated one the joints rest on their 50-deg stops under 100 N
and float32 round-off in those rows parts the backends by 1.04e-5 m in one step and by
4.9 mm over the posts test's 50 steps (measured); the 1.5 s episode runs the default
(calibrated) profile.
"""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from conftest import count_compiles, post_through_the_body, posts_initial_conditions
from test_physics import assert_sidewinds
import mjx_sidewind as ms
from mjx_sidewind import backends
from mjx_sidewind import physics
from mjx_sidewind.rollout import batch_gait, flat_initial_conditions

POS_TOL, VEL_TOL, FORCE_TOL = 1e-5, 2e-3, 0.5


def _assert_close(name, mjx_value, mj_value, atol):
  mjx_value, mj_value = np.asarray(mjx_value), np.asarray(mj_value)
  err = np.max(np.abs(mjx_value - mj_value)) if mj_value.size else 0.0
  assert err <= atol, f"{name}: max |MJX - MuJoCo| = {err:.3g} > {atol:g}"


@pytest.fixture(scope="module")
def uncalibrated_flat():
  return ms.Simulator(terrain="flat", physical=physics.UNCALIBRATED)


@pytest.fixture(scope="module")
def uncalibrated_posts():
  return ms.Simulator(terrain="posts", physical=physics.UNCALIBRATED)


@pytest.fixture(scope="module")
def stepped_pair(uncalibrated_flat, reference):
  """C MuJoCo state after 300 steps of the reference gait, the jitted MJX step and the
  mjx.Model it steps: the simulator's, carrying its physical values as rollouts write them
  (`physics.mjx_model_with`)."""
  flat_sim = uncalibrated_flat
  m = flat_sim.mj_model
  d = mujoco.MjData(m)
  gait = batch_gait(reference, 1)
  ic = flat_initial_conditions(np.array([0.3]))
  d.qpos[:] = np.asarray(jax.jit(jax.vmap(flat_sim.initial_qpos))(gait, ic))[0]
  controls = np.asarray(flat_sim.spool_sequence(reference, 600), dtype=np.float64)
  for n in range(300):
    d.ctrl[:] = controls[n]
    mujoco.mj_step(m, d)
  step = jax.jit(mjx.step)
  mx = physics.mjx_model_with(flat_sim.mjx_model, flat_sim.index, flat_sim.physical)
  return m, d, controls, step, mx


def test_one_step_field_by_field(stepped_pair):
  m, d, controls, step, mx = stepped_pair
  d.ctrl[:] = controls[300]
  dx = step(mx, mjx.put_data(m, d))
  d_ref = mujoco.MjData(m)
  mujoco.mj_copyData(d_ref, m, d)
  mujoco.mj_step(m, d_ref)
  _assert_close("qpos", dx.qpos, d_ref.qpos, POS_TOL)
  _assert_close("qvel", dx.qvel, d_ref.qvel, VEL_TOL)
  _assert_close("ten_length", dx.ten_length, d_ref.ten_length, POS_TOL)
  _assert_close("actuator_force", dx.actuator_force, d_ref.actuator_force, FORCE_TOL)
  _assert_close("sensordata[markers]", dx.sensordata[:39], d_ref.sensordata[:39], POS_TOL)
  assert int(np.sum(np.asarray(dx._impl.contact.dist) < 0)) == int(np.sum(d_ref.contact.dist < 0))


@pytest.mark.slow  # 26 s on 2 cores; test_one_step_field_by_field and test_terrain's height-field episode keep MJX against C MuJoCo in the CPU lane
def test_short_horizon_step_by_step(stepped_pair):
  m, d, controls, step, mx = stepped_pair
  d_ref = mujoco.MjData(m)
  mujoco.mj_copyData(d_ref, m, d)
  dx = mjx.put_data(m, d)
  worst = 0.0
  for n in range(300, 500):
    d_ref.ctrl[:] = controls[n]
    mujoco.mj_step(m, d_ref)
    dx = step(mx, dx.replace(ctrl=jnp.asarray(controls[n], jnp.float32)))
    worst = max(worst, float(np.abs(np.asarray(dx.sensordata[:39]) - d_ref.sensordata[:39]).max()))
    assert worst < 1e-3, f"markers differ by {worst:.3g} m after {n - 299} steps"


N_SAMPLES, SAMPLE_EVERY = 3, 250  # 1.5 s at dt = 2 ms


@pytest.fixture(scope="module")
def compiled_flat(flat_sim):
  return backends.get("mjx").batch_episodes(flat_sim, N_SAMPLES, SAMPLE_EVERY)


@pytest.mark.slow  # 66 s on 2 cores; MJX against C MuJoCo stays in the CPU lane in test_one_step_field_by_field and test_terrain's height-field episode
def test_rollout_matches_cpu_mujoco(flat_sim, reference):
  gaits = batch_gait(reference, 2)._replace(phase0=jnp.array([0.0, 1.0]))
  ic = flat_initial_conditions(np.array([0.0, 2.0]))
  traj_mjx = backends.run(flat_sim, "mjx", gaits, ic, N_SAMPLES, SAMPLE_EVERY)
  traj_mj = backends.run(flat_sim, "mujoco", gaits, ic, N_SAMPLES, SAMPLE_EVERY)
  np.testing.assert_allclose(traj_mjx.time, traj_mj.time, atol=1e-4)  # float32 clock
  _assert_close("markers", traj_mjx.markers, traj_mj.markers, 2e-2)
  np.testing.assert_allclose(traj_mjx.cable_work_abs[:, -1], traj_mj.cable_work_abs[:, -1], rtol=0.10)
  assert np.all(traj_mj.cable_work_abs[:, -1] > 0) and np.all(np.diff(traj_mj.cable_work_abs) >= 0)


@pytest.mark.slow  # 75 s on 2 cores; values that compile nothing stay in the CPU lane (test_physical, test_sweep_physical)
def test_no_recompile_when_values_change(flat_sim, posts_sim, reference):
  """G, gait, initial condition and post positions are traced: one compile per shape."""
  def flat_call(G, amp, heading):
    gaits = batch_gait(reference._replace(G=G, amp_h=amp), 2)
    return backends.run(flat_sim, "mjx", gaits,
                        flat_initial_conditions(np.array([heading, heading + 1])),
                        N_SAMPLES, SAMPLE_EVERY)

  flat_call(0.0, math.radians(75), 0.0)  # warm-up compiles
  assert count_compiles(lambda: flat_call(1.0, math.radians(60), 1.3).markers) == 0
  assert count_compiles(lambda: flat_call(0.5, math.radians(70), -2.0).markers) == 0

  def posts_call(spacing, heading):
    gaits = batch_gait(reference, 2)
    ic = posts_initial_conditions([heading, heading], [spacing, spacing + 0.1], posts_sim.n_posts)
    return backends.run(posts_sim, "mjx", gaits, ic, 1, 50)

  posts_call(0.6, 0.0)
  assert count_compiles(lambda: posts_call(0.8, 0.7).markers) == 0


@pytest.mark.slow  # 78 s on 2 cores; posts against C MuJoCo run in the GPU lane (tests/test_gpu.py)
def test_posts_act_on_both_backends_and_agree(uncalibrated_posts, reference):
  """A post placed through the middle of the body pushes it on CPU MuJoCo as on MJX.

  Regression: `mujoco.rollout`'s initial state (FULLPHYSICS) leaves out mocap_pos, so
  the CPU path once ran every episode with the posts at the model's default place, 10 m
  away. Over 50 steps (0.1 s) from a post through module 6 (a violent, chaotic start)
  the post moves the markers by 21 cm on CPU MuJoCo; MJX follows within 3.9 cm (18 %
  of that), and within 0.7 mm when the posts are far away (measured, 2 episodes).
  """
  posts_sim = uncalibrated_posts
  gaits = batch_gait(reference, 2)._replace(phase0=jnp.array([0.0, 1.0]))
  far, near = post_through_the_body(posts_sim, gaits)
  mj_far, mj_near, mjx_far, mjx_near = (
      backends.run(posts_sim, b, gaits, ic, 1, 50).markers
      for ic, b in ((far, "mujoco"), (near, "mujoco"), (far, "mjx"), (near, "mjx")))
  effect = np.max(np.abs(mj_near - mj_far))
  assert effect > 5e-2, f"the post moved the CPU MuJoCo body by only {effect:.3g} m"
  _assert_close("markers, posts far", mjx_far, mj_far, 2e-3)
  _assert_close("markers, post through the body", mjx_near, mj_near, 0.3 * effect)


@pytest.mark.slow
def test_reference_gait_sidewinds_mjx(flat_sim, reference):
  """Slow lane (44 s on 2 cores): in CI, test_rollout_matches_cpu_mujoco ties MJX to C
  MuJoCo over 1.5 s and test_physics checks that C MuJoCo sidewinds."""
  assert_sidewinds(flat_sim, "mjx", reference)


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["flat", "posts"])
def test_mjx_ten_cycles_stay_finite(terrain, flat_sim, posts_sim, reference):
  """The MJX twin of test_physics.test_ten_cycles_stay_finite_and_grounded."""
  sim = flat_sim if terrain == "flat" else posts_sim
  G = jnp.asarray([0.0, 0.5, 1.0, 1.5])
  gaits = batch_gait(reference, 4)._replace(G=G)
  headings = np.linspace(0, 2 * math.pi, 4, endpoint=False)
  ic = (flat_initial_conditions(headings) if terrain == "flat" else
        posts_initial_conditions(headings, [0.6, 0.65, 0.7, 0.8], sim.n_posts))
  spc = sim.steps_per_cycle(reference) // 20
  traj = backends.run(sim, "mjx", gaits, ic, 200, spc)
  assert not np.any(traj.unstable) and np.all(np.isfinite(traj.markers))
  assert np.all(traj.max_speed < 2.5)
  assert np.all(traj.markers[..., 2] > 0.0) and np.all(traj.markers[..., 2] < 0.5)
