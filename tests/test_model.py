"""The MjSpec-built model: cable lengths by construction, joints, contact filtering."""

import dataclasses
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
HINGES, SPOOLS = slice(7, 18), slice(18, 40)  # qpos: root, hinges 1..11, then the 22 spools


@pytest.fixture(scope="module")
def mj():
  m = ml.build_model(ROBOT, ms.SimConfig())
  return m, mujoco.MjData(m)


@pytest.mark.parametrize("k", range(1, 12))
def test_tendon_length_is_spec_formula(mj, k):
  """model §3 by construction, for every joint: yaw (1, 2, 4, ...) and pitch (3, 6, 9)."""
  m, d = mj
  rng = np.random.default_rng(k)
  limit = math.radians(max(PHYS.yaw_limit_deg, PHYS.pitch_limit_deg))
  jid = m.joint(ml.joint_name(k)).id
  for alpha in np.concatenate([np.linspace(-limit, limit, 41), rng.uniform(-limit, limit, 20)]):
    d.qpos[:] = m.qpos0
    d.qpos[HINGES] = rng.uniform(-limit, limit, 11)  # other joints anywhere: lengths are local
    d.qpos[m.jnt_qposadr[jid]] = alpha
    d.qpos[SPOOLS] = rng.uniform(0.05, 0.3, 22)  # the spool branch: the line let out
    mujoco.mj_kinematics(m, d)
    mujoco.mj_tendon(m, d)
    for s, side in enumerate(ml.SIDES):
      tid = m.tendon(ml.cable_name(k, side)).id
      spool = m.jnt_qposadr[m.joint(ml.spool_name(k, side)).id]
      span = d.ten_length[tid] - (ml.SPOOL_LINE_M - d.qpos[spool])
      with enable_x64():
        expected = float(gl.geometric_lengths(jnp.asarray(alpha, jnp.float64), PHYS)[s])
      assert span == pytest.approx(expected, abs=1e-9), (k, side, alpha)


def test_joint_planes_and_axes():
  m = ml.build_model(ROBOT, ms.SimConfig())
  for k in range(1, 12):
    axis = m.jnt_axis[m.joint(ml.joint_name(k)).id]
    expected = [0, 1, 0] if k in (3, 6, 9) else [0, 0, 1]
    np.testing.assert_allclose(axis, expected)


def test_each_cable_is_a_line_on_a_servo_driven_spool():
  """22 lines (one-sided length limits on their tendons), each on a spool of its own: a slide
  joint whose armature is the rotor's inertia and whose damping is the back-EMF; its servo is
  a position loop with no derivative action, its force clamped at the tension limit both
  ways."""
  m = ml.build_model(ROBOT, ms.SimConfig())
  assert m.nu == m.ntendon == 22 and m.nq == 40 and m.nv == 39
  assert np.all(m.tendon_limited == 1)
  np.testing.assert_allclose(m.tendon_range, [[0.0, ml.SPOOL_LINE_M]] * 22)
  np.testing.assert_allclose(m.tendon_solref_lim, [ml.line_solref(0.002)] * 22)
  assert np.all(m.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT)
  spools = m.jnt_dofadr[m.actuator_trnid[:, 0]]
  assert np.all(m.jnt_type[m.actuator_trnid[:, 0]] == mujoco.mjtJoint.mjJNT_SLIDE)
  np.testing.assert_allclose(m.dof_armature[spools], PHYS.spool_inertia)
  np.testing.assert_allclose(m.dof_damping[spools], PHYS.max_tension / PHYS.reel_speed)
  np.testing.assert_allclose(m.actuator_forcerange, [[-PHYS.max_tension, PHYS.max_tension]] * 22)
  assert np.all(m.actuator_forcelimited == 1)
  assert np.all(m.actuator_biasprm[:, 2] == 0)
  assert np.all(m.actuator_gainprm[:, 0] >= PHYS.cable_stiffness)  # raised for the line


@pytest.mark.parametrize("let_out, pulls", [(-1e-3, True), (1e-3, False)])
def test_a_line_pulls_only_when_taut(mj, let_out, pulls):
  """A spool that has let out 1 mm less line than the span needs stretches its line, which
  pulls (a tendon-limit force); 1 mm more leaves it slack, with no force at all."""
  m, d = mj
  mujoco.mj_resetData(m, d)
  d.qpos[HINGES] = 0.3
  mujoco.mj_kinematics(m, d)
  mujoco.mj_tendon(m, d)
  span = d.ten_length - (ml.SPOOL_LINE_M - d.qpos[SPOOLS])
  d.qpos[SPOOLS] = span + let_out
  d.ctrl[:] = d.qpos[SPOOLS]
  mujoco.mj_forward(m, d)
  lines = d.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_TENDON
  assert (lines.sum() == 22) == pulls
  if pulls:
    assert np.all(d.efc_force[lines] > 0)


def test_contact_pairs_are_filtered():
  m = ml.build_model(ROBOT, ms.SimConfig(), n_posts=5)
  assert m.npair == 12 + 12 * 5 + len(ml.self_contact_pairs(ROBOT))
  assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)  # no implicit pairs
  every = ml.build_model(dataclasses.replace(ROBOT, self_contact_culling=False), ms.SimConfig(),
                         n_posts=5)
  n_self = sum(1 for i, j in itertools.combinations(range(12), 2) if j - i >= 3)
  assert every.npair == 12 + 12 * 5 + n_self


def test_self_contact_culling_bound_covers_every_allowed_limit():
  limits = np.degrees(ml.self_contact_limits(ROBOT))
  assert np.all(limits >= max(physics.PARAMETERS["yaw_limit_deg"].high,
                              physics.PARAMETERS["pitch_limit_deg"].high) + 10.0 - 1e-9)


def test_capsule_clearance_is_mujocos_distance():
  m = ml.build_model(ROBOT, ms.SimConfig())
  d = mujoco.MjData(m)
  rng = np.random.default_rng(1)
  gids = [m.geom(ml.module_name(i)).id for i in range(12)]
  for _ in range(50):
    d.qpos[HINGES] = rng.uniform(-1.8, 1.8, 11)
    mujoco.mj_kinematics(m, d)
    for i, j in [(0, 3), (1, 5), (2, 9), (0, 11), (4, 8)]:
      ours = ml.capsule_clearance(ROBOT, ROBOT.joint_planes[i:j], d.qpos[None, 7 + i:7 + j])
      assert ours[0] == pytest.approx(mujoco.mj_geomDistance(m, d, gids[i], gids[j], 10.0, None),
                                      abs=1e-9)


def test_culled_self_contact_pairs_cannot_touch():
  """Random and extreme bends within the culling's bound (every allowed limit + 10 deg): the
  pairs left out stay apart in MuJoCo's own distance. Modules 2 and 6, which the bound
  keeps, touch with joints 3-6 at 100 deg (34 mm apart at 90 deg)."""
  kept = set(ml.self_contact_pairs(ROBOT))
  culled = [(i, j) for i, j in itertools.combinations(range(12), 2)
            if j - i >= ROBOT.self_contact_min_separation and (i, j) not in kept]
  assert len(culled) == 15 and {j - i for i, j in culled} == {3, 4}
  m = ml.build_model(ROBOT, ms.SimConfig())
  assert np.all(m.pair_margin == 0) and np.all(m.pair_gap == 0)  # contact at distance < 0
  d = mujoco.MjData(m)
  rng = np.random.default_rng(0)
  limits = ml.self_contact_limits(ROBOT)
  gids = [m.geom(ml.module_name(i)).id for i in range(12)]
  closest = np.inf
  for _ in range(1500):
    d.qpos[HINGES] = limits * rng.choice([rng.uniform(-1, 1, 11), rng.choice([-1.0, 1.0], 11)])
    mujoco.mj_kinematics(m, d)
    closest = min(closest, *(mujoco.mj_geomDistance(m, d, gids[i], gids[j], 1.0, None)
                             for i, j in culled))
  assert closest > 0.005
  assert (2, 6) in kept
  coil = np.radians([[100.0] * 4])
  assert ml.capsule_clearance(ROBOT, ROBOT.joint_planes[2:6], coil)[0] < 0


def test_modules_two_apart_cannot_touch_within_joint_range():
  """Why self-contact starts at a separation of 3: closer modules never meet."""
  m = ml.build_model(ROBOT, ms.SimConfig())
  d = mujoco.MjData(m)
  rng = np.random.default_rng(0)
  limit = math.radians(max(PHYS.yaw_limit_deg, PHYS.pitch_limit_deg))
  gids = [m.geom(ml.module_name(i)).id for i in range(12)]
  closest = np.inf
  for _ in range(3000):
    d.qpos[HINGES] = rng.choice([-limit, limit, 0.0], 11) * rng.uniform(0.7, 1.0, 11)
    mujoco.mj_kinematics(m, d)
    for i in range(10):
      dist = mujoco.mj_geomDistance(m, d, gids[i], gids[i + 2], 1.0, None)
      closest = min(closest, dist)
  assert closest > 0.005


def test_total_mass():
  """The modules carry the robot's mass; the spools' bodies add 22 g that are no part of it
  (their inertia at the line is their joints' armature) and touch nothing: their geoms are
  in no contact pair."""
  m = ml.build_model(ROBOT, ms.SimConfig())
  modules = [m.body(ml.module_name(i)).id for i in range(12)]
  assert sum(m.body_mass[modules]) == pytest.approx(PHYS.total_mass(ROBOT), rel=1e-9)
  spools = [m.body(ml.spool_name(k, s)).id for k in range(1, 12) for s in ml.SIDES]
  assert sum(m.body_mass[spools]) == pytest.approx(22 * physics.SPOOL_BODY_MASS_KG)
  assert np.all(m.body_parentid[spools] == 0)  # trees of their own
  spool_geoms = np.isin(m.geom_bodyid, spools)
  paired = np.concatenate([m.pair_geom1, m.pair_geom2])
  assert np.all(m.geom_contype[spool_geoms] == 0) and not np.isin(np.flatnonzero(spool_geoms),
                                                                   paired).any()


def test_bend_bound_is_the_culling_bound_only_where_pairs_are_culled():
  np.testing.assert_array_equal(ml.self_contact_bend_bound(ROBOT), ml.self_contact_limits(ROBOT))
  for robot in (dataclasses.replace(ROBOT, self_contact_culling=False),
                dataclasses.replace(ROBOT, self_contact=False)):
    assert np.all(np.isinf(ml.self_contact_bend_bound(robot)))
