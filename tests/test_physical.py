"""Physical parameters as traced, batched values (physics.PhysicalParams): one compile for any
values, each episode of a batch its own values, equal to a model compiled with them, on MJX and
CPU MuJoCo; results that do not depend on the batch; gradients; clear errors; `--set`.

Cost on a 2-core CPU. MJX compiles dominate (one per simulator and batch shape), so the MJX
tests share one module-scoped batch (`mjx_batch`) on a 4-module robot without self-contact
(SMALL: one yaw-pitch-yaw chain, every physical field present; 12 s per compile instead of 40 s
for the 12-module robot) and 200-step horizons. The float64 gradient check runs in a
subprocess (float64 is process-wide) started with that fixture, so its compile overlaps the MJX
compiles on the second core. CPU MuJoCo tests use the default robot.
"""

import json
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_sidewind as ms
from conftest import PLAIN_RUN, DIFFERENCE_STEPS, agrees_with_differences, count_compiles
from mjx_sidewind import backends
from mjx_sidewind import cli, physics
from mjx_sidewind import experiments as ex
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.rollout import batch_gait, flat_initial_conditions
from mjx_sidewind.types import ExperimentConfig

SMALL = ms.RobotParams(n_modules=4, body_length=0.44, pitch_joints=(2,), self_contact=False)
BASE = physics.profile()
# The mixed episode: bend limit, mass, anchors, cable, joint friction, tension, ground.
MIXED = physics.with_values(BASE, {
    "yaw_limit_deg": 60.0, "module_mass": 0.25, "anchor_angle_deg": 43.0,
    "cable_stiffness": 1e5, "joint_friction": 0.1, "max_tension": 150.0, "ground_friction": 0.5})
# Every field away from its profile value, so every model field changes.
EVERY_FIELD = physics.with_values(BASE, {
    "ground_friction": 0.5, "post_friction": 0.3, "yaw_limit_deg": 60.0, "pitch_limit_deg": 50.0,
    "stop_timeconst": 0.01, "stop_dampratio": 0.7, "joint_friction": 0.1, "joint_damping": 0.05,
    "joint_stiffness": 0.2, "cable_stiffness": 1e5, "spool_inertia": 60.0, "max_tension": 150.0,
    "anchor_angle_deg": 43.0, "anchor_radius": 0.04, "loosening_rate": 0.05, "module_mass": 0.25,
    "contact_timeconst": 0.01, "contact_dampratio": 0.8, "reel_speed": 0.05, "cable_slack": 0.005})
assert all(a != b for a, b in zip(EVERY_FIELD, BASE))

N_SAMPLES, SAMPLE_EVERY = 4, 50  # 200 steps (0.4 s) on MJX
# MJX runs in float32; a batch of 2 and one of 4 vectorize the same episode's arithmetic
# differently (XLA CPU), and a simulator whose model was compiled with the episode's values
# starts from other float32 constants (model_fields rescales the inverse weights and the
# damping; MuJoCo's compiler computes them, 4e-13 apart in float64). That summation order and
# rounding, grown by the contact solve, moved markers by 5e-7 m (batch sizes) and 6.5e-7 m
# (compiled model) over 200 steps (measured); the ground friction 1 % off moves them 1.6 mm,
# another episode's values 0.7-3 cm. Hence 1e-4 m (joint angles: 1e-4 rad, measured 5e-7).
MJX_TOL_M = 1e-4


def take(tree, index):
  """Episodes `index` (an int keeps a batch axis of one) of a batched pytree."""
  index = slice(index, index + 1) if isinstance(index, int) else index
  return jax.tree.map(lambda x: np.asarray(x)[index], tree)


def max_diff(a, b):
  return float(np.max(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))))


# --- the float64 gradient check, in a subprocess ---------------------------------------------
# d(mean marker x after 100 steps) / d(each of four physical values) by forward mode through
# Simulator.episode_advance with the values traced, against central differences at the
# relative steps DIFFERENCE_STEPS. SMALL robot, MJX, float64, the default profile, from the
# state after 1 s.
GRADIENT_CHECK = r"""
import json, sys
STEPS = %r
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, numpy as np
import mjx_sidewind as ms
from mjx_sidewind.rollout import flat_initial_conditions
robot = ms.RobotParams(n_modules=4, body_length=0.44, pitch_joints=(2,), self_contact=False)
from mjx_sidewind import physics
sim = ms.Simulator(robot, terrain="flat")
names = ("ground_friction", "cable_stiffness", "anchor_angle_deg", "module_mass")
gait = ms.GaitParams(*(jnp.float64(x) for x in ms.reference_gait()))
ic = jax.tree.map(lambda x: x[0], flat_initial_conditions(np.array([0.3])))

# From the body settled for 1 s at the profile's values (the state held fixed), so that no
# contact or line engages at the start: one that did would make the rollout jump.
start = jax.jit(lambda: sim.episode_advance(sim.episode_start(gait, ic), gait, ic, 0, 5, 100)[0])()

def mean_x(values):
  p = sim.physical._replace(**dict(zip(names, values)))
  return sim.episode_advance(start, gait, ic, 5, 1, 100, physical=p)[1].markers[-1, :, 0].mean()

jvp = jax.jit(lambda v, t: jax.jvp(mean_x, (v,), (t,)))
value_of = jax.jit(mean_x)
v0 = jnp.asarray([float(getattr(sim.physical, n)) for n in names])
grad, fd = [], []
with jax.default_matmul_precision("highest"):
  for i in range(len(names)):
    e = jnp.zeros(len(names)).at[i].set(1.0)
    value, d = jvp(v0, e)
    grad.append(float(d))
    steps = {}
    for rel in STEPS:
      h = rel * float(v0[i])
      steps[rel] = (float(value_of(v0 + h * e)) - float(value_of(v0 - h * e))) / (2 * h)
    fd.append(steps)
print(json.dumps({"names": names, "grad": grad, "fd": fd, "value": float(value),
                  "dtype": str(value.dtype)}))
""" % (DIFFERENCE_STEPS,)


@pytest.fixture(scope="module")
def float64_gradient():
  """The running subprocess; test_forward_gradient_in_physical_values... waits for it."""
  proc = subprocess.Popen([sys.executable, "-c", GRADIENT_CHECK], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)
  yield proc
  if proc.poll() is None:
    proc.kill()
    proc.communicate()


# --- one MJX batch, shared -------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_sim():
  return ms.Simulator(SMALL, terrain="flat")


@pytest.fixture(scope="module")
def mjx_batch(small_sim, float64_gradient):
  """Four episodes (own phase and heading each) with two physical batches of one shape, A =
  (base, mixed, base, mixed) and B = (base, base, mixed, mixed), then A again, and A's first
  two episodes as a batch of 2. Counts the compilations of each call."""
  del float64_gradient  # started first: its compile overlaps these
  gaits = batch_gait(ms.reference_gait(), 4)._replace(phase0=jnp.asarray([0.0, 1.0, 2.0, 3.0]))
  ics = flat_initial_conditions(np.array([0.0, 0.7, 1.4, 2.1]))
  physical = {"A": physics.stack([BASE, MIXED, BASE, MIXED]),
              "B": physics.stack([BASE, BASE, MIXED, MIXED])}
  cache = backends.get("mjx").batch_episodes(small_sim, N_SAMPLES, SAMPLE_EVERY)  # run's
  cache_before = cache._cache_size()
  out, compiles = {}, {}
  for key, (g, c, p) in (("A", (gaits, ics, physical["A"])), ("B", (gaits, ics, physical["B"])),
                         ("A again", (gaits, ics, physical["A"])),
                         ("A[:2]", (take(gaits, slice(0, 2)), take(ics, slice(0, 2)),
                                    take(physical["A"], slice(0, 2))))):
    compiles[key] = count_compiles(lambda g=g, c=c, p=p, key=key: out.setdefault(
        key, backends.run(small_sim, "mjx", g, c, N_SAMPLES, SAMPLE_EVERY, physical=p)).markers)
  return {"gaits": gaits, "ics": ics, "traj": out, "compiles": compiles,
          "new_cache_entries": cache._cache_size() - cache_before}


def test_new_values_of_one_shape_compile_once(mjx_batch):
  compiles, traj = mjx_batch["compiles"], mjx_batch["traj"]
  assert compiles["A"] >= 1 and compiles["B"] == 0 and compiles["A again"] == 0
  assert compiles["A[:2]"] >= 1  # a new batch shape
  assert mjx_batch["new_cache_entries"] == 2  # batch shapes 4 and 2, whatever the values
  a, b = traj["A"].markers, traj["B"].markers
  # Episodes 0 (base in both) and 3 (mixed in both): the same, whatever their neighbours.
  np.testing.assert_array_equal(a[[0, 3]], b[[0, 3]])
  # Episodes 1 and 2 swapped base and mixed values: they move differently (measured 0.7-3 cm,
  # 10^4 times the float32 noise).
  for e in (1, 2):
    assert max_diff(a[e], b[e]) > 1e-3, e
  assert not np.any(traj["A"].unstable) and not np.any(traj["B"].unstable)


def test_mjx_same_batch_twice_is_identical(mjx_batch):
  first, again = mjx_batch["traj"]["A"], mjx_batch["traj"]["A again"]
  for name, x, y in zip(first._fields, first, again):
    np.testing.assert_array_equal(x, y, err_msg=name)


def test_mjx_episode_barely_depends_on_its_batch_size(mjx_batch):
  """A's first two episodes alone in a batch of 2 against the batch of 4 (MJX_TOL_M)."""
  two, four = mjx_batch["traj"]["A[:2]"], mjx_batch["traj"]["A"]
  err = max_diff(two.markers, four.markers[:2])
  assert err < MJX_TOL_M, f"markers differ by {err:.3g} m between batch sizes 2 and 4"


@pytest.mark.slow  # 38 s on 2 cores (a second MJX compile); the model fields against MuJoCo's compile and CPU MuJoCo's bit-for-bit twin stay in the CPU lane
def test_mjx_episodes_equal_a_simulator_compiled_with_their_values(mjx_batch):
  """A's episodes 0 (base) and 1 (mixed) on a simulator whose MjModel was compiled with the
  mixed values (its default), the base episode now the one carrying other values."""
  mixed_sim = ms.Simulator(SMALL, terrain="flat", physical=MIXED)
  gaits, ics = take(mjx_batch["gaits"], slice(0, 2)), take(mjx_batch["ics"], slice(0, 2))
  other = backends.run(mixed_sim, "mjx", gaits, ics, N_SAMPLES, SAMPLE_EVERY,
                       physical=physics.stack([BASE, MIXED]))
  batch = mjx_batch["traj"]["A"]
  for e in (0, 1):
    err = max_diff(other.markers[e], batch.markers[e])
    assert err < MJX_TOL_M, f"episode {e}: markers differ by {err:.3g} m"
    assert max_diff(other.joint_angles[e], batch.joint_angles[e]) < 1e-4  # rad
  # The simulator's own default is MIXED: episode 1 without per-episode values is the same.
  default = backends.run(mixed_sim, "mjx", gaits, ics, N_SAMPLES, SAMPLE_EVERY)
  np.testing.assert_array_equal(default.markers[1], other.markers[1])


# --- the map onto model fields -----------------------------------------------------------------
def _compiled_and_mapped(sim, p):
  compiled = ms.Simulator(sim.robot, sim.sim, sim.terrain, physical=p).mj_model
  return compiled, physics.model_fields(sim.index, p, np)


@pytest.mark.parametrize("terrain", ["flat", "posts"])
def test_model_fields_equal_a_model_compiled_with_the_values(terrain, flat_sim, posts_sim):
  """Every field of physics.FIELDS written from the default model's index equals MuJoCo's
  compile with the values to 1e-9 relative (measured 4e-13: the inverse weights are
  rescaled, not recomputed), and every one of them changed."""
  sim = flat_sim if terrain == "flat" else posts_sim
  compiled, mapped = _compiled_and_mapped(sim, EVERY_FIELD)
  for name in physics.FIELDS:
    if name == "body_subtreemass" and terrain == "posts":
      continue  # test_subtree_mass_with_posts
    want = getattr(compiled, name)
    np.testing.assert_allclose(mapped[name], want, rtol=1e-9, atol=0, err_msg=name)
    assert not np.array_equal(want, getattr(sim.mj_model, name)), f"{name} did not change"


def test_subtree_mass_with_posts(posts_sim):
  compiled, mapped = _compiled_and_mapped(posts_sim, BASE._replace(module_mass=0.25))
  np.testing.assert_allclose(mapped["body_subtreemass"], compiled.body_subtreemass, rtol=1e-9)


def test_model_fields_batched_and_traced(flat_sim):
  """Under jit and vmap (as MJX applies them) each row of a batch gets its own values' fields,
  equal to the host map's to float32 precision; their derivatives are finite, and the simple
  ones are what the model's definition says."""
  idx = flat_sim.index
  fields = jax.jit(jax.vmap(lambda q: physics.model_fields(idx, q, jnp)))(
      physics.stack([BASE, EVERY_FIELD], np.float32))
  for row, p in enumerate((BASE, EVERY_FIELD)):
    host = physics.model_fields(idx, p, np)
    for name in physics.FIELDS:
      np.testing.assert_allclose(fields[name][row], host[name], rtol=2e-6, atol=1e-7,
                                 err_msg=name)
  point = PhysicalParams(*(jnp.float32(x) for x in BASE))
  jac = jax.jit(jax.jacfwd(lambda q: physics.model_fields(idx, q, jnp)))(point)
  for name, d in jac.items():
    for pname, x in zip(PhysicalParams._fields, d):
      assert np.all(np.isfinite(x)), (name, pname)
  m = flat_sim.mj_model
  ground = idx.ground_pair
  np.testing.assert_allclose(jac["pair_friction"].ground_friction[ground, :2], 1.0)
  np.testing.assert_allclose(jac["body_mass"].module_mass[idx.module_body], 1.0)
  # The servo gain kp' = 1 / (1 / kp - c) of each line's compliance c: d kp' / d kp = (kp' / kp)^2.
  gain = m.actuator_gainprm[:, 0]
  np.testing.assert_allclose(jac["actuator_gainprm"].cable_stiffness[:, 0],
                             (gain / BASE.cable_stiffness) ** 2, rtol=1e-4)
  np.testing.assert_allclose(jac["actuator_forcerange"].max_tension, [[-1.0, 1.0]] * m.nu)
  yaw = idx.yaw_jnt
  np.testing.assert_allclose(jac["jnt_range"].yaw_limit_deg[yaw], [[-math.pi / 180,
                                                                    math.pi / 180]] * yaw.sum(),
                             rtol=1e-6)
  np.testing.assert_allclose(jac["jnt_range"].yaw_limit_deg[~yaw], 0.0)
  # The spools: armature is the rotor's inertia, damping the back-EMF max_tension / reel_speed.
  spool = idx.spool_dof
  np.testing.assert_allclose(jac["dof_armature"].spool_inertia[spool], 1.0)
  np.testing.assert_allclose(jac["dof_armature"].spool_inertia[~spool], 0.0)
  np.testing.assert_allclose(jac["dof_damping"].max_tension[spool], 1 / BASE.reel_speed,
                             rtol=1e-5)
  np.testing.assert_allclose(jac["dof_damping"].max_tension[~spool], 0.0)
  # The anchors move only the cable sites.
  moved = np.any(jac["site_pos"].anchor_angle_deg != 0, axis=1)
  np.testing.assert_array_equal(moved, idx.cable_site)


def test_mj_models_with_copies_only_what_differs(flat_sim):
  m = flat_sim.mj_model
  before = {k: np.array(getattr(m, k)) for k in physics.FIELDS}
  models = physics.mj_models_with(m, flat_sim.physical, flat_sim.index,
                                  physics.stack([BASE, MIXED, BASE]))
  assert models[0] is m and models[2] is m and models[1] is not m
  mapped = physics.model_fields(flat_sim.index, MIXED, np)
  for k in physics.FIELDS:
    np.testing.assert_array_equal(getattr(models[1], k), mapped[k], err_msg=k)
    np.testing.assert_array_equal(getattr(m, k), before[k], err_msg=f"{k}: base model changed")


# --- CPU MuJoCo ------------------------------------------------------------------------------
# 40 samples of 50 steps (2000 steps): the horizon of `fast_experiment`, so both tests share
# the CPU path's jitted controller for batches of 1 and 7 (compiled per batch size).
CPU_SAMPLES, CPU_EVERY = 40, 50


def test_cpu_episodes_carry_their_own_values_bit_for_bit(flat_sim, reference):
  """The same gait and start under three sets of values, each more than once, in one batch of
  7: each episode equals, bit for bit, itself run alone (on the model built with its values:
  `mj_models_with` in a batch of one), and the three sets differ. Against a simulator compiled
  with the mixed values (MuJoCo's own inverse weights and damping, 4e-13 relative from the
  rescaled ones) the mixed episode agrees to 1e-9 m (measured 1e-13 m: float64)."""
  values = [MIXED, BASE, EVERY_FIELD] * 2 + [MIXED]
  gaits = batch_gait(reference._replace(phase0=0.5), 7)
  ics = flat_initial_conditions(np.full(7, 0.4))
  batch = backends.run(flat_sim, "mujoco", gaits, ics, CPU_SAMPLES, CPU_EVERY,
                       physical=physics.stack(values))
  assert not np.any(batch.unstable)
  for e, p in enumerate(values):
    alone = backends.run(flat_sim, "mujoco", take(gaits, e), take(ics, e), CPU_SAMPLES,
                         CPU_EVERY, physical=physics.stack([p]))
    for name, x, y in zip(batch._fields, batch, alone):
      np.testing.assert_array_equal(x[e], y[0], err_msg=f"episode {e}: {name}")
  for e, f in ((0, 1), (0, 2), (1, 2)):
    assert max_diff(batch.markers[e], batch.markers[f]) > 1e-3, (e, f)
  compiled = backends.run(ms.Simulator(terrain="flat", physical=MIXED), "mujoco",
                          take(gaits, 0), take(ics, 0), CPU_SAMPLES, CPU_EVERY)
  assert max_diff(compiled.markers[0], batch.markers[0]) < 1e-9
  np.testing.assert_allclose(compiled.tensions[0], batch.tensions[0], atol=1e-6)


@pytest.fixture(scope="module")
def fast_experiment(flat_sim):
  """2 cycles of a 0.5 Hz gait (1000 steps a cycle) at A_H = 30 deg, on flat ground."""
  gait = ms.reference_gait()._replace(omega=0.5, amp_h=math.radians(30))
  return ex.Experiment(flat_sim, ExperimentConfig(n_cycles=2)), gait


def test_cpu_episode_does_not_depend_on_its_batch(fast_experiment):
  """Issue part 0: an episode alone, in a batch of 7 and in a batch of 64 (different
  neighbours, some with other physical values) gives identical EpisodeMetrics on CPU MuJoCo.
  (Before, the vmapped float32 controls differed by an ulp between batch sizes, which the
  contact dynamics grew into different episodes.)"""
  exp, gait = fast_experiment
  ic, phase0, _ = ex.sample_initial_conditions(5, 64, 1.0, 0)
  gaits = ex.gait_batch(gait, phase0)
  physical = physics.stack([MIXED if e % 4 == 1 else BASE for e in range(64)])
  horizon = exp.horizon(gait)
  assert horizon == (CPU_SAMPLES, CPU_EVERY)

  def run(index):
    return exp.run(take(gaits, index), take(ic, index), "mujoco", horizon,
                   physical=take(physical, index))

  order = np.array([3, 17, 40, 5, 9, 62, 1])  # episode 40 third of seven
  everyone, seven, alone = run(slice(None)), run(order), run(40)
  for name, x64, x7, x1 in zip(everyone._fields, everyone, seven, alone):
    np.testing.assert_array_equal(x7, x64[order], err_msg=name)
    np.testing.assert_array_equal(x1[0], x64[40], err_msg=name)
  assert not everyone.unstable[40] and np.isfinite(everyone.speed_m_per_cycle[40])
  assert len(np.unique(everyone.speed_m_per_cycle)) > 32  # the episodes are not all alike


# --- gradients -------------------------------------------------------------------------------
def test_forward_gradient_in_physical_values_matches_central_differences(float64_gradient):
  """float64, 100 steps of the default profile from a settled state: d mean marker x / d
  (ground friction, cable stiffness, anchor angle, module mass) by forward mode through MJX
  within 1e-4 relative of central differences at half the step sizes or more (`conftest.
  agrees_with_differences`: a difference across a contact or line engaging jumps)."""
  out, err = float64_gradient.communicate(timeout=900)
  assert float64_gradient.returncode == 0, err[-3000:]
  result = json.loads(out.strip().splitlines()[-1])
  assert result["dtype"] == "float64"
  for name, derivative, differences in zip(result["names"], result["grad"], result["fd"]):
    assert np.isfinite(derivative) and derivative != 0, name
    assert agrees_with_differences(derivative, differences, rtol=1e-4), (name, derivative,
                                                                          differences)


# --- errors ----------------------------------------------------------------------------------
def test_unknown_name_lists_the_known_ones():
  for call in (lambda: physics.parse_assignments(["nope=1"]),
               lambda: physics.with_values(BASE, {"nope": 1.0})):
    with pytest.raises(ValueError, match="unknown physical parameter") as info:
      call()
    assert "nope" in str(info.value)
    assert all(name in str(info.value) for name in physics.PARAMETERS)


def test_out_of_range_names_the_field_and_range():
  with pytest.raises(ValueError, match=r"--set yaw_limit_deg = 95.0 is outside the allowed "
                     r"range \[10, 90\]"):
    physics.parse_assignments(["yaw_limit_deg=95"])
  with pytest.raises(ValueError, match="expected NAME=VALUE"):
    physics.parse_assignments(["yaw_limit_deg"])
  with pytest.raises(ValueError, match="must be a number"):
    physics.parse_assignments(["yaw_limit_deg=steep"])
  assert physics.parse_assignments(["yaw_limit_deg=60", " ground_friction=0.5"]) == {
      "yaw_limit_deg": 60.0, "ground_friction": 0.5}
  # A batch names the field and its first bad value.
  bad = physics.stack([BASE, BASE._replace(max_tension=0.5)])
  with pytest.raises(ValueError, match=r"max_tension = 0.5 is outside the allowed range "
                     r"\[1, 1000\] N"):
    physics.validate(bad)
  with pytest.raises(ValueError, match="ground_friction = nan"):
    physics.validate(BASE._replace(ground_friction=float("nan")))


def test_stop_stiffer_than_the_step_resolves_is_rejected():
  with pytest.raises(ValueError, match=r"stop_timeconst = 0.003 s must be at least 2 \* dt = "
                     r"0.004 s"):
    ms.Simulator(physical=BASE._replace(stop_timeconst=0.003))


def test_anchors_outside_the_module_are_rejected():
  with pytest.raises(ValueError, match=r"L1 = 0.04459 m must fit inside the module radius "
                     r"0.0375 m"):
    ms.Simulator(physical=physics.UNCALIBRATED._replace(anchor_radius=0.06))
  wide = ms.RobotParams(module_diameter=0.2, body_length=1.21)  # half a pitch: 0.0504 m
  with pytest.raises(ValueError, match=r"L2 = 0.07518 m must be at most half the module "
                     r"pitch, 0.05042 m"):
    physics.validate(physics.UNCALIBRATED._replace(anchor_radius=0.1, anchor_angle_deg=41.25),
                     wide)


# --- the command line --------------------------------------------------------------------------
def test_cli_set_changes_the_run_and_is_recorded(cli_json):
  plain = cli_json(PLAIN_RUN)
  changed = cli_json([*PLAIN_RUN, "--set", "yaw_limit_deg=60", "--set", "ground_friction=0.5"])
  assert plain["set"] == {} and plain["physical"] == physics.as_dict(BASE)
  assert changed["set"] == {"yaw_limit_deg": 60.0, "ground_friction": 0.5}
  assert changed["physical"] == dict(physics.as_dict(BASE), yaw_limit_deg=60.0,
                                     ground_friction=0.5)
  assert changed["profile"] == plain["profile"] == physics.DEFAULT_PROFILE
  assert changed["gait"] == plain["gait"]  # the same gait, the same initial condition
  speed_change = abs(changed["speed_m_per_cycle"] - plain["speed_m_per_cycle"])
  assert speed_change > 1e-3, (plain["speed_m_per_cycle"], changed["speed_m_per_cycle"])


@pytest.mark.parametrize("item, message", [
    ("nope=1", "unknown physical parameter (known: ground_friction, post_friction"),
    ("yaw_limit_deg=95", "is outside the allowed range [10, 90]"),
    ("yaw_limit_deg", "expected NAME=VALUE"),
])
def test_cli_bad_set_exits_2_with_the_message(item, message, capsys):
  assert cli.main([*PLAIN_RUN, "--set", item]) == 2
  captured = capsys.readouterr()
  assert message in captured.err and captured.out == ""
