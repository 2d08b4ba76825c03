"""Why an episode did not traverse (experiments.FAILURES): the codes' order of precedence on
hand-made metrics, the metrics that tell the modes apart on hand-made trajectories with
known answers (a body stopped between two posts, against one, turned into one, sliding along
the row, rotated in place), and the per-cell counts of a sweep and their figure."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr

from mjx_sidewind import experiments as ex
from mjx_sidewind import gait as gait_lib
from mjx_sidewind import metrics, plots
from mjx_sidewind.params import HORIZONTAL
from mjx_sidewind.rollout import row_of_posts
from mjx_sidewind.types import EpisodeMetrics, ExperimentConfig
from test_experiments import FAR_POSTS, PERIOD, SPC, gait, posts_ic, straight_body, trajectory

N_SAMPLES = 10 * SPC  # ExperimentConfig's 10 cycles
TIME = (np.arange(N_SAMPLES) + 1) * PERIOD / SPC  # s, as test_experiments.trajectory samples
IN_CONTACT_Y = -0.06  # m: the centre line this far from a post on y = 0 touches it (0.0675)


FLAGS = ("crossed", "jammed", "success", "unstable")


def _metrics(**fields) -> EpisodeMetrics:
  """Host metrics of len(first given field) episodes: the given fields, every other one 0
  (False for the flags)."""
  n = len(next(iter(fields.values())))
  return EpisodeMetrics(*(np.asarray(fields[f]) if f in fields else
                          np.zeros(n, bool if f in FLAGS else float)
                          for f in EpisodeMetrics._fields))


def test_failure_codes_in_their_order_of_precedence():
  t, f = True, False
  # traversed (posts and slide do not count), unstable over a jam, wedged, a wedge that
  # turned (a reoriented jam), a reoriented jam at one post (a negative turn), stalled,
  # slid along the row, not crossed (slid less than a spacing), not crossed.
  m = _metrics(success=[t, f, f, f, f, f, f, f, f], crossed=[t, f, f, f, f, f, f, f, f],
               unstable=[f, t, f, f, f, f, f, f, f], jammed=[f, t, t, t, t, t, f, f, f],
               posts_touched=[2, 2, 2, 3, 1, 1, 1, 1, 0],
               heading_change_deg=[90.0, 0.0, 44.0, 60.0, -45.0, 10.0, 80.0, 0.0, 0.0],
               slide_along_row_spacings=[3.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.5, 0.9, 0.0])
  codes = ex.failure_codes(m)
  assert codes.dtype == np.int8
  assert [ex.FAILURES[c] for c in codes] == [
      "traversed", "unstable", "wedged", "reoriented_jam", "reoriented_jam", "stalled",
      "slid_along_row", "not_crossed", "not_crossed"]
  # A larger threshold: the 60 deg turn is a wedge, the -45 deg one a stall.
  assert ex.failure_codes(m, reorient_jam_deg=70.0)[[3, 4]].tolist() == [2, 4]
  assert ExperimentConfig().reorient_jam_deg == 45.0
  with pytest.raises(ValueError, match="reorient_jam_deg"):
    ExperimentConfig(reorient_jam_deg=0.0)


def test_summary_counts_each_failure_mode():
  m = _metrics(success=[True, False, False, False], unstable=[False, True, False, False],
               jammed=[False, False, True, False], posts_touched=[0, 0, 2, 0],
               reorientation_deg=[0.0, np.nan, np.nan, np.nan])
  counts = ex.summarize(m, "posts")["failure_counts"]
  assert counts == {"traversed": 1, "unstable": 1, "wedged": 1, "reoriented_jam": 0,
                    "stalled": 0, "slid_along_row": 0, "not_crossed": 1}
  assert all(type(c) is int for c in counts.values()) and json.dumps(counts)
  assert "failure_counts" not in ex.summarize(m, "flat")


def test_posts_in_contact_counts_distinct_posts_at_each_sample():
  posts = jnp.asarray([[-0.3, 0.0], [0.3, 0.0], [2.0, 0.0]])  # two over the body, one beyond
  body = np.stack([straight_body((0.0, y), 0.0) for y in (-0.5, IN_CONTACT_Y, -0.02)])
  reach = 0.0375 + 0.025 + 0.005  # module radius + post radius + contact margin, m
  np.testing.assert_array_equal(metrics.posts_in_contact(jnp.asarray(body), posts, reach),
                                [0, 2, 2])
  assert metrics.posts_in_contact(jnp.asarray(body), jnp.zeros((0, 2)), reach).tolist() == [0] * 3


def test_post_spacing_is_the_nearest_two_posts():
  assert float(metrics.post_spacing(jnp.asarray(row_of_posts(0.7, 5, offset=0.2)))) == (
      pytest.approx(0.7))
  assert float(metrics.post_spacing(jnp.asarray([[1.5, 0.0], [0.0, 0.0], [0.6, 0.0]]))) == (
      pytest.approx(0.6))
  assert math.isinf(float(metrics.post_spacing(jnp.zeros((1, 2)))))


def test_slide_along_row_from_first_contact():
  """A body translated along x at 0.01 m per sample touches from sample 5: by sample 15 it
  has slid 0.10 m; touching nowhere, 0."""
  x = 0.01 * np.arange(20)
  markers = jnp.asarray(np.stack([straight_body((xi, -0.1), 0.0) for xi in x]))
  touching = jnp.arange(20) >= 5
  assert float(metrics.slide_along_row(markers, touching, 15)) == pytest.approx(0.10, abs=1e-6)
  assert float(metrics.slide_along_row(markers, jnp.zeros(20, bool), 15)) == 0.0


def test_heading_change_of_a_body_rotated_in_place_is_wrapped():
  """Turned in place from 170 to -170 deg, the body turned by +20 deg, not -340."""
  headings = np.radians([170.0] * 5 + [-170.0] * 5)
  markers = jnp.asarray(np.stack([straight_body((0.3, -0.4), h) for h in headings]))
  window = jnp.arange(10) < 5
  assert math.degrees(float(metrics.heading_change(markers, window, ~window))) == (
      pytest.approx(20.0, abs=1e-3))


def test_joint_deflection_over_the_window():
  commanded = jnp.linspace(-1.0, 1.0, 22).reshape(2, 11)
  window = jnp.asarray([True, False])
  assert float(metrics.joint_deflection(commanded + 0.1, commanded, window)) == (
      pytest.approx(0.1, abs=1e-6))
  assert math.isnan(float(metrics.joint_deflection(commanded, commanded, ~window & window)))


@pytest.fixture(scope="module")
def posts_metrics(posts_sim):
  """`episode_metrics` at the post row, jitted once for 10-cycle trajectories by two posts,
  as host values with a leading episode axis."""
  cfg = ExperimentConfig(terrain="posts")
  run = jax.jit(lambda traj, ic: ex.episode_metrics(traj, ic, gait(), posts_sim, cfg,
                                                    physical=posts_sim.physical))
  return lambda traj, post_xy: EpisodeMetrics(*(np.asarray(x)[None]
                                                for x in run(traj, posts_ic(post_xy))))


def _approach(stop_y=IN_CONTACT_Y, headings_deg=None, x=0.0):
  """Markers of a straight body (centred on x = `x`, m, a scalar or per sample) moving +y at
  0.01 m/s from y = -0.5 m until its centre line reaches `stop_y`, then still; heading 0 or
  `headings_deg` per sample."""
  y = np.minimum(-0.5 + 0.01 * TIME, stop_y)
  x = np.broadcast_to(x, y.shape)
  headings = np.zeros(N_SAMPLES) if headings_deg is None else np.radians(headings_deg)
  return np.stack([straight_body((xi, yi), h) for xi, yi, h in zip(x, y, headings)])


def test_body_stopped_between_two_posts_is_wedged(posts_metrics):
  m = posts_metrics(trajectory(_approach()), [[-0.35, 0.0], [0.35, 0.0]])
  assert bool(m.jammed[0]) and int(m.posts_touched[0]) == 2
  assert float(m.heading_change_deg[0]) == pytest.approx(0.0, abs=1e-3)
  assert ex.FAILURES[int(ex.failure_codes(m)[0])] == "wedged"


def test_body_stopped_against_one_post_stalls_with_its_joint_deflection(posts_sim,
                                                                        posts_metrics):
  """Horizontal joints 0.1 rad off their command (the vertical ones 1 rad, left out): the
  deflection in post contact is 0.1 rad; with the posts out of reach it is NaN."""
  traj = trajectory(_approach())
  commanded = np.asarray(jax.vmap(lambda t: gait_lib.commanded_angles(
      t, gait(), posts_sim.robot, posts_sim.sim.phase_reference))(traj.time))
  horizontal = np.isin(np.arange(commanded.shape[1]),
                       posts_sim.robot.plane_joint_ids(HORIZONTAL))
  traj = traj._replace(joint_angles=jnp.asarray(commanded + np.where(horizontal, 0.1, 1.0),
                                                jnp.float32))
  m = posts_metrics(traj, [[0.0, 0.0], [2.0, 0.0]])
  assert bool(m.jammed[0]) and int(m.posts_touched[0]) == 1
  assert float(m.joint_deflection_deg[0]) == pytest.approx(math.degrees(0.1), rel=1e-3)
  assert ex.FAILURES[int(ex.failure_codes(m)[0])] == "stalled"
  far = posts_metrics(traj, FAR_POSTS)
  assert int(far.posts_touched[0]) == 0 and math.isnan(float(far.joint_deflection_deg[0]))


def test_body_turned_into_a_jam_is_a_reoriented_jam(posts_metrics):
  """Heading 0 through cycle 1, turned to 60 deg over cycle 2 on the way in, then stuck on one
  post (its centre line 0.03 m from it): the jam cycle's heading is 60 deg from before."""
  turn = np.clip((np.arange(N_SAMPLES) - SPC) / SPC, 0.0, 1.0) * 60.0
  m = posts_metrics(trajectory(_approach(headings_deg=turn)), [[0.0, 0.0], [2.0, 0.0]])
  assert bool(m.jammed[0]) and not bool(m.crossed[0]) and int(m.posts_touched[0]) == 1
  assert float(m.heading_change_deg[0]) == pytest.approx(60.0, abs=0.1)
  assert ex.FAILURES[int(ex.failure_codes(m)[0])] == "reoriented_jam"


def test_body_sliding_along_the_row_slid(posts_metrics):
  """In contact from about 43 s, then along +x at 0.01 m/s to the end (150 s): about 1.06 m,
  1.5 post spacings, never a jam (0.15 m per cycle)."""
  slide = 0.01 * np.maximum(TIME - 44.0, 0.0)
  m = posts_metrics(trajectory(_approach(x=slide)), [[0.0, 0.0], [0.7, 0.0]])
  assert not bool(m.jammed[0]) and not bool(m.crossed[0])
  assert float(m.slide_along_row_spacings[0]) == pytest.approx(1.06 / 0.7, rel=1e-4)
  assert ex.FAILURES[int(ex.failure_codes(m)[0])] == "slid_along_row"


def test_crossing_and_falling_short(posts_metrics):
  """A body that crosses turning 30 deg: its heading change over the decided cycle (the one
  after the crossing) is the reorientation; one still short of the row at the end touched
  nothing and did not cross."""
  y = -0.6 + 0.01 * TIME
  turned = np.stack([straight_body((0.0, yi), 0.0 if yi <= 0 else math.radians(30))
                     for yi in y])
  m = posts_metrics(trajectory(turned), FAR_POSTS)
  assert ex.failure_codes(m).tolist() == [0]
  assert float(m.heading_change_deg[0]) == pytest.approx(float(m.reorientation_deg[0]),
                                                         abs=1e-4)
  short = posts_metrics(trajectory(_approach(stop_y=-0.4)), FAR_POSTS)
  assert int(short.posts_touched[0]) == 0 and float(short.slide_along_row_spacings[0]) == 0.0
  assert float(short.heading_change_deg[0]) == pytest.approx(0.0, abs=1e-3)
  assert ex.FAILURES[int(ex.failure_codes(short)[0])] == "not_crossed"


def test_flat_ground_has_no_failure_metrics(flat_sim):
  cfg = ExperimentConfig(terrain="flat", n_cycles=2)
  markers = np.stack([straight_body((0.0, 0.001 * s), 0.0) for s in range(2 * SPC)])
  m = jax.jit(lambda traj: ex.episode_metrics(traj, posts_ic(np.zeros((0, 2))), gait(),
                                              flat_sim, cfg, physical=flat_sim.physical))(
      trajectory(markers))
  assert math.isnan(float(m.heading_change_deg)) and math.isnan(float(m.joint_deflection_deg))
  assert int(m.posts_touched) == 0 and float(m.slide_along_row_spacings) == 0.0


def test_failure_modes_figure_stacks_each_cells_shares():
  """One G, two spacings of 4 episodes: each mode's bars are its share of each cell."""
  codes = np.array([[[0, 2, 2, 6], [5, 5, 5, 1]]], np.int8)
  flags = {"flag_values": np.array(list(ex.FAILURES), np.int8),
           "flag_meanings": " ".join(ex.FAILURES.values())}
  ds = xr.Dataset({"failure": (("G", "spacing", "ic"), codes, flags),
                   "cell_n_episodes": (("G", "spacing"), np.full((1, 2), 4))},
                  coords={"G": [1.0], "spacing": ("spacing", [0.5, 0.7], {"units": "m"}),
                          "ic": np.arange(4)}, attrs={"terrain": "posts"})
  fig = plots.sweep_figure(ds, "failure_modes")
  ax = fig.axes[0]
  heights = [[bar.get_height() for bar in bars] for bars in ax.containers]
  assert heights == [[0.25, 0.0], [0.0, 0.25], [0.5, 0.0], [0.0, 0.0], [0.0, 0.0],
                     [0.0, 0.75], [0.25, 0.0]]
  assert [t.get_text() for t in ax.get_xticklabels()] == ["0.5", "0.7"]
  assert [t.get_text() for t in fig.legends[0].get_texts()] == [
      name.replace("_", " ") for name in ex.FAILURES.values()]


def test_dataset_counts_each_failure_mode_per_cell(tiny_posts_sweep):
  _, ds = tiny_posts_sweep
  for code, name in ex.FAILURES.items():
    np.testing.assert_array_equal(ds[f"cell_n_{name}"], (ds["failure"] == code).sum("ic"))
  assert sum(ds[f"cell_n_{name}"] for name in ex.FAILURES.values()).equals(
      ds["cell_n_episodes"])
  for name in ("heading_change_deg", "posts_touched", "slide_along_row_spacings",
               "joint_deflection_deg"):
    assert ds[name].dims == ds["success"].dims and ds[name].attrs["units"]
