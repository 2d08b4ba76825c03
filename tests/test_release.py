"""What a release carries: packaged sweep files found by name, the typed marker, failures as
NaN with a reason code in the dataset."""

import pathlib

import numpy as np
import pytest

from mjx_sidewind import experiments as ex
from mjx_sidewind import resources

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_packaged_sweeps_are_the_checkout_sweeps():
  names = resources.packaged_sweeps()
  assert set(names) == {p.stem for p in (ROOT / "sweeps").glob("*.toml")}
  assert "posts_demo_ci" in names


def test_resolve_sweep_by_path_or_name(tmp_path, monkeypatch):
  monkeypatch.chdir(tmp_path)
  demo = resources.packaged_sweeps()["posts_demo_ci"]
  assert resources.resolve_sweep("posts_demo_ci") == demo
  assert resources.resolve_sweep("posts_demo_ci.toml") == demo
  assert resources.resolve_sweep("sweeps/posts_demo_ci.toml") == demo
  own = tmp_path / "posts_demo_ci.toml"
  own.write_text("x")
  assert resources.resolve_sweep("posts_demo_ci.toml") == pathlib.Path("posts_demo_ci.toml")
  with pytest.raises(ValueError, match="no packaged sweep has that name .*flat_G_ci"):
    resources.resolve_sweep("no_such_sweep")
  with pytest.raises(ValueError, match="not found"):
    resources.resolve_sweep("elsewhere/flat_G_ci.toml")  # a folder given: no fallback


def test_typed_marker_and_license_ship():
  assert (ROOT / "mjx_sidewind" / "py.typed").is_file()
  assert "Apache License" in (ROOT / "LICENSE").read_text()


def test_failure_codes_order():
  t, f = True, False
  m = ex.EpisodeMetrics(*([np.zeros(5)] * 4), crossed=np.array([t, f, t, t, f]),
                        jammed=np.array([f, f, t, t, t]), success=np.array([t, f, f, f, f]),
                        cycles_to_traverse=np.zeros(5), reorientation_deg=np.zeros(5),
                        unstable=np.array([f, f, f, t, f]),
                        per_cycle_displacement_m=np.zeros((5, 1)))
  codes = ex.failure_codes(m)
  assert codes.tolist() == [0, 3, 2, 1, 2]
  assert [ex.FAILURES[c] for c in codes] == ["traversed", "not_crossed", "jammed",
                                             "unstable", "jammed"]


def test_dataset_failures_are_nan_with_reason(tiny_posts_sweep):
  _, ds = tiny_posts_sweep
  failed = ds["success"].values == 0
  assert not np.isinf(ds["cycles_to_traverse"]).any()
  assert np.isnan(ds["cycles_to_traverse"].values[~ds["crossed"].values]).all()
  code = ds["failure"]
  assert code.dims == ds["success"].dims and code.dtype == np.int8
  assert np.array_equal(code.values == 0, ~failed)
  assert code.attrs["flag_meanings"].split() == list(ex.FAILURES.values())
  assert list(code.attrs["flag_values"]) == list(ex.FAILURES)
