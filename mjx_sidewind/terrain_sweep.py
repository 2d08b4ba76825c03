"""`mjx-sidewind terrain-sweep FILE --out DIR`: a terrain family over a grid of G and its values.

Sweep files (TOML):

    description = "..."
    terrain = "field"              # terrain.FAMILIES
    n_cycles = 10
    [initial_conditions]
    n = 32                         # episodes per cell
    seed = 0
    [fixed]                        # optional: terrain values held fixed (terrain.PARAMETERS)
    min_gap = 0.1
    [grid]                         # one dimension per key, in file order: G and terrain values
    G = [0.0, 0.5, 1.0]
    density = [1.0, 4.0]

Cell c (C order over the grid) draws its starts and terrains from SeedSequence([seed, c]),
so a cell's episodes do not depend on the grid around it. Each cell runs as one batch on
the backend (one compile for the sweep: every cell has the same shapes) and is written to
DIR/cells/cell_K.npz with the sweep's identity; a rerun skips the cells on disk of the same
sweep. DIR/results.nc (dims: the grid's, then `ic`), DIR/summary.json (per cell:
`terrain_experiment.summarize`) and two figures (`plot`) follow. It is a smaller runner than
`mjx-sidewind sweep` (no shards, batches of one cell); the post-row sweep machinery stays
as it is.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import pathlib
import time
import tomllib

import numpy as np

from mjx_sidewind.dataset import IC_DIM
from mjx_sidewind.sweep_inputs import cell_seed
from mjx_sidewind.validate import check_int_range

GRID_KEYS = ("G",)  # besides the terrain values
_TOP = ("description", "terrain", "n_cycles", "initial_conditions", "fixed", "grid")


def load(path) -> dict:
  """A parsed, validated terrain sweep file: every error names its key."""
  from mjx_sidewind import terrain as terrain_lib
  from mjx_sidewind.params import G_MAX
  from mjx_sidewind.validate import check_choice, check_range

  path = pathlib.Path(path)
  text = path.read_text()
  raw = tomllib.loads(text)
  for key in raw:
    if key not in _TOP:
      raise ValueError(f"{path.name}: unknown key {key!r} (allowed: {', '.join(_TOP)})")
  family = check_choice("terrain", raw.get("terrain", ""), terrain_lib.FAMILIES)
  n_cycles = check_int_range("n_cycles", raw.get("n_cycles", 10), 2, 1000)
  ics = raw.get("initial_conditions", {})
  for key in ics:
    if key not in ("n", "seed"):
      raise ValueError(f"unknown key 'initial_conditions.{key}' (allowed: n, seed)")
  n_ic = check_int_range("initial_conditions.n", ics.get("n", 32), 1, 10**6)
  seed = check_int_range("initial_conditions.seed", ics.get("seed", 0), 0, 2**32 - 1)
  allowed = (*GRID_KEYS, *terrain_lib.PARAMETERS)
  fixed, grid = raw.get("fixed", {}), raw.get("grid", {})
  for section, table in (("fixed", fixed), ("grid", grid)):
    for key in table:
      if key not in allowed:
        raise ValueError(f"unknown key '{section}.{key}' (allowed: {', '.join(allowed)})")
      if key in fixed and key in grid:
        raise ValueError(f"{key} is in both [fixed] and [grid]")
  for key, values in grid.items():
    if not isinstance(values, list) or not values:
      raise ValueError(f"grid.{key} must be a non-empty list of numbers")
  values = {k: [float(v) for v in vs] for k, vs in grid.items()}
  for i, g in enumerate(values.get("G", [fixed.get("G", 0.0)])):
    check_range(f"grid.G[{i}]" if "G" in values else "fixed.G", g, 0.0, G_MAX)
  cells = [dict(fixed, **dict(zip(values, combo)))
           for combo in itertools.product(*values.values())]
  for c, cell in enumerate(cells):  # every cell's terrain values, before any simulation
    terrain_lib.validate(terrain_params(cell), prefix=f"cell {c}: ")
  return {"source": path.name, "text": text, "description": raw.get("description", ""),
          "terrain": family, "n_cycles": n_cycles, "n_ic": n_ic, "seed": seed,
          "fixed": fixed, "dims": list(values), "values": values, "cells": cells}


def terrain_params(cell: dict):
  """The `terrain.TerrainParams` of a cell (defaults for the values it does not name)."""
  from mjx_sidewind import terrain as terrain_lib

  return terrain_lib.TerrainParams(**{k: v for k, v in cell.items() if k != "G"})


def identity(sweep: dict, backend: str) -> str:
  """What a cell file must match to be reused: the file's settings and the backend."""
  keys = ("terrain", "n_cycles", "n_ic", "seed", "fixed", "dims", "values")
  record = json.dumps({k: sweep[k] for k in keys} | {"backend": backend}, sort_keys=True)
  return hashlib.sha256(record.encode()).hexdigest()[:16]


def run(sweep: dict, out_dir, backend: str, quiet: bool = False):
  """Runs (or resumes) every cell, then writes results.nc, summary.json and the figures;
  returns the dataset."""
  from mjx_sidewind import experiments as ex
  from mjx_sidewind import terrain_experiment as te
  from mjx_sidewind.gait import reference_gait
  from mjx_sidewind.rollout import Simulator

  out = pathlib.Path(out_dir)
  (out / "cells").mkdir(parents=True, exist_ok=True)
  sim = Simulator(terrain=sweep["terrain"])
  experiment = te.TerrainExperiment(sim, te.TerrainExperimentConfig(
      family=sweep["terrain"], n_cycles=sweep["n_cycles"]))
  ident = identity(sweep, backend)
  fields = te.TerrainMetrics._fields
  per_cell = []
  for c, cell in enumerate(sweep["cells"]):
    path = out / "cells" / f"cell_{c}.npz"
    if path.exists():
      with np.load(path, allow_pickle=False) as f:
        if str(f["identity"]) == ident:
          per_cell.append(te.TerrainMetrics(*(f[k] for k in fields)))
          continue
    gait = reference_gait(G=cell.get("G", 0.0))
    offset = experiment.travel_offset(gait)
    ic, phase = te.sample_initial_conditions(cell_seed(sweep["seed"], c), sweep["n_ic"],
                                             sweep["terrain"], terrain_params(cell), offset)
    start = time.perf_counter()
    m = experiment.run(ex.gait_batch(gait, phase), ic, backend, experiment.horizon(gait))
    if not quiet:
      print(f"cell {c + 1}/{len(sweep['cells'])} {cell}: {int(m.success.sum())}/"
            f"{sweep['n_ic']} crossed cleanly, {time.perf_counter() - start:.0f} s", flush=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, identity=np.array(ident), **m._asdict())
    tmp.replace(path)
    per_cell.append(m)
  ds = dataset(sweep, per_cell, sim, backend)
  ds.to_netcdf(out / "results.nc")
  summary = [dict(cell, **te.summarize(m)) for cell, m in zip(sweep["cells"], per_cell)]
  (out / "summary.json").write_text(json.dumps({"sweep": sweep["source"], "backend": backend,
                                                "cells": summary}, indent=1))
  plot(ds, out)
  return ds


def dataset(sweep: dict, per_cell: list, sim, backend: str):
  """The labeled per-episode dataset: dims (*grid, ic[, cycle | joint | sample, xy])."""
  import xarray as xr

  from mjx_sidewind.rollout import device_description

  shape = tuple(len(sweep["values"][d]) for d in sweep["dims"])
  dims = tuple(sweep["dims"])
  extra = {"progress_m_per_cycle": ("cycle",), "compliance_share": ("joint",),
           "path_xy": ("sample", "xy")}
  data = {}
  for name in per_cell[0]._fields:
    stacked = np.stack([np.asarray(getattr(m, name)) for m in per_cell])
    stacked = stacked.reshape(shape + stacked.shape[1:])
    if stacked.dtype == bool:
      stacked = stacked.astype(np.int8)
    data[name] = (dims + (IC_DIM,) + extra.get(name, ()), stacked)
  ds = xr.Dataset(data, coords={d: sweep["values"][d] for d in dims})
  ds.attrs.update(title=sweep["description"], terrain=sweep["terrain"],
                  n_cycles=sweep["n_cycles"], n_ic=sweep["n_ic"], seed=sweep["seed"],
                  fixed=json.dumps(sweep["fixed"]), sweep_file=sweep["source"],
                  sweep_text=sweep["text"], backend=backend,
                  device=device_description(backend), dt=sim.sim.dt)
  return ds


def plot(ds, out_dir) -> list[pathlib.Path]:
  """success_heatmap.png (success probability over the grid's two dimensions with 95%
  Wilson intervals) and terrains.png (four sampled terrains with the body's path)."""
  from matplotlib.figure import Figure

  from mjx_sidewind import experiments as ex

  out = pathlib.Path(out_dir)
  dims = [d for d in ds["success"].dims if d != IC_DIM]
  k = ds["success"].sum(IC_DIM).transpose(*dims).values.astype(float)
  n = ds.sizes[IC_DIM]
  low, high = ex.wilson_interval(k, np.full_like(k, n))
  p = k / n
  if p.ndim == 1:
    p, low, high, dims = p[:, None], low[:, None], high[:, None], dims + ["(one cell)"]
  fig = Figure(figsize=(1.8 + 1.6 * p.shape[1], 1.4 + 0.9 * p.shape[0]))
  ax = fig.subplots()
  mesh = ax.imshow(p, vmin=0, vmax=1, cmap="viridis", origin="lower", aspect="auto")
  for i, j in itertools.product(range(p.shape[0]), range(p.shape[1])):
    ax.text(j, i, f"{p[i, j]:.2f}\n[{low[i, j]:.2f}, {high[i, j]:.2f}]", ha="center",
            va="center", fontsize=8, color="white" if p[i, j] < 0.5 else "black")
  ax.set_yticks(range(p.shape[0]), [f"{v:g}" for v in ds[dims[0]].values])
  ax.set_ylabel(dims[0])
  if dims[1] in ds.coords:
    ax.set_xticks(range(p.shape[1]), [f"{v:g}" for v in ds[dims[1]].values])
  else:
    ax.set_xticks([])
  ax.set_xlabel(dims[1])
  ax.set_title(f"{ds.attrs['terrain']}: success probability, 95% Wilson, {n} episodes/cell",
               fontsize=9)
  fig.colorbar(mesh, ax=ax, label="success probability (1)")
  fig.tight_layout()
  paths = [out / "success_heatmap.png"]
  fig.savefig(paths[0], dpi=120)
  paths.append(out / "terrains.png")
  terrain_figure(ds, paths[-1])
  return paths


def terrain_figure(ds, path, n_terrains: int = 4) -> None:
  """Four sampled terrains of the sweep's first and last cells, regenerated from their
  seeds (no simulation), with each episode's path of the centre of geometry."""
  from matplotlib.figure import Figure
  from matplotlib.patches import Circle

  from mjx_sidewind import terrain as terrain_lib

  sweep = {"fixed": json.loads(ds.attrs["fixed"])}
  dims = [d for d in ds["success"].dims if d != IC_DIM]
  shape = tuple(ds.sizes[d] for d in dims)
  flat_cells = [0, int(np.prod(shape)) - 1]
  layout = terrain_lib.TerrainLayout()
  fig = Figure(figsize=(3.2 * n_terrains, 3.4))
  axes = fig.subplots(1, n_terrains)
  family = ds.attrs["terrain"]
  for a, ax in enumerate(axes):
    c = flat_cells[a * len(flat_cells) // n_terrains]
    e = a % 2
    index = np.unravel_index(c, shape)
    cell = dict(sweep["fixed"], **{d: float(ds[d].values[i]) for d, i in zip(dims, index)})
    seeds = terrain_lib.episode_seeds(cell_seed(int(ds.attrs["seed"]), c), ds.sizes[IC_DIM])
    land = terrain_lib.generate_batch(family, seeds[e:e + 1], terrain_params(cell), layout)
    sel = {d: int(i) for d, i in zip(dims, index)} | {IC_DIM: e}
    path_xy = ds["path_xy"].isel(sel).values
    ok = bool(ds["success"].isel(sel).values)
    if family in terrain_lib.POST_FAMILIES:
      for x, y in land.post_xy[0]:
        if x < terrain_lib.FAR_POST / 2:
          ax.add_patch(Circle((x, y), layout.post_diameter / 2, color="0.3"))
    else:
      gx, gy = terrain_lib.grid_coordinates(layout)
      top = terrain_lib.PARAMETERS["roughness"].high  # one colour scale, m, every panel
      ax.pcolormesh(gx, gy, land.heights[0], cmap="terrain", shading="auto", vmin=-top,
                    vmax=top)
    ax.axhspan(0, layout.band_depth, color="tab:orange", alpha=0.08)
    ax.plot(path_xy[:, 0], path_xy[:, 1], color="tab:green" if ok else "tab:red", lw=1.5)
    ax.plot(*path_xy[0], "o", color="k", ms=3)
    finite = path_xy[np.all(np.isfinite(path_xy), axis=1)]
    lo, hi = finite.min(axis=0) - 0.3, finite.max(axis=0) + 0.3
    ax.set_xlim(lo[0], max(hi[0], lo[0] + 1.5))
    ax.set_ylim(min(lo[1], -0.8), max(hi[1], layout.band_depth + 0.5))
    ax.set_aspect("equal")
    ax.set_title(", ".join(f"{k} {v:g}" for k, v in cell.items()) + f"\nepisode {e}: "
                 + ("crossed" if ok else "did not cross"), fontsize=8)
    ax.set_xlabel("x (m)")
  axes[0].set_ylabel("y (m), band shaded")
  fig.tight_layout()
  fig.savefig(path, dpi=120)
