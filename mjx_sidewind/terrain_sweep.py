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
    G = [0.0, 0.5, 1.0]            # a list, or {start, stop, step} with stop included
    density = [1.0, 4.0]

Only the values the family reads (`terrain.FAMILY_PARAMETERS`) and G may be named; values
are numbers checked against their ranges, and a grid repeats none (`sweep_file.grid_values`,
the checks of `mjx-sidewind sweep`). Every error names the file and the key.

Cell c (C order over the grid) draws its starts and terrains from SeedSequence([seed, c]),
so a cell's episodes do not depend on the grid around it. Each cell runs as one batch on
the backend (one compile for the sweep: every cell has the same shapes) and is written to
DIR/cells/cell_K.npz with an identity record (`store.write_batch`: the sweep's identity and
settings, the cell, its episode count and a checksum of its metrics). A rerun keeps the
cell files that verify as this sweep's and re-runs the others, naming each (truncated,
swapped, edited); a DIR holding another sweep's cells is refused. DIR/results.nc (dims: the
grid's, then `ic`) and DIR/summary.json (per cell: `terrain_experiment.summarize`) follow;
the two figures (`plot`) are drawn from the dataset after it is written. It is a smaller
runner than `mjx-sidewind sweep` (no shards, batches of one cell); the post-row sweep
machinery stays as it is.
"""

from __future__ import annotations

import itertools
import json
import math
import pathlib
import sys
import time
import tomllib
import warnings

import numpy as np

from mjx_sidewind.dataset import IC_DIM
from mjx_sidewind.files import (differences, json_checksum, read_text, save_figure, write_netcdf,
                                 write_text)
from mjx_sidewind.provenance import invocation, software
from mjx_sidewind.schema import TERRAIN_METRICS
from mjx_sidewind.sweep_inputs import cell_seed
from mjx_sidewind.validate import check_int_range
from mjx_sidewind.types import TerrainMetrics

__all__ = ["GRID_KEYS", "CELLS", "RESULTS", "SUMMARY", "load", "terrain_params", "settings",
           "cell_path", "run", "dataset", "plot", "terrain_figure"]

GRID_KEYS = ("G",)  # besides the terrain values
CELLS, RESULTS, SUMMARY = "cells", "results.nc", "summary.json"
_TOP = ("description", "terrain", "n_cycles", "initial_conditions", "fixed", "grid")


def load(path) -> dict:
  """A parsed, validated terrain sweep file: every error names the file and its key."""
  path = pathlib.Path(path)
  text = read_text(path, "terrain sweep file")
  try:
    return _parse(text, path.name)
  except ValueError as err:
    raise ValueError(f"{path.name}: {err}") from None


def _parse(text: str, source: str) -> dict:
  from mjx_sidewind import terrain as terrain_lib
  from mjx_sidewind.params import GAIT_PARAMETERS
  from mjx_sidewind.sweep_file import MAX_CELLS, grid_values, parameter_value
  from mjx_sidewind.validate import check_choice

  try:
    raw = tomllib.loads(text)
  except tomllib.TOMLDecodeError as err:
    raise ValueError(f"not valid TOML: {err}") from None
  for key in raw:
    if key not in _TOP:
      raise ValueError(f"unknown key {key!r} (allowed: {', '.join(_TOP)})")
  for key in ("initial_conditions", "fixed", "grid"):
    if not isinstance(raw.get(key, {}), dict):
      raise ValueError(f"'{key}' must be a table, got {raw[key]!r}")
  description = raw.get("description", "")
  if not isinstance(description, str):
    raise ValueError(f"description must be a string, got {description!r}")
  family = check_choice("terrain", raw.get("terrain", ""), terrain_lib.FAMILIES)
  n_cycles = check_int_range("n_cycles", raw.get("n_cycles", 10), 2, 1000)
  ics = raw.get("initial_conditions", {})
  for key in ics:
    if key not in ("n", "seed"):
      raise ValueError(f"unknown key 'initial_conditions.{key}' (allowed: n, seed)")
  n_ic = check_int_range("initial_conditions.n", ics.get("n", 32), 1, 10**6)
  seed = check_int_range("initial_conditions.seed", ics.get("seed", 0), 0, 2**32 - 1)
  table = {"G": GAIT_PARAMETERS["G"], **terrain_lib.PARAMETERS}
  fixed, grid = raw.get("fixed", {}), raw.get("grid", {})
  for section, part in (("fixed", fixed), ("grid", grid)):
    for key in part:
      if key not in table:
        raise ValueError(f"unknown key '{section}.{key}' (allowed: {', '.join(table)})")
      if key in fixed and key in grid:
        raise ValueError(f"{key} is in both [fixed] and [grid]")
    terrain_lib.check_used(family, [k for k in part if k not in GRID_KEYS], f"{section}.")
  fixed = {k: parameter_value(f"fixed.{k}", k, v, table) for k, v in fixed.items()}
  values = {k: list(grid_values(f"grid.{k}", k, spec, table=table)) for k, spec in grid.items()}
  check_int_range("grid (number of cells)", math.prod(len(v) for v in values.values()), 1,
                  MAX_CELLS)
  cells = [dict(fixed, **dict(zip(values, combo)))
           for combo in itertools.product(*values.values())]
  for c, cell in enumerate(cells):  # every cell's terrain values, before any simulation
    terrain_lib.validate(terrain_params(cell), prefix=f"cell {c}: ")
  return {"source": source, "text": text, "description": description,
          "terrain": family, "n_cycles": n_cycles, "n_ic": n_ic, "seed": seed,
          "fixed": fixed, "dims": list(values), "values": values, "cells": cells}


def terrain_params(cell: dict):
  """The `terrain.TerrainParams` of a cell (defaults for the values it does not name)."""
  from mjx_sidewind import terrain as terrain_lib

  return terrain_lib.TerrainParams(**{k: v for k, v in cell.items() if k not in GRID_KEYS})


def settings(sweep: dict, backend: str, sim) -> dict:
  """What a cell file must match to be reused, JSON-ready: the file's settings, the backend,
  and the model, solver, terrain layout and physical values of the simulator `sim` the
  cells run on."""
  import dataclasses

  from mjx_sidewind import physics

  keys = ("terrain", "n_cycles", "n_ic", "seed", "fixed", "dims", "values")
  return json.loads(json.dumps({k: sweep[k] for k in keys} | {
      "backend": backend, "robot": dataclasses.asdict(sim.robot),
      "sim": dataclasses.asdict(sim.sim), "layout": dataclasses.asdict(sim.terrain_layout),
      "physical": physics.as_dict(sim.physical)}))


def cell_path(out_dir, c: int) -> pathlib.Path:
  """DIR/cells/cell_C.npz."""
  return pathlib.Path(out_dir) / CELLS / f"cell_{c}.npz"


def _verified_cell(out: pathlib.Path, c: int, record: dict):
  """Cell c's metrics from its file if it verifies as this sweep's (`record`: `settings`),
  else None (no file; or a damaged or swapped one, named in a warning and re-run); a
  file of another sweep is refused."""
  from mjx_sidewind import store

  path = cell_path(out, c)
  if not path.exists():
    return None
  try:
    identity, metrics = store.read_batch(path, TerrainMetrics)
    if identity.get("sweep_id") == json_checksum(record) and identity.get("cell") == c:
      return metrics
    if identity.get("sweep_id") == json_checksum(record):
      raise store.BatchFileError(f"{path}: holds cell {identity.get('cell')!r}, not cell {c}")
  except store.BatchFileError as err:
    warnings.warn(f"{err}: cell {c} counts as not done (re-run now)")
    return None
  recorded = identity.get("settings")
  changed = (differences(recorded, record) if isinstance(recorded, dict) else ["settings"])
  raise ValueError(f"{out} holds another terrain sweep's cells ({path}: settings differ in "
                   f"{', '.join(changed) or 'its identity'}): use another --out directory or "
                   "remove this one")


def run(sweep: dict, out_dir, backend: str, quiet: bool = False, force: bool = False):
  """Runs (or resumes) every cell, then writes results.nc and summary.json; returns the
  dataset (figures: `plot`). --out is checked writable, and the job sized (refused beyond
  `sweep.MAX_STEPS` steps unless `force`), before any simulation."""
  from mjx_sidewind import experiments as ex
  from mjx_sidewind import store
  from mjx_sidewind import terrain_experiment as te
  from mjx_sidewind.gait import reference_gait
  from mjx_sidewind.rollout import Simulator
  from mjx_sidewind.sweep import job_size

  out = store.results_dir(out_dir)
  sim = Simulator(terrain=sweep["terrain"])
  experiment = te.TerrainExperiment(sim, te.TerrainExperimentConfig(
      family=sweep["terrain"], n_cycles=sweep["n_cycles"]))
  gaits = [reference_gait(G=cell.get("G", 0.0)) for cell in sweep["cells"]]
  line = job_size(len(gaits) * sweep["n_ic"],
                  max(math.prod(experiment.horizon(g)) for g in gaits), backend, force)
  if not quiet:
    print(line, file=sys.stderr)
  store.check_writable(out / CELLS, "--out")
  record = settings(sweep, backend, sim)
  per_cell = [_verified_cell(out, c, record) for c in range(len(gaits))]
  for c, (cell, gait) in enumerate(zip(sweep["cells"], gaits)):
    if per_cell[c] is not None:
      continue
    offset = experiment.travel_offset(gait)
    ic, phase = te.sample_initial_conditions(cell_seed(sweep["seed"], c), sweep["n_ic"],
                                             sweep["terrain"], terrain_params(cell), offset)
    start = time.perf_counter()
    m = experiment.run(ex.gait_batch(gait, phase), ic, backend, experiment.horizon(gait))
    if not quiet:
      print(f"cell {c + 1}/{len(gaits)} {cell}: {int(m.success.sum())}/"
            f"{sweep['n_ic']} crossed cleanly, {time.perf_counter() - start:.0f} s", flush=True)
    arrays = {k: np.asarray(v) for k, v in m._asdict().items()}
    store.write_batch(cell_path(out, c), arrays, {
        "sweep_id": json_checksum(record), "settings": record, "cell": c,
        "n_episodes": sweep["n_ic"]})
    per_cell[c] = TerrainMetrics(**arrays)
  ds = dataset(sweep, per_cell, sim, backend)
  ds.attrs["sweep_id"] = json_checksum(record)
  write_netcdf(out / RESULTS, ds)
  summary = [dict(cell, **te.summarize(m)) for cell, m in zip(sweep["cells"], per_cell)]
  write_text(out / SUMMARY, json.dumps({"sweep": sweep["source"], "backend": backend,
                                        "cells": summary}, indent=1))
  return ds


def dataset(sweep: dict, per_cell: list, sim, backend: str):
  """The labeled per-episode dataset: dims (*grid, ic[, cycle | joint | sample, xy])."""
  import xarray as xr

  from mjx_sidewind import backends

  shape = tuple(len(sweep["values"][d]) for d in sweep["dims"])
  dims = tuple(sweep["dims"])
  rows = {m.name: m for m in TERRAIN_METRICS}
  data = {}
  for name in per_cell[0]._fields:
    stacked = np.stack([np.asarray(getattr(m, name)) for m in per_cell])
    stacked = stacked.reshape(shape + stacked.shape[1:])
    if stacked.dtype == bool:
      stacked = stacked.astype(np.int8)
    row = rows[name]
    data[name] = (dims + (IC_DIM,) + row.dims, stacked,
                  {"long_name": row.long_name, "units": row.units})
  coords = {d: ((d,), np.asarray(sweep["values"][d]), _coordinate_attrs(d)) for d in dims}
  ds = xr.Dataset(data, coords=coords)
  started = invocation()
  ds.attrs.update(title=sweep["description"], terrain=sweep["terrain"],
                  n_cycles=sweep["n_cycles"], n_ic=sweep["n_ic"], seed=sweep["seed"],
                  fixed=json.dumps(sweep["fixed"]), sweep_file=sweep["source"],
                  sweep_text=sweep["text"], backend=backend,
                  device=backends.get(backend).device_description(), dt=sim.sim.dt,
                  **software(), written_utc=started["utc"],
                  written_command_line=started["command_line"],
                  written_xla_flags=started["xla_flags"])
  return ds


def _coordinate_attrs(name: str) -> dict:
  """A grid coordinate's long name and units, from its parameter table (G's or the
  terrain's)."""
  from mjx_sidewind.params import GAIT_PARAMETERS
  from mjx_sidewind.terrain_params import PARAMETERS

  row = GAIT_PARAMETERS[name] if name in GAIT_PARAMETERS else PARAMETERS[name]
  return {"long_name": row.label or name, "units": row.unit}


def plot(ds, out_dir) -> list[pathlib.Path]:
  """success_heatmap.png (success probability over the grid's two dimensions with 95%
  Wilson intervals) and terrains.png (four sampled terrains with the body's path)."""
  from matplotlib.figure import Figure

  from mjx_sidewind.stats import wilson_interval

  out = pathlib.Path(out_dir)
  dims = [d for d in ds["success"].dims if d != IC_DIM]
  k = ds["success"].sum(IC_DIM).transpose(*dims).values.astype(float)
  n = ds.sizes[IC_DIM]
  low, high = wilson_interval(k, np.full_like(k, n))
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
  save_figure(fig, paths[0], dpi=120)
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
    e = a % min(2, ds.sizes[IC_DIM])  # two episodes of each cell, or its one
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
    lo, hi = ((finite.min(axis=0) - 0.3, finite.max(axis=0) + 0.3) if len(finite) else
              (np.array([-0.75, -0.8]), np.array([0.75, 0.8])))  # an unstable episode's
    ax.set_xlim(lo[0], max(hi[0], lo[0] + 1.5))
    ax.set_ylim(min(lo[1], -0.8), max(hi[1], layout.band_depth + 0.5))
    ax.set_aspect("equal")
    ax.set_title(", ".join(f"{k} {v:g}" for k, v in cell.items()) + f"\nepisode {e}: "
                 + ("crossed" if ok else "did not cross"), fontsize=8)
    ax.set_xlabel("x (m)")
  axes[0].set_ylabel("y (m), band shaded")
  fig.tight_layout()
  save_figure(fig, path, dpi=120)
