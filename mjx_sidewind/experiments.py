"""The experiments of model §5 as batch functions: (gaits, initial conditions) -> per-episode metrics.

Geometry of the post row. Posts stand on the x axis (the "row line" y = 0),
`spacing` apart. An episode starts with the body's centre of geometry at
(0, -distance). The body does not travel square to its axis: on flat ground
the reference gait carries it at about -80 deg (G = 0 and 1, calibrated profile;
-55 and -120 deg uncalibrated) from its heading (the tail-to-head principal axis;
measured by
`Experiment.travel_offset`, a short flat-ground calibration per gait). The
heading is set so that this travel direction points at +y, square to the
row, plus the sampled attack angle. The post lattice is shifted along x by
`lattice_offset` of a spacing, which sets where along the row the body
arrives.

Definitions (all measured from the markers, on the device):
  * crossed: every marker beyond the row line (y > 0) at some sample; the
    crossing cycle is the time of the first such sample over the gait period.
  * in contact: some post centre within module radius + post radius +
    `contact_margin` of the body's centre line.
  * jammed: during some whole gait cycle before crossing, the centre of
    geometry moved less than `jam_progress` while the body touched a post at
    one or more samples of that cycle.
  * success: crossed within `n_cycles`, never jammed before, and stable.
  * heading before the row: circular mean over the second half of cycle 1
    (after settling from the initial pose, before any contact for the default
    distances); after: over the gait cycle following the crossing sample (or
    what remains of the episode). Reorientation = after - before, wrapped to
    (-180, 180] deg.
  * speed, cost of transport and wavelength use the steady window: from the
    end of cycle 1 to the end (flat ground) or to first post contact (posts).
  * ground contact: a module's lowest point (`metrics.ground_clearance`) within
    `ground_margin` of the ground; the template's pattern is `gait.template_contact`
    of the commanded angles at the sample's gait phase (`Simulator.template`, tabulated
    at gait.TEMPLATE_PHASES phases per cycle). Over the steady window: each
    module's share of samples in contact (actual and template), the contact-pattern
    error (share of module-samples where the two differ), the mean number of contact
    patches (runs of adjacent modules in contact) and the slip speed (`metrics.slip_speed`).

Decided episodes (`decided_sample`). At the post row an episode's outcome is decided at
the first of: the sample where it went unstable; the end of the gait cycle after its
crossing (the reorientation's window); the end of its first jam cycle. The metrics read
the trajectory up to that sample and hold its last values after it, so an episode that
stopped stepping there (`backends.run(..., decided_at=...)`, as sweeps do) has the
metrics of one that ran on: success is decided by then, instability after a crossing
does not undo it, and the per-cycle displacement of later cycles is NaN.

Failure modes (`FAILURES`, `failure_codes`: the dataset's `failure`). Why an episode did not
traverse, told from the markers, joint angles and posts up to the decided sample (the
trajectory records no contact forces, so a contact is a post within contact distance):
the first that applies of
  * traversed: success.
  * unstable.
  * wedged: jammed with two or more distinct posts in contact at one sample
    (`posts_touched`, up to the decided sample, the end of the jam cycle) and the heading
    turned by less than `ExperimentConfig.reorient_jam_deg` (`heading_change_deg`: the
    circular-mean heading over the decided sample's gait cycle, here the jam cycle, minus
    the heading before the row); the source's rigid robot, unable to deform enough to
    squeeze between two posts.
  * reoriented_jam: jammed with |heading change| of `reorient_jam_deg` or more; the
    source's robot that, unable to absorb a collision, turns rapidly into a jam.
  * stalled: jammed otherwise (against one post, little turning).
  * slid_along_row: not crossed, not jammed, and the centre of geometry moved along the row
    (x) by more than one post spacing (the smallest distance between two posts) from
    first post contact to the decided sample (`slide_along_row_spacings`).
  * not_crossed: the rest (still short of the row, or still crossing, when the cycles end).
A crossing after a jam is decided at the jam, so it is a jam. `joint_deflection_deg` (mean
|measured - commanded| horizontal joint angle over the samples in post contact) goes with
them but tells none apart.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_sidewind import gait as gait_lib
from mjx_sidewind import backends, geometry, metrics, physics
from mjx_sidewind.backends import cpu
from mjx_sidewind.params import HORIZONTAL, SCENE_PARAMETERS, GaitParams, RobotParams
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.rollout import Simulator, batch_gait, real_dtype, row_of_posts
from mjx_sidewind.schema import EPISODE_METRICS
from mjx_sidewind.stats import MIN_SPREAD_N, circular_mean_sd, wilson_interval
from mjx_sidewind.validate import check_array, check_instance, check_int_range
from mjx_sidewind.types import (EpisodeMetrics, ExperimentConfig, InitialCondition,
                                InitialConditionRanges, Trajectory)

__all__ = ["SAMPLES_PER_CYCLE", "REFERENCE_SPEED_M_PER_CYCLE", "reach_warning", "FAILURES",
           "failure_codes", "sample_initial_conditions", "decided_sample", "held_after",
           "episode_metrics", "Experiment", "flat_simulator", "EpisodeBatch", "episode_batch",
           "summarize", "gait_batch"]

SAMPLES_PER_CYCLE = 20


# Flat-ground speed of the reference gait at G = 0, m/cycle: 0.269 body lengths per cycle x
# 1.31 m (sweeps/flat_G_ci.toml, CPU MuJoCo, 2 ICs x 2 cycles), measured on the profile now
# named calibrated_v1 (the identified default runs 0.26 m/cycle: docs/calibration.md);
# `reach_warning` tells by it a horizon too short to reach the row.
REFERENCE_SPEED_M_PER_CYCLE = 0.35


def reach_warning(n_cycles: int, distance_m: float, flag: str) -> str | None:
  """A warning where `n_cycles` cannot carry the centre of geometry over `distance_m` (the
  nearest start from the row line) at REFERENCE_SPEED_M_PER_CYCLE once the first cycle has
  settled, naming the setting `flag`; None where they can."""
  needed = math.ceil(1 + distance_m / REFERENCE_SPEED_M_PER_CYCLE)
  if n_cycles >= needed:
    return None
  return (f"warning: {n_cycles} cycles cannot reach a row {distance_m:g} m away or more: at "
          f"the reference gait's flat-ground speed ({REFERENCE_SPEED_M_PER_CYCLE:g} m/cycle, "
          f"after a settling cycle) the body needs at least {needed}; set {flag} {needed} or "
          "more")


# Why an episode did not traverse (the dataset's `failure`; CF flag_values/flag_meanings):
# the first that applies, in this order (module docstring, "Failure modes").
FAILURES = {0: "traversed", 1: "unstable", 2: "wedged", 3: "reoriented_jam", 4: "stalled",
            5: "slid_along_row", 6: "not_crossed"}


def failure_codes(m: EpisodeMetrics,
                  reorient_jam_deg: float = ExperimentConfig.reorient_jam_deg) -> np.ndarray:
  """Per-episode FAILURES code (int8) of host metrics of a post-row batch; a jam whose
  |heading_change_deg| is `reorient_jam_deg` (deg, `ExperimentConfig`) or more is a
  reoriented one."""
  success, unstable, jammed = (np.asarray(x, bool) for x in (m.success, m.unstable, m.jammed))
  turned = np.abs(np.asarray(m.heading_change_deg)) >= reorient_jam_deg
  wedged = jammed & (np.asarray(m.posts_touched) >= 2) & ~turned
  slid = np.asarray(m.slide_along_row_spacings) > 1.0
  return np.select([success, unstable, wedged, jammed & turned, jammed, slid],
                   [0, 1, 2, 3, 4, 5], 6).astype(np.int8)


def sample_initial_conditions(seed: int, n: int, spacing, n_posts: int, travel_offset=0.0, *,
                              ranges: InitialConditionRanges = InitialConditionRanges()):
  """Reproducible initial conditions for a post row (or flat ground if n_posts = 0).

  `spacing` (m) and `travel_offset` (rad, travel direction minus heading) are
  scalars or (n,) arrays. Returns (InitialCondition, phase0 (n,), dict of the
  sampled values).
  """
  check_int_range("n", n, 1, 10**8)
  check_int_range("n_posts", n_posts, 0, 1000)
  check_instance("ranges", ranges, InitialConditionRanges)
  spacing = np.broadcast_to(np.asarray(spacing, dtype=float), (n,))
  allowed = SCENE_PARAMETERS["spacing"]
  if not allowed.contains(spacing).all():
    raise ValueError(f"spacing must be finite and in {allowed.range_text()}, got "
                     f"{spacing[~allowed.contains(spacing)][0]}")
  offset = check_array("travel_offset", np.reshape(travel_offset, -1), (None,),
                       "travel direction minus heading, rad")
  if offset.size not in (1, n):
    raise ValueError(f"travel_offset must be a scalar or one per episode ({n},), got "
                     f"{offset.size} values")
  rng = np.random.default_rng(seed)
  draw = {name: rng.uniform(*getattr(ranges, name), n)
          for name in ("distance", "attack_angle_deg", "lattice_offset", "phase")}
  heading = math.pi / 2 - offset + np.radians(draw["attack_angle_deg"])
  centre = np.stack([np.zeros(n), -draw["distance"]], axis=1)
  posts = np.stack([row_of_posts(s, n_posts, offset=u * s)
                    for s, u in zip(spacing, draw["lattice_offset"])]) if n_posts else (
                        np.zeros((n, 0, 2)))
  dtype = real_dtype()
  ic = InitialCondition(centre_xy=jnp.asarray(centre, dtype), heading=jnp.asarray(heading, dtype),
                        post_xy=jnp.asarray(posts, dtype))
  return ic, jnp.asarray(draw["phase"], dtype), dict(draw, spacing=spacing)


def _first(flags):
  """Index of the first True of flags (S,), or S."""
  return jnp.where(jnp.any(flags), jnp.argmax(flags), flags.shape[0])


def _beyond_row(markers):
  """(S,) bool: every marker past the row line y = 0."""
  return jnp.all(markers[..., 1] > 0.0, axis=-1)


def _contact_reach(robot: RobotParams, cfg: ExperimentConfig) -> float:
  """Largest distance from a post's centre to the body's centre line that counts as in
  contact, m: module radius + post radius + `contact_margin`."""
  return robot.module_radius + robot.post_diameter / 2 + cfg.contact_margin


def _touching(markers, ic: InitialCondition, robot: RobotParams, cfg: ExperimentConfig):
  """(S,) bool: some post within contact distance (`_contact_reach`) of the body's centre
  line (posts)."""
  if cfg.terrain != "posts":
    return jnp.zeros(markers.shape[0], bool)
  return metrics.posts_in_contact(markers, ic.post_xy, _contact_reach(robot, cfg)) > 0


def decided_sample(traj: Trajectory, ic: InitialCondition, sim: Simulator,
                   cfg: ExperimentConfig) -> jax.Array:
  """The sample at which one episode's outcome is decided (module docstring, "Decided
  episodes"), int32; S (the sample count) if it is not. Causal: the answer, where it is
  below a sample s, depends on samples up to s only, so it can be asked of a trajectory
  recorded up to s (later samples zero)."""
  spc, markers = SAMPLES_PER_CYCLE, traj.markers
  n_samples = markers.shape[0]
  blown = jnp.cumsum(~jnp.all(jnp.isfinite(markers), axis=(-2, -1))) > 0
  decided = _first(traj.unstable | (traj.max_speed > cfg.unstable_speed) | blown)
  if cfg.terrain == "posts":
    first_cross = _first(_beyond_row(markers))
    touching = _touching(markers, ic, sim.robot, cfg)
    jam = metrics.jam_cycles(metrics.per_cycle_displacement(markers, spc), touching, spc,
                             first_cross, cfg.jam_progress)
    cycle_end = metrics.cycle_ends(n_samples, spc)
    decided = jnp.minimum(decided, jnp.minimum(
        jnp.where(first_cross < n_samples, first_cross + spc - 1, n_samples),
        jnp.where(jnp.any(jam), cycle_end[jnp.argmax(jam)], n_samples)))
  return jnp.minimum(decided, n_samples).astype(jnp.int32)


def held_after(traj: Trajectory, sample) -> Trajectory:
  """`traj` with every recorded value after `sample` replaced by its value there (times
  kept; qpos dropped)."""
  idx = jnp.minimum(jnp.arange(traj.time.shape[0]), sample)
  hold = lambda x: jnp.take(x, idx, axis=0)  # noqa: E731
  return traj._replace(markers=hold(traj.markers), joint_angles=hold(traj.joint_angles),
                       tensions=hold(traj.tensions), cable_work_abs=hold(traj.cable_work_abs),
                       cable_work_signed=hold(traj.cable_work_signed),
                       max_speed=hold(traj.max_speed), unstable=hold(traj.unstable), qpos=None)


def episode_metrics(traj: Trajectory, ic: InitialCondition, gait: GaitParams, sim: Simulator,
                    cfg: ExperimentConfig, *, physical: PhysicalParams,
                    template: jax.Array | None = None) -> EpisodeMetrics:
  """Metrics of one episode with its physical values (pure jax; vmap for batches);
  `template`: the gait's `Simulator.template` (computed here if not given). They read the
  trajectory up to its `decided_sample`."""
  decided = decided_sample(traj, ic, sim, cfg)
  traj = held_after(traj, decided)
  spc = SAMPLES_PER_CYCLE
  robot = sim.robot
  period = 1.0 / gait.omega
  markers, time = traj.markers, traj.time
  n_samples = markers.shape[0]
  idx = jnp.arange(n_samples)
  unstable = (traj.unstable[-1] | (traj.max_speed[-1] > cfg.unstable_speed)
              | ~jnp.all(jnp.isfinite(markers)))
  touching = _touching(markers, ic, robot, cfg) & (idx <= decided)
  first_touch = _first(touching)

  # Steady window: end of cycle 1 .. first contact (or the end). Shorter than one cycle
  # (a post touched during cycle 2), speed and c_mt would measure a fraction of the
  # gait's within-cycle wobble, so they are NaN (left out of the cell means).
  start = spc - 1
  stop = jnp.maximum(jnp.minimum(first_touch, decided + 1) - 1, start + 1)
  whole_cycle = stop - start >= spc
  speed, distance, _ = metrics.window_speed(time, markers, start, stop, period)
  speed = jnp.where(whole_cycle, speed, jnp.nan)
  work = traj.cable_work_abs if cfg.work == "absolute" else traj.cable_work_signed
  cot = jnp.where(whole_cycle, metrics.cost_of_transport(
      work[stop] - work[start], physical.total_mass(robot), distance), jnp.nan)
  in_window = (idx >= start) & (idx <= stop)
  wavelength = metrics.wavelength(markers, in_window)
  wavelength_per_wave = metrics.wavelength_per_wave(markers, in_window, gait.xi_h)

  # Ground contact against the template's pattern.
  contact = metrics.ground_clearance(markers, robot.pitch, robot.capsule_half_length,
                                     robot.module_radius) <= cfg.ground_margin
  table = sim.template(gait) if template is None else template
  template = jax.vmap(lambda t: gait_lib.template_contact_at(table, t, gait))(time)
  weight = in_window[:, None] / jnp.sum(in_window)
  contact_fraction = jnp.sum(weight * contact, axis=0)
  template_fraction = jnp.sum(weight * template, axis=0)
  pattern_error = jnp.mean(jnp.sum(weight * (contact != template), axis=0))
  patches = jnp.sum(in_window * metrics.contact_patches(contact)) / jnp.sum(in_window)
  slip = metrics.slip_speed(time, markers, contact, in_window)

  # Crossing, jamming, reorientation; what tells the failure modes apart.
  progress = jnp.where(metrics.cycle_ends(n_samples, spc) <= decided,
                       metrics.per_cycle_displacement(markers, spc), jnp.nan)  # cycles 2..n
  if cfg.terrain == "posts":
    beyond = _beyond_row(markers)
    crossed = jnp.any(beyond)
    first_cross = _first(beyond)
    cycles = jnp.where(crossed, time[jnp.minimum(first_cross, n_samples - 1)] / period, jnp.nan)
    jammed = metrics.jammed(progress, touching, spc, first_cross, cfg.jam_progress)
    before = (idx >= spc // 2) & (idx < spc)
    after = (idx >= first_cross) & (idx < first_cross + spc)
    reorient = jnp.where(crossed, jnp.degrees(metrics.heading_change(markers, before, after)),
                         jnp.nan)
    success = crossed & ~jammed & ~unstable
    last = jnp.minimum(decided, n_samples - 1)  # the decided sample, or the last one
    decided_cycle = (idx > last - spc) & (idx <= last)
    heading_change = jnp.degrees(metrics.heading_change(markers, before, decided_cycle))
    # up to the decided sample: the trajectory holds that sample's values after it
    posts_touched = jnp.max(metrics.posts_in_contact(markers, ic.post_xy,
                                                     _contact_reach(robot, cfg)))
    slide = (metrics.slide_along_row(markers, touching, last)
             / metrics.post_spacing(ic.post_xy))
    commanded = jax.vmap(lambda t: gait_lib.commanded_angles(t, gait, robot,
                                                             sim.sim.phase_reference))(time)
    joints = robot.plane_joint_ids(HORIZONTAL)
    deflection = jnp.degrees(metrics.joint_deflection(traj.joint_angles[:, joints],
                                                      commanded[:, joints], touching))
  else:
    crossed = jammed = success = jnp.zeros((), bool)
    cycles = reorient = heading_change = deflection = jnp.full((), jnp.nan)
    posts_touched = jnp.zeros((), jnp.int32)
    slide = jnp.zeros(())
  return EpisodeMetrics(speed_m_per_cycle=speed, speed_bl_per_cycle=speed / robot.body_length,
                        cost_of_transport=cot, wavelength_m=wavelength, crossed=crossed,
                        jammed=jammed, success=success, cycles_to_traverse=cycles,
                        reorientation_deg=reorient, unstable=unstable,
                        per_cycle_displacement_m=progress,
                        ground_contact_fraction=contact_fraction,
                        template_contact_fraction=template_fraction,
                        contact_pattern_error=pattern_error, contact_patches=patches,
                        slip_speed_m_per_s=slip,
                        decided_cycles=jnp.minimum(decided + 1, n_samples) / spc,
                        wavelength_per_wave_m=wavelength_per_wave,
                        heading_change_deg=heading_change, posts_touched=posts_touched,
                        slide_along_row_spacings=slide, joint_deflection_deg=deflection)


class Experiment:
  """One scene and experiment configuration; runs batches on either backend.

  MJX: rollout and metrics are one jitted function per batch shape. CPU
  MuJoCo: the rollout runs in C, the same jitted metrics run on its output.
  """

  config_type = ExperimentConfig  # what `cfg` is
  metrics_type = EpisodeMetrics  # what `episode_reduce` returns; `run` gives it as numpy
  metric_rows = EPISODE_METRICS  # `schema`'s rows of metrics_type, in its field order
  # The values `sample_cell` draws per episode (a sweep dataset's ic_* variables).
  draws = ("distance", "attack_angle_deg", "lattice_offset", "phase")
  # What `crosscheck` pairs between backends: a speed (compared relative to the pair's mean),
  # then two quantities compared where both sides succeeded.
  paired = ("speed_m_per_cycle", "cycles_to_traverse", "reorientation_deg")
  summary_dims: dict[str, tuple[str, ...]] = {}  # `summarize` keys of a vector: its dims

  def __init__(self, sim: Simulator, cfg: ExperimentConfig):
    check_instance("sim", sim, Simulator, "e.g. mjx_sidewind.Simulator(terrain='posts')")
    check_instance("cfg", cfg, self.config_type)
    if cfg.terrain != sim.terrain:
      raise ValueError(f"experiment terrain {cfg.terrain!r} does not match the simulator's "
                       f"{sim.terrain!r}")
    self.sim, self.cfg = sim, cfg

  def travel_offset(self, gait: GaitParams, physical: PhysicalParams | None = None,
                    n_episodes: int = 4, cycles: int = 3) -> float:
    """Travel direction minus heading on flat ground for this (host) gait and host physical
    values (default: the simulator's), rad.

    CPU MuJoCo, `n_episodes` starting phases, measured after the first cycle; computed
    once per process for each gait, physical values and numerics.
    """
    physical = self.sim.physical if physical is None else physical
    return _travel_offset(self.sim.robot, self.sim.sim, self.sim.physical,
                          gait=tuple(float(x) for x in gait),
                          physical=tuple(float(x) for x in physical), n_episodes=n_episodes,
                          cycles=cycles, sample_every=self.horizon(gait)[1])

  def travel_offsets(self, points: list[tuple[GaitParams, PhysicalParams]], backend: str,
                     n_episodes: int = 4, cycles: int = 3) -> list[float]:
    """`travel_offset` of each (host gait, host physical values) of `points`, rad: all of
    them in one flat-ground batch on `backend` (a sweep's cells on its device, where one
    CPU MuJoCo calibration per cell would take longer than the sweep)."""
    if backend == backends.HOST:
      return [self.travel_offset(g, p, n_episodes, cycles) for g, p in points]
    return list(_travel_offsets(self.sim.robot, self.sim.sim, self.sim.physical, points,
                                n_episodes=n_episodes, cycles=cycles,
                                sample_every=self.horizon(points[0][0])[1], backend=backend))

  def horizon(self, gait: GaitParams) -> tuple[int, int]:
    """(n_samples, sample_every) for cfg.n_cycles at the gait's (host) frequency."""
    sample_every = max(1, self.sim.steps_per_cycle(gait) // SAMPLES_PER_CYCLE)
    return self.cfg.n_cycles * SAMPLES_PER_CYCLE, sample_every

  def episode_reduce(self, traj: Trajectory, gait: GaitParams, ic: InitialCondition,
                     physical: PhysicalParams, template: jax.Array | None = None):
    """One episode's metrics, as `backends.run(..., reduce=...)` reduces a trajectory."""
    return episode_metrics(traj, ic, gait, self.sim, self.cfg, physical=physical,
                           template=template)

  def decided_at(self, traj: Trajectory, gait: GaitParams, ic: InitialCondition,
                 physical: PhysicalParams) -> jax.Array:
    """`decided_sample` of one episode, as `backends.run(..., decided_at=...)` asks it."""
    return decided_sample(traj, ic, self.sim, self.cfg)

  @property
  def aims_travel(self) -> bool:
    """Whether episodes are headed by the gait's flat-ground travel offset, so that they
    travel at their target (the row, a band); on flat ground there is none."""
    return self.cfg.terrain != "flat"

  def sample_cell(self, seed: int, n: int, cell: dict, travel_offset: float,
                  ranges: InitialConditionRanges) -> tuple[InitialCondition, jax.Array, dict]:
    """`n` episodes' start poses (and a post row's posts) of a sweep cell (`cell`: its
    parameter values, the post spacing in m) from `seed`: `sample_initial_conditions`."""
    return sample_initial_conditions(seed, n, cell.get("spacing", 1.0), self.sim.n_posts,
                                     travel_offset, ranges=ranges)

  def cell_terrain(self, seed: int, n: int, values) -> dict[str, np.ndarray]:
    """The terrain arrays (`InitialCondition` fields) of a cell's `n` episodes that
    `sample_cell` leaves out: none here (a post row's posts are in its start poses)."""
    return {}

  def summarize(self, m: EpisodeMetrics) -> dict:
    """Per-cell summary of host metrics (`summarize`)."""
    return summarize(m, self.cfg.terrain, reorient_jam_deg=self.cfg.reorient_jam_deg)

  @property
  def stops_decided(self) -> bool:
    """Whether `run` stops decided episodes: at the post row, where outcomes are decided
    early (on flat ground only an unstable episode is, and stepping in stretches would
    cost more than it saves)."""
    return self.cfg.terrain == "posts"

  def run(self, gaits: GaitParams, ic: InitialCondition, backend: str,
          horizon: tuple[int, int], physical: PhysicalParams | None = None, *,
          stop_decided: bool = True, mesh=None) -> EpisodeMetrics:
    """Per-episode metrics of a batch, numpy arrays. All gaits must share `horizon`;
    `physical`: per-episode values (leading axis), default the simulator's.
    `stop_decided` (where `stops_decided`): decided episodes stop stepping (module
    docstring, "Decided episodes"; their metrics are those of a full run, exactly on
    CPU MuJoCo). `mesh`: device backends, a 1-D mesh to shard the batch over."""
    stop = stop_decided and self.stops_decided
    out = backends.run(self.sim, backend, gaits, ic, *horizon, physical=physical,
                       decided_at=self.decided_at if stop else None,
                       check_every=SAMPLES_PER_CYCLE, reduce=self.episode_reduce, mesh=mesh)
    return self.metrics_type(*(np.asarray(x) for x in out))

  def trajectory_metrics(self, traj: Trajectory, gaits: GaitParams, ic: InitialCondition,
                         physical: PhysicalParams) -> EpisodeMetrics:
    """Per-episode metrics of a batch of host (CPU MuJoCo) trajectories, as `run` computes
    them (`backends.cpu.host_reduce`)."""
    return cpu.host_reduce(self.sim, self.episode_reduce, traj, gaits, ic, physical)


@functools.lru_cache(maxsize=None)
def flat_simulator(robot: RobotParams, sim_cfg, physical: PhysicalParams) -> Simulator:
  """The flat-ground scene of a simulator's robot, numerics and compiled values."""
  return Simulator(robot, sim_cfg, "flat", physical)


@functools.lru_cache(maxsize=None)
def _travel_offset(robot: RobotParams, sim_cfg, compiled: PhysicalParams, *,
                   gait: tuple[float, ...], physical: tuple[float, ...], n_episodes: int,
                   cycles: int, sample_every: int) -> float:
  """`Experiment.travel_offset` of host values (tuples of floats): CPU MuJoCo on the
  flat-ground scene, rad."""
  return float(_travel_offsets(robot, sim_cfg, compiled,
                               [(GaitParams(*gait), PhysicalParams(*physical))],
                               n_episodes=n_episodes, cycles=cycles, sample_every=sample_every,
                               backend=backends.HOST)[0])


def _travel_offsets(robot: RobotParams, sim_cfg, compiled: PhysicalParams, points, *,
                    n_episodes: int, cycles: int, sample_every: int, backend: str) -> np.ndarray:
  """Travel direction minus heading (rad) of each (host gait, host physical values) of
  `points`, `n_episodes` starting phases each, in one flat-ground batch on `backend`: the
  centre of geometry's displacement after the first cycle against the mean heading."""
  phases = np.linspace(0, 2 * math.pi, n_episodes, endpoint=False)
  n = len(points) * n_episodes
  ic, _, _ = sample_initial_conditions(0, n, 1.0, 0)
  gaits = GaitParams(*(np.repeat([float(getattr(g, f)) for g, _ in points], n_episodes)
                       for f in GaitParams._fields))._replace(phase0=np.tile(phases, len(points)))
  gaits = jax.tree.map(lambda x: jnp.asarray(x, real_dtype()), gaits)
  physical = PhysicalParams(*(np.repeat(x, n_episodes)
                              for x in physics.stack([p for _, p in points])))
  traj = backends.run(flat_simulator(robot, sim_cfg, compiled), backend, gaits, ic,
                      cycles * SAMPLES_PER_CYCLE, sample_every, physical=physical)
  markers = np.asarray(traj.markers, np.float64)
  disp, _ = metrics.window_displacement(np.asarray(traj.time, np.float64), markers,
                                        SAMPLES_PER_CYCLE - 1)
  travel = np.arctan2(disp[:, 1], disp[:, 0])
  head = np.asarray(geometry.mean_angle(geometry.heading(markers[:, SAMPLES_PER_CYCLE:])))
  return np.array([float(geometry.mean_angle(jnp.asarray(d)))
                   for d in np.reshape(travel - head, (len(points), n_episodes))])


@dataclasses.dataclass(frozen=True)
class EpisodeBatch:
  """Episodes of one gait from sampled initial conditions (`mjx-sidewind run`, `show`)."""

  simulator: Simulator
  experiment: Experiment
  gait: GaitParams  # host values, one gait
  ic: InitialCondition  # leading episode axis
  phase0: jax.Array  # (n,) each episode's starting gait phase, rad
  horizon: tuple[int, int]  # (n_samples, sample_every)
  travel_offset: float  # rad, travel direction minus heading (0 on flat ground)

  def gaits(self) -> GaitParams:
    """The gait of every episode, each with its starting phase."""
    return gait_batch(self.gait, self.phase0)


def episode_batch(gait: GaitParams, terrain: str, *, n_ic: int, seed: int, n_cycles: int,
                  spacing: float, physical: PhysicalParams, sim_cfg, work: str = "absolute"
                  ) -> EpisodeBatch:
  """`n_ic` episodes of `gait` (host values) on `terrain`, initial conditions drawn with
  `seed` (`sample_initial_conditions`; at a post row of `spacing` m, headed by the gait's
  travel offset), on a simulator compiled with `physical` and `sim_cfg` (`SimConfig`)."""
  simulator = Simulator(RobotParams(), sim_cfg, terrain, physical)
  experiment = Experiment(simulator, ExperimentConfig(terrain=terrain, n_cycles=n_cycles,
                                                      work=work))
  offset = experiment.travel_offset(gait) if terrain == "posts" else 0.0
  ic, phase0, _ = sample_initial_conditions(seed, n_ic, spacing, simulator.n_posts, offset)
  return EpisodeBatch(simulator, experiment, gait, ic, phase0, experiment.horizon(gait), offset)


def summarize(m: EpisodeMetrics, terrain: str, *,
              reorient_jam_deg: float = ExperimentConfig.reorient_jam_deg) -> dict:
  """Per-cell summary of a batch of episodes (plain floats, JSON-ready): means over the
  episodes that count (the stable ones for the metrics `schema` marks `cell_mean`),
  standard deviations from MIN_SPREAD_N of them on (else NaN), the reorientation's as
  circular statistics (`circular_mean_sd`); at the post row, how many episodes ended in each
  of FAILURES (`failure_counts`; `failure_codes` with `reorient_jam_deg`, deg)."""
  stable = ~m.unstable
  n, n_unstable = int(m.unstable.size), int(m.unstable.sum())

  def stats(x, mask):
    x = x[mask & np.isfinite(x)]
    return (float(x.mean()) if x.size else float("nan"),
            float(x.std(ddof=1)) if x.size >= MIN_SPREAD_N else float("nan"))

  out = {"n_episodes": n, "n_unstable": n_unstable}
  for row in EPISODE_METRICS:
    if row.cell_mean:
      out[row.name], out[f"{row.name}_std"] = stats(getattr(m, row.name), stable)
  if terrain == "posts":
    k = int(m.success.sum())
    low, high = wilson_interval(k, n)
    cyc, cyc_sd = stats(m.cycles_to_traverse, m.success)
    rot, rot_sd = circular_mean_sd(m.reorientation_deg[m.success])
    codes = failure_codes(m, reorient_jam_deg)
    out.update({"n_success": k, "n_jammed": int(m.jammed.sum()),
                "traverse_probability": k / n, "traverse_probability_ci": [float(low), float(high)],
                "cycles_to_traverse_mean": cyc, "cycles_to_traverse_std": cyc_sd,
                "reorientation_deg_mean": rot, "reorientation_deg_std": rot_sd,
                "failure_counts": {name: int(np.sum(codes == code))
                                   for code, name in FAILURES.items()}})
  return out


def gait_batch(gait: GaitParams, phase0) -> GaitParams:
  """The same gait for every episode, each with its own starting phase."""
  phase0 = jnp.asarray(phase0, real_dtype())
  return batch_gait(gait, phase0.shape[0])._replace(phase0=phase0)
