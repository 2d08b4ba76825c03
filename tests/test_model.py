"""The MjSpec-built model: cable lengths by construction, joints, contact filtering."""

import itertools
import math

import jax.numpy as jnp
from jax import enable_x64
import mujoco
import numpy as np
import pytest

import mjx_sidewind as ms
from mjx_sidewind import gait as gl
from mjx_sidewind import model as ml
from mjx_sidewind import physics

ROBOT = ms.RobotParams()
PHYS = physics.profile()


@pytest.fixture(scope="module")
def mj():
  m = ml.build_model(ROBOT, ms.SimConfig())
  return m, mujoco.MjData(m)


@pytest.mark.parametrize("k", range(1, 12))
def test_tendon_length_is_spec_formula(mj, k):
  """SPEC §3 by construction, for every joint: yaw (1, 2, 4, ...) and pitch (3, 6, 9)."""
  m, d = mj
  rng = np.random.default_rng(k)
  limit = math.radians(max(PHYS.yaw_limit_deg, PHYS.pitch_limit_deg))
  jid = m.joint(ml.joint_name(k)).id
  for alpha in np.concatenate([np.linspace(-limit, limit, 41), rng.uniform(-limit, limit, 20)]):
    d.qpos[:] = m.qpos0
    d.qpos[7:] = rng.uniform(-limit, limit, 11)  # other joints anywhere: lengths are local
    d.qpos[m.jnt_qposadr[jid]] = alpha
    mujoco.mj_kinematics(m, d)
    mujoco.mj_tendon(m, d)
    for s, side in enumerate(ml.SIDES):
      tid = m.tendon(ml.cable_name(k, side)).id
      with enable_x64():
        expected = float(gl.geometric_lengths(jnp.asarray(alpha, jnp.float64), PHYS)[s])
      assert d.ten_length[tid] == pytest.approx(expected, abs=1e-9), (k, side, alpha)


def test_joint_planes_and_axes():
  m = ml.build_model(ROBOT, ms.SimConfig())
  for k in range(1, 12):
    axis = m.jnt_axis[m.joint(ml.joint_name(k)).id]
    expected = [0, 1, 0] if k in (3, 6, 9) else [0, 0, 1]
    np.testing.assert_allclose(axis, expected)


def test_actuators_pull_only_up_to_stall_tension():
  m = ml.build_model(ROBOT, ms.SimConfig())
  assert m.nu == 22
  np.testing.assert_allclose(m.actuator_forcerange, [[-PHYS.max_tension, 0.0]] * 22)
  assert np.all(m.actuator_forcelimited == 1)
  assert np.all(m.actuator_biasprm[:, 2] < 0)  # damping resolved from dampratio


def test_contact_pairs_are_filtered():
  m = ml.build_model(ROBOT, ms.SimConfig(), n_posts=5)
  n_self = sum(1 for i, j in itertools.combinations(range(12), 2) if j - i >= 3)
  assert m.npair == 12 + 12 * 5 + n_self
  assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)  # no implicit pairs


def test_modules_two_apart_cannot_touch_within_joint_range():
  """Why self-contact starts at a separation of 3: closer modules never meet."""
  m = ml.build_model(ROBOT, ms.SimConfig())
  d = mujoco.MjData(m)
  rng = np.random.default_rng(0)
  limit = math.radians(max(PHYS.yaw_limit_deg, PHYS.pitch_limit_deg))
  gids = [m.geom(ml.module_name(i)).id for i in range(12)]
  closest = np.inf
  for _ in range(3000):
    d.qpos[7:] = rng.choice([-limit, limit, 0.0], 11) * rng.uniform(0.7, 1.0, 11)
    mujoco.mj_kinematics(m, d)
    for i in range(10):
      dist = mujoco.mj_geomDistance(m, d, gids[i], gids[i + 2], 1.0, None)
      closest = min(closest, dist)
  assert closest > 0.005


def test_total_mass():
  m = ml.build_model(ROBOT, ms.SimConfig())
  assert sum(m.body_mass) == pytest.approx(PHYS.total_mass(ROBOT), rel=1e-9)
