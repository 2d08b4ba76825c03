"""Per-episode metrics computed from a `Trajectory` (jax.numpy; numpy arrays work too).

Shapes below are for one episode; every function broadcasts over leading
batch axes.
"""

from __future__ import annotations

import jax.numpy as jnp


def centre_of_geometry(markers):
  """Mean of the markers, (..., S, n_markers, 3) -> (..., S, 3), m (SPEC §5.1)."""
  return markers.mean(axis=-2)


def body_axis(markers):
  """Unit principal direction of the markers in the ground plane, (..., S, 2).

  The sign is fixed so that the axis points from tail toward head.
  """
  xy = markers[..., :2] - markers[..., :2].mean(axis=-2, keepdims=True)
  cov = jnp.einsum("...ni,...nj->...ij", xy, xy)
  _, vecs = jnp.linalg.eigh(cov)
  axis = vecs[..., :, -1]
  head_to_tail = markers[..., 0, :2] - markers[..., -1, :2]
  sign = jnp.where(jnp.sum(axis * head_to_tail, axis=-1, keepdims=True) < 0, -1.0, 1.0)
  return axis * sign


def steady_speed(time, markers, cycle_period, first_sample):
  """Displacement per gait cycle after `first_sample` and its direction.

  Args:
    time: (..., S) sample times, s.
    markers: (..., S, n_markers, 3), m.
    cycle_period: gait period, s.
    first_sample: static index where the measuring window starts.

  Returns:
    (speed in m per cycle, fraction of the displacement across the mean body axis).
  """
  cog = centre_of_geometry(markers)[..., :2]
  disp = cog[..., -1, :] - cog[..., first_sample, :]
  elapsed = time[..., -1] - time[..., first_sample]
  speed = jnp.linalg.norm(disp, axis=-1) / elapsed * cycle_period
  axis = body_axis(markers[..., first_sample:, :, :]).mean(axis=-2)
  axis = axis / jnp.linalg.norm(axis, axis=-1, keepdims=True)
  along = jnp.abs(jnp.sum(disp * axis, axis=-1))
  across = jnp.sqrt(jnp.maximum(jnp.sum(disp**2, axis=-1) - along**2, 0.0))
  return speed, across / jnp.maximum(jnp.linalg.norm(disp, axis=-1), 1e-12)


def per_cycle_displacement(markers, samples_per_cycle):
  """Net displacement of the centre of geometry over each whole cycle, (..., n_cycles), m."""
  cog = centre_of_geometry(markers)[..., :2]
  ends = cog[..., samples_per_cycle - 1::samples_per_cycle, :]
  return jnp.linalg.norm(jnp.diff(ends, axis=-2), axis=-1)
