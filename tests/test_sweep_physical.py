"""Sweeps over physical parameters (physics.PARAMETERS): sweep-file keys, per-episode values,
the records, resume refusals and errors.

One small sweep on CPU MuJoCo: flat ground, the yaw bend limit (50, 83 deg) x G (0, 1),
one initial condition per cell, 2 cycles of the trackable gait (15,120 steps an episode),
in batches of 2 so that the second batch's cells carry other physical values than the
first's.
"""

import json
import shutil

import jax
import numpy as np
import pytest
import xarray as xr

from mjx_sidewind import cli, physics, store, sweep
from mjx_sidewind import experiments as ex
from mjx_sidewind.params import RobotParams, SimConfig
from mjx_sidewind.rollout import Simulator
from mjx_sidewind.sweep_file import load_sweep, parse_recorded, parse_sweep
from mjx_sidewind.types import EpisodeMetrics, ExperimentConfig
from conftest import count_compiles

YAW_SWEEP = """
description = "flat ground: yaw bend limit x G"
terrain = "flat"
n_cycles = 2
[initial_conditions]
n = 1
[fixed]
joint_damping = 0.0
[grid]
yaw_limit_deg = [50, 83]
G = [0.0, 1.0]
"""
SET = {"ground_friction": 0.7}  # --set at the profile's value: cell yaw 83 is the profile


@pytest.fixture(scope="module")
def yaw_file(tmp_path_factory):
  path = tmp_path_factory.mktemp("physical") / "yaw.toml"
  path.write_text(YAW_SWEEP)
  return path


@pytest.fixture(scope="module")
def yaw_run(yaw_file):
  """The sweep, batch by batch, with the XLA compilations of each batch."""
  run = sweep.open_run(load_sweep(yaw_file, physical=SET), yaw_file.parent / "run",
                       sweep.SweepOptions(backend="mujoco", batch_size=2, quiet=True))
  compiles = [count_compiles(lambda k=k: run.run_batch(k)) for k in range(run.n_batches)]
  run.run()
  return run, compiles, xr.load_dataset(run.dir / store.RESULTS)


@pytest.fixture(scope="module")
def experiments():
  """Experiments on simulators compiled with given physical values, one per set of values."""
  cache = {}

  def get(values: physics.PhysicalParams) -> ex.Experiment:
    if values not in cache:
      sim = Simulator(RobotParams(), SimConfig(), "flat", values)
      cache[values] = ex.Experiment(sim, ExperimentConfig(terrain="flat", n_cycles=2))
    return cache[values]
  return get


def _episode(run: sweep.SweepRun, e: int):
  """Episode e's gait, IC (a batch of one) and its physical values (host floats)."""
  take = lambda a: np.asarray(a)[e:e + 1]  # noqa: E731
  one = physics.PhysicalParams(*(float(x[e]) for x in run.physical))
  return jax.tree.map(take, run.gait), jax.tree.map(take, run.ic), one


def _saved(ds: xr.Dataset, run: sweep.SweepRun, e: int) -> list[np.ndarray]:
  """Episode e's metrics as the dataset holds them."""
  out = []
  for name in EpisodeMetrics._fields:
    x = ds[name].transpose(*run.sweep.dim_names, "ic", ...).values
    out.append(x.reshape(run.n_episodes, *x.shape[len(run.sweep.dim_names) + 1:])[e])
  return out


def test_physical_grid_runs_compiles_once_and_is_recorded(yaw_run):
  run, compiles, ds = yaw_run
  assert compiles[1] == 0, compiles  # batch 1 (yaw 83) reuses batch 0's (yaw 50) functions
  assert dict(ds.sizes) == {"yaw_limit_deg": 2, "G": 2, "ic": 1, "cycle": 1, "module": 12}
  np.testing.assert_array_equal(ds["yaw_limit_deg"], [50.0, 83.0])
  assert ds["yaw_limit_deg"].attrs == {"long_name": "yaw_limit_deg", "units": "deg"}
  np.testing.assert_array_equal(run.physical.yaw_limit_deg, [50, 50, 83, 83])
  assert run.physical.yaw_limit_deg.dtype == np.float64
  assert ds.attrs["physical_profile"] == physics.DEFAULT_PROFILE
  fixed = json.loads(ds.attrs["physical_params"])
  profile = physics.as_dict(physics.profile())
  assert fixed == {k: v for k, v in profile.items() if k != "yaw_limit_deg"}
  assert "fixed_amp_h_deg" in ds.attrs and "fixed_ground_friction" not in ds.attrs
  manifest = json.loads((run.dir / store.MANIFEST).read_text())
  assert manifest["overrides"] == {"fixed.ground_friction": 0.7}
  assert manifest["config"]["profile"] == physics.DEFAULT_PROFILE
  assert manifest["config"]["fixed"]["ground_friction"] == 0.7
  assert manifest["physics"]["physical"] == profile
  again = parse_recorded(manifest["text"], manifest["source"], manifest["overrides"])
  assert again.config() == manifest["config"]  # what crosscheck and Ray shards rebuild
  speed = ds["speed_m_per_cycle"].isel(ic=0).values  # (yaw, G)
  assert np.all(np.isfinite(speed)) and not np.any(ds["unstable"])
  assert np.all(np.abs(speed[0] - speed[1]) > 0.02), speed  # the bend limit matters


def test_each_episode_equals_it_run_alone(yaw_run, experiments):
  """Every episode again, alone (a batch of one), with its cell's values on a simulator of
  the profile: bit for bit."""
  run, _, ds = yaw_run
  alone = experiments(physics.profile())
  for e in range(run.n_episodes):
    gait, ic, values = _episode(run, e)
    m = alone.run(gait, ic, "mujoco", run.horizon, physics.batch(values, 1))
    for name, a, b in zip(EpisodeMetrics._fields, m, _saved(ds, run, e)):
      np.testing.assert_array_equal(a[0], b, err_msg=f"episode {e}: {name}")


@pytest.mark.parametrize("yaw", [83.0, 50.0])
def test_each_episode_equals_a_simulator_compiled_with_its_values(yaw_run, experiments, yaw):
  """The cell's episodes on a simulator compiled with the cell's values (no per-episode
  values): bit for bit."""
  run, _, ds = yaw_run
  for e in np.flatnonzero(run.physical.yaw_limit_deg == yaw):
    gait, ic, values = _episode(run, e)
    m = experiments(values).run(gait, ic, "mujoco", run.horizon)
    for name, a, b in zip(EpisodeMetrics._fields, m, _saved(ds, run, e)):
      np.testing.assert_array_equal(a[0], b, err_msg=f"episode {e}: {name}")


def test_resume_with_other_physical_values_is_refused(yaw_run, yaw_file, capsys):
  run, _, _ = yaw_run
  before = sorted(p.name for p in (run.dir / store.BATCHES).iterdir())
  args = ["sweep", str(yaw_file), "--out", str(run.dir), "--quiet"]
  assert cli.main([*args, "--set", "ground_friction=0.6"]) == 2
  err = capsys.readouterr().err
  assert "settings differ in fixed.ground_friction" in err
  assert ("was started with --set ground_friction=0.7, this command gives --set "
          "ground_friction=0.6" in err and "resume with the flags it was started with" in err)
  assert cli.main([*args, "--set", "yaw_limit_deg=60"]) == 2
  assert "'yaw_limit_deg' is swept in [grid] (grid.yaw_limit_deg)" in capsys.readouterr().err
  assert cli.main([*args, "--set", "ground_friction=0.7"]) == 0  # the same sweep: resumes
  assert sorted(p.name for p in (run.dir / store.BATCHES).iterdir()) == before


def test_recorded_profile_values_are_checked(yaw_run, tmp_path):
  """A manifest whose profile had other values refuses new batches, naming the value; one
  from before profiles (no physical or profile entry) is not compared."""
  run, _, _ = yaw_run
  copy = tmp_path / "copy"
  shutil.copytree(run.dir, copy)
  path = copy / store.MANIFEST
  manifest = json.loads(path.read_text())
  next(iter(sorted((copy / store.BATCHES).glob("*.npz")))).unlink()
  changed = json.loads(json.dumps(manifest))
  changed["physics"]["physical"]["reel_speed"] = 0.02
  path.write_text(json.dumps(store.seal_manifest(changed)))
  with pytest.raises(ValueError, match="physical.reel_speed.*new batches would not match"):
    sweep.open_run(run.sweep, copy, sweep.SweepOptions(quiet=True))
  old = json.loads(json.dumps(manifest))
  del old["physics"]["physical"], old["physics"]["profile"]
  path.write_text(json.dumps(store.seal_manifest(old)))
  assert sweep.open_run(run.sweep, copy, sweep.SweepOptions(quiet=True)).pending() == [0]


def test_fixed_set_and_zipped_values_reach_each_episode(tmp_path):
  text = YAW_SWEEP.replace("[grid]\nyaw_limit_deg = [50, 83]\nG = [0.0, 1.0]",
                           "[grid]\nstop = {yaw_limit_deg = [50, 60], stop_timeconst = [0.01, "
                           "0.02], G = [0.0, 1.0]}\nmodule_mass = {start = 0.15, stop = 0.2, "
                           "step = 0.05}")
  s = parse_sweep(text, "zip.toml", n_ic=2, physical={"ground_friction": 0.5},
                  profile=physics.DEFAULT_PROFILE)
  assert s.dim_names == ("stop", "module_mass") and s.shape == (2, 2)
  assert s.overrides == {"initial_conditions.n": 2, "profile": physics.DEFAULT_PROFILE,
                         "fixed.ground_friction": 0.5}
  run = sweep.open_run(s, tmp_path / "zip", sweep.SweepOptions(backend="mujoco", quiet=True))
  p = run.physical  # episodes: (stop, module_mass, ic) in C order
  np.testing.assert_array_equal(p.yaw_limit_deg, np.repeat([50, 60], 4))
  np.testing.assert_array_equal(p.stop_timeconst, np.repeat([0.01, 0.02], 4))
  np.testing.assert_array_equal(p.module_mass, np.tile(np.repeat([0.15, 0.2], 2), 2))
  np.testing.assert_array_equal(p.ground_friction, np.full(8, 0.5))
  np.testing.assert_array_equal(p.joint_damping, np.zeros(8))
  np.testing.assert_array_equal(p.reel_speed, np.full(8, physics.profile().reel_speed))
  np.testing.assert_array_equal(run.gait.G, np.repeat([0.0, 1.0], 4))
  assert run.sim.physical == physics.validate(physics.profile())  # compiled at the profile
  assert s.config()["fixed"]["ground_friction"] == 0.5 and s.config()["profile"] == physics.DEFAULT_PROFILE
  with pytest.raises(ValueError, match="<sweep>: --set yaw_limit_deg: 'yaw_limit_deg' is swept"):
    parse_sweep(YAW_SWEEP, physical={"yaw_limit_deg": 60.0})
  with pytest.raises(ValueError, match="--set reel_speed = 2 is outside the allowed range"):
    parse_sweep(YAW_SWEEP, physical={"reel_speed": 2})


@pytest.mark.parametrize("old, new, message", [
    ("joint_damping = 0.0", "damping = 0.0", "unknown key 'fixed.damping'"),
    ("yaw_limit_deg = [50, 83]", "bend = {yaw_limit = [50, 83]}",
     "unknown key 'grid.bend.yaw_limit'"),
    ("yaw_limit_deg = [50, 83]", "yaw_limit_deg = [50, 95]",
     "grid.yaw_limit_deg[1] = 95 is outside the allowed range [10, 90] deg"),
    ("joint_damping = 0.0", "joint_damping = -1",
     "fixed.joint_damping = -1 is outside the allowed range [0, 10] N m s/rad"),
    ("joint_damping = 0.0", 'joint_damping = "none"',
     "fixed.joint_damping must be a number, got 'none'"),
    ("yaw_limit_deg = [50, 83]", 'yaw_limit_deg = ["50"]',
     "grid.yaw_limit_deg[0] must be a number"),
    ("joint_damping = 0.0", "yaw_limit_deg = 60",
     "fixed.yaw_limit_deg: 'yaw_limit_deg' is also in [grid]"),
    ("joint_damping = 0.0", "stop_timeconst = 0.001", "stop_timeconst = 0.001 s must be at least"),
    ("joint_damping = 0.0", "anchor_radius = 0.09", "must fit inside the module radius"),
    ('terrain = "flat"', 'terrain = "flat"\nprofile = "tuned"',
     "profile = 'tuned' is not one of"),
])
def test_bad_physical_key_is_rejected_naming_it(yaw_file, tmp_path, old, new, message, capsys):
  assert old in YAW_SWEEP
  bad = tmp_path / "bad.toml"
  bad.write_text(YAW_SWEEP.replace(old, new))
  assert cli.main(["sweep", str(bad), "--out", str(tmp_path / "out")]) == 2
  err = capsys.readouterr().err
  assert "bad.toml: " in err and message in err, err
  assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, message", [
    (["--set", "yaw_limit_deg=60"],
     "--set yaw_limit_deg: 'yaw_limit_deg' is swept in [grid] (grid.yaw_limit_deg)"),
    (["--set", "friction=0.5"], "--set friction: unknown physical parameter (known: "),
    (["--set", "ground_friction=high"], "the value must be a number"),
    (["--set", "ground_friction=11"], "--set ground_friction = 11.0 is outside the allowed range"),
    (["--set", "ground_friction"], "expected NAME=VALUE"),
    (["--profile", "tuned"], "--profile = 'tuned' is not one of"),
])
def test_bad_command_line_value_is_rejected_naming_it(yaw_file, tmp_path, args, message, capsys):
  assert cli.main(["sweep", str(yaw_file), "--out", str(tmp_path / "out"), *args]) == 2
  assert message in capsys.readouterr().err
  assert not (tmp_path / "out").exists()
