"""The body's geometry from its markers (jax.numpy; numpy arrays work too): centre of
geometry, principal axis and heading, and the angle arithmetic they need.

Shapes are for one episode; every function broadcasts over leading batch axes. Lengths
in m, angles in rad.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["centre_of_geometry", "body_axis", "heading", "mean_angle", "wrap_angle",
           "distance_to_posts"]


def centre_of_geometry(markers):
  """Mean of the markers, (..., S, n_markers, 3) -> (..., S, 3), m (model §5.1)."""
  return markers.mean(axis=-2)


def body_axis(markers):
  """Unit principal direction of the markers in the ground plane, (..., S, 2).

  The sign is fixed so that the axis points from tail toward head. The major
  eigenvector of the 2 x 2 scatter matrix comes in closed form, at angle
  atan2(2 s_xy, s_xx - s_yy) / 2, so a batch of any size needs no batched
  eigensolver (whose workspace limits the batch on a GPU: benchmarks/README.md).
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


def distance_to_posts(markers, post_xy):
  """Ground-plane distance from each post centre to the body's centre line, (..., S, n_posts), m."""
  a = markers[..., :-1, None, :2]  # (..., S, n_seg, 1, 2)
  b = markers[..., 1:, None, :2]
  p = post_xy[..., None, None, :, :]  # (..., 1, 1, n_posts, 2)
  ab = b - a
  t = jnp.clip(jnp.sum((p - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
  closest = a + t[..., None] * ab
  return jnp.linalg.norm(p - closest, axis=-1).min(axis=-2)
