"""Crossing a band of heterogeneous terrain (`terrain`): episodes, per-episode metrics, summary.

An episode starts with the body's centre of geometry at (0, -distance), its heading
set (as at the post row, `experiments`) so that its flat-ground travel direction
points at +y, the intended direction, plus the sampled attack angle. Definitions
(all from the sampled markers):

  * progress per cycle: displacement of the centre of geometry along +y over each
    whole cycle after the first (m); the mean is the progress from the end of cycle 1
    to the crossing (or the end), per cycle.
  * crossed: every marker beyond the band's far edge (y > band_depth) at some sample.
  * obstacle contact: post terrains, a post within module radius + post radius +
    `contact_margin` of the centre line; ground terrains, a marker inside the band
    (the body is on the uneven ground).
  * jammed: `metrics.jammed` with the progress along +y (the post row's rule).
  * left the terrain (ground terrains): a marker beyond the height field's edge at some
    sample. The body then falls off the edge; that is the arena ending, not a numerical
    instability, so such an episode is not counted unstable (it failed to cross if it
    left before crossing: bodies deflected along the band walk off sideways).
  * success: crossed within n_cycles, never jammed, stable, no slot miss.
  * heading deviation: angle of the centre of geometry's displacement from the end of
    cycle 1 to the crossing (or the end) from +y, deg, in (-180, 180].
  * cable work: absolute cable work over the same window (J), and the cost of
    transport over its distance (`metrics.cost_of_transport`).
  * compliance share: per joint, the share of samples after cycle 1 at which the
    joint is more than `compliance_threshold_deg` from its commanded angle.
  * slot miss (post terrains): a post within contact distance at a sample was not in
    that sample's slots (`terrain.slot_miss`), or at some refresh the nearest post left
    out was within contact distance + `TerrainLayout.reach_margin` (a miss between
    samples is then possible).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_sidewind import experiments as ex
from mjx_sidewind import gait as gait_lib
from mjx_sidewind import geometry
from mjx_sidewind import metrics
from mjx_sidewind import terrain as terrain_lib
from mjx_sidewind.params import GaitParams, RobotParams
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.rollout import Simulator, real_dtype
from mjx_sidewind.schema import CYCLE_DIM, JOINT_DIM, TERRAIN_METRICS
from mjx_sidewind.stats import MIN_SPREAD_N, spread_text, wilson_interval
from mjx_sidewind.validate import check_choice, check_int_range, check_range
from mjx_sidewind.types import (ExperimentConfig, InitialCondition, InitialConditionRanges,
                                TerrainMetrics, Trajectory)

__all__ = ["SAMPLES_PER_CYCLE", "TerrainExperimentConfig", "START_RANGES", "TerrainMetrics",
           "terrain_episode_metrics", "terrain_arrays", "sample_initial_conditions",
           "TerrainExperiment", "terrain_batch", "summarize", "format_summary"]

SAMPLES_PER_CYCLE = ex.SAMPLES_PER_CYCLE


@dataclasses.dataclass(frozen=True)
class TerrainExperimentConfig:
  """Static settings of a terrain experiment (changing any recompiles)."""

  family: str = "field"  # terrain.FAMILIES
  n_cycles: int = 10  # model §5.2's cycle limit, kept for the band
  jam_progress: float = ExperimentConfig.jam_progress  # m per cycle, the post row's
  contact_margin: float = ExperimentConfig.contact_margin  # m, the post row's
  unstable_speed: float = ExperimentConfig.unstable_speed  # m/s
  # deg: a joint this far from its command has been pushed by contact or gravity. On flat
  # ground at G = 0 the servo's reel-speed limit and the stops already keep joints off
  # their template: the 95th percentile of |actual - commanded| over all joints and samples
  # after cycle 1 is 14.2 deg (CPU MuJoCo, 8 episodes x 3 cycles;
  # tests/test_terrain.py::test_compliance_threshold_above_flat_tracking); above that.
  compliance_threshold_deg: float = 20.0

  @property
  def terrain(self) -> str:
    """The simulator's terrain this experiment runs on (`experiments.Experiment`)."""
    return self.family

  def __post_init__(self):
    check_choice("terrain", self.family, terrain_lib.FAMILIES)
    check_int_range("n_cycles", self.n_cycles, 2, 1000)
    check_range("jam_progress", self.jam_progress, 0.0, 1.0)
    check_range("contact_margin", self.contact_margin, 0.0, 0.1)
    check_range("unstable_speed", self.unstable_speed, 0.0, 100.0, low_inclusive=False)
    check_range("compliance_threshold_deg", self.compliance_threshold_deg, 0.0, 90.0,
                low_inclusive=False)


# The start: `terrain_params.START_DISTANCE` before the band.
START_RANGES = InitialConditionRanges(distance=terrain_lib.START_DISTANCE)


def terrain_episode_metrics(traj: Trajectory, ic: InitialCondition, gait: GaitParams,
                            sim: Simulator, cfg: TerrainExperimentConfig, *,
                            physical: PhysicalParams) -> TerrainMetrics:
  """Metrics of one episode (pure jax; vmap for batches)."""
  spc, robot, layout = SAMPLES_PER_CYCLE, sim.robot, sim.terrain_layout
  period = 1.0 / gait.omega
  markers, time = traj.markers, traj.time
  n_samples = markers.shape[0]
  idx = jnp.arange(n_samples)
  unstable = (traj.unstable[-1] | (traj.max_speed[-1] > cfg.unstable_speed)
              | ~jnp.all(jnp.isfinite(markers)))
  reach = terrain_lib.contact_distance(robot, layout) + cfg.contact_margin
  if sim.uses_slots:
    touching = geometry.distance_to_posts(markers, ic.post_xy).min(axis=-1) < reach
    first = sim.markers_at(sim.initial_qpos(gait, ic, physical))
    missed, left_out = terrain_lib.slot_miss(markers, first, ic.post_xy, sim.n_posts, reach)
    clearance = left_out - reach
    missed = missed | (clearance < layout.reach_margin)
    left = jnp.zeros((), bool)
  else:
    y = markers[..., 1]
    touching = jnp.any((y >= 0.0) & (y <= layout.band_depth), axis=-1)
    missed, clearance = jnp.zeros((), bool), jnp.full((), jnp.inf, markers.dtype)
    half = layout.hfield_half_size
    left = jnp.any((jnp.abs(markers[..., 0]) > half)
                   | (jnp.abs(y - layout.hfield_centre_y) > half))
    unstable = unstable & ~left

  beyond = jnp.all(markers[..., 1] > layout.band_depth, axis=-1)
  crossed = jnp.any(beyond)
  first_cross = jnp.where(crossed, jnp.argmax(beyond), n_samples)
  cycles = jnp.where(crossed, time[jnp.minimum(first_cross, n_samples - 1)] / period, jnp.nan)
  cog = geometry.centre_of_geometry(markers)[:, :2]
  ends = cog[spc - 1::spc]
  progress = jnp.diff(ends[:, 1])  # cycles 2..n, along +y
  jammed = metrics.jammed(progress, touching, spc, first_cross, cfg.jam_progress)

  start, stop = spc - 1, jnp.clip(first_cross, spc, n_samples - 1)
  disp = cog[stop] - cog[start]
  elapsed_cycles = (time[stop] - time[start]) / period
  mean_progress = disp[1] / elapsed_cycles
  deviation = jnp.degrees(geometry.wrap_angle(jnp.arctan2(disp[0], disp[1])))
  work = traj.cable_work_abs[stop] - traj.cable_work_abs[start]
  cot = metrics.cost_of_transport(work, physical.total_mass(robot), jnp.linalg.norm(disp))

  commanded = jax.vmap(lambda t: gait_lib.commanded_angles(t, gait, robot,
                                                           sim.sim.phase_reference))(time)
  away = jnp.abs(traj.joint_angles - commanded) > jnp.radians(cfg.compliance_threshold_deg)
  after_first = (idx >= spc)[:, None]
  compliance = jnp.sum(away & after_first, axis=0) / jnp.sum(after_first)
  return TerrainMetrics(
      progress_m_per_cycle=progress, mean_progress_m_per_cycle=mean_progress,
      crossed=crossed, jammed=jammed, success=crossed & ~jammed & ~unstable & ~missed,
      cycles_to_cross=cycles, heading_deviation_deg=deviation, cable_work_j=work,
      cost_of_transport=cot, compliance_share=compliance,
      obstacle_contact_share=jnp.mean(touching), unstable=unstable, left_terrain=left,
      slot_miss=missed,
      slot_clearance_m=clearance, path_xy=cog)


def terrain_arrays(seed: int, n: int, family: str, params: terrain_lib.TerrainParams,
                   layout: terrain_lib.TerrainLayout = terrain_lib.TerrainLayout()
                   ) -> dict[str, np.ndarray]:
  """`n` episodes' terrains of `family` from (seed, episode) (`terrain.episode_seeds`),
  `params` host values (scalars or (n,)), as the `InitialCondition` field they fill:
  {"post_xy": (n, max_posts, 2)} or {"heights": (n, hfield_cells, hfield_cells)}, m,
  JAX's default float."""
  land = terrain_lib.generate_batch(family, terrain_lib.episode_seeds(seed, n), params, layout)
  dtype = real_dtype()
  if family in terrain_lib.POST_FAMILIES:
    return {"post_xy": np.asarray(land.post_xy, dtype)}
  return {"heights": np.asarray(land.heights, dtype)}


def sample_initial_conditions(seed: int, n: int, family: str, params: terrain_lib.TerrainParams,
                              travel_offset: float = 0.0, *,
                              layout: terrain_lib.TerrainLayout = terrain_lib.TerrainLayout(),
                              ranges: InitialConditionRanges = START_RANGES
                              ) -> tuple[InitialCondition, jax.Array]:
  """Reproducible episodes: start poses from `seed` (`experiments.sample_initial_conditions`)
  and each episode's terrain from (seed, episode) (`terrain_arrays`); `params` host
  terrain values, scalars or (n,). Returns (InitialCondition, phase0 (n,))."""
  ic, phase0, _ = ex.sample_initial_conditions(seed, n, 1.0, 0, travel_offset, ranges=ranges)
  land = terrain_arrays(seed, n, family, params, layout)
  return ic._replace(**{k: jnp.asarray(v) for k, v in land.items()}), phase0


class TerrainExperiment(ex.Experiment):
  """One terrain family on one simulator: `experiments.Experiment` (its batches on every
  backend, its travel offset and horizon) with the terrain's episodes, metrics and
  summaries."""

  config_type = TerrainExperimentConfig
  metrics_type = TerrainMetrics
  metric_rows = TERRAIN_METRICS
  draws = ("distance", "attack_angle_deg", "phase")
  paired = ("mean_progress_m_per_cycle", "cycles_to_cross", "heading_deviation_deg")
  summary_dims = {"compliance_share_per_joint": (JOINT_DIM,),
                  "progress_m_per_cycle_mean": (CYCLE_DIM,)}

  def episode_reduce(self, traj: Trajectory, gait: GaitParams, ic: InitialCondition,
                     physical: PhysicalParams, template: jax.Array | None = None):
    """One episode's terrain metrics (the template is not needed)."""
    return terrain_episode_metrics(traj, ic, gait, self.sim, self.cfg, physical=physical)

  def sample_cell(self, seed: int, n: int, cell: dict, travel_offset: float,
                  ranges: InitialConditionRanges) -> tuple[InitialCondition, jax.Array, dict]:
    """Start poses of a sweep cell's `n` episodes (their terrains: `cell_terrain`)."""
    return ex.sample_initial_conditions(seed, n, 1.0, 0, travel_offset, ranges=ranges)

  def cell_terrain(self, seed: int, n: int, values: terrain_lib.TerrainParams
                   ) -> dict[str, np.ndarray]:
    """The terrains of a sweep cell's `n` episodes (`terrain_arrays`; `values` the cell's
    host terrain values)."""
    return terrain_arrays(seed, n, self.cfg.family, values, self.sim.terrain_layout)

  def summarize(self, m: TerrainMetrics) -> dict:
    """Per-cell summary of host metrics (`summarize`)."""
    return summarize(m)


def terrain_batch(gait: GaitParams, family: str, values: terrain_lib.TerrainParams, *,
                  n_ic: int, seed: int, n_cycles: int, physical: PhysicalParams, sim_cfg
                  ) -> ex.EpisodeBatch:
  """`n_ic` episodes of `gait` on terrains of `family` with host terrain `values`, drawn
  from `seed` (`sample_initial_conditions`), as `mjx-sidewind run --terrain FAMILY` runs
  them (`experiments.EpisodeBatch`, its experiment a TerrainExperiment)."""
  simulator = Simulator(RobotParams(), sim_cfg, family, physical)
  experiment = TerrainExperiment(simulator, TerrainExperimentConfig(family=family,
                                                                    n_cycles=n_cycles))
  offset = experiment.travel_offset(gait)
  ic, phase0 = sample_initial_conditions(seed, n_ic, family, values, offset)
  return ex.EpisodeBatch(simulator, experiment, gait, ic, phase0, experiment.horizon(gait),
                         offset)


def summarize(m: TerrainMetrics) -> dict:
  """Per-cell summary of a batch of episodes (plain floats, JSON-ready): the metrics `schema`
  marks `cell_mean` as mean and spread over the stable episodes without a slot miss."""
  n = int(m.success.size)
  valid = ~m.unstable & ~m.slot_miss
  k = int(m.success.sum())
  low, high = wilson_interval(k, n)

  def mean_sd(x, mask):
    x = np.asarray(x, float)[mask]
    x = x[np.isfinite(x)]
    return (float(x.mean()) if x.size else math.nan,
            float(x.std(ddof=1)) if x.size >= MIN_SPREAD_N else math.nan)

  out = {"n_episodes": n, "n_unstable": int(m.unstable.sum()),
         "n_slot_miss": int(m.slot_miss.sum()), "n_left_terrain": int(m.left_terrain.sum()),
         "n_success": k, "n_jammed": int(m.jammed.sum()),
         "n_crossed": int(m.crossed.sum()), "success_probability": k / n,
         "success_probability_ci": [float(low), float(high)],
         "min_slot_clearance_m": float(np.min(m.slot_clearance_m))}
  for row in TERRAIN_METRICS:
    if row.cell_mean:
      out[row.name], out[f"{row.name}_std"] = mean_sd(getattr(m, row.name), valid)
  out["cycles_to_cross"], out["cycles_to_cross_std"] = mean_sd(m.cycles_to_cross, m.success)
  out["compliance_share_per_joint"] = [float(x) for x in
                                       np.mean(np.asarray(m.compliance_share)[valid], axis=0)]
  out["progress_m_per_cycle_mean"] = [float(x) for x in
                                      np.mean(np.asarray(m.progress_m_per_cycle)[valid], axis=0)]
  return out


def format_summary(result: dict) -> str:
  """`run`'s table of a terrain result (`summarize` plus the run's settings)."""
  lo, hi = result["success_probability_ci"]
  joints = " ".join(f"{x:.2f}" for x in result["compliance_share_per_joint"])
  lines = [
      f"{result['terrain']} terrain, backend {result['backend']} ({result['device']}), dt "
      f"{result['dt_s'] * 1e3:g} ms, gait period {result['gait_period_s']:.2f} s, G "
      f"{result['gait']['G']:g}, {result['n_episodes']} episodes x {result['cycles']} cycles "
      f"in {result['wall_s']:.1f} s",
      f"  {'success probability':26s} {result['success_probability']:.3f} (95% Wilson "
      f"{lo:.3f}-{hi:.3f}), {result['n_success']}/{result['n_episodes']}, "
      f"{result['n_crossed']} crossed, {result['n_jammed']} jammed",
      f"  {'progress per cycle':26s} "
      + spread_text(result["mean_progress_m_per_cycle"],
                       result["mean_progress_m_per_cycle_std"], 3, "m along +y"),
      f"  {'cycles to cross':26s} {result['cycles_to_cross']:.2f}",
      f"  {'heading deviation':26s} "
      + spread_text(result["heading_deviation_deg"], result["heading_deviation_deg_std"], 1,
                       "deg"),
      f"  {'cable work':26s} {result['cable_work_j']:.1f} J (cost of transport "
      f"{result['cost_of_transport']:.2f})",
      f"  {'obstacle contact':26s} {result['obstacle_contact_share']:.3f} of samples",
      f"  {'joints away from command':26s} {joints} (share of samples, joints 1..11)",
      f"  {'unstable / slot misses':26s} {result['n_unstable']} / {result['n_slot_miss']}",
      f"  {'left the height field':26s} {result['n_left_terrain']}"]
  return "\n".join(lines)
