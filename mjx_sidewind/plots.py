"""`mjx-sidewind plot DIR`: figures of a finished sweep, drawn from DIR/results.nc only.

Figures, each as PNG and SVG (in DIR/figures unless --out says otherwise):
  traverse_heatmap        posts: traverse probability on the swept grid (G up; post
                          spacing in m, or the other grid dimensions, across), each cell
                          annotated successes/trials and its d/λ (spacing over the cell's
                          measured body wavelength)
  traverse_vs_spacing     posts: traverse probability vs spacing (m; vs d/λ where spacing
                          is not swept), one line per G, 95% Wilson intervals
  traverse_vs_ratio       posts with spacing swept: the same vs d/λ
  speed_cot_vs_G          flat and posts: speed and cost of transport vs G (with one G: vs
                          the other grid dimensions), mean +- 1 s.d. over stable episodes
                          (posts: before first post contact); the s.d. from 3 episodes on
  traverse_distributions  posts: cycles to traverse (box plots) and reorientation
                          (histograms of the wrapped angle, circular means and s.d.,
                          `stats.circular_mean_sd`) per G, successful episodes pooled over
                          the other grid dimensions
  failure_modes           posts: share of each cell's episodes in each failure mode
                          (`experiments.FAILURES`), stacked bars, one panel per G
  success_heatmap         terrain bands: success probability on the swept grid (G up), each
                          cell with its 95% Wilson interval
  terrains                terrain bands: four of the sweep's terrains, generated again
                          from its seeds, each with its episode's path (green: crossed)
A grid without a G dimension is drawn at its fixed G; the other grid dimensions
(spacing, a zipped wave, ...) are flattened into columns. A panel with nothing to draw
says "no data" and why inside itself and draws nothing else; legends stand below the
panels. Dimensionless quantities carry no unit in their labels.

For notebooks: `sweep_figure` returns one of these as a Figure,
`convergence_vs_n_ic` shows a sweep's answer against the number of initial
conditions, and single episodes get a top-view time-lapse (`timelapse`),
commanded vs actual joint angles with cable tensions (`tracking_and_tensions`),
animations (`animate_episode`; `render_episode` + `animate_frames` through
MuJoCo's renderer where `gl_available()`).
"""

from __future__ import annotations

import itertools
import json
import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import xarray as xr
from matplotlib import colormaps
from matplotlib.animation import FuncAnimation
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from mjx_sidewind import gait as gait_lib
from mjx_sidewind.files import no_data, save_figure
from mjx_sidewind.params import GaitParams, RobotParams
from mjx_sidewind.rollout import Simulator
from mjx_sidewind.stats import MIN_SPREAD_N, circular_mean_sd, wilson_interval
from mjx_sidewind.sweep_file import PARAMS, SCENES
from mjx_sidewind.types import Trajectory

__all__ = ["MAX_LINES", "FORMATS", "RATIO_LABEL", "SPACING_LABEL", "G_LABEL", "heatmap",
           "traverse_vs_spacing", "traverse_vs_ratio", "speed_cot_vs_G", "traverse_distributions",
           "FAILURE_COLOURS", "failure_modes", "success_heatmap", "terrains",
           "FIGURES", "plot_sweep", "sweep_figure", "convergence_vs_n_ic", "body_outline",
           "timelapse", "tracking_and_tensions", "animate_episode", "animate_frames",
           "qpos_from_trajectory", "gl_available", "render_episode", "backend_comparison"]

MAX_LINES = 8  # more columns than this: speed and c_mt are pooled over them
FORMATS = ("png", "svg")
RATIO_LABEL = "post spacing / measured body wavelength, d/λ"
SPACING_LABEL = "post spacing d (m)"
G_LABEL = "compliance G"


class _Grid:
  """A dataset viewed as (G, column[, IC]) arrays; columns = the other grid dims, C order."""

  def __init__(self, ds: xr.Dataset):
    if "G" not in ds.dims:
      ds = ds.expand_dims(G=[ds.attrs["fixed_G"]])
    self.ds = ds
    self.other = [d for d in ds["cell_n_episodes"].dims if d != "G"]
    self.G = ds["G"].values
    labels = [[self._coord_label(d, i) for i in range(ds.sizes[d])] for d in self.other]
    self.columns = [", ".join(parts) for parts in itertools.product(*labels)] or [""]

  def _coord_label(self, dim: str, i: int) -> str:
    params = [c for c in self.ds.coords if c in PARAMS and self.ds[c].dims == (dim,)]
    return ", ".join(f"{p} = {self.ds[p].values[i]:g}"
                     + ("" if self.ds[p].attrs.get("units") in (None, "1") else
                        f" {self.ds[p].attrs['units']}") for p in params)

  def view(self, da: xr.DataArray) -> np.ndarray:
    """(n_G, n_columns, ...) values of a per-cell or per-episode variable."""
    da = da.transpose("G", *self.other, ...)
    return da.values.reshape(len(self.G), -1, *da.shape[1 + len(self.other):])

  def ratio(self) -> np.ndarray:
    """Spacing over the measured wavelength per commanded wave, per cell (n_G, n_columns)."""
    ds = self.ds
    spacing = ds["spacing"] if "spacing" in ds.coords else ds.attrs["fixed_spacing"]
    return self.view(spacing / ds["cell_wavelength_per_wave_m"])


def _label(ds: xr.Dataset, name: str) -> str:
  """A variable's long name and units (none for a dimensionless one)."""
  units = ds[name].attrs["units"]
  return ds[name].attrs["long_name"] + ("" if units == "1" else f" ({units})")


def _edges(x: np.ndarray) -> np.ndarray:
  """Cell edges around sorted centres: midpoints, the ends mirrored."""
  if x.size == 1:
    return np.array([x[0] - 0.02, x[0] + 0.02])
  mid = (x[1:] + x[:-1]) / 2
  return np.concatenate([[2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]])


def _offsets(x: np.ndarray, n: int) -> np.ndarray:
  """Small horizontal shifts that keep n overlapping series' error bars apart."""
  gaps = np.diff(np.unique(x[np.isfinite(x)]))
  step = 0.15 * (gaps.min() if gaps.size else 0.1) / max(n - 1, 1)
  return (np.arange(n) - (n - 1) / 2) * step


def _has_no_data_note(ax) -> bool:
  return any(t.get_text().startswith("no data:") for t in ax.texts)


def _outside_legend(fig: Figure, ax) -> None:
  """One legend for the figure, below its panels (never over the data)."""
  handles, labels = ax.get_legend_handles_labels()
  if any(labels):
    fig.legend(handles, labels, loc="outside lower center", fontsize="small",
               ncols=min(len(labels), 4 if max(map(len, labels)) < 30 else 2))


def _mean_sd(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """Mean, sample s.d. (NaN below `stats.MIN_SPREAD_N` values) and count of the
  finite values along the last axis."""
  count = np.sum(np.isfinite(values), axis=-1)
  total = np.nansum(values, axis=-1)
  mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
  sq = np.nansum((values - mean[..., None]) ** 2, axis=-1)
  sd = np.where(count >= MIN_SPREAD_N, np.sqrt(sq / np.maximum(count - 1, 1)), np.nan)
  return mean, sd, count


def _categorical_x(grid: _Grid, ax) -> np.ndarray:
  """The grid's columns as categories along x (one G: the other dimensions are the axis)."""
  x = np.arange(len(grid.columns), dtype=float)
  ax.set_xticks(x, grid.columns, rotation=15 if len(grid.columns) > 2 else 0,
                ha="right" if len(grid.columns) > 2 else "center", fontsize="small")
  ax.set_xlim(-0.5, len(x) - 0.5)
  ax.set_xlabel(", ".join(grid.other) + f" (G = {grid.G[0]:g})")
  return x


def heatmap(grid: _Grid, fig: Figure) -> None:
  """Traverse probability on the swept grid: G up, the other dimensions (post spacing, m)
  across; each cell says successes/trials and its d/λ (the cell's measured wavelength)."""
  ds, ax = grid.ds, fig.subplots()
  p = grid.view(ds["cell_traverse_probability"])
  k, n = grid.view(ds["cell_n_success"]), grid.view(ds["cell_n_episodes"])
  ratio = grid.ratio()
  size = float(np.clip(120 / max(p.shape[1], 1), 5, 9))
  mesh = ax.pcolormesh(np.arange(p.shape[1] + 1) - 0.5, np.arange(p.shape[0] + 1) - 0.5, p,
                       cmap="viridis", norm=Normalize(0.0, 1.0), edgecolors="white",
                       linewidth=1.0)
  for (i, j), pc in np.ndenumerate(p):
    r = ratio[i, j]
    ax.text(j, i, f"{k[i, j]:.0f}/{n[i, j]:.0f}\n" + (f"d/λ {r:.2f}" if np.isfinite(r) else
                                                      "d/λ n/a"),
            ha="center", va="center", fontsize=size, color="white" if pc < 0.5 else "black")
  if grid.other == ["spacing"]:
    ax.set_xticks(range(p.shape[1]), [f"{s:g}" for s in ds["spacing"].values])
    ax.set_xlabel(SPACING_LABEL)
  elif grid.other:
    ax.set_xticks(range(p.shape[1]), grid.columns, rotation=15 if p.shape[1] > 2 else 0,
                  ha="right" if p.shape[1] > 2 else "center", fontsize="small")
    ax.set_xlabel(", ".join(grid.other))
  else:
    ax.set_xticks([0], [f"{ds.attrs.get('fixed_spacing', float('nan')):g}"])
    ax.set_xlabel(SPACING_LABEL)
  ax.set_yticks(range(len(grid.G)), [f"{g:g}" for g in grid.G])
  ax.set_ylabel(G_LABEL)
  ax.set_title("traverse probability (cells: successes/trials; d/λ: spacing over the "
               "cell's\nmeasured body wavelength)", fontsize="medium")
  fig.colorbar(mesh, ax=ax, label="traverse probability")


def _traverse_lines(grid: _Grid, fig: Figure, x: np.ndarray, xlabel: str) -> None:
  """Traverse probability against x (n_G, n_columns), one line per G, 95 % Wilson
  intervals."""
  ds, ax = grid.ds, fig.subplots()
  p = grid.view(ds["cell_traverse_probability"])
  low = grid.view(ds["cell_traverse_probability_ci_low"])
  high = grid.view(ds["cell_traverse_probability_ci_high"])
  ax.set_xlabel(xlabel)
  ax.set_ylabel("traverse probability")
  ax.set_title("traverse probability, 95% Wilson intervals")
  if not np.any(np.isfinite(x)):
    no_data(ax, "no cell has a measured body wavelength")
    return
  for i, (g, dx) in enumerate(zip(grid.G, _offsets(x, len(grid.G)))):
    order = np.argsort(x[i])
    # at 0 (or n) of n successes a stored interval's end may miss p by a rounding (5.6e-17)
    err = np.maximum(np.stack([p[i] - low[i], high[i] - p[i]]), 0.0)[:, order]
    ax.errorbar(x[i][order] + dx, p[i][order], yerr=err, marker="o", capsize=3,
                label=f"G = {g:g}")
  ax.set_ylim(-0.03, 1.03)
  _outside_legend(fig, ax)


def traverse_vs_spacing(grid: _Grid, fig: Figure) -> None:
  if grid.other == ["spacing"]:
    _traverse_lines(grid, fig, grid.view(grid.ds["spacing"].broadcast_like(
        grid.ds["cell_n_episodes"])), SPACING_LABEL)
  else:
    _traverse_lines(grid, fig, grid.ratio(), RATIO_LABEL)


def traverse_vs_ratio(grid: _Grid, fig: Figure) -> None:
  _traverse_lines(grid, fig, grid.ratio(), RATIO_LABEL)


def speed_cot_vs_G(grid: _Grid, fig: Figure) -> None:
  """Speed and c_mt against G (one line per column, or pooled over more than MAX_LINES);
  with one G, against the other grid dimensions."""
  ds = grid.ds
  stable = ~grid.view(ds["unstable"]).astype(bool)
  across = len(grid.G) == 1 and len(grid.columns) > 1
  pooled = not across and len(grid.columns) > MAX_LINES
  if across:
    groups = [(f"G = {grid.G[0]:g}", slice(None))]
  elif pooled:
    groups = [("all " + ", ".join(grid.other) + " pooled", slice(None))]
  else:
    groups = [(label, slice(j, j + 1)) for j, label in enumerate(grid.columns)]
  window = "before first post contact, " if ds.attrs["terrain"] == "posts" else ""
  axes = fig.subplots(1, 2)
  for ax, name in zip(axes, ("speed_bl_per_cycle", "cost_of_transport")):
    values = np.where(stable, grid.view(ds[name]), np.nan)
    ax.set_ylabel(_label(ds, name))
    if not np.any(np.isfinite(values)):
      ax.set_xlabel(G_LABEL)
      no_data(ax, "no stable episode had a whole cycle " + (
          "before first post contact" if window else "after the first"))
      continue
    if across:
      x = _categorical_x(grid, ax)
      mean, sd, _ = _mean_sd(values[0])
      ax.errorbar(x, mean, yerr=sd, marker="o", capsize=3, ls="none", label=groups[0][0])
      continue
    for (label, cols), dx in zip(groups, _offsets(grid.G, len(groups))):
      mean, sd, _ = _mean_sd(values[:, cols].reshape(len(grid.G), -1))
      ax.errorbar(grid.G + dx, mean, yerr=sd, marker="o", capsize=3, label=label or None)
    ax.set_xlabel(G_LABEL)
  live = [ax for ax in axes if not _has_no_data_note(ax)]
  if live and any(label for label, _ in groups):
    _outside_legend(fig, live[0])
  fig.suptitle(f"mean ± 1 s.d. over stable episodes ({window}from the end of cycle 1; "
               f"s.d. where n ≥ {MIN_SPREAD_N})")


def traverse_distributions(grid: _Grid, fig: Figure) -> None:
  """Cycles to traverse (box plots) and reorientation (histograms of the angle wrapped to
  [-180, 180) with circular means) per G, over successful episodes pooled over the other
  grid dimensions."""
  ds = grid.ds
  success = grid.view(ds["success"]).astype(bool)
  rng = np.random.default_rng(0)  # horizontal jitter of the points only
  cycles_ax, turn_ax = fig.subplots(1, 2)

  def kept(name):
    values = grid.view(ds[name])
    return [values[i][success[i] & np.isfinite(values[i])] for i in range(len(grid.G))]

  cycles = kept("cycles_to_traverse")
  cycles_ax.set_xlabel(G_LABEL)
  cycles_ax.set_ylabel(_label(ds, "cycles_to_traverse"))
  full = [(i, v) for i, v in enumerate(cycles) if v.size]
  if full:
    pos, data = zip(*full)
    cycles_ax.boxplot(data, positions=pos, widths=0.5, showfliers=False)
    for i, v in full:
      cycles_ax.scatter(i + rng.uniform(-0.15, 0.15, v.size), v, s=8, alpha=0.5,
                        rasterized=True)
    cycles_ax.set_xticks(range(len(grid.G)),
                         [f"{g:g}\n(n={v.size})" for g, v in zip(grid.G, cycles)])
    cycles_ax.set_xlim(-0.5, len(grid.G) - 0.5)
  else:
    no_data(cycles_ax, "no successful traversals")
  turns = kept("reorientation_deg")
  turn_ax.set_xlabel("reorientation, wrapped to [-180, 180) (deg)")
  turn_ax.set_ylabel("successful episodes")
  if not any(v.size for v in turns):
    no_data(turn_ax, "no successful traversals")
  else:
    bins = np.linspace(-180, 180, 13)
    for i, (g, v) in enumerate(zip(grid.G, turns)):
      if not v.size:
        continue
      colour = f"C{i}"
      wrapped = (v + 180.0) % 360.0 - 180.0
      mean, sd = circular_mean_sd(v)
      spread = f"circ. s.d. {sd:.0f}°" if np.isfinite(sd) else f"n < {MIN_SPREAD_N}"
      turn_ax.hist(wrapped, bins=bins, histtype="step", lw=1.5, color=colour,
                   label=f"G = {g:g}: mean {mean:.0f}°, {spread} (n={v.size})")
      turn_ax.axvline(mean, color=colour, ls="--", lw=1)
    turn_ax.set_xticks(np.arange(-180, 181, 90))
    turn_ax.set_xlim(-180, 180)
    turn_ax.yaxis.get_major_locator().set_params(integer=True)
    _outside_legend(fig, turn_ax)
  fig.suptitle("successful traversals, pooled over " + (", ".join(grid.other) or "the cell")
               + "; dashed: circular mean")


# Colours of the failure modes (`experiments.FAILURES`, read from the dataset's `failure`
# flags): success green, instability grey, the jams warm, the misses cool.
FAILURE_COLOURS = {"traversed": "tab:green", "unstable": "0.6", "wedged": "tab:red",
                   "reoriented_jam": "tab:orange", "stalled": "tab:brown",
                   "slid_along_row": "tab:purple", "not_crossed": "tab:blue"}


def failure_modes(grid: _Grid, fig: Figure) -> None:
  """Share of each cell's episodes in each failure mode (the dataset's `failure` codes and
  their CF flag_meanings), stacked bars: one panel per G, the other grid dimensions (post
  spacing, m) along x."""
  ds = grid.ds
  failure = ds["failure"]
  codes = grid.view(failure)  # (n_G, n_columns, n_ic)
  names = failure.attrs["flag_meanings"].split()
  shares = np.stack([np.mean(codes == code, axis=-1) for code in failure.attrs["flag_values"]])
  x = np.arange(len(grid.columns))
  spacings = grid.other == ["spacing"]
  if spacings:
    ticks, xlabel = [f"{v:g}" for v in ds["spacing"].values], SPACING_LABEL
  else:
    ticks, xlabel = grid.columns, ", ".join(grid.other) or "(one cell)"
  slanted = not spacings and len(x) > 2
  axes = fig.subplots(1, len(grid.G), sharey=True, squeeze=False)[0]
  for ax, g, share in zip(axes, grid.G, np.moveaxis(shares, 1, 0)):
    bottom = np.zeros(len(x))
    for i, (name, part) in enumerate(zip(names, share)):
      ax.bar(x, part, bottom=bottom, width=0.8, color=FAILURE_COLOURS.get(name, f"C{i}"),
             label=name.replace("_", " "))
      bottom += part
    ax.set_xticks(x, ticks, rotation=15 if slanted else 0, ha="right" if slanted else "center",
                  fontsize="small")
    ax.set_xlabel(xlabel)
    ax.set_title(f"G = {g:g}", fontsize="medium")
  axes[0].set_ylim(0.0, 1.0)
  axes[0].set_ylabel("share of episodes")
  _outside_legend(fig, axes[0])
  fig.suptitle(f"outcome of each cell's {ds.sizes['ic']} episodes: traversed, or why not "
               "(experiments.FAILURES)")


def success_heatmap(grid: _Grid, fig: Figure) -> None:
  """A terrain band's success probability on the swept grid: G up, the other dimensions
  across; each cell says its probability and 95 % Wilson interval."""
  ds, ax = grid.ds, fig.subplots()
  p = grid.view(ds["cell_success_probability"])
  low = grid.view(ds["cell_success_probability_ci_low"])
  high = grid.view(ds["cell_success_probability_ci_high"])
  mesh = ax.pcolormesh(np.arange(p.shape[1] + 1) - 0.5, np.arange(p.shape[0] + 1) - 0.5, p,
                       cmap="viridis", norm=Normalize(0.0, 1.0), edgecolors="white",
                       linewidth=1.0)
  for (i, j), pc in np.ndenumerate(p):
    ax.text(j, i, f"{pc:.2f}\n[{low[i, j]:.2f}, {high[i, j]:.2f}]", ha="center", va="center",
            fontsize=8, color="white" if pc < 0.5 else "black")
  ax.set_xticks(range(p.shape[1]), grid.columns, fontsize="small")
  ax.set_xlabel(", ".join(grid.other) or "(one cell)")
  ax.set_yticks(range(len(grid.G)), [f"{g:g}" for g in grid.G])
  ax.set_ylabel(G_LABEL)
  ax.set_title(f"{ds.attrs['terrain']}: success probability, 95% Wilson, "
               f"{ds.sizes['ic']} episodes/cell", fontsize="medium")
  fig.colorbar(mesh, ax=ax, label="success probability")


def terrains(grid: _Grid, fig: Figure, n_panels: int = 4) -> None:
  """Sampled terrains of the sweep's first and last cells (two episodes each, or the one),
  generated again from the sweep's seeds as its episodes had them
  (`sweep_inputs.cell_terrain`: no simulation), each with its episode's path of the centre
  of geometry (green where it crossed, red where not) from its start (the dot); uneven
  ground with its height scale."""
  from mjx_sidewind import terrain as terrain_lib  # noqa: PLC0415
  from mjx_sidewind.sweep_file import parse_recorded  # noqa: PLC0415
  from mjx_sidewind.sweep_inputs import cell_terrain, plan_sweep  # noqa: PLC0415

  ds = grid.ds
  plan = plan_sweep(parse_recorded(ds.attrs["sweep_file"], ds.attrs["sweep_source"],
                                   json.loads(ds.attrs["overrides"])))
  sweep, layout = plan.sweep, plan.simulator.terrain_layout
  n_ic, dims = sweep.n_ic, sweep.dim_names
  ends = [0, len(plan.cells) - 1]
  extra = {d: 0 for d in ds["success"].dims if d not in (*dims, "ic")}  # _Grid's own G
  axes = fig.subplots(1, n_panels)
  for a, ax in enumerate(axes):
    c, e = ends[a * len(ends) // n_panels], a % min(2, n_ic)
    land = cell_terrain(plan, c)
    where = dict(zip(dims, map(int, np.unravel_index(c, sweep.shape))), ic=e, **extra)
    path_xy = ds["path_xy"].isel(where).values
    ok = bool(ds["success"].isel(where).values)
    if "post_xy" in land:
      for x, y in land["post_xy"][e]:
        if x < terrain_lib.FAR_POST / 2:
          ax.add_patch(Circle((x, y), layout.post_diameter / 2, color="0.3"))
    else:
      gx, gy = terrain_lib.grid_coordinates(layout)
      top = terrain_lib.PARAMETERS["roughness"].high  # one colour scale, m, every panel
      ground = ax.pcolormesh(gx, gy, land["heights"][e], cmap="terrain", shading="auto",
                             vmin=-top, vmax=top)
    ax.axhspan(0, layout.band_depth, color="tab:orange", alpha=0.08)
    ax.plot(path_xy[:, 0], path_xy[:, 1], color="tab:green" if ok else "tab:red", lw=1.5)
    ax.plot(*path_xy[0], "o", color="k", ms=3)
    finite = path_xy[np.all(np.isfinite(path_xy), axis=1)]
    lo, hi = ((finite.min(axis=0) - 0.3, finite.max(axis=0) + 0.3) if len(finite) else
              (np.array([-0.75, -0.8]), np.array([0.75, 0.8])))  # an unstable episode's
    ax.set_xlim(lo[0], max(hi[0], lo[0] + 1.5))
    ax.set_ylim(min(lo[1], -0.8), max(hi[1], layout.band_depth + 0.5))
    ax.set_aspect("equal")
    swept = {p: plan.cells[c][p] for d in sweep.dims for p in d.values}
    ax.set_title(", ".join(f"{k} {v:g}" for k, v in swept.items()) + f"\nepisode {e}: "
                 + ("crossed" if ok else "did not cross"), fontsize=8)
    ax.set_xlabel("x (m)")
  axes[0].set_ylabel("y (m), band shaded")
  if "heights" in land:  # one colour scale for every panel
    fig.colorbar(ground, ax=list(axes), label="ground height (m)", shrink=0.8)


def _posts(ds: xr.Dataset) -> bool:
  return ds.attrs["terrain"] == "posts"


def _band(ds: xr.Dataset) -> bool:
  return ds.attrs["terrain"] not in SCENES


def _posts_with_spacing(ds: xr.Dataset) -> bool:
  """A post row whose spacing is swept: traverse_vs_spacing draws it in m, so d/λ gets its own
  figure (otherwise traverse_vs_spacing draws d/λ)."""
  return _posts(ds) and "spacing" in ds.coords and ds["spacing"].ndim == 1 and (
      ds["spacing"].dims[0] in ds["cell_n_episodes"].dims)


# name: (draw, figure size in inches, whether it applies to a dataset)
FIGURES = {"traverse_heatmap": (heatmap, (7.5, 5.0), _posts),
           "traverse_vs_spacing": (traverse_vs_spacing, (8.0, 4.5), _posts),
           "traverse_vs_ratio": (traverse_vs_ratio, (8.0, 4.5), _posts_with_spacing),
           "speed_cot_vs_G": (speed_cot_vs_G, (11.0, 4.0),
                              lambda ds: ds.attrs["terrain"] in SCENES),
           "traverse_distributions": (traverse_distributions, (12.0, 4.0), _posts),
           "failure_modes": (failure_modes, (11.0, 4.0), _posts),
           "success_heatmap": (success_heatmap, (5.0, 4.0), _band),
           "terrains": (terrains, (12.8, 3.6), _band)}


def plot_sweep(ds: xr.Dataset, out_dir) -> list[pathlib.Path]:
  """Writes every figure that applies to the dataset (FIGURES); returns the files."""
  out_dir = pathlib.Path(out_dir)
  out_dir.mkdir(parents=True, exist_ok=True)
  written = []
  for name, (_, _, applies) in FIGURES.items():
    if not applies(ds):
      continue
    fig = sweep_figure(ds, name)
    for fmt in FORMATS:
      written.append(out_dir / f"{name}.{fmt}")
      save_figure(fig, written[-1], dpi=150)
  return written


def sweep_figure(ds: xr.Dataset, name: str) -> Figure:
  """One of FIGURES drawn from a sweep dataset, as a Figure (a notebook displays it)."""
  draw, size, _ = FIGURES[name]
  fig = Figure(figsize=size, layout="constrained")
  FigureCanvasAgg(fig)
  draw(_Grid(ds), fig)
  return fig

def convergence_vs_n_ic(ds: xr.Dataset, ax) -> None:
  """How a sweep's answer moves with the number of initial conditions per cell, one line per G.

  Uses the first n ICs of every cell (n = 1, 2, 4, .., all), pooled over the
  other grid dimensions: at a post row the traverse probability with its 95%
  Wilson interval, on flat ground the mean speed +- 1.96 s.e. over stable
  episodes.
  """
  grid = _Grid(ds)
  n_ic = ds.sizes["ic"]
  ns = np.unique(np.append(2 ** np.arange(int(np.log2(n_ic)) + 1), n_ic))
  posts = ds.attrs["terrain"] == "posts"
  stable = ~grid.view(ds["unstable"]).astype(bool)
  values = grid.view(ds["success" if posts else "speed_bl_per_cycle"])
  for i, (g, dx) in enumerate(zip(grid.G, _offsets(np.log2(ns), len(grid.G)))):
    if posts:
      k = np.array([values[i, :, :n].sum() for n in ns])
      trials = ns * values.shape[1]
      low, high = wilson_interval(k, trials)
      mean = k / trials
      err = [mean - low, high - mean]
    else:
      kept = [values[i, :, :n][stable[i, :, :n] & np.isfinite(values[i, :, :n])] for n in ns]
      mean = np.array([v.mean() if v.size else np.nan for v in kept])
      err = np.array([1.96 * v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else np.nan
                      for v in kept])
    ax.errorbar(ns * 2.0**dx, mean, yerr=err, marker="o", capsize=3, label=f"G = {g:g}")
  ax.set_xscale("log", base=2)
  ax.set_xticks(ns, [f"{n}" for n in ns])
  ax.set_xlabel("initial conditions per cell, first n")
  ax.legend(fontsize="small")
  if posts:
    ax.set(ylabel="traverse probability", ylim=(-0.03, 1.03),
           title="traverse probability, 95% Wilson interval")
  else:
    ax.set(ylabel=_label(ds, "speed_bl_per_cycle"), title="mean speed, 95% interval (1.96 s.e.)")
  if grid.other:
    ax.set_title(f"{ax.get_title()}\npooled over {', '.join(grid.other)}", fontsize="medium")


# --- Single episodes: top views, tracking, animation (notebooks) --------------


def body_outline(markers: np.ndarray, radius: float) -> np.ndarray:
  """Closed outline (2 n + 1, 2) of a tube of `radius` (m) around n markers (n, 3), m."""
  xy = np.asarray(markers, float)[:, :2]
  tangent = np.gradient(xy, axis=0)
  tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
  normal = radius * np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
  ring = np.concatenate([xy + normal, (xy - normal)[::-1]])
  return np.concatenate([ring, ring[:1]])


def _draw_posts(ax, post_xy, robot: RobotParams) -> None:
  for x, y in np.asarray(post_xy if post_xy is not None else np.zeros((0, 2))):
    ax.add_patch(Circle((x, y), robot.post_diameter / 2, color="0.3", zorder=3))


def timelapse(ax, markers: np.ndarray, time: np.ndarray, post_xy: np.ndarray | None = None, *,
              n_outlines: int = 8, robot: RobotParams = RobotParams()) -> None:
  """Body outlines seen from above at `n_outlines` regular instants, coloured by time.

  markers (S, n_markers, 3) m and time (S,) s of one episode; posts (n, 2) m
  drawn as discs; a dot marks the head, a dashed line the centre of geometry.
  """
  markers, time = np.asarray(markers), np.asarray(time)
  cmap, norm = colormaps["viridis"], Normalize(time[0], time[-1])
  for s in np.linspace(0, len(time) - 1, n_outlines).round().astype(int):
    colour = cmap(norm(time[s]))
    ax.plot(*body_outline(markers[s], robot.module_radius).T, color=colour, lw=1.2)
    ax.plot(*markers[s, 0, :2], "o", color=colour, ms=3)
  ax.plot(*markers[:, :, :2].mean(axis=1).T, "--", color="0.4", lw=0.8)
  _draw_posts(ax, post_xy, robot)
  lo, hi = markers[..., :2].min(axis=(0, 1)) - 0.15, markers[..., :2].max(axis=(0, 1)) + 0.15
  ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]))  # posts beyond the body's reach left out
  ax.set_aspect("equal", adjustable="datalim")
  ax.set_xlabel("x (m)")
  ax.set_ylabel("y (m)")
  ax.figure.colorbar(ScalarMappable(norm, cmap), ax=ax, label="time (s)", shrink=0.8)


def tracking_and_tensions(fig: Figure, sim: Simulator, gait: GaitParams, traj: Trajectory,
                          joints=(2, 3, 6)) -> None:
  """Commanded against actual joint angle (deg, top) and cable tensions (N, bottom) over time.

  One episode (no batch axis); one column per joint, numbered 1..n_joints from the head.
  """
  time = np.asarray(traj.time)
  commanded = np.asarray(jax.vmap(lambda t: gait_lib.commanded_angles(
      t, gait, sim.robot, sim.sim.phase_reference))(jnp.asarray(time)))
  axes = fig.subplots(2, len(joints), sharex=True, squeeze=False)
  for col, j in zip(axes.T, joints):
    plane = sim.robot.joint_planes[j - 1]
    col[0].plot(time, np.degrees(commanded[:, j - 1]), "--", color="0.3", label="commanded")
    col[0].plot(time, np.degrees(traj.joint_angles[:, j - 1]), label="actual")
    col[0].set_title(f"joint {j} ({plane})")
    for side, name in enumerate(("left", "right")):
      col[1].plot(time, traj.tensions[:, j - 1, side], label=name)
    col[1].set_xlabel("time (s)")
  axes[0, 0].set_ylabel("joint angle (deg)")
  axes[1, 0].set_ylabel("cable tension (N)")
  axes[0, 0].legend(fontsize="small")
  axes[1, 0].legend(fontsize="small")


def _animation(fig: Figure, update, n_frames: int, interval_ms: float) -> FuncAnimation:
  return FuncAnimation(fig, update, frames=n_frames, interval=interval_ms, blit=False)


def animate_episode(markers: np.ndarray, time: np.ndarray, post_xy: np.ndarray | None = None,
                    *, robot: RobotParams = RobotParams(), every: int = 1,
                    interval_ms: float = 80) -> FuncAnimation:
  """Top-view animation of one episode's body outline (markers (S, n, 3) m, time (S,) s).

  In a notebook `IPython.display.HTML(anim.to_jshtml())`; as a file
  `anim.save("episode.gif", writer="pillow")`.
  """
  markers, time = np.asarray(markers)[::every], np.asarray(time)[::every]
  fig = Figure(figsize=(4.5, 4.5), layout="constrained")
  FigureCanvasAgg(fig)
  ax = fig.subplots()
  lo = markers[..., :2].min(axis=(0, 1)) - 0.1
  hi = markers[..., :2].max(axis=(0, 1)) + 0.1
  ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), xlabel="x (m)", ylabel="y (m)")
  ax.set_aspect("equal")
  _draw_posts(ax, post_xy, robot)
  body, = ax.plot([], [], color="C0", lw=1.5)
  head, = ax.plot([], [], "o", color="C0", ms=4)
  label = ax.set_title("")

  def update(s):
    body.set_data(*body_outline(markers[s], robot.module_radius).T)
    head.set_data([markers[s, 0, 0]], [markers[s, 0, 1]])
    label.set_text(f"t = {time[s]:.1f} s")
  return _animation(fig, update, len(time), interval_ms)


def animate_frames(frames: np.ndarray, interval_ms: float = 80) -> FuncAnimation:
  """Animation of rendered images (F, H, W, 3) uint8, e.g. from `render_episode`."""
  h, w = frames.shape[1:3]
  fig = Figure(figsize=(w / 100, h / 100), dpi=100)
  FigureCanvasAgg(fig)
  ax = fig.add_axes((0, 0, 1, 1))
  ax.axis("off")
  image = ax.imshow(frames[0])
  return _animation(fig, lambda f: image.set_data(frames[f]), len(frames), interval_ms)


def qpos_from_trajectory(sim: Simulator, markers: np.ndarray, joint_angles: np.ndarray
                         ) -> np.ndarray:
  """Full MuJoCo qpos (S, nq) of one episode from its markers (S, n, 3) and joint angles (S, nj).

  The hinge angles set the body's shape; the root pose is the rigid motion
  (Kabsch fit) that carries the shape's markers onto the recorded ones.
  """
  m, d = sim.mj_model, mujoco.MjData(sim.mj_model)
  sites = [m.site(f"marker_{k}").id for k in range(markers.shape[1])]
  out = np.zeros((len(markers), m.nq))
  for s, (world, angles) in enumerate(zip(np.asarray(markers, float), joint_angles)):
    d.qpos[:] = m.qpos0
    d.qpos[:7] = [0, 0, 0, 1, 0, 0, 0]
    d.qpos[sim.hinge_qpos] = angles
    mujoco.mj_kinematics(m, d)
    local = d.site_xpos[sites]
    lc, wc = local.mean(axis=0), world.mean(axis=0)
    u, _, vt = np.linalg.svd((local - lc).T @ (world - wc))
    rot = vt.T @ np.diag([1, 1, np.sign(np.linalg.det(vt.T @ u.T))]) @ u.T
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rot.reshape(-1))
    d.qpos[:3], d.qpos[3:7] = wc - rot @ lc, quat
    out[s] = d.qpos  # the spools at qpos0: the markers do not record them
  return out


def gl_available() -> bool:
  """Whether MuJoCo's renderer can open a headless OpenGL context here (`show.gl_platform`,
  probed in a child process)."""
  from mjx_sidewind import show  # noqa: PLC0415

  try:
    show.gl_platform()
    return True
  except RuntimeError:
    return False


def render_episode(sim: Simulator, traj: Trajectory, post_xy: np.ndarray | None = None, *,
                   size: tuple[int, int] = (240, 320), every: int = 1, distance: float = 2.2,
                   elevation_deg: float = -50.0) -> np.ndarray:
  """MuJoCo-rendered frames (F, H, W, 3) uint8 of one episode, the camera following the body
  (`show.render_frames`: posts, row line and path drawn).

  Needs an OpenGL backend (`gl_available`). post_xy (n_posts, 2) m places the posts. The
  recorded qpos is drawn where the trajectory has it, else poses fitted to the markers
  (`qpos_from_trajectory`).
  """
  from mjx_sidewind import show  # noqa: PLC0415

  qpos = (np.asarray(traj.qpos) if traj.qpos is not None else
          qpos_from_trajectory(sim, traj.markers, traj.joint_angles))
  post_xyz = (np.column_stack([post_xy, np.full(sim.n_posts, sim.robot.post_height / 2)])
              if sim.n_posts else np.zeros((0, 3)))
  return show.render_frames(sim.mj_model, qpos, post_xyz, np.asarray(traj.markers),
                            np.asarray(traj.time), platform=show.gl_platform(), size=size,
                            every=every, distance=distance, elevation_deg=elevation_deg)


def backend_comparison(fig: Figure, a: Trajectory, b: Trajectory, labels=("MJX", "CPU MuJoCo"),
                       episode_labels=None) -> None:
  """The same batch of episodes from two backends: centre-of-geometry paths seen from above
  (left; a solid, b dashed) and the mean marker distance between them over time (right, m)."""
  paths, gap = fig.subplots(1, 2)
  cog_a, cog_b = (np.asarray(t.markers)[..., :2].mean(axis=-2) for t in (a, b))
  dist = np.linalg.norm(np.asarray(a.markers) - np.asarray(b.markers), axis=-1).mean(axis=-1)
  names = episode_labels or [f"episode {e}" for e in range(len(cog_a))]
  for e, name in enumerate(names):
    colour = f"C{e}"
    paths.plot(*cog_a[e].T, color=colour, label=f"{name}, {labels[0]}")
    paths.plot(*cog_b[e].T, "--", color=colour, label=f"{name}, {labels[1]}")
    gap.semilogy(np.asarray(a.time)[e], np.maximum(dist[e], 1e-9), color=colour, label=name)
  paths.set_aspect("equal", adjustable="datalim")
  paths.set(xlabel="x (m)", ylabel="y (m)", title="centre of geometry")
  paths.legend(fontsize="small")
  gap.set(xlabel="time (s)", ylabel="mean marker distance (m)",
          title=f"{labels[0]} vs {labels[1]}, same episodes")
  gap.legend(fontsize="small")
