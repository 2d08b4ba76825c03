"""Physics invariants in CPU MuJoCo (fast): sidewinding, compliance G, long-horizon stability."""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import mjx_sidewind as ms
from mjx_sidewind import backends
from mjx_sidewind import gait as gl
from mjx_sidewind import metrics
from mjx_sidewind.rollout import batch_gait, flat_initial_conditions
from conftest import posts_initial_conditions

SAMPLES_PER_CYCLE = 20


def _episodes(sim, gaits, ic, cycles):
  """Batched CPU MuJoCo episodes; every gait of the batch shares the first one's frequency."""
  spc = sim.steps_per_cycle(jax.tree.map(lambda x: x[0], gaits)) // SAMPLES_PER_CYCLE
  return backends.run(sim, "mujoco", gaits, ic, cycles * SAMPLES_PER_CYCLE, spc)


def assert_sidewinds(sim, backend, reference, n_episodes=4):
  """Reference gait, G = 0: at least 0.15 body lengths per cycle on average, mostly across
  the body axis. Episodes differ in heading and starting phase; their steady speeds
  spread over 0.15-0.17 BL/cycle (8 episodes, CPU MuJoCo, measured), hence the mean."""
  gaits = batch_gait(reference, n_episodes)._replace(
      phase0=jnp.linspace(0, 2 * math.pi, n_episodes, endpoint=False))
  ic = flat_initial_conditions(np.linspace(0, 6, n_episodes))
  spc = sim.steps_per_cycle(reference) // SAMPLES_PER_CYCLE
  traj = backends.run(sim, backend, gaits, ic, 3 * SAMPLES_PER_CYCLE, spc)
  speed, across = metrics.steady_speed(traj.time, traj.markers, 1 / reference.omega,
                                       SAMPLES_PER_CYCLE - 1)
  speed_bl = np.asarray(speed) / sim.robot.body_length
  assert speed_bl.mean() >= 0.15 and speed_bl.min() >= 0.13, speed_bl
  assert np.all(np.asarray(across) > 0.7), across


def test_reference_gait_sidewinds_cpu_mujoco(flat_sim, reference):
  assert_sidewinds(flat_sim, "mujoco", reference)


def _joint_deflection(G, torque, alpha_cmd=math.radians(30), k=5, seconds=1.5):
  """Holds every joint at its commanded angle (gravity off, body floating) and pushes joint k.

  Returns actual minus commanded angle of joint k after `seconds`, rad.
  """
  sim = ms.Simulator()
  m = sim.mj_model
  m.opt.gravity[:] = 0.0
  d = mujoco.MjData(m)
  amp = math.radians(75)
  d.qpos[sim.hinge_qpos] = alpha_cmd
  lengths = np.asarray(gl.compliant_lengths(jnp.full(11, alpha_cmd), amp, G, sim.physical))
  span = np.asarray(gl.geometric_lengths(jnp.full(11, alpha_cmd), sim.physical))
  d.ctrl[:] = lengths.reshape(-1)
  d.qpos[sim.spool_qpos] = np.maximum(lengths, span).reshape(-1)  # every line taut or slack
  d.qpos[2] = 1.0
  dof = m.jnt_dofadr[m.joint(f"joint_{k}").id]
  d.qfrc_applied[dof] = torque
  for _ in range(int(seconds / m.opt.timestep)):
    mujoco.mj_step(m, d)
  return d.qpos[m.jnt_qposadr[m.joint(f"joint_{k}").id]] - alpha_cmd


# Joint 5 is horizontal; positive torque bends it toward positive angles.
TORQUE = 0.3  # N m: a few times the drag a module sees, far below the cables' capacity
RIGID, YIELDS = math.radians(1), math.radians(5)


def test_G0_resists_both_ways():
  assert abs(_joint_deflection(0.0, +TORQUE)) < RIGID
  assert abs(_joint_deflection(0.0, -TORQUE)) < RIGID


def test_G_half_yields_only_toward_larger_bend():
  assert _joint_deflection(0.5, +TORQUE) > YIELDS
  assert abs(_joint_deflection(0.5, -TORQUE)) < RIGID


def test_G1_yields_both_ways_anisotropically():
  # Commanded straight: both cables carry ~5 mm of slack, so it gives both ways.
  assert _joint_deflection(1.0, +TORQUE, alpha_cmd=0.0) > YIELDS
  assert _joint_deflection(1.0, -TORQUE, alpha_cmd=0.0) < -YIELDS
  # Commanded at 30 deg it gives far more toward the larger bend than back.
  larger = _joint_deflection(1.0, +TORQUE)
  smaller = -_joint_deflection(1.0, -TORQUE)
  assert larger > YIELDS and 0 < smaller < larger / 3


G_VALUES = (0.0, 0.5, 1.0, 1.5)


@pytest.mark.parametrize("terrain", ["flat", "posts"])
def test_ten_cycles_stay_finite_and_grounded(terrain, flat_sim, posts_sim, reference):
  """10 gait cycles at the default time step for every G: no NaN, no blow-up, no flight."""
  sim = flat_sim if terrain == "flat" else posts_sim
  n = len(G_VALUES)
  gaits = batch_gait(reference, n)._replace(G=jnp.asarray(G_VALUES, jnp.float32))
  headings = np.linspace(0, 2 * math.pi, n, endpoint=False)
  if terrain == "flat":
    ic = flat_initial_conditions(headings)
  else:
    ic = posts_initial_conditions(headings, [0.6, 0.65, 0.7, 0.8], sim.n_posts)
  traj = _episodes(sim, gaits, ic, cycles=10)
  assert not np.any(traj.unstable) and np.all(np.isfinite(traj.markers))
  # The gait moves ~0.02 m/s; settling from the initial pose (lowest point on the
  # ground, the rest lifted by the vertical wave) drops the head at up to ~1.5 m/s.
  # A blow-up is orders of magnitude faster.
  assert np.all(traj.max_speed < 2.5)
  z = traj.markers[..., 2]
  assert np.all(z > 0.0) and np.all(z < 0.5)  # on the ground, never thrown
  # A line pulls only; its tension passes the servo's limit only while it back-drives the
  # spool against the motor's back-EMF (measured at most 4 % above it over these episodes).
  assert np.all(traj.tensions >= -1e-3)
  assert np.all(traj.tensions <= 1.1 * sim.physical.max_tension)
