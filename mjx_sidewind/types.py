"""The records that flow between the simulator, the metrics and the stores: what an
episode starts from, what it leaves, and what is measured of it (per-episode metrics at
the post row and on flat ground, and on a terrain band), with the settings that shape
them (the experiment's, the ranges initial conditions are drawn from). No simulator
imports (no MuJoCo, no MJX, no jax at run time), so that readers of results load without
them.

Traced: every field of a named tuple is an array (batch along a leading axis), so a record
crosses `jit`, `vmap` and `lax.scan` as a pytree. Each metric's long name, units and
dimensions are its row in `schema`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, NamedTuple

from mjx_sidewind.validate import check_choice, check_int_range, check_range

if TYPE_CHECKING:
  import jax

__all__ = ["WORK_KINDS", "EpisodeMetrics", "ExperimentConfig", "InitialCondition",
           "InitialConditionRanges", "TerrainMetrics", "Trajectory"]

WORK_KINDS = ("absolute", "signed")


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
  tensions: jax.Array  # (S, n_joints, 2) line tension (left, right), N >= 0
  # (`model.cable_tensions`, over the sample's last step)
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


@dataclasses.dataclass(frozen=True)
class InitialConditionRanges:
  """Uniform ranges the initial-condition sampler (`experiments.sample_initial_conditions`)
  draws from (SI units, angles in deg)."""

  distance: tuple[float, float] = (0.6, 0.9)  # centre of geometry to row line, m
  attack_angle_deg: tuple[float, float] = (-30.0, 30.0)  # heading minus pi
  lattice_offset: tuple[float, float] = (0.0, 1.0)  # fraction of a spacing
  phase: tuple[float, float] = (0.0, 2 * math.pi)  # gait starting phase, rad

  def __post_init__(self):
    for name, low, high in (("distance", 0.3, 10.0), ("attack_angle_deg", -90.0, 90.0),
                            ("lattice_offset", 0.0, 1.0), ("phase", -10.0, 10.0)):
      lo, hi = getattr(self, name)
      check_range(f"{name}[0]", lo, low, high)
      check_range(f"{name}[1]", hi, lo, high)


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
  """Static settings of an experiment (`experiments.Experiment`; changing any recompiles)."""

  terrain: str = "flat"  # "flat" (model §5.1) or "posts" (§5.2, §5.3)
  n_cycles: int = 10  # gait cycles per episode; model §5.2's limit for posts
  work: str = "absolute"  # cable work for the cost of transport
  jam_progress: float = 0.02  # m per cycle: under 10 % of a normal cycle's 0.21 m
  contact_margin: float = 0.005  # m
  # m: a module this close to the ground touches it; the resting penetration of the
  # default contact softness is about 1 mm (test_experiments), a lifted module is
  # tens of mm up (the template's side view, gait.side_view)
  ground_margin: float = 0.005
  unstable_speed: float = 5.0  # m/s: a body faster than this has blown up
  # deg: a jam whose heading turned this much or more from before the row is a
  # reorientation into a jam, not a wedge (`experiments.FAILURES`)
  reorient_jam_deg: float = 45.0

  def __post_init__(self):
    check_choice("terrain", self.terrain, ("flat", "posts"))
    check_int_range("n_cycles", self.n_cycles, 2, 1000)
    check_choice("work", self.work, WORK_KINDS)
    check_range("jam_progress", self.jam_progress, 0.0, 1.0)
    check_range("contact_margin", self.contact_margin, 0.0, 0.1)
    check_range("ground_margin", self.ground_margin, 0.0, 0.1)
    check_range("unstable_speed", self.unstable_speed, 0.0, 100.0, low_inclusive=False)
    check_range("reorient_jam_deg", self.reorient_jam_deg, 0.0, 180.0, low_inclusive=False)


class EpisodeMetrics(NamedTuple):
  """Per-episode outcome at the post row or on flat ground (`experiments.episode_metrics`;
  add a leading batch axis for batches)."""

  speed_m_per_cycle: jax.Array
  speed_bl_per_cycle: jax.Array
  cost_of_transport: jax.Array
  wavelength_m: jax.Array  # per fitted wave (metrics.wavelength)
  crossed: jax.Array  # bool
  jammed: jax.Array  # bool
  success: jax.Array  # bool
  cycles_to_traverse: jax.Array  # nan where not crossed
  reorientation_deg: jax.Array  # nan where not crossed
  unstable: jax.Array  # bool
  # (n_cycles - 1,) net displacement over cycles 2..n; NaN after the outcome was decided
  per_cycle_displacement_m: jax.Array
  ground_contact_fraction: jax.Array  # (n_modules,) share of the steady window in contact
  template_contact_fraction: jax.Array  # (n_modules,) the same for the template's pattern
  contact_pattern_error: jax.Array  # share of module-samples where the two differ
  contact_patches: jax.Array  # mean number of separate contact patches
  slip_speed_m_per_s: jax.Array  # mean ground-plane speed of modules in contact
  # cycles the outcome took to be decided (`experiments.decided_sample`; n_cycles if it was
  # not): what an episode is stepped for when decided episodes stop (to the end of that cycle)
  decided_cycles: jax.Array
  # the body's projected length over the commanded waves xi_H (metrics.wavelength_per_wave),
  # the definition the calibration targets (docs/body_shape.md)
  wavelength_per_wave_m: jax.Array
  # What the failure modes (`experiments.FAILURES`) are told by, up to the decided sample:
  # heading over the decided sample's gait cycle minus that before the row, deg (NaN on flat)
  heading_change_deg: jax.Array
  # int32, the most distinct posts in contact at one sample (metrics.posts_in_contact)
  posts_touched: jax.Array
  # |x displacement| of the centre of geometry along the row from first post contact, in
  # post spacings (metrics.post_spacing); 0 where no post was touched
  slide_along_row_spacings: jax.Array
  # mean |measured - commanded| horizontal joint angle over samples in post contact, deg;
  # NaN where no post was touched
  joint_deflection_deg: jax.Array


class TerrainMetrics(NamedTuple):
  """Per-episode outcome on a terrain band (`terrain_experiment.terrain_episode_metrics`; add
  a leading batch axis for batches)."""

  progress_m_per_cycle: jax.Array  # (n_cycles - 1,) along +y, cycles 2..n
  mean_progress_m_per_cycle: jax.Array  # end of cycle 1 to crossing (or end), per cycle
  crossed: jax.Array  # bool
  jammed: jax.Array  # bool
  success: jax.Array  # bool
  cycles_to_cross: jax.Array  # nan where not crossed
  heading_deviation_deg: jax.Array
  cable_work_j: jax.Array
  cost_of_transport: jax.Array
  compliance_share: jax.Array  # (n_joints,)
  obstacle_contact_share: jax.Array  # share of samples in contact with an obstacle
  unstable: jax.Array  # bool
  left_terrain: jax.Array  # bool: beyond the height field's edge (ground terrains)
  slot_miss: jax.Array  # bool (always False on ground terrains)
  slot_clearance_m: jax.Array  # nearest left-out post beyond contact, m (inf: ground)
  path_xy: jax.Array  # (S, 2) the centre of geometry at each sample, m (for figures)
