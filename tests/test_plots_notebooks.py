"""Figure and animation helpers the notebooks use (mjx_sidewind.plots): episode views on a short
CPU MuJoCo episode, the qpos reconstruction behind rendering, and the convergence figure on a
hand-made dataset with a known answer."""

import math

import mujoco
import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure

from mjx_sidewind import backends
from mjx_sidewind import plots
from mjx_sidewind.experiments import FAILURES, gait_batch
from mjx_sidewind.rollout import flat_initial_conditions
from mjx_sidewind.stats import circular_mean_sd, wilson_interval


@pytest.fixture(scope="module")
def episode(flat_sim, reference):
  """One flat-ground episode, 12 samples of 100 steps (2.4 s), CPU MuJoCo."""
  gait = reference._replace(G=0.5)
  traj = backends.run(flat_sim, "mujoco", gait_batch(gait, np.zeros(1)),
                      flat_initial_conditions(np.zeros(1)), n_samples=12, sample_every=100)
  return gait, type(traj)(*(np.asarray(x)[0] for x in traj))


def test_body_outline_of_straight_body():
  markers = np.stack([np.linspace(0, 1, 5), np.zeros(5), np.zeros(5)], axis=1)
  ring = plots.body_outline(markers, 0.1)
  assert ring.shape == (11, 2) and np.array_equal(ring[0], ring[-1])
  np.testing.assert_allclose(np.abs(ring[:, 1]), 0.1)
  np.testing.assert_allclose(ring[:5, 0], markers[:, 0])


def test_qpos_from_trajectory_reproduces_markers(flat_sim, episode):
  """Kinematics of the reconstructed qpos puts every marker where the episode recorded it."""
  _, traj = episode
  qpos = plots.qpos_from_trajectory(flat_sim, traj.markers, traj.joint_angles)
  m = flat_sim.mj_model
  d = mujoco.MjData(m)
  sites = [m.site(f"marker_{k}").id for k in range(traj.markers.shape[1])]
  for q, recorded in zip(qpos, traj.markers):
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.site_xpos[sites], recorded, atol=1e-9)


def test_episode_figures_and_animation(flat_sim, episode, tmp_path):
  gait, traj = episode
  fig = Figure()
  plots.timelapse(fig.subplots(), traj.markers, traj.time, post_xy=np.array([[0.0, 0.6]]),
                  n_outlines=4)
  assert len(fig.axes[0].patches) == 1  # the post
  fig = Figure()
  plots.tracking_and_tensions(fig, flat_sim, gait, traj, joints=(2, 3))
  actual = fig.axes[0].lines[1].get_ydata()
  np.testing.assert_allclose(actual, np.degrees(traj.joint_angles[:, 1]))
  anim = plots.animate_episode(traj.markers, traj.time, every=4)
  assert anim.to_jshtml().count("data:image/png;base64") == 3
  anim.save(tmp_path / "episode.gif", writer="pillow")
  assert (tmp_path / "episode.gif").read_bytes()[:3] == b"GIF"


@pytest.mark.skipif(not plots.gl_available(), reason="no OpenGL backend for MuJoCo's renderer")
def test_render_episode(flat_sim, episode):
  _, traj = episode
  frames = plots.render_episode(flat_sim, traj, size=(48, 64), every=6)
  assert frames.shape == (2, 48, 64, 3) and frames.dtype == np.uint8
  assert frames.std() > 0  # not a blank image
  assert plots.animate_frames(frames).to_jshtml().count("data:image/png;base64") == 2


def test_convergence_vs_n_ic_on_known_answer():
  """4 ICs per cell; at G = 0 only IC 0 succeeds, at G = 1 all do: p over the first n ICs."""
  n_ic, spacing = 4, [0.6, 0.8]
  success = np.zeros((2, 2, n_ic), bool)
  success[0, :, 0] = True
  success[1] = True
  ep = ("G", "spacing", "ic")
  ds = xr.Dataset(
      {"success": (ep, success), "unstable": (ep, np.zeros_like(success)),
       "speed_bl_per_cycle": (ep, np.ones(success.shape), {"long_name": "speed",
                                                           "units": "body lengths/cycle"}),
       "cell_n_episodes": (("G", "spacing"), np.full((2, 2), n_ic))},
      coords={"G": ("G", [0.0, 1.0], {"units": "1"}),
              "spacing": ("spacing", spacing, {"units": "m"}), "ic": np.arange(n_ic)},
      attrs={"terrain": "posts"})
  traverse = Figure().subplots()
  plots.convergence_vs_n_ic(ds, traverse)
  y = [np.asarray(line.get_ydata(), float) for line in traverse.lines if len(line.get_ydata())]
  np.testing.assert_allclose(y[0], [1, 0.5, 0.25])  # n = 1, 2, 4
  np.testing.assert_allclose(y[-1], [1, 1, 1])
  low, high = wilson_interval(8, 8)
  segments = traverse.collections[-1].get_segments()  # G = 1 error bars
  np.testing.assert_allclose(segments[-1][:, 1], [low, high])


def test_backend_comparison_distance(episode):
  """Two 'backends' 3 cm apart along y: every marker distance is 0.03 m."""
  _, traj = episode
  a = type(traj)(*(x[None] if np.ndim(x) else x[None] for x in traj))
  b = a._replace(markers=a.markers + np.array([0.0, 0.03, 0.0]))
  fig = Figure()
  plots.backend_comparison(fig, a, b)
  np.testing.assert_allclose(fig.axes[1].lines[0].get_ydata(), 0.03)


def _sweep_dataset(success, speed, wavelength, reorientation, G=None, spacing=(0.6, 0.8)):
  """A post-row sweep dataset as `dataset.build_dataset` lays it out, made by hand: per-episode
  values (spacing[, G], ic) and the per-cell summaries the figures read. G None: one G (1.0),
  not a grid dimension."""
  success = np.asarray(success, bool)
  ep = ("spacing", "ic") if G is None else ("G", "spacing", "ic")
  cell, n = ep[:-1], success.shape[-1]
  k = success.sum(axis=-1)
  low, high = wilson_interval(k, n)

  def metric(values, long_name, units):
    return (ep, np.broadcast_to(np.asarray(values, float), success.shape).copy(),
            {"long_name": long_name, "units": units})
  data = {"success": (ep, success), "unstable": (ep, np.zeros_like(success)),
          "failure": (ep, np.where(success, 0, 6).astype(np.int8),  # traversed, not_crossed
                      {"flag_values": np.array(list(FAILURES), np.int8),
                       "flag_meanings": " ".join(FAILURES.values())}),
          "speed_bl_per_cycle": metric(speed, "speed", "body lengths/cycle"),
          "cost_of_transport": metric(speed, "mechanical cost of transport c_mt", "1"),
          "cycles_to_traverse": metric(np.where(success, 4.0, np.nan), "cycles to traverse",
                                       "cycles"),
          "reorientation_deg": metric(np.where(success, reorientation, np.nan),
                                      "reorientation", "deg"),
          "cell_n_episodes": (cell, np.full(k.shape, n)), "cell_n_success": (cell, k),
          "cell_traverse_probability": (cell, k / n),
          "cell_traverse_probability_ci_low": (cell, low),
          "cell_traverse_probability_ci_high": (cell, high),
          "cell_wavelength_m": (cell, np.broadcast_to(np.asarray(wavelength, float), k.shape)),
          "cell_wavelength_per_wave_m": (cell, np.broadcast_to(np.asarray(wavelength, float),
                                                               k.shape))}
  coords = {"spacing": ("spacing", list(spacing), {"units": "m"}), "ic": np.arange(n)}
  attrs = {"terrain": "posts"}
  if G is None:
    attrs["fixed_G"] = 1.0
  else:
    coords["G"] = ("G", list(G), {"units": "1"})
  return xr.Dataset(data, coords=coords, attrs=attrs)


def _inside(fig, ax, text) -> bool:
  box, frame = text.get_window_extent(fig.canvas.get_renderer()), ax.get_window_extent()
  return (frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0
          and box.y1 <= frame.y1)


def _panels(fig):
  return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


def test_every_figure_renders_with_no_successes_one_ic_and_one_g(tmp_path):
  """Each figure of a sweep whose cells have no successes, one IC and one G (not swept):
  written as PNG; the heatmap is drawn on the swept spacings (m) with k/n and d/λ in every
  cell; the panels without data say so inside their own axes and draw nothing else (no
  ticks, lines, bars or legend); speed is drawn against the other grid dimension."""
  ds = _sweep_dataset(np.zeros((2, 1)), speed=[[0.3], [0.2]], wavelength=[0.6, 0.7],
                      reorientation=0.0)
  written = plots.plot_sweep(ds, tmp_path)
  names = {f.stem for f in written}
  post_row = {name for name, (_, _, applies) in plots.FIGURES.items() if applies(ds)}
  assert names == post_row == set(plots.FIGURES) - {"success_heatmap", "terrains"}
  assert all(f.stat().st_size > 1000 for f in written)
  for name in post_row:
    fig = plots.sweep_figure(ds, name)
    fig.canvas.draw()
    for ax in _panels(fig):
      notes = [t for t in ax.texts if t.get_text().startswith("no data:")]
      if notes:
        assert all(_inside(fig, ax, t) for t in notes), name
        assert not (ax.lines or ax.collections or ax.patches or ax.get_xticks().size
                    or ax.get_yticks().size), name
        assert not fig.legends, name
  heat = _panels(plots.sweep_figure(ds, "traverse_heatmap"))[0]
  assert [t.get_text() for t in heat.get_xticklabels()] == ["0.6", "0.8"]
  assert "post spacing d (m)" == heat.get_xlabel() and heat.get_ylabel() == "compliance G"
  assert [t.get_text() for t in heat.texts] == ["0/1\nd/λ 1.00", "0/1\nd/λ 1.14"]
  speed = _panels(plots.sweep_figure(ds, "speed_cot_vs_G"))[0]
  assert [t.get_text() for t in speed.get_xticklabels()] == ["spacing = 0.6 m", "spacing = 0.8 m"]
  np.testing.assert_allclose(speed.lines[0].get_ydata(), [0.3, 0.2])
  assert speed.get_ylabel() == "speed (body lengths/cycle)"
  assert _panels(plots.sweep_figure(ds, "speed_cot_vs_G"))[1].get_ylabel() == (
      "mechanical cost of transport c_mt")  # dimensionless: no "(1)"
  for ax in _panels(plots.sweep_figure(ds, "traverse_distributions")):
    assert [t.get_text().split("\n")[0] for t in ax.texts] == ["no data:"]


def test_panels_without_data_and_circular_reorientation():
  """Speeds all NaN: both speed panels say "no data" and draw nothing. Reorientations of
  170 and -170 deg (and -175) average to about -178 deg, not 0: the histogram spans the
  wrapped angle and the legend gives the circular mean and spread."""
  ds = _sweep_dataset(np.ones((2, 2, 3)), speed=np.nan, wavelength=0.7,
                      reorientation=np.array([170.0, -170.0, -175.0]), G=[0.0, 1.0])
  fig = plots.sweep_figure(ds, "speed_cot_vs_G")
  for ax in _panels(fig):
    assert ax.texts[0].get_text().startswith("no data:") and not ax.lines
  fig = plots.sweep_figure(ds, "traverse_distributions")
  turn = _panels(fig)[1]
  assert turn.get_xlim() == (-180.0, 180.0)
  labels = [t.get_text() for t in fig.legends[0].get_texts()]
  mean, sd = circular_mean_sd([170.0, -170.0, -175.0] * 2)
  assert mean == pytest.approx(-178.3, abs=0.1) and sd < 10
  assert labels[0] == f"G = 0: mean {mean:.0f}°, circ. s.d. {sd:.0f}° (n=6)"
  assert math.isnan(circular_mean_sd([10.0, 20.0])[1])  # n < 3: no spread
