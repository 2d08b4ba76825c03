"""The ensemble design: its values inside the unknowns' ranges, and the sweep files it writes."""

import numpy as np
import pytest

from mjx_sidewind import calibrate, ensemble, physics
from mjx_sidewind.sweep_file import load_sweep


def test_design_fills_every_unknowns_range_and_ties_the_pitch_limit():
  values = ensemble.design(64, seed=3)
  for u in ensemble.ENSEMBLE_UNKNOWNS:
    x = values[u.name]
    assert x.shape == (64,) and np.all((x >= u.low) & (x <= u.high)), u.name
    assert x.max() - x.min() > 0.8 * (u.high - u.low), u.name  # a space-filling design
  np.testing.assert_array_equal(values["pitch_limit_deg"], values["yaw_limit_deg"])
  for u in ensemble.ENSEMBLE_UNKNOWNS:  # every bound is one the simulator accepts
    spec = physics.PARAMETERS[u.name]
    assert spec.low <= u.low < u.high <= spec.high, u.name
  np.testing.assert_array_equal(ensemble.design(64, seed=3)["module_mass"], values["module_mass"])
  with pytest.raises(ValueError, match="n = 0"):
    ensemble.design(0)


def test_design_sweeps_zip_the_design_into_one_dimension(tmp_path):
  flat, posts = ensemble.design_sweeps(tmp_path, 8, seed=1, spacings=(0.7, 0.75), n_ic_posts=3)
  values = ensemble.design(8, seed=1)
  f, p = load_sweep(flat), load_sweep(posts)
  assert (f.terrain, p.terrain, f.n_ic, p.n_ic) == ("flat", "posts", 1, 3)
  assert len(f.cells()) == 8 * len(ensemble.FLAT_CONDITIONS) and len(p.cells()) == 8 * 2 * 2
  # Flat ground keeps the floor's friction: the obstacle runs' unknowns are the post row's.
  assert "ground_friction" not in flat.read_text() and "post_friction" not in flat.read_text()
  assert {c.get("ground_friction", 0.7) for c in f.cells()} == {0.7}
  first = p.cells()[0]
  for name in ("yaw_limit_deg", "ground_friction", "post_friction", "pitch_limit_deg"):
    assert first[name] == pytest.approx(values[name][0])
  assert {c["G"] for c in p.cells()} == {0.0, 1.0} and {c["spacing"] for c in p.cells()} == {0.7, 0.75}
  # A later wave keeps some of the sets, under its own name.
  _, kept = ensemble.design_sweeps(tmp_path, 8, seed=1, members=[2, 5], name="wave2")
  cells = load_sweep(kept).cells()
  assert kept.name == "wave2_posts.toml" and len(cells) == 2 * 2 * 3
  assert sorted({c["module_mass"] for c in cells}) == pytest.approx(
      sorted(values["module_mass"][[2, 5]]))


def test_obstacle_unknowns_are_not_flat_grounds():
  assert {u.name for u in calibrate.UNKNOWNS}.isdisjoint(
      {u.name for u in ensemble.OBSTACLE_UNKNOWNS})
