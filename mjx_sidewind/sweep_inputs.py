"""A sweep's episodes as inputs: the model it runs, its one gait frequency and horizon, and
every episode's gait, initial condition and physical values.

Episodes are laid out in C order (cell-major, then IC). Their inputs depend only on
(seed, cell index, IC index), never on batching: cell c draws its ICs with seed
SeedSequence([seed, c]) (a terrain band its terrains too, `terrain.episode_seeds`). The
experiment (`experiment_for`: flat ground, the post row or a terrain band) says how a
cell's episodes are drawn and measured. Nothing here reads or writes a results directory;
the one costly step, the travel-direction calibration of the post row and the bands
(`travel_offsets`), runs CPU MuJoCo and is recorded in the manifest so that it runs once
per sweep.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import jax
import numpy as np

from mjx_sidewind import experiments as ex
from mjx_sidewind import physics
from mjx_sidewind.backends import HOST
from mjx_sidewind import terrain_experiment as te
from mjx_sidewind.gait import trackable_frequency
from mjx_sidewind.params import (FREQUENCY_MAX_HZ, REEL_SPEED_MARGIN, SWEPT_GAIT, GaitParams,
                                  RobotParams, gait_from_values, validate_gait)
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.rollout import Simulator, real_dtype, step_progress
from mjx_sidewind.sweep_file import OMEGA_KEY, SCENES, Sweep
from mjx_sidewind.terrain_params import TerrainParams
from mjx_sidewind.validate import check_range
from mjx_sidewind.types import ExperimentConfig, InitialCondition

__all__ = ["TRAVEL_EPISODES", "TRAVEL_CYCLES", "TERRAIN_CACHE_CELLS", "SweepPlan", "plan_sweep",
           "experiment_for", "derived_omega", "travel_steps", "travel_offsets", "cell_seed",
           "EpisodeInputs", "episode_inputs", "cell_terrain"]

# The travel-direction calibration per gait: episodes and cycles (`Experiment.travel_offset`).
TRAVEL_EPISODES, TRAVEL_CYCLES = 4, 3
# Cells whose terrains `EpisodeInputs.take` keeps generated: a batch runs through the cells
# in order, so the last two hold the one it ends in and the next.
TERRAIN_CACHE_CELLS = 2


@dataclasses.dataclass(frozen=True)
class SweepPlan:
  """What a sweep runs, built from its file alone (no results directory, no simulation)."""

  sweep: Sweep
  simulator: Simulator
  experiment: ex.Experiment
  cells: tuple[dict, ...]  # each cell's parameter values (`Sweep.cells`)
  physical: PhysicalParams  # per cell (leading cell axis), float64
  omega: float  # Hz, every episode's gait frequency
  horizon: tuple[int, int]  # (n_samples, sample_every), every episode's

  @property
  def n_episodes(self) -> int:
    return len(self.cells) * self.sweep.n_ic

  @property
  def steps_per_episode(self) -> int:
    return self.horizon[0] * self.horizon[1]

  def gaits(self) -> list[GaitParams]:
    """Each cell's (host) gait at the sweep's frequency."""
    return [gait_from_values(cell, self.omega) for cell in self.cells]


def plan_sweep(sweep: Sweep) -> SweepPlan:
  """The sweep's simulator (compiled at its profile's values), experiment, cells, gait
  frequency (the file's `omega`, else `derived_omega`) and horizon."""
  simulator = Simulator(RobotParams(), sweep.sim_config(), sweep.terrain,
                        physics.profile(sweep.profile))
  experiment = experiment_for(simulator, sweep)
  cells = tuple(sweep.cells())
  every_cell = gait_from_values({k: sweep.values(k) for k in SWEPT_GAIT}, 1.0)
  validate_gait(every_cell)  # amplitudes first: the frequency divides by them
  omega = sweep.omega or derived_omega(sweep, simulator.physical, cells, every_cell)
  return SweepPlan(sweep, simulator, experiment, cells, sweep.physical(), omega,
                   experiment.horizon(gait_from_values(cells[0], omega)))


def experiment_for(simulator: Simulator, sweep: Sweep) -> ex.Experiment:
  """The sweep's experiment on `simulator`: flat ground or the post row
  (`experiments.Experiment`), else a terrain band (`terrain_experiment.TerrainExperiment`)."""
  if sweep.terrain in SCENES:
    return ex.Experiment(simulator, ExperimentConfig(terrain=sweep.terrain,
                                                     n_cycles=sweep.n_cycles, work=sweep.work))
  return te.TerrainExperiment(simulator, te.TerrainExperimentConfig(family=sweep.terrain,
                                                                    n_cycles=sweep.n_cycles))


def derived_omega(sweep: Sweep, physical: PhysicalParams, cells, every_cell: GaitParams
                  ) -> float:
  """The smallest trackable frequency over the cells' gaits at `physical`'s anchors and reel
  speed, Hz, checked against its range: that of the cell with the largest amplitude (the
  frequency falls with the larger of A_H and A_V, `gait.max_cable_rate_per_hz`)."""
  widest = int(np.argmax(np.maximum(every_cell.amp_h, every_cell.amp_v)))
  try:
    omega = trackable_frequency(physical, gait_from_values(cells[widest], 1.0), REEL_SPEED_MARGIN)
  except ValueError as err:
    raise ValueError(f"{sweep.source}: {err} as fixed.{OMEGA_KEY}") from None
  return check_range(f"{sweep.source}: the gait frequency derived from the amplitudes "
                     f"and the reel speed (set fixed.{OMEGA_KEY} to choose one), Hz", omega,
                     0.0, FREQUENCY_MAX_HZ, low_inclusive=False)


def _travel_points(plan: SweepPlan) -> list[tuple[GaitParams, PhysicalParams]]:
  """Each cell's (host gait, host physical values): its travel offset's inputs."""
  return [(g, PhysicalParams(*(float(x[c]) for x in plan.physical)))
          for c, g in enumerate(plan.gaits())]


def travel_steps(plan: SweepPlan) -> int:
  """Environment-steps of the travel-direction calibration (`travel_offsets`): 0 on flat
  ground, else TRAVEL_EPISODES x TRAVEL_CYCLES cycles per distinct gait."""
  if not plan.experiment.aims_travel:
    return 0
  return (len(set(_travel_points(plan))) * TRAVEL_EPISODES * TRAVEL_CYCLES
          * ex.SAMPLES_PER_CYCLE * plan.horizon[1])


def travel_offsets(plan: SweepPlan, quiet: bool = False, backend: str = HOST) -> list[float]:
  """Per cell: travel direction minus heading (rad), so that episodes head at the row or
  the band; measured once per distinct (gait, physical values) of the cells, on CPU MuJoCo
  or, for a sweep on a device backend, all of them in one batch there (`backend`), with a
  progress bar of its steps unless `quiet`. Zero on flat ground."""
  if not plan.experiment.aims_travel:
    return [0.0] * len(plan.cells)
  points = _travel_points(plan)
  distinct = list(dict.fromkeys(points))
  where = "CPU MuJoCo" if backend == HOST else backend
  with step_progress(f"travel direction of {len(distinct)} gaits ({where})",
                     travel_steps(plan), disable=quiet):
    offsets = dict(zip(distinct, plan.experiment.travel_offsets(
        distinct, backend, TRAVEL_EPISODES, TRAVEL_CYCLES)))
  return [offsets[p] for p in points]


def cell_seed(seed: int, cell: int) -> int:
  """The seed of cell `cell`'s initial conditions."""
  return int(np.random.SeedSequence([seed, cell]).generate_state(1)[0])


@dataclasses.dataclass(frozen=True)
class EpisodeInputs:
  """Every episode's inputs (host arrays, leading episode axis, cell-major), but a terrain
  band's terrains, which `take` generates per cell as it needs them (a sweep of rough
  ground would otherwise hold a height field per episode)."""

  gait: GaitParams  # JAX's default float
  ic: InitialCondition  # a band's without its terrain arrays (`Experiment.cell_terrain`)
  physical: PhysicalParams  # float64: CPU MuJoCo's per-episode models take them exactly
  draws: dict[str, np.ndarray]  # the sampled IC values (`Experiment.draws`), (cells, n_ic)
  cell_terrain: Callable[[int], dict[str, np.ndarray]]  # cell -> its episodes' terrain
  n_ic: int

  def take(self, episodes: np.ndarray) -> tuple[GaitParams, InitialCondition, PhysicalParams]:
    """The inputs of the given episode indices (host arrays), terrains filled in."""
    pick = lambda a: a[episodes]  # noqa: E731
    gait, ic, physical = (jax.tree.map(pick, x) for x in (self.gait, self.ic, self.physical))
    cells, rows = np.divmod(np.asarray(episodes), self.n_ic)
    land = {}
    for c in np.unique(cells):
      here = cells == c
      for name, x in self.cell_terrain(int(c)).items():
        land.setdefault(name, np.empty((len(cells), *x.shape[1:]), x.dtype))[here] = x[rows[here]]
    return gait, ic._replace(**land), physical


def episode_inputs(plan: SweepPlan, travel: list[float]) -> EpisodeInputs:
  """Every episode's gait, IC and physical values, the ICs drawn per cell (`cell_seed`,
  `Experiment.sample_cell`) and headed by the cell's travel offset (`travel_offsets`, rad);
  a band's terrains from the same seed (`Experiment.cell_terrain`)."""
  sweep, n, experiment = plan.sweep, plan.sweep.n_ic, plan.experiment
  ics, phases, draws = [], [], []
  for c, cell in enumerate(plan.cells):
    ic, phase0, draw = experiment.sample_cell(cell_seed(sweep.seed, c), n, cell, travel[c],
                                              sweep.ranges)
    ics.append(ic), phases.append(phase0), draws.append(draw)
  ic = InitialCondition(*(None if getattr(ics[0], f) is None  # heights: terrain only
                          else np.concatenate([np.asarray(getattr(ic, f)) for ic in ics])
                          for f in InitialCondition._fields))
  gaits = plan.gaits()
  fields = {f: np.repeat(np.array([getattr(g, f) for g in gaits], real_dtype()), n)
            for f in GaitParams._fields[:-1]}
  gait = GaitParams(**fields, phase0=np.concatenate([np.asarray(p) for p in phases]))
  return EpisodeInputs(gait, ic, PhysicalParams(*(np.repeat(x, n) for x in plan.physical)),
                       {k: np.stack([d[k] for d in draws]) for k in experiment.draws},
                       functools.lru_cache(maxsize=TERRAIN_CACHE_CELLS)(
                           functools.partial(cell_terrain, plan)), n)


def cell_terrain(plan: SweepPlan, c: int) -> dict[str, np.ndarray]:
  """The terrain arrays of cell c's episodes, from the cell's seed (`cell_seed`) and its
  terrain values (`Experiment.cell_terrain`: none on flat ground and at the post row; the
  values the cell does not hold, a family's unused ones, at `TerrainParams`' defaults)."""
  values = TerrainParams(**{k: v for k, v in plan.cells[c].items()
                            if k in TerrainParams._fields})
  return plan.experiment.cell_terrain(cell_seed(plan.sweep.seed, c), plan.sweep.n_ic, values)
