"""Sweep files (TOML): a grid of gait, scene and physical parameters times initial conditions.

    description = "..."            # free text, becomes the dataset's title
    terrain = "posts"              # "flat", "posts" or a terrain family (terrain.FAMILIES)
    n_cycles = 10                  # gait cycles per episode
    work = "absolute"              # optional, flat and posts: cable work in the cost of
                                   # transport (terrain bands measure absolute work)
    dt = 0.002                     # optional: physics and control step, s (default SimConfig's)
    profile = "uncalibrated"       # optional: physical values not named below (physics.PROFILES;
                                   # default physics.DEFAULT_PROFILE)

    [initial_conditions]
    n = 100                        # initial conditions per grid cell
    seed = 0                       # optional (0)
    distance = [0.6, 0.9]          # optional uniform ranges, see InitialConditionRanges
    attack_angle_deg = [-30, 30]
    lattice_offset = [0, 1]
    phase = [0, 6.283185]

    [fixed]                        # optional: parameters held fixed (default: reference gait)
    spacing = 0.70                 # m
    omega = 0.06                   # Hz; default: the smallest trackable over the sweep's gaits
    ground_friction = 0.5          # any physical parameter (physics.PARAMETERS); default: profile
    density = 4.0                  # a terrain family's values (terrain.FAMILY_PARAMETERS);
                                   # default: terrain.TerrainParams's

    [grid]                         # one dimension per key, in file order
    G = [0.0, 0.5, 1.0]            # a list, or {start, stop, step} with stop included
    wave = {amp_h_deg = [82.5, 75], xi_h = [1.1, 1.0]}  # a table zips parameters: one dim
    stop = {yaw_limit_deg = [50, 60], stop_timeconst = [0.01, 0.02]}  # physical ones too

Parameters (PARAMS: gait and scene, the terrain families' values and the physical ones of
physics.PARAMETERS, in their units and allowed ranges) may appear in [fixed] or [grid]
(once); `spacing` only for posts, a terrain value only for a family that reads it
(`terrain.check_used`), and every cell's terrain values are checked together
(`terrain.validate`: packing, the height field's limits). A terrain family's episodes start
0.45-0.6 m before its band unless initial_conditions.distance says otherwise
(`terrain_params.START_DISTANCE`). The command line may replace initial_conditions.n
(--n-ic), the time step (--dt), the profile (--profile) and fixed physical values (--set
NAME=VALUE, not of a parameter in [grid]); `Sweep.overrides` records them. A derived omega
uses the profile's values (reel speed, anchors), whatever [fixed], [grid] or --set give:
one horizon per sweep.
Every error names the offending key.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import pathlib
import tomllib
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from mjx_sidewind import physics, terrain_params
from mjx_sidewind.files import read_text
from mjx_sidewind.params import (FREQUENCY_MAX_HZ, GAIT_PARAMETERS, MAX_DT, SCENE_PARAMETERS,
                                  SWEPT_GAIT, RobotParams, SimConfig)
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.schema import CYCLE_DIM, JOINT_DIM, MODULE_DIM, SAMPLE_DIM, XY_DIM
from mjx_sidewind.validate import check_choice, check_int_range, check_range
from mjx_sidewind.types import ExperimentConfig, InitialConditionRanges

__all__ = ["SCENES", "TERRAINS", "PARAMS", "PHYSICAL", "OMEGA_KEY", "RESERVED_DIMS", "MAX_CELLS",
           "MAX_IC", "Dim", "Sweep", "parameter_value", "grid_values", "parse_sweep",
           "parse_recorded", "load_sweep"]

SCENES = ("flat", "posts")  # `experiments`' scenes; the other terrains are bands (families)
TERRAINS = (*SCENES, *terrain_params.FAMILIES)
# Every parameter a sweep file may name (`params.Parameter` rows): the gait's but omega
# (OMEGA_KEY), the scene's, the terrain families' and the physical ones; a physical
# parameter's default (None) is the sweep's profile's value, a terrain value's
# `terrain.TerrainParams`'.
PARAMS = {**{k: GAIT_PARAMETERS[k] for k in SWEPT_GAIT}, **SCENE_PARAMETERS,
          **terrain_params.PARAMETERS, **physics.PARAMETERS}
PHYSICAL = tuple(physics.PARAMETERS)  # the physical parameters among PARAMS
OMEGA_KEY = "omega"  # Hz, [fixed] only: every episode of a sweep shares one horizon
# The dataset's own dimensions (the episode's, and those of its metrics, `schema`).
RESERVED_DIMS = ("ic", CYCLE_DIM, MODULE_DIM, JOINT_DIM, SAMPLE_DIM, XY_DIM)
_TOP = ("description", "terrain", "n_cycles", "work", "dt", "profile", "initial_conditions", "fixed",
        "grid")
_RANGES = tuple(f.name for f in dataclasses.fields(InitialConditionRanges))
_IC = ("n", "seed", *_RANGES)
_RANGE = ("start", "stop", "step")
MAX_CELLS, MAX_IC = 10**6, 10**6


class Dim(NamedTuple):
  """One grid dimension: its name and the parameter values along it (zipped if several)."""

  name: str
  values: dict[str, tuple[float, ...]]

  def __len__(self):
    return len(next(iter(self.values.values())))


@dataclasses.dataclass(frozen=True)
class Sweep:
  """A parsed, validated sweep file (`load_sweep`)."""

  source: str  # file name
  text: str  # the file as written
  description: str
  terrain: str
  n_cycles: int
  work: str
  dt: float  # s, the physics and control step (SimConfig.dt)
  profile: str  # physical profile (physics.PROFILES) of the parameters not named
  n_ic: int  # initial conditions per cell
  seed: int
  ranges: InitialConditionRanges
  # Every parameter not in the grid, gait, scene and physical (defaults filled in: the
  # reference gait, the profile's values; --set applied).
  fixed: dict[str, float]
  omega: float | None  # Hz; None: the smallest trackable frequency over the sweep's gaits
  dims: tuple[Dim, ...]
  # Command-line replacements, e.g. {"initial_conditions.n": 4, "dt": 0.003,
  # "profile": "uncalibrated", "fixed.ground_friction": 0.5}
  overrides: dict[str, int | float | str]

  @property
  def shape(self) -> tuple[int, ...]:
    return tuple(len(d) for d in self.dims)

  @property
  def dim_names(self) -> tuple[str, ...]:
    return tuple(d.name for d in self.dims)

  def cells(self) -> list[dict[str, float]]:
    """Every cell's parameter values (fixed and swept), in C order over the grid."""
    out = []
    for index in itertools.product(*(range(len(d)) for d in self.dims)):
      cell = dict(self.fixed)
      for d, i in zip(self.dims, index):
        cell.update({p: v[i] for p, v in d.values.items()})
      out.append(cell)
    return out

  def values(self, name: str) -> np.ndarray:
    """A parameter's value in every cell, float64 (n_cells,), in the order of `cells`."""
    for axis, d in enumerate(self.dims):
      if name in d.values:
        along = [-1 if a == axis else 1 for a in range(len(self.dims))]
        v = np.asarray(d.values[name], np.float64).reshape(along)
        return np.broadcast_to(v, self.shape).reshape(-1).copy()
    return np.full(math.prod(self.shape), self.fixed[name], np.float64)

  def terrain_values(self) -> terrain_params.TerrainParams:
    """Every cell's terrain values (`terrain.TerrainParams`, its units): host float64 arrays
    of shape (n_cells,), in the order of `cells`; those the family does not read (and all,
    on flat ground and at the post row) at their defaults."""
    used = terrain_params.FAMILY_PARAMETERS.get(self.terrain, ())
    n = math.prod(self.shape)
    return terrain_params.TerrainParams(**{
        name: self.values(name) if name in used else np.full(n, default, np.float64)
        for name, default in terrain_params.TerrainParams._field_defaults.items()})

  def sim_config(self) -> SimConfig:
    """The numerics the sweep runs with: SimConfig's defaults at the sweep's time step."""
    return SimConfig(dt=self.dt)

  def physical(self) -> PhysicalParams:
    """Every cell's physical values (physics.PARAMETERS' units): host float64 arrays of
    shape (n_cells,), in the order of `cells`."""
    return PhysicalParams(*(self.values(name) for name in PhysicalParams._fields))

  def config(self) -> dict:
    """Everything that determines the results, JSON-ready (the text's comments excluded):
    with the profile and every physical value of every cell ([fixed] and [grid])."""
    return json.loads(json.dumps({
        "terrain": self.terrain, "n_cycles": self.n_cycles, "work": self.work, "dt": self.dt,
        "profile": self.profile, "n_ic": self.n_ic, "seed": self.seed,
        "ranges": dataclasses.asdict(self.ranges), "fixed": self.fixed, "omega": self.omega,
        "dims": [[d.name, d.values] for d in self.dims]}))


def _check_keys(section: str, table: dict, allowed) -> None:
  for key in table:
    if key not in allowed:
      raise ValueError(f"unknown key '{section}{key}' (allowed: {', '.join(allowed)})")


def _number(key: str, value) -> float:
  if isinstance(value, bool) or not isinstance(value, (int, float)):
    raise ValueError(f"{key} must be a number, got {value!r}")
  return float(value)


def _finite(key: str, value) -> float:
  x = _number(key, value)
  if not math.isfinite(x):
    raise ValueError(f"{key} must be a finite number, got {x!r}")
  return x


def parameter_value(key: str, name: str, value, table: Mapping = PARAMS) -> float:
  """`value` of parameter `name` as a float (a number, not a bool or a string), checked
  against its range in `table` (`params.Parameter` rows; terrain sweeps pass theirs)."""
  x = _number(key, value)
  if not table[name].contains(x):
    raise ValueError(f"{key} = {x:g} is outside the allowed range {table[name].range_text()}")
  return x


def grid_values(key: str, name: str, spec, unique: bool = True, table: Mapping = PARAMS
                ) -> tuple[float, ...]:
  """A grid entry: a list of numbers or {start, stop, step} (finite; stop included), each
  checked against its range in `table`; `unique`: no value twice (a zipped table checks
  its rows instead)."""
  if isinstance(spec, dict):
    missing = [k for k in _RANGE if k not in spec]
    extra = [k for k in spec if k not in _RANGE]
    if missing or extra:
      raise ValueError(f"{key} must be a list or a {{start, stop, step}} table "
                       f"(missing {missing}, unknown {extra})")
    start, stop, step = (_finite(f"{key}.{k}", spec[k]) for k in _RANGE)
    check_range(f"{key}.step", step, 0.0, math.inf, low_inclusive=False)
    span = (stop - start) / step  # may overflow to inf
    if not span < MAX_CELLS:
      raise ValueError(f"{key} (number of values) = {span + 1:.3g} is outside the allowed "
                       f"range [1, {MAX_CELLS}]")
    count = math.floor(span + 1e-9) + 1
    check_int_range(f"{key} (number of values)", count, 1, MAX_CELLS)
    values = [round(start + step * i, 12) for i in range(count)]
  elif isinstance(spec, list) and spec:
    values = [_number(f"{key}[{i}]", v) for i, v in enumerate(spec)]
  else:
    raise ValueError(f"{key} must be a non-empty list of numbers or a {{start, stop, step}} "
                     f"table, got {spec!r}")
  values = [parameter_value(f"{key}[{i}]", name, v, table) for i, v in enumerate(values)]
  if unique and len(set(values)) != len(values):
    raise ValueError(f"{key} repeats a value: {values}")
  return tuple(values)


def _grid(grid: dict, terrain: str) -> tuple[Dim, ...]:
  dims, seen = [], set()
  for key, spec in grid.items():
    if key in PARAMS:
      dim = Dim(key, {key: grid_values(f"grid.{key}", key, spec)})
    elif (isinstance(spec, dict) and spec and not set(spec) <= set(_RANGE)
          and key.isidentifier() and key not in RESERVED_DIMS):
      for p in spec:
        if p not in PARAMS:
          raise ValueError(f"unknown key 'grid.{key}.{p}' (allowed: {', '.join(PARAMS)})")
      dim = Dim(key, {p: grid_values(f"grid.{key}.{p}", p, s, unique=False)
                      for p, s in spec.items()})
      lengths = {p: len(v) for p, v in dim.values.items()}
      if len(set(lengths.values())) != 1:
        raise ValueError(f"grid.{key}: zipped parameters need equal lengths, got {lengths}")
      rows = list(zip(*dim.values.values()))
      if len(set(rows)) != len(rows):
        raise ValueError(f"grid.{key} repeats a row of ({', '.join(dim.values)}): {rows}")
    else:
      raise ValueError(f"unknown key 'grid.{key}' (allowed: {', '.join(PARAMS)}, or a table "
                       f"of them zipped into one dimension)")
    for p in dim.values:
      if p in seen:
        raise ValueError(f"grid.{key}: parameter '{p}' is swept twice")
      _check_applies(f"grid.{key}" if key == p else f"grid.{key}.{p}", p, terrain)
      seen.add(p)
    dims.append(dim)
  size = math.prod(len(d) for d in dims)
  check_int_range("grid (number of cells)", size, 1, MAX_CELLS)
  return tuple(dims)


def _applies(name: str, terrain: str) -> bool:
  """Whether `terrain` reads parameter `name`: the post spacing only at the post row, a
  terrain value only in a family that reads it (`terrain.FAMILY_PARAMETERS`)."""
  if name == "spacing":
    return terrain == "posts"
  if name in terrain_params.PARAMETERS:
    return name in terrain_params.FAMILY_PARAMETERS.get(terrain, ())
  return True


def _check_applies(key: str, name: str, terrain: str) -> None:
  """Refuses parameter `name`, named in the file at `key`, where `terrain` does not read it."""
  if _applies(name, terrain):
    return
  if name == "spacing":
    raise ValueError(f"{key}: 'spacing' applies to terrain 'posts' only")
  terrain_params.check_used(terrain, [name], prefix=key.removesuffix(name))


def _grid_key(dims: tuple[Dim, ...], name: str) -> str:
  """The [grid] key that sweeps `name`."""
  dim = next(d for d in dims if name in d.values)
  return f"grid.{name}" if dim.name == name else f"grid.{dim.name}.{name}"


def _set_values(physical: Mapping[str, float], dims: tuple[Dim, ...]) -> dict[str, float]:
  """The --set values: physical parameters in range, none of them swept in [grid]."""
  out = {}
  for name, value in physical.items():
    if name not in physics.PARAMETERS:
      raise ValueError(f"--set {name}: unknown physical parameter (known: {', '.join(PHYSICAL)})")
    out[name] = parameter_value(f"--set {name}", name, value)
    if any(name in d.values for d in dims):
      raise ValueError(f"--set {name}: '{name}' is swept in [grid] ({_grid_key(dims, name)}); "
                       "--set replaces fixed values only")
  return out


def _default(key: str, param, profile: PhysicalParams) -> float:
  """A parameter's value where the file names none: its table's default, else a physical
  one's `profile` value or a terrain value's `terrain.TerrainParams` default."""
  if param.default is not None:
    return param.default
  if key in physics.PARAMETERS:
    return getattr(profile, key)
  return terrain_params.TerrainParams._field_defaults[key]


def _experiment(raw: dict) -> tuple[str, int, str]:
  """The file's (terrain, n_cycles, work), checked by `ExperimentConfig`'s rules; a terrain
  family takes no `work` (its bands measure absolute cable work)."""
  terrain = check_choice("terrain", raw["terrain"], TERRAINS)
  if terrain in SCENES:
    cfg = ExperimentConfig(terrain=terrain, n_cycles=raw["n_cycles"],
                           work=raw.get("work", "absolute"))
    return cfg.terrain, cfg.n_cycles, cfg.work
  if "work" in raw:
    raise ValueError(f"work: terrain {terrain!r} measures absolute cable work "
                     "(terrain_experiment); leave work out")
  return terrain, ExperimentConfig(n_cycles=raw["n_cycles"]).n_cycles, "absolute"


def parse_sweep(text: str, source: str = "<sweep>", *, n_ic: int | None = None,
                physical: Mapping[str, float] | None = None, profile: str | None = None,
                dt: float | None = None) -> Sweep:
  """Parses and validates sweep-file text. Command-line replacements (recorded in
  `Sweep.overrides`): `n_ic` of initial_conditions.n, `physical` ({name: value}, --set) of
  fixed physical values, `profile` (--profile) of the file's profile, `dt` (--dt, s) of
  its time step."""
  try:
    raw = tomllib.loads(text)
  except tomllib.TOMLDecodeError as err:
    raise ValueError(f"{source}: not valid TOML: {err}") from None
  try:
    _check_keys("", raw, _TOP)
    for key in ("initial_conditions", "fixed", "grid"):
      if not isinstance(raw.get(key, {}), dict):
        raise ValueError(f"'{key}' must be a table, got {raw[key]!r}")
    ic, fixed = raw.get("initial_conditions", {}), raw.get("fixed", {})
    missing = [k for k in ("terrain", "n_cycles") if k not in raw]
    missing += ["initial_conditions.n"] if n_ic is None and "n" not in ic else []
    if missing:
      raise ValueError(f"missing key '{missing[0]}'")
    _check_keys("initial_conditions.", ic, _IC)
    _check_keys("fixed.", fixed, (*PARAMS, OMEGA_KEY))
    terrain, n_cycles, work = _experiment(raw)
    for key in fixed:
      if key in PARAMS:
        _check_applies(f"fixed.{key}", key, terrain)
    if profile is None:
      name = check_choice("profile", raw.get("profile", physics.DEFAULT_PROFILE),
                          tuple(physics.PROFILES))
    else:
      name = check_choice("--profile", profile, tuple(physics.PROFILES))
    dims = _grid(raw.get("grid", {}), terrain)
    set_values = _set_values(physical or {}, dims)
    overrides = {k: v for k, v in (("initial_conditions.n", n_ic), ("profile", profile),
                                   ("dt", dt)) if v is not None}
    step = (check_range("dt", raw.get("dt", SimConfig().dt), 0.0, MAX_DT, low_inclusive=False)
            if dt is None else check_range("--dt", dt, 0.0, MAX_DT, low_inclusive=False))
    overrides.update({f"fixed.{k}": v for k, v in set_values.items()})
    n = (check_int_range("initial_conditions.n", ic.get("n"), 1, MAX_IC) if n_ic is None
         else check_int_range("--n-ic", n_ic, 1, MAX_IC))
    seed = check_int_range("initial_conditions.seed", ic.get("seed", 0), 0, 2**32 - 1)
    ranges = {}
    for key in _RANGES:
      if key in ic:
        pair = ic[key]
        if not (isinstance(pair, list) and len(pair) == 2):
          raise ValueError(f"initial_conditions.{key} must be [low, high], got {pair!r}")
        ranges[key] = tuple(_number(f"initial_conditions.{key}[{i}]", v)
                            for i, v in enumerate(pair))
    if terrain in terrain_params.FAMILIES:
      ranges.setdefault("distance", terrain_params.START_DISTANCE)
    try:
      ranges = InitialConditionRanges(**ranges)
    except ValueError as err:
      raise ValueError(f"initial_conditions.{err}") from None
    swept = {p for d in dims for p in d.values}
    base = physics.profile(name)
    values = {}
    for key, param in PARAMS.items():
      if key in fixed and key in swept:
        raise ValueError(f"fixed.{key}: '{key}' is also in [grid]")
      if key in swept or not _applies(key, terrain):
        continue
      if key in set_values:
        values[key] = set_values[key]
      else:
        values[key] = parameter_value(f"fixed.{key}", key,
                                      fixed.get(key, _default(key, param, base)))
    omega = fixed.get(OMEGA_KEY)
    if omega is not None:
      omega = check_range(f"fixed.{OMEGA_KEY}", omega, 0.0, FREQUENCY_MAX_HZ,
                          low_inclusive=False)
    description = raw.get("description", "")
    if not isinstance(description, str):
      raise ValueError(f"description must be a string, got {description!r}")
    sweep = Sweep(source=source, text=text, description=description, terrain=terrain,
                  n_cycles=n_cycles, work=work, dt=step, profile=name, n_ic=n, seed=seed,
                  ranges=ranges, fixed=values, omega=omega, dims=dims, overrides=overrides)
    # Ranges hold; what remains is geometry (anchors inside the module) and time constants
    # the step resolves, over every cell.
    physics.validate(sweep.physical(), RobotParams(), step)
    if terrain in terrain_params.FAMILIES:  # packing and height limits, every cell
      terrain_params.validate(sweep.terrain_values(), prefix="")
  except ValueError as err:
    raise ValueError(f"{source}: {err}") from None
  return sweep


def parse_recorded(text: str, source: str, overrides: Mapping) -> Sweep:
  """The sweep of a manifest: its file text with its `Sweep.overrides` applied again."""
  physical = {k.removeprefix("fixed."): v for k, v in overrides.items() if k.startswith("fixed.")}
  return parse_sweep(text, source, n_ic=overrides.get("initial_conditions.n"),
                     physical=physical, profile=overrides.get("profile"),
                     dt=overrides.get("dt"))


def load_sweep(path, n_ic: int | None = None, physical: Mapping[str, float] | None = None,
               profile: str | None = None, dt: float | None = None) -> Sweep:
  """Reads and validates a sweep file; `n_ic`, `physical` ({name: value}), `profile` and
  `dt` (s) replace its initial_conditions.n, fixed physical values, profile and time step
  (`parse_sweep`)."""
  path = pathlib.Path(path)
  return parse_sweep(read_text(path, "sweep file"), path.name, n_ic=n_ic, physical=physical,
                     profile=profile, dt=dt)
