"""`mjx-sidewind plot DIR`: figures of a finished sweep, drawn from DIR/results.nc only.

Figures, each as PNG and SVG (in DIR/figures unless --out says otherwise):
  traverse_heatmap        posts: traverse probability over (G, spacing / measured body
                          wavelength), each cell annotated successes/trials
  traverse_vs_spacing     posts: traverse probability vs spacing (vs spacing / wavelength
                          where spacing is not swept), one line per G, 95% Wilson intervals
  speed_cot_vs_G          speed and cost of transport vs G, mean +- 1 s.d. over stable
                          episodes (posts: before first post contact)
  traverse_distributions  posts: cycles to traverse and reorientation per G, successful
                          episodes, pooled over the other grid dimensions
A grid without a G dimension is drawn at its fixed G; the other grid dimensions
(spacing, a zipped wave, ...) are flattened into columns.
"""

from __future__ import annotations

import itertools
import pathlib

import numpy as np
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from mjx_sidewind.sweep import RESULTS
from mjx_sidewind.sweep_file import PARAMS

MAX_LINES = 8  # more columns than this: speed and c_mt are pooled over them
FORMATS = ("png", "svg")
RATIO_LABEL = "post spacing / measured body wavelength, d/λ (1)"
G_LABEL = "compliance G (1)"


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
    """Spacing over measured wavelength per cell, (n_G, n_columns)."""
    ds = self.ds
    spacing = ds["spacing"] if "spacing" in ds.coords else ds.attrs["fixed_spacing"]
    return self.view(spacing / ds["cell_wavelength_m"])


def _label(ds: xr.Dataset, name: str) -> str:
  return f"{ds[name].attrs['long_name']} ({ds[name].attrs['units']})"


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


def heatmap(grid: _Grid, fig: Figure) -> None:
  ds, ax = grid.ds, fig.subplots()
  p = grid.view(ds["cell_traverse_probability"])
  k, n = grid.view(ds["cell_n_success"]), grid.view(ds["cell_n_episodes"])
  x = grid.ratio()
  size = float(np.clip(140 / max(p.shape[1], 1), 4, 9))
  norm = Normalize(0.0, 1.0)
  mesh = None
  for i in range(len(grid.G)):
    ok = np.isfinite(x[i])
    order = np.argsort(x[i][ok])
    xs, ps, ks, ns = (a[i][ok][order] for a in (x, p, k, n))
    if not xs.size:
      continue
    mesh = ax.pcolormesh(_edges(xs), [i - 0.5, i + 0.5], ps[None], cmap="viridis", norm=norm,
                         edgecolors="white", linewidth=0.5)
    for xc, pc, kc, nc in zip(xs, ps, ks, ns):
      ax.text(xc, i, f"{kc:.0f}/{nc:.0f}", ha="center", va="center", fontsize=size,
              color="white" if pc < 0.5 else "black")
  ax.set_yticks(range(len(grid.G)), [f"{g:g}" for g in grid.G])
  ax.set_xlabel(RATIO_LABEL)
  ax.set_ylabel(G_LABEL)
  ax.set_title("traverse probability (cells: successes/trials)")
  if mesh is not None:
    fig.colorbar(mesh, ax=ax, label="traverse probability (1)")


def traverse_vs_spacing(grid: _Grid, fig: Figure) -> None:
  ds, ax = grid.ds, fig.subplots()
  by_spacing = grid.other == ["spacing"]
  x = grid.view(ds["spacing"].broadcast_like(ds["cell_n_episodes"])) if by_spacing else (
      grid.ratio())
  p = grid.view(ds["cell_traverse_probability"])
  low = grid.view(ds["cell_traverse_probability_ci_low"])
  high = grid.view(ds["cell_traverse_probability_ci_high"])
  for i, (g, dx) in enumerate(zip(grid.G, _offsets(x, len(grid.G)))):
    order = np.argsort(x[i])
    err = np.stack([p[i] - low[i], high[i] - p[i]])[:, order]
    ax.errorbar(x[i][order] + dx, p[i][order], yerr=err, marker="o", capsize=3,
                label=f"G = {g:g}")
  ax.set_xlabel(_label(ds, "spacing").replace("post spacing", "post spacing d")
                if by_spacing else RATIO_LABEL)
  ax.set_ylabel("traverse probability (1)")
  ax.set_ylim(-0.03, 1.03)
  ax.set_title("traverse probability, 95% Wilson intervals")
  ax.legend(ncols=2 if len(grid.G) > 6 else 1, fontsize="small")


def speed_cot_vs_G(grid: _Grid, fig: Figure) -> None:
  ds = grid.ds
  stable = ~grid.view(ds["unstable"]).astype(bool)
  pooled = len(grid.columns) > MAX_LINES
  groups = ([("all " + ", ".join(grid.other) + " pooled", slice(None))] if pooled else
            [(label, slice(j, j + 1)) for j, label in enumerate(grid.columns)])
  for ax, name in zip(fig.subplots(1, 2), ("speed_bl_per_cycle", "cost_of_transport")):
    values = grid.view(ds[name])
    for (label, cols), dx in zip(groups, _offsets(grid.G, len(groups))):
      v = np.where(stable[:, cols] & np.isfinite(values[:, cols]), values[:, cols], np.nan)
      v = v.reshape(len(grid.G), -1)
      count = np.sum(np.isfinite(v), axis=1)
      mean = np.array([np.nanmean(r) if c else np.nan for r, c in zip(v, count)])
      sd = np.array([np.nanstd(r, ddof=1) if c > 1 else 0.0 for r, c in zip(v, count)])
      ax.errorbar(grid.G + dx, mean, yerr=sd, marker="o", capsize=3, label=label or None)
    ax.set_xlabel(G_LABEL)
    ax.set_ylabel(_label(ds, name))
    if any(label for label, _ in groups):
      ax.legend(fontsize="small")
  window = "before first post contact, " if ds.attrs["terrain"] == "posts" else ""
  fig.suptitle(f"mean ± 1 s.d. over stable episodes ({window}from the end of cycle 1)")


def traverse_distributions(grid: _Grid, fig: Figure) -> None:
  ds = grid.ds
  success = grid.view(ds["success"]).astype(bool)
  rng = np.random.default_rng(0)  # horizontal jitter of the points only
  for ax, name in zip(fig.subplots(1, 2), ("cycles_to_traverse", "reorientation_deg")):
    values = grid.view(ds[name])
    groups = [values[i][success[i] & np.isfinite(values[i])] for i in range(len(grid.G))]
    full = [(i, v) for i, v in enumerate(groups) if v.size]
    if full:
      pos, data = zip(*full)
      ax.boxplot(data, positions=pos, widths=0.5, showfliers=False)
      for i, v in full:
        ax.scatter(i + rng.uniform(-0.15, 0.15, v.size), v, s=8, alpha=0.5, rasterized=True)
    else:
      ax.text(0.5, 0.5, "no successful traversals", transform=ax.transAxes, ha="center")
    ax.set_xticks(range(len(grid.G)), [f"{g:g}\n(n={v.size})" for g, v in zip(grid.G, groups)])
    ax.set_xlim(-0.5, len(grid.G) - 0.5)
    ax.set_xlabel(G_LABEL)
    ax.set_ylabel(_label(ds, name))
  fig.suptitle("successful traversals, pooled over " + (", ".join(grid.other) or "the cell"))


FIGURES = {"traverse_heatmap": (heatmap, (7.5, 5.0), True),
           "traverse_vs_spacing": (traverse_vs_spacing, (7.0, 4.5), True),
           "speed_cot_vs_G": (speed_cot_vs_G, (10.0, 4.0), False),
           "traverse_distributions": (traverse_distributions, (10.0, 4.0), True)}


def plot_sweep(ds: xr.Dataset, out_dir) -> list[pathlib.Path]:
  """Writes every figure that applies to the dataset's terrain; returns the files."""
  out_dir = pathlib.Path(out_dir)
  out_dir.mkdir(parents=True, exist_ok=True)
  grid, written = _Grid(ds), []
  for name, (draw, size, posts_only) in FIGURES.items():
    if posts_only and ds.attrs["terrain"] != "posts":
      continue
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    draw(grid, fig)
    for fmt in FORMATS:
      written.append(out_dir / f"{name}.{fmt}")
      fig.savefig(written[-1], dpi=150)
  return written


def add_parser(sub) -> None:
  p = sub.add_parser("plot", help="draw a finished sweep's figures",
                     description="Draws the figures of a sweep from DIR/results.nc "
                     "(PNG and SVG).")
  p.add_argument("dir", help="results directory of `mjx-sidewind sweep`")
  p.add_argument("--out", default=None, help="figure directory (default DIR/figures)")


def run_cli(args) -> int:
  path = pathlib.Path(args.dir) / RESULTS
  if not path.exists():
    raise ValueError(f"{path} not found: run (or finish) `mjx-sidewind sweep FILE --out "
                     f"{args.dir}` first")
  with xr.open_dataset(path) as ds:
    ds = ds.load()
  for f in plot_sweep(ds, args.out or pathlib.Path(args.dir) / "figures"):
    print(f)
  return 0
