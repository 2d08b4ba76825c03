"""Heterogeneous terrain (model §5.4): per-episode post fields and uneven ground, from a seed.

Geometry. The robot starts before a band it must cross: the band spans
y in [0, band_depth] and x in [-band_half_width, band_half_width] (the same frame
as the post row of `experiments`, whose row line is y = 0); the body's travel
direction points at +y. Families:

  field   random posts, hard-core (random sequential adsorption): candidates drawn
          uniformly in the band are kept in order while their surface gap to every
          kept post is at least `min_gap`, until `density` x band area are kept
  square  square lattice of `lattice_spacing`, turned by `orientation_deg`
  hex     hexagonal (triangular) lattice, the same parameters
  rough   Gaussian-correlated random ground (`roughness` the RMS height,
          `correlation_length` the Gaussian correlation length), inside the band
  step    a single step of `step_height` at the band's near edge
  slope   ground rising at `slope_deg` across the band, level beyond it

Every generator is a pure jax function of (key, traced parameters) with static
sizes from `TerrainLayout`: a post terrain is `max_posts` centres (unused ones far
away, `FAR_POST`), a ground terrain a height grid of `hfield_cells` x
`hfield_cells`. A sweep over density, spacing or roughness therefore compiles once.
Terrains are generated on the host CPU (`generate_batch`) and reach every backend
as the same arrays, so a terrain seed gives the same terrain on every backend.

Slots. A field holds far more posts than the body can touch; the MuJoCo scene has
`n_slots` mocap posts only, and at the start of each control interval (each
trajectory sample) they are moved to the posts nearest the body's centre line
(`nearest_posts`). `slot_miss` checks, from the sampled trajectory, that no post
in contact was left out; docs/terrain.md gives the cost.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_sidewind import geometry
# The families, their values and ranges and the layout live in `terrain_params` (no jax), and
# are this module's names too.
from mjx_sidewind.terrain_params import (  # noqa: F401
    FAMILIES, FAMILY_PARAMETERS, GROUND_FAMILIES, PARAMETERS, POST_FAMILIES, START_DISTANCE,
    TerrainLayout, TerrainParams, check_used, validate)
from mjx_sidewind.validate import check_choice, check_int_range

__all__ = ["FAR_POST", "CANDIDATES_PER_POST", "random_field", "lattice", "grid_coordinates",
           "band_mask", "rough_ground", "step_ground", "slope_ground", "Terrain", "generate",
           "episode_seeds", "generate_batch", "hfield_data", "contact_distance", "nearest_posts",
           "slot_positions", "slot_miss"]

FAR_POST = 1.0e3  # m: where unused post entries stand, beyond any reach
CANDIDATES_PER_POST = 8  # candidate draws per post slot of the field generator


# --- post terrains ----------------------------------------------------------------------

def _far_posts(n: int, dtype) -> jax.Array:
  """`n` unused post entries, far away and 1 m apart (so none is nearest twice)."""
  i = jnp.arange(n, dtype=dtype)
  return jnp.stack([FAR_POST + i, jnp.full((n,), FAR_POST, dtype)], axis=-1)


def random_field(key: jax.Array, density, min_gap, layout: TerrainLayout) -> jax.Array:
  """Hard-core random field: (max_posts, 2) post centres, m; unused entries at FAR_POST.

  Random sequential adsorption: `CANDIDATES_PER_POST` x max_posts candidates, uniform in
  the band, are taken in order; a candidate is kept while fewer than round(density x
  band area) are kept and its centre is at least post_diameter + min_gap from every kept
  one. Below `terrain_params.MAX_PACKING_FRACTION` the pool reaches the target (tests/test_terrain.py).
  """
  n, dtype = layout.max_posts, jnp.result_type(float)
  lo = jnp.array([-layout.band_half_width, 0.0], dtype)
  hi = jnp.array([layout.band_half_width, layout.band_depth], dtype)
  cand = jax.random.uniform(key, (CANDIDATES_PER_POST * n, 2), dtype, lo, hi)
  target = jnp.round(density * layout.band_area).astype(jnp.int32)
  exclusion2 = (layout.post_diameter + min_gap) ** 2

  def keep(carry, c):
    posts, count = carry
    d2 = jnp.sum((posts - c) ** 2, axis=-1)
    ok = (count < target) & jnp.all(d2 >= exclusion2)
    posts = jnp.where(ok, posts.at[jnp.minimum(count, n - 1)].set(c), posts)
    return (posts, count + ok.astype(jnp.int32)), None

  (posts, _), _ = jax.lax.scan(keep, (_far_posts(n, dtype), jnp.zeros((), jnp.int32)), cand)
  return posts


def lattice(key: jax.Array, spacing, orientation_deg, layout: TerrainLayout,
            hexagonal: bool) -> jax.Array:
  """Square or hexagonal lattice of `spacing` (m) turned by `orientation_deg`, shifted by a
  random fraction of a cell, clipped to the band: (max_posts, 2) centres, m."""
  n, dtype = layout.max_posts, jnp.result_type(float)
  half_diag = math.hypot(layout.band_half_width, layout.band_depth / 2)
  k = math.ceil(half_diag / PARAMETERS["lattice_spacing"].low / (0.5 * math.sqrt(3))) + 1
  i, j = (x.ravel().astype(dtype) for x in jnp.meshgrid(jnp.arange(-k, k + 1),
                                                          jnp.arange(-k, k + 1)))
  a1 = jnp.array([1.0, 0.0], dtype)
  a2 = jnp.array([0.5, 0.5 * math.sqrt(3)], dtype) if hexagonal else jnp.array([0.0, 1.0], dtype)
  shift = jax.random.uniform(key, (2,), dtype)
  local = spacing * ((i + shift[0])[:, None] * a1 + (j + shift[1])[:, None] * a2)
  theta = jnp.radians(orientation_deg)
  rot = jnp.array([[jnp.cos(theta), -jnp.sin(theta)], [jnp.sin(theta), jnp.cos(theta)]])
  pts = local @ rot.T + jnp.array([0.0, layout.band_depth / 2], dtype)
  inside = ((jnp.abs(pts[:, 0]) <= layout.band_half_width) & (pts[:, 1] >= 0)
            & (pts[:, 1] <= layout.band_depth))
  order = jnp.argsort(~inside, stable=True)[:n]  # the inside points first, in grid order
  return jnp.where(inside[order][:, None], pts[order], _far_posts(n, dtype))


# --- ground terrains --------------------------------------------------------------------

def grid_coordinates(layout: TerrainLayout) -> tuple[np.ndarray, np.ndarray]:
  """World (x, y) of the height grid, each (hfield_cells,), m: row r at y[r], column c at
  x[c] (MuJoCo's hfield layout: data[r * ncol + c])."""
  u = np.linspace(-layout.hfield_half_size, layout.hfield_half_size, layout.hfield_cells)
  return np.round(u, 9), np.round(u + layout.hfield_centre_y, 9)  # grid points on the band edges


def band_mask(layout: TerrainLayout) -> np.ndarray:
  """Grid points (rows, cols) inside the band, bool."""
  x, y = grid_coordinates(layout)
  return (((y >= 0) & (y <= layout.band_depth))[:, None]
          & (np.abs(x) <= layout.band_half_width)[None, :])


def _band_window(layout: TerrainLayout, dtype) -> jax.Array:
  """1 inside the band, falling linearly to 0 over two grid cells outside it (no cliff at
  the band's border), (rows, cols)."""
  x, y = (jnp.asarray(v, dtype) for v in grid_coordinates(layout))
  ramp = 2 * layout.cell_size
  wx = jnp.clip((layout.band_half_width + ramp - jnp.abs(x)) / ramp, 0.0, 1.0)
  wy = jnp.clip(jnp.minimum(y + ramp, layout.band_depth + ramp - y) / ramp, 0.0, 1.0)
  return wy[:, None] * wx[None, :]


def rough_ground(key: jax.Array, roughness, correlation_length, layout: TerrainLayout
                 ) -> jax.Array:
  """Gaussian-correlated random heights (rows, cols), m: white noise filtered in Fourier
  space to the covariance exp(-r^2 / correlation_length^2), scaled to RMS `roughness`
  over the band, windowed to the band (level, h = 0, outside it)."""
  n, dtype = layout.hfield_cells, jnp.result_type(float)
  noise = jax.random.normal(key, (n, n), dtype)
  k = 2 * jnp.pi * jnp.fft.fftfreq(n, d=layout.cell_size).astype(dtype)
  k2 = k[:, None] ** 2 + k[None, :] ** 2
  # Spectrum of a Gaussian covariance with length l: proportional to exp(-k^2 l^2 / 4).
  field = jnp.fft.ifft2(jnp.fft.fft2(noise) * jnp.exp(-k2 * correlation_length**2 / 8)).real
  window = _band_window(layout, dtype)
  inside = jnp.asarray(band_mask(layout))
  mean = jnp.sum(jnp.where(inside, field, 0.0)) / jnp.sum(inside)
  rms = jnp.sqrt(jnp.sum(jnp.where(inside, (field - mean) ** 2, 0.0)) / jnp.sum(inside))
  return (field - mean) / jnp.maximum(rms, 1e-12) * roughness * window


def step_ground(step_height, layout: TerrainLayout) -> jax.Array:
  """A step of `step_height` (m) at the band's near edge y = 0, level on both sides."""
  _, y = grid_coordinates(layout)
  dtype = jnp.result_type(float)
  up = jnp.asarray(y >= 0.0, dtype)[:, None]
  return jnp.broadcast_to(step_height * up, (layout.hfield_cells,) * 2)


def slope_ground(slope_deg, layout: TerrainLayout) -> jax.Array:
  """Ground rising at `slope_deg` across the band (y from 0 to band_depth), level before
  and after it, m."""
  _, y = grid_coordinates(layout)
  dtype = jnp.result_type(float)
  rise = jnp.tan(jnp.radians(slope_deg)) * jnp.clip(jnp.asarray(y, dtype), 0.0, layout.band_depth)
  return jnp.broadcast_to(rise[:, None], (layout.hfield_cells,) * 2)


# --- one entry point --------------------------------------------------------------------

class Terrain(NamedTuple):
  """One episode's terrain (leading batch axis for batches)."""

  post_xy: jax.Array  # (max_posts, 2) post centres, m; (0, 2) for ground families
  heights: jax.Array  # (hfield_cells, hfield_cells) m; (0, 0) for post families


def generate(family: str, key: jax.Array, params: TerrainParams, layout: TerrainLayout
             ) -> Terrain:
  """The terrain of `family` from `key` and traced `params` (pure, jit-able)."""
  check_choice("terrain", family, FAMILIES)
  dtype = jnp.result_type(float)
  no_posts, flat = jnp.zeros((0, 2), dtype), jnp.zeros((0, 0), dtype)
  if family == "field":
    return Terrain(random_field(key, params.density, params.min_gap, layout), flat)
  if family in ("square", "hex"):
    return Terrain(lattice(key, params.lattice_spacing, params.orientation_deg, layout,
                           family == "hex"), flat)
  if family == "rough":
    heights = rough_ground(key, params.roughness, params.correlation_length, layout)
  elif family == "step":
    heights = step_ground(params.step_height, layout)
  else:
    heights = slope_ground(params.slope_deg, layout)
  return Terrain(no_posts, heights.astype(dtype))


def episode_seeds(seed: int, n: int) -> np.ndarray:
  """Per-episode terrain seeds (n,) uint32 from one seed (numpy SeedSequence): episode e's
  terrain depends on (seed, e) only."""
  check_int_range("terrain seed", seed, 0, 2**32 - 1)
  return np.random.SeedSequence(seed).generate_state(n).astype(np.uint32)


def generate_batch(family: str, seeds: np.ndarray, params: TerrainParams,
                   layout: TerrainLayout = TerrainLayout()) -> Terrain:
  """Terrains of a batch on the host CPU: `seeds` (n,) uint32, `params` host values
  (scalars or (n,) arrays), validated. numpy arrays out; every backend gets these."""
  validate(params, layout)
  n = int(np.shape(seeds)[0])
  dtype = jnp.result_type(float)
  values = TerrainParams(*(np.broadcast_to(np.asarray(x, np.float64), (n,)).astype(dtype)
                           for x in params))
  with jax.default_device(jax.devices("cpu")[0]):
    out = _generate_fn(family, layout)(jnp.asarray(seeds, jnp.uint32), values)
  return Terrain(*(np.asarray(x) for x in out))


_GENERATORS: dict = {}


def _generate_fn(family: str, layout: TerrainLayout):
  """Jitted, vmapped `generate`, one per (family, layout)."""
  if (family, layout) not in _GENERATORS:
    _GENERATORS[family, layout] = jax.jit(jax.vmap(
        lambda s, p: generate(family, jax.random.key(s), p, layout)))
  return _GENERATORS[family, layout]


def hfield_data(heights: jax.Array, layout: TerrainLayout) -> jax.Array:
  """MuJoCo's normalized hfield data (rows * cols,) in [0, 1] of heights (m): the hfield
  geom stands at z = -max_elevation with elevation 2 x max_elevation (`model.build_spec`),
  so h = 0 is the level z = 0 of flat ground."""
  e = layout.max_elevation
  return jnp.clip((heights + e) / (2 * e), 0.0, 1.0).reshape(heights.shape[:-2] + (-1,))


# --- slots ------------------------------------------------------------------------------

def contact_distance(robot, layout: TerrainLayout) -> float:
  """Centre-line-to-post-centre distance below which a post touches a module, m."""
  return robot.module_radius + layout.post_diameter / 2


def nearest_posts(post_xy: jax.Array, markers: jax.Array, n_slots: int
                  ) -> tuple[jax.Array, jax.Array]:
  """Indices (n_slots,) of the posts nearest the body's centre line (markers (M, 3)), and
  the distance of the nearest post left out, m."""
  dist = geometry.distance_to_posts(markers[None], post_xy)[0]  # (n_posts,)
  neg, idx = jax.lax.top_k(-dist, n_slots + 1)
  return idx[:n_slots], -neg[n_slots]


def slot_positions(post_xy: jax.Array, markers: jax.Array, n_slots: int, height: float
                   ) -> jax.Array:
  """Mocap positions (n_slots, 3) of the slots for the body at `markers`: the nearest
  posts' centres at mid-height `height / 2`."""
  idx, _ = nearest_posts(post_xy, markers, n_slots)
  xy = post_xy[idx]
  return jnp.concatenate([xy, jnp.full((n_slots, 1), height / 2, xy.dtype)], axis=1)


def slot_miss(markers: jax.Array, first_markers: jax.Array, post_xy: jax.Array,
              n_slots: int, reach: float) -> tuple[jax.Array, jax.Array]:
  """Whether, over a sampled trajectory (markers (S, M, 3); the slots of sample s were
  chosen from the body at sample s - 1, those of sample 0 from `first_markers`), a post
  within `reach` of the body at some sample was not in that sample's slots; and the
  smallest distance of a left-out post at any refresh (m)."""
  chosen_from = jnp.concatenate([first_markers[None], markers[:-1]], axis=0)
  idx, left_out = jax.vmap(lambda m: nearest_posts(post_xy, m, n_slots))(chosen_from)
  dist = geometry.distance_to_posts(markers, post_xy)  # (S, P)
  in_slot = jnp.zeros(dist.shape, bool).at[jnp.arange(dist.shape[0])[:, None], idx].set(True)
  return jnp.any((dist < reach) & ~in_slot), jnp.min(left_out)
