"""Per-episode metrics computed from a `Trajectory` (jax.numpy; numpy arrays work too).

Shapes below are for one episode; every function broadcasts over leading
batch axes unless it says otherwise. Time in s, lengths in m, angles in rad.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_sidewind.geometry import (body_axis, centre_of_geometry, distance_to_posts, heading,
                                   mean_angle, wrap_angle)

__all__ = ["window_displacement", "distance", "window_speed", "steady_speed",
           "per_cycle_displacement", "cycle_ends", "jam_cycles", "jammed", "cost_of_transport",
           "wavelength_per_sample", "window_mean", "wavelength", "projected_length",
           "wavelength_per_wave", "ground_clearance", "contact_patches", "slip_speed",
           "heading_change", "posts_in_contact", "post_spacing", "slide_along_row",
           "joint_deflection"]


def window_displacement(time, markers, start, stop=-1):
  """Centre-of-geometry displacement (..., 2) and elapsed time (...) from sample `start` to
  sample `stop` (indices; a traced one works for one episode), m and s."""
  cog = centre_of_geometry(markers)[..., :2]
  return cog[..., stop, :] - cog[..., start, :], time[..., stop] - time[..., start]


def distance(displacement, smoothing: float = 0.0):
  """Length of displacement vectors (..., 2) -> (...), m. `smoothing` (m^2, static) > 0
  adds to the squared length, which keeps the gradient finite at zero displacement."""
  squared = jnp.sum(displacement * displacement, axis=-1)
  return jnp.sqrt(squared + smoothing if smoothing else squared)


def window_speed(time, markers, start, stop, cycle_period, *, smoothing: float = 0.0):
  """Speed over samples `start`..`stop` (`window_displacement`): distance per gait cycle
  (m/cycle, `cycle_period` s) and the distance (m) and displacement (..., 2) it comes from.
  The one definition of speed: sweeps, `run`, tuning and calibration all use it."""
  displacement, elapsed = window_displacement(time, markers, start, stop)
  travelled = distance(displacement, smoothing)
  return travelled / elapsed * cycle_period, travelled, displacement


def steady_speed(time, markers, cycle_period, first_sample):
  """`window_speed` from `first_sample` to the end, and the fraction of the displacement
  across the body's mean axis over that window.

  Args:
    time: (..., S) sample times, s.
    markers: (..., S, n_markers, 3), m.
    cycle_period: gait period, s (scalar or (...)).
    first_sample: static index where the measuring window starts.

  Returns:
    (speed in m per cycle, fraction of the displacement across the mean body axis).
  """
  speed, travelled, disp = window_speed(time, markers, first_sample, -1, cycle_period)
  axis = body_axis(markers[..., first_sample:, :, :]).mean(axis=-2)
  axis = axis / jnp.linalg.norm(axis, axis=-1, keepdims=True)
  along = jnp.abs(jnp.sum(disp * axis, axis=-1))
  across = jnp.sqrt(jnp.maximum(travelled**2 - along**2, 0.0))
  return speed, across / jnp.maximum(travelled, 1e-12)


def per_cycle_displacement(markers, samples_per_cycle):
  """Net displacement of the centre of geometry over each whole cycle after the first, m."""
  cog = centre_of_geometry(markers)[..., :2]
  ends = cog[..., samples_per_cycle - 1::samples_per_cycle, :]
  return jnp.linalg.norm(jnp.diff(ends, axis=-2), axis=-1)


def cycle_ends(n_samples: int, samples_per_cycle: int):
  """Last sample of each whole cycle after the first, (n_cycles - 1,): where the entries
  of `per_cycle_displacement` end."""
  return jnp.arange(2 * samples_per_cycle - 1, n_samples, samples_per_cycle)


def jam_cycles(progress, touching, samples_per_cycle: int, first_cross, threshold):
  """Which whole cycles after the first (n_cycles - 1,) are jams: the cycle ends before
  sample `first_cross`, the body progressed less than `threshold` (m; `progress` over
  cycles 2..n) and touched an obstacle (`touching` (S,) bool) at one or more of its
  samples. S is a whole number of cycles."""
  spc, n = samples_per_cycle, progress.shape[-1]
  touch_cycle = jnp.any(touching[spc:].reshape(-1, spc), axis=-1)[:n]
  cycle_end = cycle_ends(touching.shape[0], spc)[:n]
  return (progress < threshold) & touch_cycle & (cycle_end < first_cross)


def jammed(progress, touching, samples_per_cycle: int, first_cross, threshold):
  """Whether the body jammed: some cycle is one of `jam_cycles`."""
  return jnp.any(jam_cycles(progress, touching, samples_per_cycle, first_cross, threshold))


def cost_of_transport(work, mass, distance, gravity=9.81):
  """Mechanical cost of transport c_mt = W / (m g d), dimensionless (model §5.1)."""
  return work / (mass * gravity * jnp.maximum(distance, 1e-9))


def wavelength_per_sample(markers):
  """Wavelength of the body's actual shape along its axis at each sample, (..., S), m.

  For each sample the tangent angles of the marker polyline, as a function of
  arc length s, are fitted by least squares with a + b cos(2 pi k s / L) +
  c sin(2 pi k s / L) for k on a fine grid of waves per body; the k with the
  smallest residual is the number of waves the body holds. The wavelength
  along the body's axis is its projected length along that axis over k.
  model §5.3 plots against this measured value, not the commanded xi.

  One sample at a time (`lax.map`): the fit's design matrix (271 wave numbers x
  12 segments x 3) for all 200 samples of an episode at once made its metrics'
  working memory 23 MiB per episode (XLA's CPU estimate), 400 times the
  trajectory, and a GPU sweep batch of 15,360 episodes asked for 158.6 GiB; a
  sample at a time, 0.5 MiB per episode.
  """
  markers = jnp.asarray(markers)
  shapes = markers.reshape(-1, *markers.shape[-2:])
  return jax.lax.map(_shape_wavelength, shapes).reshape(markers.shape[:-2])


def window_mean(values, window):
  """Mean of per-sample `values` (..., S) over the samples where `window` (S,) bool holds."""
  return jnp.sum(jnp.where(window, values, 0.0), axis=-1) / jnp.sum(window, axis=-1)


def wavelength(markers, window):
  """`wavelength_per_sample` averaged over the samples where `window` (S,) bool holds, m."""
  return window_mean(wavelength_per_sample(markers), window)


def projected_length(markers):
  """Length of the body projected on its principal axis in the ground plane, (..., S) from
  markers (..., S, n_markers, 3), m."""
  xy = markers[..., :2]
  along = jnp.einsum("...mi,...i->...m", xy, body_axis(markers))
  return along.max(axis=-1) - along.min(axis=-1)


def wavelength_per_wave(markers, window, waves):
  """The body's projected length (`projected_length`) averaged over `window` (S,) bool, over
  the commanded number of waves it holds (`waves`, the template's xi_H), m: the wavelength
  "per commanded wave" (docs/body_shape.md), beside `wavelength`'s per fitted wave."""
  return window_mean(projected_length(markers), window) / waves


def _shape_wavelength(markers):
  """`wavelength_per_sample` of one body shape, (n_markers, 3) -> (), m."""
  xy = markers[:, :2]
  seg = xy[:-1] - xy[1:]  # tail-ward segments -> head-ward vectors
  seg_len = jnp.linalg.norm(seg, axis=-1)
  tangent = jnp.unwrap(jnp.arctan2(seg[:, 1], seg[:, 0]))
  s = jnp.cumsum(seg_len) - seg_len / 2
  u = s / jnp.sum(seg_len)  # (n_seg,) in (0, 1)
  ks = jnp.linspace(0.3, 3.0, 271)  # waves per body
  phase = 2 * jnp.pi * ks[:, None] * u[None, :]  # (K, n_seg)
  basis = jnp.stack([jnp.ones_like(phase), jnp.cos(phase), jnp.sin(phase)], axis=-1)
  gram = jnp.einsum("kni,knj->kij", basis, basis) + 1e-9 * jnp.eye(3)
  rhs = jnp.einsum("kni,n->ki", basis, tangent)
  coef = jnp.linalg.solve(gram, rhs[..., None])[..., 0]
  residual = jnp.sum((tangent[None, :] - jnp.einsum("kni,ki->kn", basis, coef))**2, axis=-1)
  k_best = ks[jnp.argmin(residual)]
  return projected_length(markers) / k_best


# --- post row -------------------------------------------------------------------------

def ground_clearance(markers, pitch: float, capsule_half_length: float, radius: float):
  """Height of each module's lowest point above the ground z = 0, (S, n_modules), m.

  Module k's capsule axis lies on the segment between markers k and k + 1 (its
  hinges), centred, `capsule_half_length` to each side.
  """
  upper, lower = markers[..., :-1, 2], markers[..., 1:, 2]
  tilt_drop = capsule_half_length / pitch * jnp.abs(upper - lower)
  return 0.5 * (upper + lower) - tilt_drop - radius


def contact_patches(contact):
  """Number of runs of adjacent modules in contact, (..., S, n_modules) bool -> (..., S)."""
  starts = contact & ~jnp.concatenate([jnp.zeros_like(contact[..., :1]), contact[..., :-1]], -1)
  return jnp.sum(starts, axis=-1)


def slip_speed(time, markers, contact, window):
  """Mean ground-plane speed (m/s) of module centres in contact at two consecutive
  samples of `window` ((S,) bool), over all such module-intervals; NaN if none.

  Speeds are sample-to-sample displacements over the sample interval.
  """
  centre = 0.5 * (markers[:, :-1, :2] + markers[:, 1:, :2])  # (S, n_modules, 2)
  speed = (jnp.linalg.norm(centre[1:] - centre[:-1], axis=-1)
           / (time[1:] - time[:-1])[:, None])
  held = contact[1:] & contact[:-1] & (window[1:] & window[:-1])[:, None]
  count = jnp.sum(held)
  return jnp.where(count > 0, jnp.sum(jnp.where(held, speed, 0.0)) / jnp.maximum(count, 1),
                   jnp.nan)


def heading_change(markers, before, after):
  """Circular-mean heading (`geometry.heading`) over the samples where `after` (S,) bool holds
  minus that where `before` holds, wrapped to (-pi, pi], rad."""
  angles = heading(markers)
  return wrap_angle(mean_angle(angles, after) - mean_angle(angles, before))


def posts_in_contact(markers, post_xy, reach):
  """How many distinct posts (centres (n_posts, 2), m) lie within `reach` (m) of the body's
  centre line at each sample, (S,) int32 (0 with no posts)."""
  return jnp.sum(distance_to_posts(markers, post_xy) < reach, axis=-1, dtype=jnp.int32)


def post_spacing(post_xy):
  """The spacing of a row of posts (centres (..., n_posts, 2), m): the smallest distance
  between two of them, (...), m; inf with fewer than two."""
  gap = jnp.linalg.norm(post_xy[..., :, None, :] - post_xy[..., None, :, :], axis=-1)
  itself = jnp.eye(post_xy.shape[-2], dtype=bool)
  return jnp.min(jnp.where(itself, jnp.inf, gap), axis=(-2, -1), initial=jnp.inf)


def slide_along_row(markers, touching, end):
  """How far the centre of geometry moved along a row of posts on the x axis: |x
  displacement| from the first sample where `touching` (S,) bool holds to sample `end` (an
  index; a traced one works), m; 0 where it holds nowhere."""
  x = centre_of_geometry(markers)[:, 0]
  first = jnp.argmax(touching)  # 0 where none: then x[end] - x[0] is masked out
  return jnp.where(jnp.any(touching), jnp.abs(x[end] - x[first]), 0.0)


def joint_deflection(joint_angles, commanded, window):
  """Mean |joint_angles - commanded| ((S, n_joints) each, rad) over the joints and the samples
  where `window` (S,) bool holds, rad; NaN where it holds nowhere."""
  return window_mean(jnp.mean(jnp.abs(joint_angles - commanded), axis=-1), window)
