"""A finished sweep's labeled dataset (results.nc): per-episode metrics on the grid's
dimensions x IC, the sampled IC values, per-cell summaries with their intervals, and the
attributes that say what was run, how and by what (CF-style long names and units)."""

from __future__ import annotations

import json
import math
import pathlib
import tomllib

import numpy as np
import xarray as xr

from mjx_sidewind import experiments as ex
from mjx_sidewind.params import REEL_SPEED_MARGIN
from mjx_sidewind.provenance import invocation
from mjx_sidewind.schema import CYCLE_DIM, MODULE_DIM
from mjx_sidewind.stats import spread_text
from mjx_sidewind.sweep_file import PARAMS, PHYSICAL, Sweep
from mjx_sidewind.types import EpisodeMetrics, TerrainMetrics

__all__ = ["IC_DIM", "VARIABLES", "cell_attrs", "dataset_attrs", "build_dataset", "cell_table",
           "load_results"]

IC_DIM = "ic"
# The variables beside the metrics (whose long names and units are their `schema` rows):
# variable: (long name, units) of the sampled initial conditions and the travel offset.
VARIABLES = {
    "ic_distance": ("initial distance from the row line", "m"),
    "ic_attack_angle_deg": ("initial attack angle", "deg"),
    "ic_lattice_offset": ("post-lattice offset", "fraction of spacing"),
    "ic_phase": ("initial gait phase", "rad"),
    "travel_offset_deg": ("flat-ground travel direction minus heading", "deg"),
}


def cell_attrs(key: str, experiment: ex.Experiment) -> dict:
  """Attributes of a per-cell summary variable (a key of `experiment.summarize`): the units
  of the metric it summarizes (its `schema` row), "1" for counts and probabilities."""
  units = {row.name: row.units for row in experiment.metric_rows}
  base = key
  for suffix in ("_low", "_high", "_ci", "_std", "_mean", "_per_joint"):
    base = base.removesuffix(suffix)
  base = base.removeprefix("min_")
  source = type(experiment).__module__.rsplit(".", 1)[-1]
  circular = ", circular statistics" if base == "reorientation_deg" else ""
  return {"long_name": f"{key.replace('_', ' ')} per cell ({source}.summarize{circular})",
          "units": units.get(base, "1")}


def dataset_attrs(manifest: dict, sweep: Sweep, omega: float, horizon: tuple[int, int]
                  ) -> dict:
  """The dataset's attributes; device and software as recorded when the sweep started
  (`manifest`).

  physical_params: JSON of the physical values every cell shares (the profile's, with the
  file's [fixed] and --set values applied); swept ones are coordinates instead.
  """
  s = sweep
  recorded = tomllib.loads(manifest["text"])
  attrs = {
      "title": recorded.get("description", ""), "sweep_file": manifest["text"],
      "sweep_source": manifest["source"], "sweep_id": manifest["sweep_id"],
      "overrides": json.dumps(s.overrides), "terrain": s.terrain, "n_cycles": s.n_cycles,
      "n_ic": s.n_ic, "seed": s.seed, "work": s.work, "omega_hz": omega,
      "omega_rule": ("fixed.omega of the sweep file" if s.omega else "smallest trackable "
                     f"frequency over the sweep's gaits (margin {REEL_SPEED_MARGIN})"),
      "n_samples": horizon[0], "sample_every": horizon[1],
      "dt_s": manifest["physics"]["sim"]["dt"],
      "backend": manifest["backend"], "batch_size": manifest["batch_size"],
      "stop_decided": int(manifest["stop_decided"]),
      "device": manifest["device"], "n_devices": manifest["n_devices"],
      "robot_params": json.dumps(manifest["physics"]["robot"]),
      "sim_config": json.dumps(manifest["physics"]["sim"]), "physical_profile": s.profile,
      "physical_params": json.dumps({p: s.fixed[p] for p in PHYSICAL if p in s.fixed}),
      **manifest["software"]}
  started = manifest.get("started", {})
  attrs.update({f"started_{k}": started.get(k, "not recorded")
                 for k in ("utc", "command_line", "xla_flags")},
                written_utc=invocation()["utc"])
  return dict(attrs, **{f"fixed_{p}": v for p, v in s.fixed.items() if p not in PHYSICAL})


def build_dataset(sweep: Sweep, manifest: dict, metrics: EpisodeMetrics | TerrainMetrics, *,
                  experiment: ex.Experiment, draws: dict[str, np.ndarray], travel: list[float],
                  omega: float, horizon: tuple[int, int], n_modules: int,
                  batches_checksum: str) -> xr.Dataset:
  """The labeled results of a finished sweep: every episode's `metrics` (cell-major, then
  IC; `experiment.metrics_type`, its variables' dimensions and units from
  `experiment.metric_rows`), the IC `draws` ((cells, n_ic) each), each cell's `travel`
  offset (rad), the sweep's gait frequency (Hz) and horizon, per-cell summaries
  (`experiment.summarize`) and the checksum of the batch files they came from."""
  s, m = sweep, metrics
  grid, shape = s.dim_names, s.shape
  ep_dims, ep_shape = (*grid, IC_DIM), (*shape, s.n_ic)
  rows = {row.name: row for row in experiment.metric_rows}
  data = {}
  for name, x in m._asdict().items():
    data[name] = ((*ep_dims, *rows[name].dims), x.reshape(*ep_shape, *x.shape[1:]),
                  {"long_name": rows[name].long_name, "units": rows[name].units})
  for name, x in draws.items():
    data[f"ic_{name}"] = (ep_dims, x.reshape(ep_shape))
  if s.terrain == "posts":  # failures are NaN in the metrics; their reason, a code
    codes = ex.failure_codes(m, experiment.cfg.reorient_jam_deg)
    data["failure"] = (ep_dims, codes.reshape(ep_shape), {
        "long_name": "why the episode did not traverse", "units": "1",
        "flag_values": np.array(list(ex.FAILURES), np.int8),
        "flag_meanings": " ".join(ex.FAILURES.values())})
  data["travel_offset_deg"] = (grid, np.degrees(np.reshape(travel, shape)))
  n = s.n_ic
  cells = [experiment.summarize(type(m)(*(x[c * n:(c + 1) * n] for x in m)))
           for c in range(math.prod(shape))]
  for key in cells[0]:
    if isinstance(cells[0][key], dict):  # counts by name (failure_counts): cell_n_<name>
      for name in cells[0][key]:  # n_unstable, summarized before, counts failure "unstable"
        counts = np.reshape([cell[key][name] for cell in cells], shape)
        data.setdefault(f"cell_n_{name}", (grid, counts, cell_attrs(f"n_{name}", experiment)))
      continue
    values = np.array([cell[key] for cell in cells])
    if key in experiment.summary_dims:  # a vector per cell
      data[f"cell_{key}"] = ((*grid, *experiment.summary_dims[key]),
                             values.reshape(*shape, *values.shape[1:]),
                             cell_attrs(key, experiment))
      continue
    values = values.reshape(*shape, -1)
    for suffix, column in zip(("_low", "_high") if values.shape[-1] == 2 else ("",),
                              np.moveaxis(values, -1, 0)):
      data[f"cell_{key}{suffix}"] = (grid, column, cell_attrs(key + suffix, experiment))
  coords = {IC_DIM: np.arange(n), CYCLE_DIM: np.arange(2, s.n_cycles + 1)}
  if any(MODULE_DIM in row.dims for row in rows.values()):
    coords[MODULE_DIM] = np.arange(n_modules)
  for d in s.dims:
    if list(d.values) != [d.name]:
      coords[d.name] = np.arange(len(d))
    for p, v in d.values.items():
      coords[p] = ((d.name,), np.array(v), {"long_name": PARAMS[p].label or p,
                                            "units": PARAMS[p].unit})
  ds = xr.Dataset(data, coords=coords, attrs=dict(
      dataset_attrs(manifest, sweep, omega, horizon), batches_checksum=batches_checksum))
  for name, (long_name, units) in VARIABLES.items():
    if name in ds:
      ds[name].attrs.update(long_name=long_name, units=units)
  for name in ("cycles_to_traverse", "reorientation_deg"):
    if "failure" in ds:
      ds[name].attrs["comment"] = "NaN where the row was not crossed (variable failure)"
  return ds


def cell_table(ds: xr.Dataset) -> str:
  """A sweep dataset's per-cell summary as a text table, one row per cell: its swept values
  and, at a post row or a terrain band, successes/trials, the traverse (success)
  probability and its 95 % Wilson interval; on flat ground the mean speed and cost of
  transport with their spread (`stats.spread_text`)."""
  dims = list(ds["cell_n_episodes"].dims)
  params = [c for c in ds.coords if c in PARAMS and ds[c].ndim == 1 and ds[c].dims[0] in dims]
  terrain = ds.attrs["terrain"]
  # The probability a cell gives: of traversing the row, of crossing a band; none on flat.
  chance = {"flat": None, "posts": "traverse"}.get(terrain, "success")
  header = [p + ("" if PARAMS[p].unit in ("1", "") or p.endswith("_" + PARAMS[p].unit)
                 else f" ({PARAMS[p].unit})") for p in params]
  header += ([{"traverse": "traversed", "success": "crossed"}[chance], "probability",
              "95% Wilson"] if chance else ["speed (body lengths/cycle)", "cost of transport"])
  rows = []
  for index in np.ndindex(*(ds.sizes[d] for d in dims)):
    cell = ds.isel(dict(zip(dims, index)))
    row = [f"{float(cell[p]):g}" for p in params]
    if chance:
      row += [f"{int(cell['cell_n_success'])}/{int(cell['cell_n_episodes'])}",
              f"{float(cell[f'cell_{chance}_probability']):.3f}",
              f"{float(cell[f'cell_{chance}_probability_ci_low']):.3f}-"
              f"{float(cell[f'cell_{chance}_probability_ci_high']):.3f}"]
    else:
      row += [spread_text(float(cell["cell_speed_bl_per_cycle"]),
                             float(cell["cell_speed_bl_per_cycle_std"]), 3),
              spread_text(float(cell["cell_cost_of_transport"]),
                             float(cell["cell_cost_of_transport_std"]), 2)]
    rows.append(row)
  widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
  title = (f"{chance + ' probability' if chance else 'speed and cost of transport'} per cell, "
           f"{ds.attrs['n_ic']} episodes each ({ds.attrs['backend']}):")
  return "\n".join([title] + ["  " + "  ".join(x.ljust(w) for x, w in zip(r, widths)).rstrip()
                              for r in [header, *rows]])


def load_results(path) -> xr.Dataset:
  """A sweep's results.nc file, loaded as it is; refuses, naming it, one that is missing, not
  netCDF (truncated, foreign) or not a sweep dataset, and a directory."""
  path = pathlib.Path(path)
  if path.is_dir():
    raise ValueError(f"{path} is a directory: load_results reads a results.nc file as it is; "
                     f"for a sweep's dataset checked against its batch files, "
                     f"mjx_sidewind.sweep.open_sweep({str(path)!r})")
  if not path.is_file():
    where = (f"`mjx-sidewind sweep FILE --out {path.parent}` writes it when it finishes"
             if path.name == "results.nc" and path.parent.is_dir() else
             "load_results reads a sweep's DIR/results.nc, which `mjx-sidewind sweep FILE "
             "--out DIR` writes when it finishes")
    raise ValueError(f"{path} not found: {where}")
  try:
    ds = xr.load_dataset(path, engine="h5netcdf")
  except PermissionError:
    raise
  except (OSError, ValueError) as err:
    raise ValueError(f"{path}: not a readable netCDF dataset ({type(err).__name__}: "
                     f"{str(err).splitlines()[0][:120]})") from None
  missing = [v for v in ("success", "cell_n_episodes") if v not in ds]
  missing += [a for a in ("terrain", "n_ic", "sweep_file") if a not in ds.attrs]
  if missing:
    raise ValueError(f"{path}: not a sweep dataset (no {', '.join(missing)})")
  return ds
