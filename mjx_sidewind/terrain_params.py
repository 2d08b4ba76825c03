"""The terrain families and their values (`TerrainParams`, ranges in `PARAMETERS`, checked by
`validate`) and the terrain's static sizes (`TerrainLayout`): the part of `terrain` that needs
neither jax nor MuJoCo, so that the command line checks its flags before importing them."""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from mjx_sidewind.params import Parameter
from mjx_sidewind.validate import check_int_range, check_range

__all__ = ["POST_FAMILIES", "GROUND_FAMILIES", "FAMILIES", "MAX_PACKING_FRACTION",
           "START_DISTANCE", "TerrainLayout", "MIN_CORRELATION_CELLS", "TerrainParams",
           "PARAMETERS", "FAMILY_PARAMETERS", "check_used", "validate"]

POST_FAMILIES = ("field", "square", "hex")
GROUND_FAMILIES = ("rough", "step", "slope")
FAMILIES = POST_FAMILIES + GROUND_FAMILIES
# A random field's target count may not exceed this share of the hard-core packing
# (area fraction of discs of diameter post_diameter + min_gap): random sequential
# adsorption jams at 0.547 (Feder 1980, J. Theor. Biol. 87, 237), and near it the
# fixed candidate pool (`terrain.CANDIDATES_PER_POST`) runs dry before the target is reached.
MAX_PACKING_FRACTION = 0.3
# m, the range of an episode's start before the band (centre of geometry to y = 0). At t = 0
# a marker lies up to 0.40 m ahead of the centre of geometry along +y (64 starts each at
# G = 0 and 1, attack angles +-30 deg), and a module's skin 0.0375 m beyond it, so every
# start is off the band (tests/test_terrain.py::test_start_is_clear_of_the_band).
START_DISTANCE = (0.45, 0.6)


@dataclasses.dataclass(frozen=True)
class TerrainLayout:
  """Static sizes of the terrain (changing any recompiles), SI units."""

  # The band: 0.5 m deep, a bit less than the body's 0.6 m stroke across itself in two
  # cycles on flat ground; 4 m wide, so that a body starting at x = 0 with a 30 deg
  # attack angle stays inside it for the 10 cycles of model §5.2 (0.2 m/cycle sideways
  # drift at most, measured on the post row).
  band_depth: float = 0.5
  band_half_width: float = 2.0
  post_diameter: float = 0.05  # m, the PVC posts of model §5.2
  # Post entries per terrain: 256 over the 2 m^2 band allow 128 posts/m^2, beyond what
  # MAX_PACKING_FRACTION lets any gap >= 0.05 m reach.
  max_posts: int = 256
  # Mocap posts in the scene. Slots must hold every post within contact distance
  # (0.0625 m) + reach_margin of the centre line: an area of about
  # 2 x 0.36 m x 1.31 m + pi x 0.36^2 m^2 = 1.35 m^2, which holds 8 posts on average at
  # 6 posts/m^2; twice that. An episode where they did not suffice is flagged
  # (`TerrainMetrics.slot_miss`) and left out of the statistics.
  n_slots: int = 16
  # m: a post farther than contact distance + this from the body at a refresh cannot touch
  # it before the next refresh. The largest marker displacement over one sample interval
  # (a twentieth of a cycle) on flat ground is 0.21 m at G = 0 and 0.28 m at G = 1 (CPU
  # MuJoCo, 8 episodes x 3 cycles each; tests/test_terrain.py::test_reach_margin_covers_
  # interval_motion checks it stays below this).
  reach_margin: float = 0.30
  # Height field: a square of 2 x hfield_half_size centred at (0, hfield_centre_y),
  # hfield_cells x hfield_cells heights: 0.05 m apart, a third of the shortest correlation
  # length allowed (MIN_CORRELATION_CELLS). It spans y in [-1.5, 4.5] m: a start at
  # -0.6 m plus 10 cycles at 0.4 m/cycle (the fastest mean progress measured on rough
  # ground was 0.35) stays on it; a body past its edge falls and is reported unstable.
  hfield_half_size: float = 3.0
  hfield_centre_y: float = 1.5
  hfield_cells: int = 121
  # Heights lie in [-max_elevation, max_elevation]: twice the module diameter (0.075 m)
  # is a wall for this body, not terrain.
  max_elevation: float = 0.15
  hfield_base: float = 0.1  # m of solid below the lowest height (MuJoCo's hfield base)

  def __post_init__(self):
    check_range("band_depth", self.band_depth, 0.05, 5.0)
    check_range("band_half_width", self.band_half_width, 0.5, 20.0)
    check_range("post_diameter", self.post_diameter, 0.005, 0.5)
    check_int_range("max_posts", self.max_posts, 1, 4096)
    check_int_range("n_slots", self.n_slots, 1, 64)
    if self.n_slots >= self.max_posts:
      raise ValueError(f"n_slots = {self.n_slots} must be less than max_posts = "
                       f"{self.max_posts}")
    check_range("reach_margin", self.reach_margin, 0.0, 1.0)
    check_range("hfield_half_size", self.hfield_half_size, 0.5, 20.0)
    check_range("hfield_centre_y", self.hfield_centre_y, -10.0, 10.0)
    check_int_range("hfield_cells", self.hfield_cells, 8, 1025)
    check_range("max_elevation", self.max_elevation, 0.01, 1.0)
    check_range("hfield_base", self.hfield_base, 0.01, 1.0)

  @property
  def band_area(self) -> float:
    """m^2."""
    return 2 * self.band_half_width * self.band_depth

  @property
  def cell_size(self) -> float:
    """Distance between height-field grid points, m."""
    return 2 * self.hfield_half_size / (self.hfield_cells - 1)


MIN_CORRELATION_CELLS = 3  # correlation length >= 3 grid cells, else the grid aliases it


class TerrainParams(NamedTuple):
  """Per-episode terrain values (traced; batch along a leading axis). Each family reads
  its own; `PARAMETERS` gives the units and allowed ranges."""

  density: float | np.ndarray = 2.0  # field: posts per m^2 of band
  min_gap: float | np.ndarray = 0.10  # field: least surface gap between posts, m
  lattice_spacing: float | np.ndarray = 0.70  # square, hex: centre distance, m
  orientation_deg: float | np.ndarray = 0.0  # square, hex: lattice turned from +x, deg
  roughness: float | np.ndarray = 0.02  # rough: RMS height, m
  correlation_length: float | np.ndarray = 0.3  # rough: Gaussian correlation length, m
  step_height: float | np.ndarray = 0.03  # step: m (negative: a step down)
  slope_deg: float | np.ndarray = 5.0  # slope: deg (negative: downhill)


# Ranges; where a range depends on the layout, `validate` checks that too.
PARAMETERS = {
    "density": Parameter("posts/m^2", 0.0, 50.0, "0: no posts; the packing limit binds first"),
    "min_gap": Parameter("m", 0.0, 2.0, "surface to surface; 0 lets posts touch"),
    "lattice_spacing": Parameter("m", 0.15, 5.0, "0.15 m: the module diameter plus a post's, "
                                 "twice over, so the body fits between; the lattice "
                                 "generator's grid is sized for it"),
    "orientation_deg": Parameter("deg", -180.0, 180.0, "a full turn"),
    "roughness": Parameter("m", 0.0, 0.05, "up to two thirds of the module diameter; 3 RMS "
                           "stays inside max_elevation"),
    "correlation_length": Parameter("m", 0.05, 2.0, "below MIN_CORRELATION_CELLS cells the "
                                    "grid aliases it (checked against the layout)"),
    "step_height": Parameter("m", -0.1, 0.1, "up to 1.3 module diameters, inside "
                             "max_elevation"),
    "slope_deg": Parameter("deg", -15.0, 15.0, "15 deg over the 0.5 m band rises 0.134 m, "
                           "inside max_elevation"),
}


# The values each family reads (`terrain.generate`); any other leaves its terrain unchanged.
FAMILY_PARAMETERS = {"field": ("density", "min_gap"),
                     "square": ("lattice_spacing", "orientation_deg"),
                     "hex": ("lattice_spacing", "orientation_deg"),
                     "rough": ("roughness", "correlation_length"),
                     "step": ("step_height",), "slope": ("slope_deg",)}


def _label(prefix: str, name: str) -> str:
  """A field's name in messages: `prefix` + name, as a command-line flag after "--"."""
  return prefix + (name.replace("_", "-") if prefix == "--" else name)


def check_used(terrain: str, names, prefix: str = "terrain.") -> None:
  """Refuses a terrain value that `terrain` (a family, or flat or posts: none) does not
  read (`FAMILY_PARAMETERS`), naming it (`prefix` + its name; "--": as a flag)."""
  used = FAMILY_PARAMETERS.get(terrain, ())
  for name in names:
    if name not in used:
      uses = ", ".join(_label(prefix, n) for n in used)
      raise ValueError(f"{_label(prefix, name)}: terrain {terrain!r} does not use it "
                       f"({'it uses ' + uses if uses else 'it takes no terrain values'})")


def validate(params: TerrainParams, layout: TerrainLayout = TerrainLayout(),
             prefix: str = "terrain.") -> TerrainParams:
  """Checks host terrain values (scalars or arrays) against `PARAMETERS` and the layout;
  raises ValueError naming the field (`prefix` + its name; "--": as a flag) and its
  allowed range."""
  for name, p in PARAMETERS.items():
    for x in np.atleast_1d(np.asarray(getattr(params, name), dtype=float)).ravel():
      check_range(f"{_label(prefix, name)} ({p.unit})", float(x), p.low, p.high)
  density = np.asarray(params.density, float)
  gap = np.asarray(params.min_gap, float)
  count = density * layout.band_area
  if np.any(count > layout.max_posts):
    raise ValueError(f"{_label(prefix, 'density')} = {density.max():g} posts/m^2 needs "
                     f"{count.max():.0f} posts, more than max_posts = {layout.max_posts} "
                     f"over the {layout.band_area:g} m^2 band (allowed range [0, "
                     f"{layout.max_posts / layout.band_area:g}])")
  packing = density * math.pi * (layout.post_diameter + gap) ** 2 / 4
  if np.any(packing > MAX_PACKING_FRACTION):
    worst = np.unravel_index(np.argmax(packing), np.shape(packing)) if packing.ndim else ()
    g = float(np.broadcast_to(gap, packing.shape)[worst])
    d = float(np.broadcast_to(density, packing.shape)[worst])
    limit = MAX_PACKING_FRACTION / (math.pi * (layout.post_diameter + g) ** 2 / 4)
    raise ValueError(f"{_label(prefix, 'density')} = {d:g} posts/m^2 with min_gap {g:g} m "
                     f"is outside the allowed range [0, "
                     f"{limit:.3g}] (hard-core packing fraction at most "
                     f"{MAX_PACKING_FRACTION:g})")
  shortest = MIN_CORRELATION_CELLS * layout.cell_size
  corr = np.asarray(params.correlation_length, float)
  if np.any(corr < shortest - 1e-12):
    raise ValueError(f"{_label(prefix, 'correlation_length')} = {corr.min():g} m is outside "
                     f"the allowed range [{shortest:g}, "
                     f"{PARAMETERS['correlation_length'].high:g}] m for "
                     f"a {layout.cell_size:g} m height-field grid")
  for name, top in (("roughness", layout.max_elevation / 3),
                    ("step_height", layout.max_elevation)):
    x = np.abs(np.asarray(getattr(params, name), float))
    if np.any(x > top):
      raise ValueError(f"{_label(prefix, name)} = {x.max():g} m is outside the allowed range "
                       f"[-{top:g}, {top:g}] m for max_elevation {layout.max_elevation:g} m")
  steepest = float(np.max(np.abs(params.slope_deg)))
  if math.tan(math.radians(steepest)) * layout.band_depth > layout.max_elevation:
    top = math.degrees(math.atan(layout.max_elevation / layout.band_depth))
    raise ValueError(f"{_label(prefix, 'slope_deg')} = {steepest:g} is "
                     f"outside the allowed range [-{top:.3g}, {top:.3g}] deg for a "
                     f"{layout.band_depth:g} m band and max_elevation {layout.max_elevation:g} m")
  return params
