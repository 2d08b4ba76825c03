"""Post-row outcomes of finished sweeps as a table: per cell and per G pooled.

For the model §5.2 and §5.3 sweeps (predictions of the calibrated model): traverse
probability with its 95 % Wilson interval, jams, unstable episodes, cycles to traverse
and reorientation over the successes (circular mean and spread of the wrapped angles), per
cell and pooled per G. With --against, each sweep beside another run of it (a previous
default's prediction, say), cell by cell. Prints markdown and writes JSON.

  python benchmarks/post_row_report.py runs/posts runs/wavelength --out results/x.json
  python benchmarks/post_row_report.py NEW/posts NEW/wavelength --against OLD_posts.nc OLD_wave.nc
"""

import argparse
import pathlib

import numpy as np
import xarray as xr

from mjx_sidewind.files import to_json
from mjx_sidewind.stats import circular_mean_sd, wilson_interval


def _cells(ds: xr.Dataset) -> list[dict]:
  grid = [d for d in ds["success"].dims if d != "ic"]
  stacked = ds.stack(cell=grid)
  rows = []
  for c in range(stacked.sizes["cell"]):
    cell = stacked.isel(cell=c)
    row = {d: float(cell[d]) for d in cell.coords if cell[d].ndim == 0 and d != "cell"}
    rows.append(dict(row, **_outcomes(cell)))
  return rows


def _outcomes(part: xr.Dataset) -> dict:
  """Counts and statistics of a set of episodes (any shape)."""
  success = part["success"].values.ravel().astype(bool)
  n, k = success.size, int(success.sum())
  low, high = wilson_interval(k, n)
  cycles = part["cycles_to_traverse"].values.ravel()[success]
  reorient = part["reorientation_deg"].values.ravel()[success]

  def stat(x, f):
    return float(f(x)) if x.size else float("nan")
  return {"n": n, "successes": k, "traverse_probability": k / n,
          "wilson_95": [float(low), float(high)],
          "jammed": int(part["jammed"].values.sum()),
          "unstable": int(part["unstable"].values.sum()),
          "cycles_mean": stat(cycles, np.mean), "cycles_std": stat(cycles, np.std),
          # circular statistics: wrapped angles (stats.circular_mean_sd)
          **dict(zip(("reorientation_deg_mean", "reorientation_deg_std"),
                     circular_mean_sd(reorient)))}


def report(path) -> dict:
  """The outcomes of a finished sweep: its directory or its results.nc file."""
  path = pathlib.Path(path)
  ds = xr.open_dataset(path / "results.nc" if path.is_dir() else path)
  per_g = [dict(G=float(g), **_outcomes(ds.sel(G=g))) for g in ds["G"].values]
  return {"dataset": str(path), "title": ds.attrs.get("title", ""),
          "profile": ds.attrs.get("physical_profile", ""), "backend": ds.attrs.get("backend"),
          "device": ds.attrs.get("device"), "n_ic": int(ds.sizes["ic"]),
          "cells": _cells(ds), "per_G": per_g}


def markdown(rep: dict) -> str:
  lines = [f"**{rep['title']}** ({rep['n_ic']} ICs per cell, {rep['backend']}, "
           f"{rep['device']}, profile {rep['profile']})", "",
           "| cell | traversed | P (95 % Wilson) | jammed | unstable | cycles | reorientation, deg |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
  for row in rep["cells"] + [dict(r, pooled=True) for r in rep["per_G"]]:
    keys = [k for k in row if k not in ("n", "successes", "traverse_probability", "wilson_95",
                                        "jammed", "unstable", "cycles_mean", "cycles_std",
                                        "reorientation_deg_mean", "reorientation_deg_std",
                                        "pooled")]
    label = ", ".join(f"{k} {row[k]:g}" for k in keys) + (" (pooled)" if "pooled" in row else "")
    lo, hi = row["wilson_95"]
    lines.append(f"| {label} | {row['successes']}/{row['n']} | {row['traverse_probability']:.3f} "
                 f"({lo:.3f}-{hi:.3f}) | {row['jammed']} | {row['unstable']} | "
                 f"{row['cycles_mean']:.2f} +- {row['cycles_std']:.2f} | "
                 f"{row['reorientation_deg_mean']:.1f} +- {row['reorientation_deg_std']:.1f} |")
  return "\n".join(lines)


def _summary(row: dict) -> tuple[str, str, str]:
  """(P with its interval, jammed, cycles / reorientation) of one row, as table text."""
  lo, hi = row["wilson_95"]
  return (f"{row['successes']}/{row['n']} = {row['traverse_probability']:.2f} "
          f"({lo:.2f}-{hi:.2f})", str(row["jammed"]),
          f"{row['cycles_mean']:.1f}; {row['reorientation_deg_mean']:.0f} +- "
          f"{row['reorientation_deg_std']:.0f}")


def comparison(new: dict, old: dict) -> str:
  """Two runs of one sweep side by side, cell by cell and pooled per G."""
  lines = [f"**{new['title']}**: new {new['n_ic']} ICs per cell ({new['backend']}, "
           f"{new['device']}, profile {new['profile']}) against old {old['n_ic']} "
           f"({old['backend']}, {old['device']}, profile {old['profile']})", "",
           "| cell | traversed, new | traversed, old | jammed new / old | cycles; "
           "reorientation deg (circular), new | old |", "| --- | --- | --- | --- | --- | --- |"]
  rows = list(zip(new["cells"] + [dict(r, pooled=True) for r in new["per_G"]],
                  old["cells"] + [dict(r, pooled=True) for r in old["per_G"]]))
  for a, b in rows:
    label = ", ".join(f"{k} {a[k]:g}" for k in ("G", "spacing", "amp_h_deg", "xi_h")
                      if k in a) + (" (pooled)" if "pooled" in a else "")
    (pa, ja, ca), (pb, jb, cb) = _summary(a), _summary(b)
    lines.append(f"| {label} | {pa} | {pb} | {ja} / {jb} | {ca} | {cb} |")
  return "\n".join(lines)


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("dirs", nargs="+", help="finished sweep directories or results.nc files")
  parser.add_argument("--against", nargs="+", default=None,
                      help="the same sweeps' other runs, in the same order")
  parser.add_argument("--out", default=None, help="JSON file to write")
  args = parser.parse_args()
  reports = [report(d) for d in args.dirs]
  against = [report(d) for d in args.against] if args.against else None
  if against is not None and len(against) != len(reports):
    parser.error(f"--against takes one run per sweep: {len(reports)}, got {len(against)}")
  for k, rep in enumerate(reports):
    print(markdown(rep) if against is None else comparison(rep, against[k]), end="\n\n")
  if args.out:
    pathlib.Path(args.out).write_text(to_json({"reports": reports, "against": against}))


if __name__ == "__main__":
  main()
