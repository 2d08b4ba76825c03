"""The records that flow between the simulator, the metrics and the stores: what an
episode starts from and what it leaves. Plain named tuples of arrays with no simulator
imports (no MuJoCo, no MJX), so that readers of results load without either.

Traced: every field is an array (batch along a leading axis), so a record crosses `jit`,
`vmap` and `lax.scan` as a pytree.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
  import jax

__all__ = ["InitialCondition", "Trajectory"]


class InitialCondition(NamedTuple):
  """Where and how an episode starts. Traced; batch along a leading axis."""

  centre_xy: jax.Array  # (2,) centre of geometry of the markers, m
  heading: jax.Array  # () rad, tail-to-head principal axis of the markers from +x
  post_xy: jax.Array  # (n_posts, 2) post centres, m; (0, 2) on flat ground
  # (hfield_cells, hfield_cells) ground heights, m (terrain.GROUND_FAMILIES); None elsewhere
  heights: jax.Array | None = None


class Trajectory(NamedTuple):
  """Compact observables of one episode (add a leading batch axis for batches).

  Samples are taken every `sample_every` steps; the s-th sample is the state at
  time `time[s]`. The running values (`max_speed`, `unstable`, cable work) hold what
  happened up to each sample, so a trajectory cut at a sample (`experiments`,
  "Decided episodes") knows its whole past there.
  """

  time: jax.Array  # (S,) s
  markers: jax.Array  # (S, n_markers, 3) world positions, m
  joint_angles: jax.Array  # (S, n_joints) rad
  tensions: jax.Array  # (S, n_joints, 2) cable tension (left, right), N >= 0
  cable_work_abs: jax.Array  # (S,) J so far, sum of |tension x spool displacement|
  cable_work_signed: jax.Array  # (S,) J so far, done by the spools (reeling in under tension > 0)
  max_speed: jax.Array  # (S,) m/s, largest speed of the root module so far
  # (S,) bool, so far: the state went non-finite (MJX), MuJoCo reset it (C), MuJoCo Warp ran
  # out of contact or constraint slots (SimConfig.warp_contacts_per_env), or a joint bent
  # past the bound the model's self-contact pairs hold for (model.self_contact_bend_bound).
  unstable: jax.Array
  # (S, nq) MuJoCo qpos after each sample's last step (time[s] + dt): with the posts'
  # positions it is the whole state a replay or a rendering needs. None in trajectories
  # made by hand (e.g. from markers only).
  qpos: jax.Array | None = None
