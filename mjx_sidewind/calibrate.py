"""`mjx-sidewind calibrate`: the unknown physical parameters identified from the source's
flat-ground measurements (model §7).

Data (the source robot on flat hard ground, mu ~ 0.7, reference gait, 3 trials of 2
cycles per G; `TARGETS`): speed 0.476 / 0.400 / 0.351 m/cycle at G = 0 / 1 / 1.5; the
mechanical cost of transport falls from G = 0 to a minimum at G = 1 and rises beyond
(G = 0 to 1.5 in steps of 0.25, the source's flat sweep); the body's wavelength 0.79 /
0.91 / 1.04 m at (A_H, xi_H) = (82.5 deg, 1.1), (75 deg, 1.0), (67.5 deg, 0.9), G = 0, as
the projected length per commanded wave (`WAVELENGTH_METRIC`; docs/body_shape.md says
why; the per-fitted-wave value is reported beside it). The source gives no spread;
`TARGETS` states the error assumed for each. Post-row and wavelength traverse outcomes
are never used here: they are the calibrated model's predictions.

Unknowns (`UNKNOWNS`): each with the range its hardware allows and the reason for each
bound. Values the source or a datasheet gives (friction 0.7, l0, reel speed, the
template, the non-elastic line) stay fixed; the servo's stiffness and tension limit
range over what its control table and supply allow, never below the maker's defaults.

Method:
  1. A scrambled Sobol design over the unknowns (scipy.stats.qmc), every point run
     at every condition (`CONDITIONS`: 7 values of G at the reference gait and the two
     other waves at G = 0) from the same initial conditions (common random numbers),
     all in one batch per chunk of points on the device. Each point's misfit is the
     sum of squared residuals (`residuals`), each residual a model-minus-source
     difference over the assumed error; the cost-of-transport shape enters as
     one-sided residuals (a rise where the source falls); an unstable episode is a
     misfit (the unstable fraction over 5 % is one unit), never missing data.
  2. Local refinement from the best design point by batched, bounded Levenberg-
     Marquardt least squares (`refine`): per iteration one batch of n finite-difference
     points (`mujoco.minimize.jacobian_fd` on the vectorized residual) and one batch of
     the damped steps of a whole damping ladder. The difference step is large
     (`CalibrationConfig.fd_step` of each range): contact dynamics make the residuals
     piecewise smooth at best, and a small step measures their chaos, not their slope.
  3. Uncertainty two ways: every evaluated parameter set whose misfit is within the
     data's error of the best (chi-squared of the number of unknowns at 68 %) gives
     each parameter's plausible interval; the last Jacobian gives a linearized standard
     error with the residuals' assumed errors (no rescaling by the misfit). A parameter
     is pinned down when that error is under a quarter of its range and the plausible
     interval under half of it.

`mujoco.sysid` (MuJoCo 4's identification toolbox) was read and not used: its
residuals are time series of sensor signals from models it rebuilds through MjSpec
modifiers per parameter set, one rollout at a time; here the residual is of summary
metrics of thousands of batched episodes whose parameters are traced values, and its
optimizer is `mujoco.minimize.least_squares`, which tries damped steps one at a time
(`refine` says why that does not fit a batched simulator; its Jacobian helper is used).
Its extra (`mujoco[sysid]`) would add plotly, imageio and ffmpeg for a report drawn
here with matplotlib.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import sys
import time
import warnings
from typing import NamedTuple

import jax
import numpy as np
from scipy import stats
from scipy.stats import qmc

from mjx_sidewind import backends
from mjx_sidewind import experiments as ex
from mjx_sidewind import physics
from mjx_sidewind.files import (differences, json_checksum, no_data, save_figure, to_json,
                                write_text)
from mjx_sidewind.gait import trackable_frequency
from mjx_sidewind.params import (REEL_SPEED_MARGIN, GaitParams, RobotParams, SimConfig,
                                  gait_from_values)
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.rollout import Simulator, flat_initial_conditions
from mjx_sidewind.validate import check_choice, check_int_range, check_range
from mjx_sidewind.types import ExperimentConfig

__all__ = ["Unknown", "UNKNOWNS", "TIED", "Condition", "REFERENCE_G", "WAVES", "CONDITIONS",
           "Target", "SPEED_SIGMA", "WAVELENGTH_SIGMA", "COT_RATIO_SIGMA", "REFERENCE",
           "WAVELENGTH_METRIC", "TARGETS", "SUMMARIES", "UNSTABLE_TOLERANCE", "MISSING_RESIDUAL",
           "CalibrationConfig", "QUICK", "Calibration", "CHECKPOINT_FORMAT", "checkpoint_key",
           "read_checkpoint", "write_checkpoint", "DAMPING_LADDER", "refine", "model_values",
           "residuals", "calibrate", "plot", "as_profile", "print_summary", "to_json"]


class Unknown(NamedTuple):
  """A parameter to identify: its plausible range and why."""

  name: str  # a field of PhysicalParams
  low: float
  high: float
  reason: str


UNKNOWNS = (
    Unknown("yaw_limit_deg", 25.0, 83.0,
            "the bend at which two modules' ends meet: a property of CAD the source does not "
            "give (two plain 100 mm cylinders 75 mm wide on a 109 mm pitch meet at about 14 "
            "deg, so the ends are shaped). Upper: the uncalibrated stop, above every command "
            "(82.5 deg). The pitch joints are the same hinge turned 90 deg (their limit is "
            "tied to it), and the source's vertical wave of 25 deg lifts segments off the "
            "ground: lower 25 deg"),
    Unknown("stop_timeconst", 0.006, 0.010,
            "stiffness of the stop of printed end faces (MuJoCo solref time constant, s): "
            "lower 6 ms, the stiffest that sweeps' largest offered step (3 ms) resolves (2 "
            "dt); upper 10 ms, where a cable pulling at its stall tension already presses a "
            "joint 16 deg past a 40 deg limit (3 deg at 4 ms; docs/body_shape.md): a softer "
            "stop no longer stops"),
    Unknown("joint_friction", 0.0, 0.2,
            "dry friction of a passive printed hinge, N m: up to 10 % of the 2.2 N m that a "
            "stalled outside cable (295 N x 7.6 mm) exerts at 75 deg"),
    Unknown("joint_stiffness", 0.0, 0.3,
            "bending stiffness of the mesh skin over a hinge, N m/rad: up to 0.4 N m at 75 "
            "deg, 18 % of the stalled cable's torque"),
    Unknown("anchor_angle_deg", 41.25, 48.75,
            "model §3's bounds: the inside cable keeps a length and the outside one a moment "
            "arm at the largest command, 82.5 deg"),
    Unknown("cable_stiffness", physics.UNCALIBRATED_CABLE_STIFFNESS,
            1.5 * physics.UNCALIBRATED_CABLE_STIFFNESS,
            "axial stiffness of a cable, N/m: the servo's position loop over the 4.75 mm "
            "pulley, the line being non-elastic (source). Lower: the XL430's default Position "
            "P Gain (640; full PWM at 177 ticks: 228.5 kN/m); the source reports no change "
            "of gains, and a lower gain makes the G = 0 body softer than the servo is out "
            "of the box. Upper: 1.5x that gain (960 of the control table's 0-16383), the "
            "stiffest loop the 2 ms step integrated as an explicit spring, the cable before "
            "the servo-spool one (which resolves up to 3x: physics.PARAMETERS)"),
    Unknown("max_tension", 0.9 * physics.STALL_TENSION_N, physics.STALL_TENSION_N,
            "tension limit, N: the stall torque at the default PWM limit (885, full PWM) "
            "over the pulley radius, 1.4 N m / 4.75 mm at 11.1 V (datasheet); lower: 10 % "
            "less where the supply sags by 1 V along the power chain of 12 servos (stall "
            "torque ~ voltage)"),
    Unknown("module_mass", 0.15, 0.23,
            "kg: servo 98.2 g (datasheet) + a PLA case of 1-2.5 mm wall (40-100 g) + "
            "hardware and skin (10-35 g); the uncalibrated estimate is 178.5 g"),
)
# Parameters tied to an unknown: the pitch hinge is the yaw hinge turned 90 deg.
TIED = {"pitch_limit_deg": "yaw_limit_deg"}


class Condition(NamedTuple):
  """One gait of the calibration set (flat ground)."""

  name: str
  amp_h_deg: float
  xi_h: float
  G: float


REFERENCE_G = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5)  # the source's flat sweep
WAVES = ((82.5, 1.1), (67.5, 0.9))  # with the reference (75, 1.0): model §5.3's three
CONDITIONS = tuple(Condition(f"ref_G{G:g}", 75.0, 1.0, G) for G in REFERENCE_G) + tuple(
    Condition(f"wave_{a:g}_{x:g}", a, x, 0.0) for a, x in WAVES)


class Target(NamedTuple):
  """A measurement of the source and the error assumed for it."""

  name: str
  kind: str  # "speed" (m/cycle), "wavelength" (m) or "cot_above" (log ratio, one-sided)
  conditions: tuple[str, ...]  # one condition, or the pair (G, G = 1) of a c_mt ratio
  source: float
  sigma: float
  note: str


# Assumed errors. Speed: 0.05 m/cycle, about 10 % of 0.476, for 3 trials of 2 cycles with
# no spread given (a trial's speed varies with its start; 10 % is a typical trial-to-trial
# spread of a sidewinding robot). Wavelength: 0.05 m, about 5 % (a fit of the body's shape
# from 13 markers). c_mt ratio: 10 % (one-sided: only a c_mt below the one at G = 1 is a
# misfit, since the source's curve has its minimum there).
SPEED_SIGMA, WAVELENGTH_SIGMA, COT_RATIO_SIGMA = 0.05, 0.05, 0.10
REFERENCE = "ref_G1"  # the source's c_mt minimum
# The wavelength is the body's projected length per commanded wave (metrics.
# wavelength_per_wave): the source's three values times their xi_H are 0.87 / 0.91 / 0.94 m,
# one projected body length over the commanded waves (docs/body_shape.md, which reports the
# per-fitted-wave one beside it).
WAVELENGTH_METRIC = "wavelength_per_wave_m"
TARGETS = (
    Target("speed at G = 0", "speed", ("ref_G0",), 0.476, SPEED_SIGMA, "m/cycle"),
    Target("speed at G = 1", "speed", ("ref_G1",), 0.400, SPEED_SIGMA, "m/cycle"),
    Target("speed at G = 1.5", "speed", ("ref_G1.5",), 0.351, SPEED_SIGMA, "m/cycle"),
) + tuple(
    Target(f"c_mt at G = {G:g} above its minimum at G = 1", "cot_above",
           (f"ref_G{G:g}", REFERENCE), 0.0, COT_RATIO_SIGMA,
           f"log c_mt({G:g}) / c_mt(1) >= 0") for G in REFERENCE_G if G != 1.0
) + (
    Target("wavelength at (82.5 deg, 1.1)", "wavelength", ("wave_82.5_1.1",), 0.79,
           WAVELENGTH_SIGMA, "m per commanded wave, G = 0"),
    Target("wavelength at (75 deg, 1.0)", "wavelength", ("ref_G0",), 0.91, WAVELENGTH_SIGMA,
           "m per commanded wave, G = 0"),
    Target("wavelength at (67.5 deg, 0.9)", "wavelength", ("wave_67.5_0.9",), 1.04,
           WAVELENGTH_SIGMA, "m per commanded wave, G = 0"),
)
# Per-condition summaries of a parameter set: means over stable episodes (the wavelength per
# commanded wave, the one targeted, and per fitted wave), the unstable fraction, and the
# spread over initial conditions (sample standard deviations) of the targeted metrics.
SUMMARIES = ("speed", "cot", "wavelength", "wavelength_fitted", "unstable", "speed_sd",
             "cot_sd", "wavelength_sd")
UNSTABLE_TOLERANCE = 0.05  # unstable fraction of a condition's episodes that counts one unit
MISSING_RESIDUAL = 10.0  # a metric with no stable episode to measure it


@dataclasses.dataclass(frozen=True)
class CalibrationConfig:
  """Sizes and settings of a calibration run."""

  n_design: int = 256  # Sobol points (a power of 2 keeps the sequence balanced)
  n_ic: int = 16  # initial conditions per (parameter set, condition), shared by all
  n_cycles: int = 3  # cycle 1 settles, cycles 2-3 are measured: the source's 2 cycles
  refine_iterations: int = 3  # Levenberg-Marquardt iterations (0: design only)
  fd_step: float = 0.04  # finite-difference step, fraction of each unknown's range
  points_per_batch: int = 64  # parameter sets per device batch
  seed: int = 0
  backend: str = "auto"
  profile: str = "uncalibrated"  # the values of everything that is not identified

  def __post_init__(self):
    check_int_range("n_design", self.n_design, 1, 1 << 16)
    check_int_range("n_ic", self.n_ic, 1, 4096)
    check_int_range("n_cycles", self.n_cycles, 2, 20)
    check_int_range("refine_iterations", self.refine_iterations, 0, 100)
    check_range("fd_step", self.fd_step, 1e-4, 0.5)
    check_int_range("points_per_batch", self.points_per_batch, 1, 1 << 16)
    check_int_range("seed", self.seed, 0, 2**32 - 1)
    check_choice("backend", self.backend, ("auto", *backends.NAMES))
    check_choice("profile", self.profile, tuple(physics.PROFILES))


QUICK = dict(n_design=4, n_ic=1, n_cycles=2, refine_iterations=1, points_per_batch=16)


class Calibration:
  """The calibration problem: unknowns in the unit cube -> residuals, on one backend."""

  def __init__(self, cfg: CalibrationConfig = CalibrationConfig(), quiet: bool = False):
    self.cfg, self.quiet = cfg, quiet
    self.backend = backends.auto() if cfg.backend == "auto" else cfg.backend
    self.base = physics.profile(cfg.profile)
    self.sim = Simulator(RobotParams(), SimConfig(), "flat", self.base)
    self.exp = ex.Experiment(self.sim, ExperimentConfig(terrain="flat",
                                                           n_cycles=cfg.n_cycles))
    gaits = [self._gait(c, 1.0) for c in CONDITIONS]
    # One frequency for every condition (one horizon, one compile): the smallest the servo
    # tracks over the three waves, as the model §5.3 sweep runs them. At a cycle of 15-17 s
    # the motion is quasi-static, so per-cycle metrics barely depend on it.
    self.omega = min(trackable_frequency(self.base, g, REEL_SPEED_MARGIN) for g in gaits)
    self.horizon = self.exp.horizon(self._gait(CONDITIONS[0], self.omega))
    rng = np.random.default_rng(cfg.seed)
    self.phase0 = (np.arange(cfg.n_ic) + rng.uniform()) * 2 * math.pi / cfg.n_ic
    self.headings = rng.uniform(-math.pi, math.pi, cfg.n_ic)
    self.low = np.array([u.low for u in UNKNOWNS])
    self.high = np.array([u.high for u in UNKNOWNS])
    self.n_evaluations = 0  # parameter sets run
    self.n_episodes = 0
    self.n_unstable = 0
    self.evaluated: list[tuple[np.ndarray, float]] = []  # (unit point, misfit) of every set

  def _gait(self, c: Condition, omega: float) -> GaitParams:
    return gait_from_values({"amp_h_deg": c.amp_h_deg, "xi_h": c.xi_h, "G": c.G}, omega)

  def values(self, unit: np.ndarray) -> dict[str, float]:
    """Unknowns (and the parameters tied to them) at a point of the unit cube."""
    x = self.low + np.clip(unit, 0.0, 1.0) * (self.high - self.low)
    out = {u.name: float(v) for u, v in zip(UNKNOWNS, x)}
    out.update({tied: out[source] for tied, source in TIED.items()})
    return out

  def physical(self, unit: np.ndarray) -> PhysicalParams:
    return self.base._replace(**self.values(unit))

  def run(self, units: np.ndarray) -> dict[str, np.ndarray]:
    """Per-condition summaries (`SUMMARIES`, each (K, n_conditions)) of parameter sets
    (K, n_unknowns) in the unit cube; kept for the plausible intervals (`record`)."""
    units = np.atleast_2d(units)
    out = self.run_sets([self.physical(u) for u in units])
    self.record(units, out)
    return out

  def run_sets(self, sets: list[PhysicalParams]) -> dict[str, np.ndarray]:
    """Per-condition summaries of whole parameter sets (any values, e.g. a profile's),
    `points_per_batch` sets per batch."""
    out = {k: [] for k in SUMMARIES}
    per = self.cfg.points_per_batch
    for first in range(0, len(sets), per):
      part = self._run_batch(sets[first:first + per])
      for k in out:
        out[k].append(part[k])
    return {k: np.concatenate(v) for k, v in out.items()}

  def record(self, units: np.ndarray, summaries: dict[str, np.ndarray]) -> None:
    """Keeps each evaluated point and its misfit (the plausible intervals use them all)."""
    chi2 = np.sum(residuals(summaries)**2, axis=1)
    self.evaluated += [(u.copy(), float(c)) for u, c in zip(units, chi2)]

  def _run_batch(self, sets: list[PhysicalParams]) -> dict[str, np.ndarray]:
    k, c, n = len(sets), len(CONDITIONS), self.cfg.n_ic
    gaits = [self._gait(cond, self.omega) for cond in CONDITIONS]
    # Episode order: parameter set, condition, initial condition.
    gait = GaitParams(*(np.tile(np.repeat([float(getattr(g, f)) for g in gaits], n), k)
                        for f in GaitParams._fields[:-1]),
                      phase0=np.tile(self.phase0, k * c))
    phys = physics.stack([s for s in sets for _ in range(c * n)])
    ic = flat_initial_conditions(np.tile(self.headings, k * c))
    start = time.perf_counter()
    m = self.exp.run(jax.tree.map(np.asarray, gait), ic, self.backend, self.horizon, phys)
    self.n_evaluations += k
    self.n_episodes += k * c * n
    self.n_unstable += int(m.unstable.sum())
    if not self.quiet:
      print(f"  {k} parameter sets x {c} conditions x {n} ICs on {self.backend}: "
            f"{time.perf_counter() - start:.1f} s, {int(m.unstable.sum())} unstable",
            file=sys.stderr, flush=True)
    stable = ~m.unstable.reshape(k, c, n)

    def mean(x, reduce=np.nanmean):  # over the stable episodes; NaN where none
      x = np.where(stable, x.reshape(k, c, n), np.nan)
      with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN slices, one episode
        return reduce(x, axis=2)
    sd = lambda x: mean(x, lambda v, axis: np.nanstd(v, axis=axis, ddof=1))  # noqa: E731
    wave = getattr(m, WAVELENGTH_METRIC)
    return {"speed": mean(m.speed_m_per_cycle), "cot": mean(m.cost_of_transport),
            "wavelength": mean(wave), "wavelength_fitted": mean(m.wavelength_m),
            "unstable": 1.0 - stable.mean(axis=2), "speed_sd": sd(m.speed_m_per_cycle),
            "cot_sd": sd(m.cost_of_transport), "wavelength_sd": sd(wave)}


CHECKPOINT_FORMAT = 1  # of the design-stage checkpoint file (`write_checkpoint`)


def checkpoint_key(cfg: CalibrationConfig, backend: str) -> dict:
  """The identity of a design stage, JSON-ready: every setting its summaries depend on (the
  configuration but the refinement's, the backend), the unknowns, conditions and targets,
  and the model, solver and profile values."""
  design_settings = {k: v for k, v in dataclasses.asdict(cfg).items()
                     if k not in ("refine_iterations", "fd_step", "points_per_batch")}
  return json.loads(json.dumps({
      "config": design_settings, "backend": backend,
      "unknowns": [u._asdict() for u in UNKNOWNS],
      "conditions": [c._asdict() for c in CONDITIONS],
      "targets": [t._asdict() for t in TARGETS], "summaries": list(SUMMARIES),
      "physics": {"robot": dataclasses.asdict(RobotParams()),
                  "sim": dataclasses.asdict(SimConfig()),
                  "profile": physics.as_dict(physics.profile(cfg.profile))}}))


def read_checkpoint(path, key: dict, n_points: int) -> dict[str, np.ndarray] | None:
  """The design summaries ({kind: (m, n_conditions)}) of the first m <= n_points design
  points kept in checkpoint `path` for `key` (`checkpoint_key`); None where there is no
  file. Refuses, naming the file, one that
  is not a checkpoint of this version (not UTF-8 JSON, not an object, a part missing or of
  the wrong shape, not matching its checksum) or of another configuration (naming what
  differs): it is never overwritten."""
  path = pathlib.Path(path)
  try:
    saved = json.loads(path.read_text())
  except FileNotFoundError:
    return None
  except (UnicodeDecodeError, json.JSONDecodeError) as err:
    raise ValueError(f"{path}: not a calibration checkpoint (not UTF-8 JSON: {err})") from None
  if not isinstance(saved, dict):
    raise ValueError(f"{path}: not a calibration checkpoint (a JSON {type(saved).__name__}, "
                     "not an object)")
  missing = [k for k in ("format", "key", "summaries", "checksum") if k not in saved]
  if missing:
    raise ValueError(f"{path}: not a calibration checkpoint (no {', '.join(missing)})")
  if saved["format"] != CHECKPOINT_FORMAT:
    raise ValueError(f"{path}: checkpoint format {saved['format']!r}, this version reads "
                     f"{CHECKPOINT_FORMAT}: use another --checkpoint file")
  if saved["checksum"] != json_checksum({"key": saved["key"], "summaries": saved["summaries"]}):
    raise ValueError(f"{path}: its contents do not match their checksum (changed or damaged): "
                     "use another --checkpoint file")
  if saved["key"] != key:
    changed = (differences(saved["key"], key) if isinstance(saved["key"], dict) else ["key"])
    raise ValueError(f"{path}: the design stage of another configuration (differs in "
                     f"{', '.join(changed)}): use another --checkpoint file, or remove this "
                     "one to run the design again")
  n_conditions = len(key["conditions"])
  try:
    summaries = {k: np.array(v, dtype=float).reshape(-1, n_conditions)
                 for k, v in saved["summaries"].items()}
  except (AttributeError, TypeError, ValueError):
    summaries = {}
  rows = {v.shape[0] for v in summaries.values()}
  if set(summaries) != set(SUMMARIES) or len(rows) != 1 or rows.pop() > n_points:
    raise ValueError(f"{path}: not a calibration checkpoint (its summaries are not arrays of "
                     f"at most {n_points} design points x {n_conditions} conditions)")
  return summaries


def write_checkpoint(path, key: dict, summaries: dict[str, np.ndarray]) -> None:
  """The design stage's summaries and their `key` into checkpoint `path`, atomically, with
  a checksum of both."""
  record = json.loads(to_json({"key": key, "summaries": {k: np.asarray(v).tolist()
                                                         for k, v in summaries.items()}}))
  write_text(path, to_json({"format": CHECKPOINT_FORMAT, **record,
                            "checksum": json_checksum(record)}))


def _design_summaries(problem: Calibration, design: np.ndarray, checkpoint, key: dict,
                      saved: dict | None) -> dict:
  """The design stage's per-condition summaries: the points `saved` (`read_checkpoint`)
  holds, then the rest run a batch of points at a time, the checkpoint (if any) rewritten
  after each, so an interrupted design resumes from its last batch."""
  done = {k: np.zeros((0, len(CONDITIONS))) for k in SUMMARIES}
  if saved is not None:
    done, n = saved, len(saved["speed"])
    if not problem.quiet:
      print(f"design stage: {n} of {len(design)} points from {checkpoint}", file=sys.stderr)
    problem.n_evaluations += n
    problem.n_episodes += n * len(CONDITIONS) * problem.cfg.n_ic
    problem.n_unstable += int(round(np.sum(saved["unstable"]) * problem.cfg.n_ic))
    problem.record(design[:n], saved)
  per = problem.cfg.points_per_batch
  for first in range(len(done["speed"]), len(design), per):
    part = problem.run(design[first:first + per])
    done = {k: np.concatenate([done[k], part[k]]) for k in SUMMARIES}
    if checkpoint is not None:
      write_checkpoint(checkpoint, key, done)
  return done


# Levenberg-Marquardt damping ladder, times the mean diagonal of J^T J: every rung's step
# is evaluated in one batch.
DAMPING_LADDER = (1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0)


def refine(problem: Calibration, x: np.ndarray, summary: dict, cfg: CalibrationConfig):
  """Batched Levenberg-Marquardt from unit-cube point `x` (with its `summary`): per
  iteration one batch of n finite-difference points (`mujoco.minimize.jacobian_fd`) and
  one batch of the steps of every rung of DAMPING_LADDER; the best rung is taken if it
  lowers the misfit, else the refinement stops. Returns (x, summary, last Jacobian, log).

  `mujoco.minimize.least_squares` runs the same method but tries its damped steps one
  at a time, raising the damping by 10^0.1 per try: on a batched simulator each try is a
  whole batch (up to ~140 of them per iteration); the ladder costs one.
  """
  from mujoco import minimize  # noqa: PLC0415

  d = len(x)
  bounds = [np.zeros((d, 1)), np.ones((d, 1))]
  residual_fn = lambda cols: residuals(problem.run(np.asarray(cols).T)).T  # noqa: E731
  r = residuals(summary)[0]
  chi2 = float(r @ r)
  log = {"method": "batched Levenberg-Marquardt: finite-difference Jacobian "
                   f"(mujoco.minimize.jacobian_fd, step {cfg.fd_step:g} of each range) and "
                   f"a damping ladder {list(DAMPING_LADDER)} per iteration",
         "objective": [chi2], "accepted": []}
  jac = None
  for _ in range(cfg.refine_iterations):
    jac, _ = minimize.jacobian_fd(residual_fn, x[:, None], r[:, None], cfg.fd_step, 0, bounds)
    hess, grad = jac.T @ jac, jac.T @ r
    scale = max(float(np.trace(hess)) / d, 1e-12)
    steps = [np.linalg.solve(hess + mu * scale * np.eye(d), -grad) for mu in DAMPING_LADDER]
    candidates = np.clip(x[None] + np.array(steps), 0.0, 1.0)
    tried = problem.run(candidates)
    rc = residuals(tried)
    chi2c = np.sum(rc**2, axis=1)
    k = int(np.argmin(chi2c))
    if not chi2c[k] < chi2:
      log["accepted"].append(False)
      break
    x, r, chi2 = candidates[k], rc[k], float(chi2c[k])
    summary = {key: v[k:k + 1] for key, v in tried.items()}
    log["objective"].append(chi2)
    log["accepted"].append(True)
  log["iterations"] = len(log["accepted"])
  return x, summary, jac, log


def model_values(summary: dict[str, np.ndarray]) -> np.ndarray:
  """Each target's model value (K, n_targets) from per-condition summaries."""
  index = {c.name: i for i, c in enumerate(CONDITIONS)}
  cols = []
  for t in TARGETS:
    if t.kind in ("speed", "wavelength"):
      cols.append(summary[t.kind][:, index[t.conditions[0]]])
    else:
      cot, ref = (summary["cot"][:, index[name]] for name in t.conditions)
      with np.errstate(invalid="ignore", divide="ignore"):
        cols.append(np.log(cot / ref))
  return np.stack(cols, axis=1)


def residuals(summary: dict[str, np.ndarray]) -> np.ndarray:
  """Residuals (K, n_targets + n_conditions): targets over their errors, then each
  condition's unstable fraction over UNSTABLE_TOLERANCE; a missing metric counts
  MISSING_RESIDUAL."""
  model = model_values(summary)
  cols = []
  for j, t in enumerate(TARGETS):
    diff = model[:, j] - t.source
    if t.kind == "cot_above":
      diff = np.minimum(diff, 0.0)
    cols.append(np.where(np.isfinite(diff), diff / t.sigma, MISSING_RESIDUAL))
  cols += list((summary["unstable"] / UNSTABLE_TOLERANCE).T)
  return np.stack(cols, axis=1)


def calibrate(cfg: CalibrationConfig = CalibrationConfig(), quiet: bool = False,
              figure: str | None = None, checkpoint=None) -> dict:
  """Runs the calibration; returns the JSON-ready result (see module docstring).

  `checkpoint`: a file where the design stage's summaries are kept; a rerun with the
  same configuration resumes from it instead of running the design again (one of another
  configuration, or damaged, is refused before any work: `read_checkpoint`).
  """
  started = time.perf_counter()
  key = checkpoint_key(cfg, backends.auto() if cfg.backend == "auto" else cfg.backend)
  saved = None if checkpoint is None else read_checkpoint(checkpoint, key, cfg.n_design)
  problem = Calibration(cfg, quiet)
  d = len(UNKNOWNS)
  if not quiet:
    device = backends.get(problem.backend).device_description()
    print(f"calibrating {d} unknowns on {problem.backend} ({device}):"
          f" {cfg.n_design} design points x {len(CONDITIONS)} conditions x {cfg.n_ic} ICs, "
          f"{cfg.n_cycles} cycles at {problem.omega:.4f} Hz", file=sys.stderr, flush=True)
  design = qmc.Sobol(d, scramble=True, seed=cfg.seed).random(cfg.n_design)
  summaries = _design_summaries(problem, design, checkpoint, key, saved)
  r_design = residuals(summaries)
  chi2_design = np.sum(r_design**2, axis=1)
  best = int(np.argmin(chi2_design))

  x_best, final, jac, refined = refine(problem, design[best],
                                       {k: v[best:best + 1] for k, v in summaries.items()}, cfg)
  r_final = residuals(final)[0]
  chi2_best = float(np.sum(r_final**2))
  model = model_values(final)[0]

  # Uncertainty 1: every evaluated point within the data's error of the best.
  delta = float(stats.chi2.ppf(0.68, d))
  points = np.array([u for u, _ in problem.evaluated])
  misfits = np.array([c for _, c in problem.evaluated])
  accepted = misfits <= chi2_best + delta
  values_all = problem.low + points * (problem.high - problem.low)
  values_design = problem.low + design * (problem.high - problem.low)
  # Uncertainty 2: the linearized standard error from the last Jacobian, and the
  # correlations of its covariance (which unknowns trade off against each other).
  stderr = np.full(d, np.nan)
  correlation = np.full((d, d), np.nan)
  if jac is not None:
    cov = np.linalg.pinv(jac.T @ jac)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    stderr = sd * (problem.high - problem.low)
    with np.errstate(invalid="ignore", divide="ignore"):
      correlation = cov / np.outer(sd, sd)
  identified = problem.values(x_best)
  unknowns = []
  for i, u in enumerate(UNKNOWNS):
    lo, hi = (float(values_all[accepted, i].min()), float(values_all[accepted, i].max()))
    width = u.high - u.low
    # Pinned down: the linearized error under a quarter of the range and, where other
    # evaluated points fit as well, their spread under half of it.
    pinned = bool(np.isfinite(stderr[i]) and stderr[i] <= 0.25 * width
                  and (hi - lo) <= 0.5 * width)
    unknowns.append({"name": u.name, "value": identified[u.name], "range": [u.low, u.high],
                     "reason": u.reason, "plausible_interval": [lo, hi],
                     "linearized_stderr": float(stderr[i]), "pinned_down": pinned})
  targets = [{"name": t.name, "source": t.source, "model": float(model[j]),
              "residual": float(r_final[j]), "sigma": t.sigma, "note": t.note}
             for j, t in enumerate(TARGETS)]
  conditions = [{"name": c.name, "amp_h_deg": c.amp_h_deg, "xi_h": c.xi_h, "G": c.G,
                 "speed_m_per_cycle": float(final["speed"][0, i]),
                 "cost_of_transport": float(final["cot"][0, i]),
                 "wavelength_per_wave_m": float(final["wavelength"][0, i]),
                 "wavelength_fitted_m": float(final["wavelength_fitted"][0, i]),
                 "unstable_fraction": float(final["unstable"][0, i])}
                for i, c in enumerate(CONDITIONS)]
  result = {
      "parameters": {k: float(v) for k, v in identified.items()},
      "targets": targets, "objective": chi2_best, "n_evaluations": problem.n_evaluations,
      "n_episodes": problem.n_episodes, "n_unstable_episodes": problem.n_unstable,
      "unknowns": unknowns, "conditions": conditions,
      "correlation": {"unknowns": [u.name for u in UNKNOWNS], "matrix": correlation.tolist()},
      "fixed": {k: v for k, v in physics.as_dict(problem.base).items()
                if k not in identified},
      "design": {"n_points": cfg.n_design, "objective_best": float(chi2_design.min()),
                 "objective_median": float(np.median(chi2_design)),
                 "n_evaluated_within_error": int(accepted.sum()), "delta_chi2": delta,
                 "unstable_points": int(np.sum(summaries["unstable"].max(axis=1) > 0))},
      "refinement": refined,
      "config": dataclasses.asdict(cfg), "backend": problem.backend,
      "device": backends.get(problem.backend).device_description(), "omega_hz": problem.omega,
      "dt_s": problem.sim.sim.dt, "wall_s": time.perf_counter() - started,
      "design_points": {"unknowns": [u.name for u in UNKNOWNS],
                        "values": values_design.tolist(), "objective": chi2_design.tolist()},
  }
  if figure:
    plot(result, figure)
  return result


def plot(result: dict, path) -> None:
  """Model vs source for every target, and each unknown's misfit over the design."""
  from matplotlib.figure import Figure  # noqa: PLC0415 (no backend switching)

  unknowns = result["unknowns"]
  n = len(unknowns)
  rows = 1 + math.ceil((n + 2) / 4)
  fig = Figure(figsize=(4 * 4, 3.2 * rows), layout="constrained")
  grid = fig.add_gridspec(rows, 4)
  ax = fig.add_subplot(grid[0, :2])
  speeds = [t for t in result["targets"] if t["note"] == "m/cycle"]
  g = [float(t["name"].split("= ")[1]) for t in speeds]
  ax.errorbar(g, [t["source"] for t in speeds], yerr=[t["sigma"] for t in speeds], fmt="ko",
              capsize=3, label="source (assumed error)")
  ref = [c for c in result["conditions"] if c["name"].startswith("ref_")]
  ax.plot([c["G"] for c in ref], [c["speed_m_per_cycle"] for c in ref], "C0s-", label="model")
  ax.set(xlabel="G", ylabel="speed, m/cycle", title="flat ground, reference gait")
  ax.legend()
  ax2 = ax.twinx()
  ax2.plot([c["G"] for c in ref], [c["cost_of_transport"] for c in ref], "C1^--")
  ax2.set_ylabel("model c_mt (source: minimum at G = 1)", color="C1")
  ax = fig.add_subplot(grid[0, 2:])
  waves = [t for t in result["targets"] if t["name"].startswith("wavelength")]
  labels = [t["name"].removeprefix("wavelength at ") for t in waves]
  x = np.arange(len(waves))
  ax.errorbar(x, [t["source"] for t in waves], yerr=[t["sigma"] for t in waves], fmt="ko",
              capsize=3, label="source")
  ax.plot(x, [t["model"] for t in waves], "C0s", label="model")
  ax.set(xticks=x, xticklabels=labels, ylabel="body wavelength, m", title="G = 0")
  ax.legend()
  pts = result["design_points"]
  values, objective = np.array(pts["values"]), np.array(pts["objective"])
  for i, u in enumerate(unknowns):
    ax = fig.add_subplot(grid[1 + i // 4, i % 4])
    ax.semilogy(values[:, i], objective, ".", color="0.5", ms=3)
    ax.axvline(u["value"], color="C3")
    lo, hi = u["plausible_interval"]
    if np.isfinite(lo):
      ax.axvspan(lo, hi, color="C3", alpha=0.15)
    ax.set(xlabel=u["name"], ylabel="misfit (design)", xlim=u["range"])
    ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))
  # Which unknowns trade off: correlations of the linearized covariance at the best point.
  ax = fig.add_subplot(grid[1 + n // 4:, n % 4:] if n % 4 <= 2 else grid[rows - 1, 2:])
  corr = np.array(result["correlation"]["matrix"], dtype=float)
  ax.set_title("correlation (linearized, at the best point)")
  if not np.any(np.isfinite(corr)):
    no_data(ax, "no Jacobian: the run had no refinement iteration")
  else:
    image = ax.imshow(corr, vmin=-1, vmax=1, cmap="RdBu_r")
    names = result["correlation"]["unknowns"]
    ax.set(xticks=range(n), yticks=range(n))
    ax.set_xticklabels(names, rotation=60, ha="right", fontsize=7)
    ax.set_yticklabels(names, fontsize=7)
    fig.colorbar(image, ax=ax, shrink=0.8)
  fig.suptitle(f"calibration: misfit {result['objective']:.2f} over "
               f"{result['n_evaluations']} parameter sets ({result['device']})")
  save_figure(fig, path)


def as_profile(result: dict, base: PhysicalParams = physics.UNCALIBRATED) -> PhysicalParams:
  """The base profile with a calibration result's identified values."""
  return physics.with_values(base, result["parameters"])


def print_summary(result: dict) -> None:
  """A human-readable table of a calibration result."""
  print(f"calibration on {result['device']}: {result['n_evaluations']} parameter sets, "
        f"{result['n_episodes']} episodes ({result['n_unstable_episodes']} unstable), "
        f"misfit {result['objective']:.3f}, {result['wall_s']:.0f} s")
  width = max(len(t["name"]) for t in result["targets"])
  print(f"  {'target':{width}s} {'source':>8s} {'model':>8s} {'residual':>9s}")
  for t in result["targets"]:
    print(f"  {t['name']:{width}s} {t['source']:8.3f} {t['model']:8.3f} {t['residual']:9.2f}")
  print(f"  {'unknown':18s} {'value':>10s}  plausible interval    pinned down")
  for u in result["unknowns"]:
    lo, hi = u["plausible_interval"]
    print(f"  {u['name']:18s} {u['value']:10.4g}  [{lo:9.4g}, {hi:9.4g}]  {u['pinned_down']}")
