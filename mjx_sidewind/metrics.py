"""Per-episode metrics computed from a `Trajectory` (jax.numpy; numpy arrays work too).

Shapes below are for one episode; every function broadcasts over leading
batch axes unless it says otherwise. Time in s, lengths in m, angles in rad.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def centre_of_geometry(markers):
  """Mean of the markers, (..., S, n_markers, 3) -> (..., S, 3), m (SPEC §5.1)."""
  return markers.mean(axis=-2)


def body_axis(markers):
  """Unit principal direction of the markers in the ground plane, (..., S, 2).

  The sign is fixed so that the axis points from tail toward head. The major
  eigenvector of the 2 x 2 scatter matrix comes in closed form, at angle
  atan2(2 s_xy, s_xx - s_yy) / 2: no batched eigensolver (on an H100,
  cuSolver's rejected the 3.1 M matrices of a sweep batch of 15,360 episodes
  x 200 samples; 2.0 M ran).
  """
  xy = markers[..., :2] - markers[..., :2].mean(axis=-2, keepdims=True)
  s_xx, s_yy = jnp.sum(xy[..., 0] ** 2, axis=-1), jnp.sum(xy[..., 1] ** 2, axis=-1)
  s_xy = jnp.sum(xy[..., 0] * xy[..., 1], axis=-1)
  angle = 0.5 * jnp.arctan2(2.0 * s_xy, s_xx - s_yy)
  axis = jnp.stack([jnp.cos(angle), jnp.sin(angle)], axis=-1)
  head_to_tail = markers[..., 0, :2] - markers[..., -1, :2]
  sign = jnp.where(jnp.sum(axis * head_to_tail, axis=-1, keepdims=True) < 0, -1.0, 1.0)
  return axis * sign


def heading(markers):
  """Heading of the body: angle of its tail-to-head principal axis from +x, (..., S), rad."""
  axis = body_axis(markers)
  return jnp.arctan2(axis[..., 1], axis[..., 0])


def mean_angle(angles, weights=None):
  """Circular mean over the last axis, optionally weighted (weights >= 0), rad."""
  w = jnp.ones_like(angles) if weights is None else weights
  return jnp.arctan2(jnp.sum(w * jnp.sin(angles), -1), jnp.sum(w * jnp.cos(angles), -1))


def wrap_angle(angle):
  """Wraps to (-pi, pi]."""
  return jnp.pi - jnp.mod(jnp.pi - angle, 2 * jnp.pi)


def window_displacement(time, markers, first_sample):
  """Centre-of-geometry displacement (..., 2) and elapsed time (...) from `first_sample` to the end."""
  cog = centre_of_geometry(markers)[..., :2]
  return cog[..., -1, :] - cog[..., first_sample, :], time[..., -1] - time[..., first_sample]


def steady_speed(time, markers, cycle_period, first_sample):
  """Displacement per gait cycle after `first_sample` and its direction.

  Args:
    time: (..., S) sample times, s.
    markers: (..., S, n_markers, 3), m.
    cycle_period: gait period, s (scalar or (...)).
    first_sample: static index where the measuring window starts.

  Returns:
    (speed in m per cycle, fraction of the displacement across the mean body axis).
  """
  disp, elapsed = window_displacement(time, markers, first_sample)
  distance = jnp.linalg.norm(disp, axis=-1)
  speed = distance / elapsed * cycle_period
  axis = body_axis(markers[..., first_sample:, :, :]).mean(axis=-2)
  axis = axis / jnp.linalg.norm(axis, axis=-1, keepdims=True)
  along = jnp.abs(jnp.sum(disp * axis, axis=-1))
  across = jnp.sqrt(jnp.maximum(distance**2 - along**2, 0.0))
  return speed, across / jnp.maximum(distance, 1e-12)


def per_cycle_displacement(markers, samples_per_cycle):
  """Net displacement of the centre of geometry over each whole cycle after the first, m."""
  cog = centre_of_geometry(markers)[..., :2]
  ends = cog[..., samples_per_cycle - 1::samples_per_cycle, :]
  return jnp.linalg.norm(jnp.diff(ends, axis=-2), axis=-1)


def jammed(progress, touching, samples_per_cycle: int, first_cross, threshold):
  """Whether the body jammed: during some whole cycle after the first that ends before
  sample `first_cross`, it progressed less than `threshold` (m; `progress` (n_cycles - 1,)
  over cycles 2..n) while it touched an obstacle (`touching` (S,) bool) at one or more of
  that cycle's samples. S is a whole number of cycles."""
  spc, n = samples_per_cycle, progress.shape[-1]
  touch_cycle = jnp.any(touching[spc:].reshape(-1, spc), axis=-1)[:n]
  cycle_end = jnp.arange(touching.shape[0])[2 * spc - 1::spc][:n]
  return jnp.any((progress < threshold) & touch_cycle & (cycle_end < first_cross))


def cost_of_transport(work, mass, distance, gravity=9.81):
  """Mechanical cost of transport c_mt = W / (m g d), dimensionless (SPEC §5.1)."""
  return work / (mass * gravity * jnp.maximum(distance, 1e-9))


def wavelength_per_sample(markers):
  """Wavelength of the body's actual shape along its axis at each sample, (..., S), m.

  For each sample the tangent angles of the marker polyline, as a function of
  arc length s, are fitted by least squares with a + b cos(2 pi k s / L) +
  c sin(2 pi k s / L) for k on a fine grid of waves per body; the k with the
  smallest residual is the number of waves the body holds. The wavelength
  along the body's axis is its projected length along that axis over k.
  SPEC §5.3 plots against this measured value, not the commanded xi.

  One sample at a time (`lax.map`): the fit's design matrix (271 wave numbers x
  12 segments x 3) for all 200 samples of an episode at once made its metrics'
  working memory 23 MiB per episode (XLA's CPU estimate), 400 times the
  trajectory, and a GPU sweep batch of 15,360 episodes asked for 158.6 GiB; a
  sample at a time, 0.5 MiB per episode.
  """
  markers = jnp.asarray(markers)
  shapes = markers.reshape(-1, *markers.shape[-2:])
  return jax.lax.map(_shape_wavelength, shapes).reshape(markers.shape[:-2])


def wavelength(markers, first_sample):
  """`wavelength_per_sample` averaged over the samples from `first_sample` on, (...), m."""
  return jnp.mean(wavelength_per_sample(markers[..., first_sample:, :, :]), axis=-1)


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
  along = xy @ body_axis(markers)
  return (along.max() - along.min()) / k_best


# --- post row -------------------------------------------------------------------------

def distance_to_posts(markers, post_xy):
  """Ground-plane distance from each post centre to the body's centre line, (..., S, n_posts), m."""
  a = markers[..., :-1, None, :2]  # (..., S, n_seg, 1, 2)
  b = markers[..., 1:, None, :2]
  p = post_xy[..., None, None, :, :]  # (..., 1, 1, n_posts, 2)
  ab = b - a
  t = jnp.clip(jnp.sum((p - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
  closest = a + t[..., None] * ab
  return jnp.linalg.norm(p - closest, axis=-1).min(axis=-2)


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
