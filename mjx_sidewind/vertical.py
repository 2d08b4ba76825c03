"""Vertical compliance strategies from finished sweeps (`sweeps/vertical_*.toml`).

A strategy is a row of the sweep's zipped `strategy` dimension (droop_ratio,
vertical_phased: `params.VERTICAL_STRATEGIES`); G_v its looseness, G the horizontal
compliance. Every comparison is against G_v = 0 at the same G (exact vertical cables,
where all strategies are one rule). Means come with 95 % intervals of 1.96 standard
errors over the stable episodes of a cell; differences between cells (independent
initial conditions) with the root sum of the two squared standard errors; traverse
probabilities with Wilson intervals.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr
from matplotlib.figure import Figure
from scipy import stats

from mjx_sidewind.params import VERTICAL_STRATEGIES
from mjx_sidewind.stats import wilson_interval

__all__ = ["FLAT_METRICS", "Z95", "strategy_name", "flat_table", "best_settings", "posts_table",
           "pareto_front", "pareto_figure"]

FLAT_METRICS = ("speed_bl_per_cycle", "cost_of_transport", "contact_pattern_error",
                "contact_patches", "slip_speed_m_per_s")
Z95 = float(stats.norm.ppf(0.975))  # two-sided 95 % quantile of the standard normal


def strategy_name(droop_ratio: float, vertical_phased: float) -> str:
  """The name of a (droop_ratio, vertical_phased) row (`params.VERTICAL_STRATEGIES`), or
  "asymmetric" for a ratio strictly between the one-sided and the source's."""
  for name, (ratio, phased) in VERTICAL_STRATEGIES.items():
    if ratio is not None and (ratio, phased) == (droop_ratio, vertical_phased):
      return name
  if vertical_phased == 0.0:
    return "asymmetric"
  return f"phased, droop ratio {droop_ratio:g}"


def _strategies(ds: xr.Dataset) -> list[str]:
  if "strategy" not in ds.dims:
    raise ValueError("the dataset has no 'strategy' dimension: run a sweeps/vertical_*.toml "
                     "sweep (a zipped table of droop_ratio and vertical_phased)")
  return [strategy_name(float(r), float(p))
          for r, p in zip(ds["droop_ratio"].values, ds["vertical_phased"].values)]


def _gridded(ds: xr.Dataset) -> xr.Dataset:
  """The dataset with G and G_v as dimensions (length 1 where the sweep fixed them)."""
  for name in ("G", "G_v"):
    if name not in ds.dims:
      ds = ds.expand_dims({name: [float(ds.attrs[f"fixed_{name}"])]})
  if 0.0 not in ds["G_v"].values:
    raise ValueError("the sweep has no G_v = 0 cells to compare the strategies with")
  return ds


def _mean_se(x: np.ndarray, stable: np.ndarray) -> tuple[float, float, int]:
  x = x[stable & np.isfinite(x)]
  if x.size < 2:
    return (float(x.mean()) if x.size else math.nan), math.nan, int(x.size)
  return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size)), int(x.size)


def flat_table(ds: xr.Dataset) -> list[dict]:
  """Per (strategy, G, G_v) cell of a flat-ground sweep: each of FLAT_METRICS' mean and
  95 % interval, and its difference from G_v = 0 at the same (strategy, G) with interval."""
  ds = _gridded(ds)
  names, rows = _strategies(ds), []
  for s, name in enumerate(names):
    for G in ds["G"].values:
      def cell(G_v, s=s, G=G):
        part = ds.isel(strategy=s).sel(G=G, G_v=G_v)
        stable = ~part["unstable"].values.astype(bool)
        return {m: _mean_se(part[m].values, stable) for m in FLAT_METRICS}, int(stable.sum())
      base, _ = cell(0.0)
      for G_v in ds["G_v"].values:
        stats, n_stable = cell(G_v)
        row = {"strategy": name, "G": float(G), "G_v": float(G_v), "n_stable": n_stable}
        for m, (mean, se, _) in stats.items():
          b_mean, b_se, _ = base[m]
          half = Z95 * math.hypot(se, b_se)
          row[m] = [mean, mean - Z95 * se, mean + Z95 * se]
          row[f"{m}_change"] = [mean - b_mean, mean - b_mean - half, mean - b_mean + half]
        rows.append(row)
  return rows


def best_settings(rows: list[dict]) -> list[dict]:
  """Per (strategy, G): the G_v > 0 of lowest mean cost of transport, and whether it
  lowers the cost of transport without losing speed (c_mt change's interval below 0,
  speed change's interval not below 0)."""
  out = []
  for key in sorted({(r["strategy"], r["G"]) for r in rows}):
    loose = [r for r in rows if (r["strategy"], r["G"]) == key and r["G_v"] > 0]
    if not loose:
      continue
    best = min(loose, key=lambda r: r["cost_of_transport"][0])
    saves = best["cost_of_transport_change"][2] < 0 and best["speed_bl_per_cycle_change"][2] >= 0
    out.append(dict(best, saves_energy_keeps_speed=bool(saves)))
  return out


def posts_table(ds: xr.Dataset) -> list[dict]:
  """Per (strategy, G, G_v) cell of a post-row sweep: traverse probability with its
  Wilson interval, successes, jams and unstable episodes."""
  ds, rows = _gridded(ds), []
  for s, name in enumerate(_strategies(ds)):
    for G in ds["G"].values:
      for G_v in ds["G_v"].values:
        part = ds.isel(strategy=s).sel(G=G, G_v=G_v)
        success = part["success"].values.astype(bool)
        k, n = int(success.sum()), success.size
        low, high = wilson_interval(k, n)
        rows.append({"strategy": name, "G": float(G), "G_v": float(G_v), "n": n,
                     "successes": k, "traverse_probability": [k / n, float(low), float(high)],
                     "jammed": int(part["jammed"].values.sum()),
                     "unstable": int(part["unstable"].values.sum()),
                     "contact_pattern_error": float(np.nanmean(
                         part["contact_pattern_error"].values))})
  return rows


def pareto_front(points: np.ndarray) -> np.ndarray:
  """Indices of the points (n, 2: speed, cost) that no other point beats on both: at
  least as fast and at most as costly, better in one."""
  keep = []
  for i, (v, c) in enumerate(points):
    dominated = np.any((points[:, 0] >= v) & (points[:, 1] <= c)
                       & ((points[:, 0] > v) | (points[:, 1] < c)))
    if not dominated and np.all(np.isfinite(points[i])):
      keep.append(i)
  return np.array(keep, int)


def pareto_figure(rows: list[dict]) -> Figure:
  """Speed vs cost of transport per strategy (lines over G_v, G_v = 0 starred), one
  panel per horizontal G, 95 % intervals, the Pareto front of each panel dashed."""
  Gs = sorted({r["G"] for r in rows})
  fig = Figure(figsize=(4.2 * len(Gs), 3.8), layout="constrained")
  axes = np.atleast_1d(fig.subplots(1, len(Gs), sharey=True))
  names = list(dict.fromkeys(r["strategy"] for r in rows))
  for ax, G in zip(axes, Gs):
    panel = [r for r in rows if r["G"] == G]
    if not panel:
      ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center")
      continue
    for k, name in enumerate(names):
      line = sorted((r for r in panel if r["strategy"] == name), key=lambda r: r["G_v"])
      v = np.array([r["speed_bl_per_cycle"] for r in line])
      c = np.array([r["cost_of_transport"] for r in line])
      ax.errorbar(v[:, 0], c[:, 0], xerr=[v[:, 0] - v[:, 1], v[:, 2] - v[:, 0]],
                  yerr=[c[:, 0] - c[:, 1], c[:, 2] - c[:, 0]], marker="o", ms=4, capsize=2,
                  color=f"C{k}", label=name)
      for r, x, y in zip(line, v[:, 0], c[:, 0]):
        ax.annotate(f"{r['G_v']:g}", (x, y), textcoords="offset points", xytext=(4, 3),
                    fontsize=7, color=f"C{k}")
    base = [r for r in panel if r["G_v"] == 0.0]
    if base:
      ax.plot(base[0]["speed_bl_per_cycle"][0], base[0]["cost_of_transport"][0], "k*", ms=11,
              label="G_v = 0" if G == Gs[0] else None, zorder=5)
    points = np.array([[r["speed_bl_per_cycle"][0], r["cost_of_transport"][0]] for r in panel])
    front = pareto_front(points)
    order = front[np.argsort(points[front, 0])]
    ax.plot(points[order, 0], points[order, 1], "k--", lw=0.8,
            label="Pareto front" if G == Gs[0] else None)
    ax.set(title=f"horizontal G = {G:g}", xlabel="speed (body lengths / cycle)", yscale="log")
    ax.grid(alpha=0.3)
  axes[0].set_ylabel("cost of transport c_mt (1)")
  axes[0].legend(fontsize=7)
  fig.suptitle("vertical compliance strategies on flat ground (labels: G_v)")
  return fig
