"""Issue 42, case 4: the public functions of `mjx_sidewind` check their inputs at the
boundary and name the argument and what it accepts (before, each of these returned a value
built from the bad input, ran nothing, or failed deep inside jax or MuJoCo)."""

import math
from pathlib import Path

import numpy as np
import pytest

import mjx_sidewind as ms
from mjx_sidewind import sweep

FLAT_CI = Path(__file__).resolve().parents[1] / "sweeps" / "flat_G_ci.toml"


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(G=math.nan), ValueError, r"G = nan is outside the allowed range \[0, 3\]"),
    (dict(G=-1), ValueError, r"G = -1 is outside the allowed range"),
    (dict(G="a"), ValueError, "G must be a number, got 'a'"),
    (dict(G_v=9.0), ValueError, "G_v = 9.0 is outside"),
    (dict(phase0=math.inf), ValueError, "phase0 = inf is outside"),
    (dict(physical="calibrated"), TypeError, "physical must be a PhysicalParams"),
])
def test_reference_gait_refuses_bad_values_naming_them(kwargs, error, message):
  with pytest.raises(error, match=message):
    ms.reference_gait(**kwargs)
  assert ms.reference_gait(G=1.0).G == 1.0  # and takes good ones


@pytest.mark.parametrize("args, message", [
    ((np.zeros((2, 3)),), r"headings must be one heading per episode, rad, of shape \(any,\); "
                          r"got shape \(2, 3\)"),
    ((np.zeros(2), np.zeros((3, 2))), r"centres must be .* of shape \(2, 2\); got shape \(3, 2\)"),
    (([0.0, math.nan],), "headings must be .* with finite values; got nan"),
    (("ab",), "headings must be .*: numbers, got 'ab'"),
])
def test_flat_initial_conditions_check_shapes_and_finiteness(args, message):
  with pytest.raises(ValueError, match=message):
    ms.flat_initial_conditions(*args)
  assert ms.flat_initial_conditions(np.zeros(3)).centre_xy.shape == (3, 2)


def test_objects_where_a_string_was_given_are_named():
  with pytest.raises(TypeError, match="sim must be a mjx_sidewind.Simulator"):
    ms.run("flat", "mujoco", None, None, 10, 1)
  with pytest.raises(TypeError, match="gait must be a GaitParams"):
    ms.batch_gait("reference", 4)
  with pytest.raises(TypeError, match=r"sweep must be a Sweep \(mjx_sidewind.load_sweep"):
    ms.open_run(FLAT_CI, "out")
  with pytest.raises(TypeError, match="options must be a SweepOptions"):
    ms.open_run(ms.load_sweep(FLAT_CI), "out", "mujoco")


@pytest.mark.parametrize("shard, message", [
    ((3, 2), r"shard I = 3 is outside the allowed range \[0, 1\]"),
    ((0, 0), r"shard N = 0 is outside"), ((1, 2, 3), r"shard must be \(I, N\)"),
    ("0/2", r"shard must be \(I, N\)")])
def test_run_sweep_refuses_a_shard_that_does_not_exist(shard, message, tmp_path):
  """`run_sweep(..., shard=(3, 2))` returned None and ran nothing; the command line refused
  the same shard. Refused before the sweep is opened (nothing written)."""
  with pytest.raises(ValueError, match=message):
    ms.run_sweep(FLAT_CI, tmp_path / "out", shard=shard)
  assert not (tmp_path / "out").exists()
  assert sweep.check_shard((1, 2)) == (1, 2) and sweep.check_shard(None) is None


def test_load_results_of_a_missing_file_or_a_directory_says_what_it_reads(tmp_path):
  """`load_results('/nonexistent')` suggested `sweep FILE --out /`."""
  with pytest.raises(ValueError, match="reads a sweep's DIR/results.nc") as err:
    ms.load_results("/nonexistent")
  assert "--out /`" not in str(err.value)
  with pytest.raises(ValueError, match=f"sweep FILE --out {tmp_path}` writes it"):
    ms.load_results(tmp_path / "results.nc")
  with pytest.raises(ValueError, match="is a directory: .*open_sweep"):
    ms.load_results(tmp_path)


@pytest.mark.parametrize("kwargs, error, message", [
    (dict(spacing=math.nan), ValueError, r"spacing must be finite and in \[0.1, 5\] m, got nan"),
    (dict(spacing=0.0), ValueError, "spacing must be finite and in"),
    (dict(travel_offset=math.nan), ValueError, "travel_offset must be .* with finite values"),
    (dict(travel_offset=np.zeros(2)), ValueError, r"one per episode \(3,\), got 2 values"),
    (dict(n_posts=-1), ValueError, r"n_posts = -1 is outside the allowed range \[0, 1000\]"),
    (dict(ranges="wide"), TypeError, "ranges must be an InitialConditionRanges"),
])
def test_sample_initial_conditions_refuses_what_would_place_no_post(kwargs, error, message):
  """`sample_initial_conditions(spacing=nan)` returned NaN post positions."""
  args = dict(seed=0, n=3, spacing=0.7, n_posts=5) | kwargs
  with pytest.raises(error, match=message):
    ms.sample_initial_conditions(**args)
  ic, _, _ = ms.sample_initial_conditions(0, 3, [0.6, 0.7, 0.8], 5, np.zeros(3))
  assert np.all(np.isfinite(ic.post_xy)) and ic.post_xy.shape == (3, 5, 2)


def test_experiment_of_a_string_names_its_arguments():
  with pytest.raises(TypeError, match="sim must be a Simulator"):
    ms.Experiment("posts", ms.ExperimentConfig(terrain="posts"))
