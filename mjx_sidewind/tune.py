"""Gradient-based tuning of gait parameters and compliance through the differentiable simulation.

Two gradient estimators (`TuneConfig.estimator`):
  forward    first-order, forward mode (vmapped `jax.jvp`) through MJX: for
             the handful of tuned parameters it costs one rollout carrying a
             tangent per parameter, stores no trajectory, and passes through MJX's
             constraint solver, whose `while_loop` reverse mode cannot
             differentiate when it runs more than one iteration (one iteration
             is unstable at the default 2 ms step: benchmarks/stability.py).
             Usable over short horizons; over a gait cycle of contact the
             float32 tangents blow up (docs/tuning.md).
  smoothing  zeroth-order randomized smoothing: the gradient of the objective
             averaged over Gaussian perturbations of the (logit) parameters,
             from antithetic pairs of rollouts (Suh et al., ICML 2022). It needs
             rollouts only, so it runs on any backend, in one batch per
             iteration, over horizons long enough for the true metrics.

Parameters live in box constraints through a sigmoid reparameterization
p = lo + (hi - lo) * sigmoid(z), so every optimizer step is valid. The
optimizer is optax adam behind global-norm clipping; a step whose gradient is
not finite is skipped (and logged).

Objectives (larger is better; `OBJECTIVES` gives units):
  flat_speed      centre-of-geometry speed over the window, body lengths per
                  reference gait period (= per cycle while omega is not tuned);
  flat_cot        minus the mechanical cost of transport over the window;
  flat_speed_cot  speed - cot_weight * cost of transport;
  posts_traverse  smooth surrogate of traverse probability: the mean over
                  initial conditions of sigmoid(m / margin_scale), m the
                  signed distance of the rearmost marker past the row line at
                  the end of the horizon. Its gradient exists where the true
                  success indicator is flat.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mjx_sidewind import backends
from mjx_sidewind import experiments as ex
from mjx_sidewind import metrics
from mjx_sidewind.files import save_figure
from mjx_sidewind.gait import reference_gait
from mjx_sidewind.params import GAIT_PARAMETERS, GaitParams
from mjx_sidewind.rollout import Simulator, real_dtype
from mjx_sidewind.validate import check_choice, check_int_range, check_range
from mjx_sidewind.types import ExperimentConfig, InitialConditionRanges

__all__ = ["BOUNDS", "ESTIMATORS", "default_estimator", "OBJECTIVES", "TuneConfig", "to_params",
           "to_unconstrained", "Tuner", "random_search", "CMA_SIGMA", "cma_es", "start_gait",
           "plot_history"]

# The tunable parameters (GaitParams fields) and their boxes, in the fields' units (rad,
# waves per body, Hz, 1): params.GAIT_PARAMETERS's `tune` column.
BOUNDS = {p.field: (p.tune[0] * p.scale, p.tune[1] * p.scale)
          for p in GAIT_PARAMETERS.values() if p.tune is not None}
ESTIMATORS = ("forward", "smoothing")


def default_estimator() -> str:
  """"forward" where JAX's default device is an accelerator, "smoothing" on a CPU, where
  compiling MJX's forward-mode rollout takes minutes (docs/tuning.md)."""
  return "smoothing" if jax.default_backend() == "cpu" else "forward"
OBJECTIVES = {
    "flat_speed": "body lengths per reference cycle (maximize)",
    "flat_cot": "minus cost of transport (maximize, i.e. minimize c_mt)",
    "flat_speed_cot": "speed (BL per reference cycle) - cot_weight x c_mt (maximize)",
    "posts_traverse": "soft traverse probability (maximize)",
}


@dataclasses.dataclass(frozen=True)
class TuneConfig:
  """Static settings of a tuning run."""

  objective: str = "flat_speed"
  params: tuple[str, ...] = ("amp_h", "G")
  iterations: int = 10
  learning_rate: float = 0.05  # in the unconstrained (logit) space
  clip_norm: float = 1.0
  n_ic: int = 4  # initial conditions averaged per gradient
  horizon_cycles: float = 1.5  # simulated horizon, reference gait cycles
  settle_cycles: float = 0.5  # start of the measuring window
  sample_every: int = 50
  cot_weight: float = 0.02
  margin_scale: float = 0.1  # m
  seed: int = 0
  heldout_n: int = 8
  heldout_seed: int = 10_000
  heldout_cycles: int = 3  # flat: cycles of the held-out evaluation (posts: 10)
  estimator: str = "forward"
  backend: str = backends.GRADIENT  # rollouts of the objective; "forward" needs gradients
  smoothing_sigma: float = 0.2  # std of the logit-space perturbations
  smoothing_pairs: int = 6  # antithetic pairs per smoothed gradient

  def __post_init__(self):
    check_choice("objective", self.objective, tuple(OBJECTIVES))
    if not self.params:
      raise ValueError("params must name at least one of " + ", ".join(BOUNDS))
    for p in self.params:
      check_choice("params[]", p, tuple(BOUNDS))
    if len(set(self.params)) != len(self.params):
      raise ValueError(f"params = {self.params} repeats a name")
    check_int_range("iterations", self.iterations, 1, 10_000)
    check_range("learning_rate", self.learning_rate, 0.0, 10.0, low_inclusive=False)
    check_range("clip_norm", self.clip_norm, 0.0, 1e6, low_inclusive=False)
    check_int_range("n_ic", self.n_ic, 1, 100_000)
    check_range("horizon_cycles", self.horizon_cycles, 0.01, 20.0)
    check_range("settle_cycles", self.settle_cycles, 0.0, self.horizon_cycles,
                high_inclusive=False)
    check_int_range("sample_every", self.sample_every, 1, 100_000)
    check_range("cot_weight", self.cot_weight, 0.0, 100.0)
    check_range("margin_scale", self.margin_scale, 1e-4, 10.0)
    check_int_range("heldout_n", self.heldout_n, 1, 100_000)
    check_int_range("heldout_cycles", self.heldout_cycles, 2, 1000)
    check_choice("estimator", self.estimator, ESTIMATORS)
    check_choice("backend", self.backend, backends.NAMES)
    if self.estimator == "forward" and not backends.get(self.backend).differentiable:
      raise ValueError(f"backend = {self.backend!r}: estimator 'forward' differentiates "
                       f"through MJX, so backend must be {backends.GRADIENT!r} (or use "
                       "estimator 'smoothing')")
    check_range("smoothing_sigma", self.smoothing_sigma, 1e-4, 10.0)
    check_int_range("smoothing_pairs", self.smoothing_pairs, 1, 10_000)

  @property
  def terrain(self) -> str:
    return "posts" if self.objective.startswith("posts") else "flat"


def to_params(z: jax.Array, names) -> dict:
  """Unconstrained vector -> parameters inside BOUNDS."""
  return {n: BOUNDS[n][0] + (BOUNDS[n][1] - BOUNDS[n][0]) * jax.nn.sigmoid(z[i])
          for i, n in enumerate(names)}


def to_unconstrained(params: dict, names, inset: float = 1e-3) -> jax.Array:
  """Parameters inside BOUNDS -> unconstrained vector.

  A value on a bound (G = 0, say) is moved `inset` of the range inside, where
  the sigmoid can represent it.
  """
  out = []
  for n in names:
    lo, hi = BOUNDS[n]
    check_range(n, params[n], lo, hi)
    u = min(max((params[n] - lo) / (hi - lo), inset), 1 - inset)
    out.append(math.log(u / (1 - u)))
  return jnp.asarray(out, real_dtype())


class Tuner:
  """Builds the objective of a TuneConfig and optimizes it."""

  def __init__(self, cfg: TuneConfig, sim: Simulator | None = None,
               start: GaitParams | None = None):
    self.cfg = cfg
    self.sim = sim or Simulator(terrain=cfg.terrain)
    if self.sim.terrain != cfg.terrain:
      raise ValueError(f"objective {cfg.objective!r} needs terrain {cfg.terrain!r}")
    self.start = start or reference_gait(self.sim.physical)
    self.reference_period = 1.0 / float(self.start.omega)
    steps_per_cycle = self.reference_period / self.sim.sim.dt
    self.n_samples = max(2, int(round(cfg.horizon_cycles * steps_per_cycle / cfg.sample_every)))
    self.first = min(int(round(cfg.settle_cycles * steps_per_cycle / cfg.sample_every)),
                     self.n_samples - 2)
    self.experiment = ex.Experiment(self.sim, ExperimentConfig(terrain=cfg.terrain))
    ranges = InitialConditionRanges(distance=(0.45, 0.55)) if cfg.terrain == "posts" else (
        InitialConditionRanges())
    offset = self.experiment.travel_offset(self.start) if cfg.terrain == "posts" else 0.0
    self.ic, self.phase0, _ = ex.sample_initial_conditions(cfg.seed, cfg.n_ic, 0.7,
                                                           self.sim.n_posts, offset,
                                                           ranges=ranges)

  @property
  def steps_per_evaluation(self) -> int:
    """Environment-steps of one objective evaluation (all initial conditions)."""
    return self.cfg.n_ic * self.n_samples * self.cfg.sample_every

  @property
  def steps_per_iteration(self) -> int:
    """Environment-steps of one gradient estimate (objective value included)."""
    if self.cfg.estimator == "forward":
      return self.steps_per_evaluation * (1 + len(self.cfg.params))
    return self.steps_per_evaluation * (1 + 2 * self.cfg.smoothing_pairs)

  def gait(self, params: dict) -> GaitParams:
    return self.start._replace(**params)

  def episode_objective(self, traj) -> jax.Array:
    """The objective of each episode of a trajectory (leading batch axes kept); pure jnp."""
    cfg, robot = self.cfg, self.sim.robot
    if cfg.objective == "posts_traverse":
      margin = jnp.min(traj.markers[..., -1, :, 1], axis=-1)  # rearmost marker past y = 0
      return jax.nn.sigmoid(margin / cfg.margin_scale)
    # Per reference cycle; smoothed so that the gradient is finite at zero displacement.
    speed, distance, _ = metrics.window_speed(traj.time, traj.markers, self.first, -1,
                                              self.reference_period, smoothing=1e-12)
    speed_bl = speed / robot.body_length
    work = traj.cable_work_abs[..., -1] - traj.cable_work_abs[..., self.first]
    cot = metrics.cost_of_transport(work, self.sim.physical.total_mass(robot), distance)
    return {"flat_speed": speed_bl, "flat_cot": -cot,
            "flat_speed_cot": speed_bl - cfg.cot_weight * cot}[cfg.objective]

  def objective_of_params(self, params: dict) -> jax.Array:
    """Mean objective over the tuning initial conditions on MJX (pure, differentiable)."""
    gaits = ex.gait_batch(self.gait(params), self.phase0)
    traj = jax.vmap(lambda g, c: self.sim.rollout(g, c, self.n_samples, self.cfg.sample_every)
                    )(gaits, self.ic)
    return jnp.mean(self.episode_objective(traj))

  def evaluate(self, zs: np.ndarray) -> np.ndarray:
    """Mean objective over the tuning initial conditions of each row of zs (K, n_params).

    One batch of K x n_ic episodes on `cfg.backend`; an unstable episode makes its
    row NaN (such a gradient step is skipped).
    """
    names, n = self.cfg.params, self.cfg.n_ic
    zs = jnp.asarray(zs, real_dtype())
    gait = self.gait(to_params(zs.T, names))
    gaits = GaitParams(*(jnp.repeat(jnp.broadcast_to(jnp.asarray(x, real_dtype()), (len(zs),)),
                                    n) for x in gait))
    gaits = gaits._replace(phase0=jnp.tile(jnp.asarray(self.phase0, real_dtype()), len(zs)))
    ic = jax.tree.map(lambda x: jnp.tile(x, (len(zs),) + (1,) * (x.ndim - 1)), self.ic)
    traj = backends.run(self.sim, self.cfg.backend, gaits, ic, self.n_samples,
                        self.cfg.sample_every)
    values = np.asarray(self._episode_objective_jit(traj), np.float64)
    values = np.where(np.asarray(traj.unstable)[:, -1], np.nan, values)
    return values.reshape(len(zs), n).mean(axis=1)

  @functools.cached_property
  def _episode_objective_jit(self):
    return jax.jit(self.episode_objective)

  @functools.cached_property
  def value_and_grad(self) -> Callable:
    """Jitted z -> (objective, d objective / d z) by forward mode (compiled once per tuner)."""
    names = self.cfg.params

    def f(z):
      return self.objective_of_params(to_params(z, names))

    def vg(z):
      # The value and every tangent in one pass: jvp's primal does not depend on the
      # direction, so vmap leaves it unbatched. `f(z), jax.jacfwd(f)(z)` ran the rollout
      # twice and cost 8.6x the forward rollout against 4.8x (250 steps, 2-core CPU).
      basis = jnp.eye(z.shape[0], dtype=z.dtype)
      return jax.vmap(lambda v: jax.jvp(f, (z,), (v,)), out_axes=(None, 0))(basis)

    return jax.jit(vg)

  def smoothed_value_and_grad(self, z: jax.Array, rng: np.random.Generator):
    """(objective at z, antithetic randomized-smoothing gradient in logit space).

    g = sum_k (f(z + s e_k) - f(z - s e_k)) e_k / (2 s P), e_k ~ N(0, I), P pairs:
    an unbiased estimate of the gradient of E f(z + s e), one batch of 2P + 1 points.
    """
    cfg = self.cfg
    eps = rng.standard_normal((cfg.smoothing_pairs, len(cfg.params)))
    z = np.asarray(z, np.float64)
    f = self.evaluate(np.concatenate([z[None], z + cfg.smoothing_sigma * eps,
                                      z - cfg.smoothing_sigma * eps]))
    diff = f[1:1 + cfg.smoothing_pairs] - f[1 + cfg.smoothing_pairs:]
    grad = (diff[:, None] * eps).sum(axis=0) / (2 * cfg.smoothing_sigma * cfg.smoothing_pairs)
    return f[0], grad

  def run(self, log: Callable[[dict], None] | None = None) -> dict:
    """Optimizes; returns the history and the initial and final parameters."""
    cfg, names = self.cfg, self.cfg.params
    z = to_unconstrained({n: float(getattr(self.start, n)) for n in names}, names)
    opt = optax.chain(optax.clip_by_global_norm(cfg.clip_norm), optax.adam(cfg.learning_rate))
    state = opt.init(z)
    rng = np.random.default_rng(cfg.seed)
    vg = self.value_and_grad if cfg.estimator == "forward" else (
        lambda z: self.smoothed_value_and_grad(z, rng))
    history = []
    with jax.default_matmul_precision(self.sim.sim.matmul_precision):
      for it in range(cfg.iterations + 1):
        start = time.perf_counter()
        value, grad = vg(z)
        value, grad = float(value), np.asarray(grad)
        finite = bool(np.isfinite(value) and np.all(np.isfinite(grad)))
        record = {"iteration": it, "objective": value, "grad_norm": float(np.linalg.norm(grad)),
                  "finite": finite, "wall_s": time.perf_counter() - start,
                  "params": {n: float(v) for n, v in to_params(z, names).items()}}
        history.append(record)
        if log:
          log(record)
        if it == cfg.iterations:
          break
        if finite:  # a non-finite gradient step is skipped, never applied
          updates, state = opt.update(-jnp.asarray(grad), state, z)  # ascent
          z = optax.apply_updates(z, updates)
    return {"objective": cfg.objective, "objective_units": OBJECTIVES[cfg.objective],
            "params_initial": history[0]["params"], "params_final": history[-1]["params"],
            "estimator": cfg.estimator, "backend": cfg.backend, "history": history,
            "steps_per_evaluation": self.steps_per_evaluation,
            "steps_per_iteration": self.steps_per_iteration}

  def heldout_metric(self, params: dict, backend: str) -> tuple[float, str]:
    """The true metric on fresh initial conditions, and its name (larger is better)."""
    cfg = self.cfg
    gait = self.gait({k: float(v) for k, v in params.items()})  # omega: start's unless tuned
    n_cycles = 10 if cfg.terrain == "posts" else cfg.heldout_cycles
    experiment = ex.Experiment(self.sim, ExperimentConfig(terrain=cfg.terrain,
                                                             n_cycles=n_cycles))
    offset = experiment.travel_offset(gait) if cfg.terrain == "posts" else 0.0
    ic, phase0, _ = ex.sample_initial_conditions(cfg.heldout_seed, cfg.heldout_n, 0.7,
                                                 self.sim.n_posts, offset)
    m = experiment.run(ex.gait_batch(gait, phase0), ic, backend, experiment.horizon(gait))
    summary = ex.summarize(m, cfg.terrain)
    if cfg.terrain == "posts":
      return summary["traverse_probability"], "traverse_probability"
    if cfg.objective == "flat_cot":
      return -summary["cost_of_transport"], "minus_cost_of_transport"
    if cfg.objective == "flat_speed_cot":
      value = summary["speed_bl_per_cycle"] - cfg.cot_weight * summary["cost_of_transport"]
      return value, "speed_bl_per_cycle_minus_weighted_cot"
    return summary["speed_bl_per_cycle"], "speed_bl_per_cycle"


def random_search(tuner: Tuner, n_candidates: int, seed: int = 1) -> dict:
  """Gradient-free baseline: the best of n uniform draws inside BOUNDS, same objective.

  The draws are uniform in each parameter's range (2 %-98 %), evaluated in one batch.
  """
  names = tuner.cfg.params
  u = np.random.default_rng(seed).uniform(0.02, 0.98, (n_candidates, len(names)))
  with jax.default_matmul_precision(tuner.sim.sim.matmul_precision):
    values = tuner.evaluate(np.log(u / (1 - u)))
  best = int(np.nanargmax(values)) if np.any(np.isfinite(values)) else None
  params = None if best is None else {n: float(v) for n, v in to_params(
      jnp.asarray(np.log(u[best] / (1 - u[best])), real_dtype()), names).items()}
  return {"best_objective": float(values[best]) if best is not None else float("nan"),
          "params": params, "objectives": values.tolist(),
          "steps": n_candidates * tuner.steps_per_evaluation}


CMA_SIGMA = 1.0  # CMA-ES's initial step size in logit space: a quarter of the 2 %-98 % span


def cma_es(tuner: Tuner, n_candidates: int, seed: int = 1) -> dict:
  """Gradient-free baseline: CMA-ES (Hansen's covariance matrix adaptation, the `cmaes`
  package) in the logit space of the tuned parameters, from the start gait with step size
  CMA_SIGMA; generations of the default population (4 + 3 ln n) evaluated one batch each,
  as many whole generations as `n_candidates` evaluations allow (at least one). Returns the
  best evaluated candidate, as `random_search` does. An unstable candidate (NaN) ranks
  below every finite one."""
  from cmaes import CMA  # noqa: PLC0415 (only the baselines need it)

  names = tuner.cfg.params
  start = np.asarray(to_unconstrained({n: float(getattr(tuner.start, n)) for n in names},
                                      names), np.float64)
  opt = CMA(mean=start, sigma=CMA_SIGMA, seed=seed)
  zs, values = [], []
  with jax.default_matmul_precision(tuner.sim.sim.matmul_precision):
    for _ in range(max(1, n_candidates // opt.population_size)):
      batch = np.stack([opt.ask() for _ in range(opt.population_size)])
      value = tuner.evaluate(batch)
      cost = np.where(np.isfinite(value), -value, np.inf)  # cmaes minimizes
      cost[np.isinf(cost)] = (np.max(cost[np.isfinite(cost)]) + 1.0 if np.any(np.isfinite(cost))
                              else 1e9)
      opt.tell(list(zip(batch, cost)))
      zs.append(batch), values.append(value)
  zs, values = np.concatenate(zs), np.concatenate(values)
  best = int(np.nanargmax(values)) if np.any(np.isfinite(values)) else None
  params = None if best is None else {n: float(v) for n, v in to_params(
      jnp.asarray(zs[best], real_dtype()), names).items()}
  return {"best_objective": float(values[best]) if best is not None else float("nan"),
          "params": params, "objectives": values.tolist(),
          "generations": len(values) // opt.population_size,
          "population": opt.population_size, "steps": len(values) * tuner.steps_per_evaluation}


def start_gait(physical, amp_h_deg: float | None = None, G: float | None = None,
               params=()) -> GaitParams:
  """Reference gait with optional starting amplitude (deg) and compliance, each checked
  as --start-amp-h / --start-G against its tuning box where it is among the tuned `params`,
  else against its allowed range (params.GAIT_PARAMETERS); omega stays the one trackable
  with `physical` (host PhysicalParams)."""
  gait = reference_gait(physical)
  for flag, name, value in (("--start-amp-h (deg)", "amp_h_deg", amp_h_deg),
                            ("--start-G", "G", G)):
    if value is not None:
      p = GAIT_PARAMETERS[name]
      low, high = p.tune if p.field in params else (p.low, p.high)
      gait = gait._replace(**{p.field: check_range(flag, value, low, high) * p.scale})
  return gait  # omega stays the reference gait's trackable frequency


def plot_history(result: dict, path) -> None:
  """Objective, gradient norm and parameters over iterations, PNG/SVG by suffix (a Figure on
  the Agg canvas: matplotlib's backend, e.g. a notebook's, is left alone)."""
  from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
  from matplotlib.figure import Figure  # noqa: PLC0415

  hist = result["history"]
  its = [h["iteration"] for h in hist]
  names = list(hist[0]["params"])
  fig = Figure(figsize=(4 * (2 + len(names)), 3.2))
  FigureCanvasAgg(fig)
  axes = fig.subplots(1, 2 + len(names))
  axes[0].plot(its, [h["objective"] for h in hist], "o-")
  axes[0].set(xlabel="iteration", ylabel="objective")
  axes[0].set_title(f"{result['objective']}: {result['objective_units']}", fontsize=8)
  axes[1].semilogy(its, [max(h["grad_norm"], 1e-12) for h in hist], "o-")
  axes[1].set(xlabel="iteration", ylabel="gradient norm (logit space)")
  for ax, n in zip(axes[2:], names):
    values = [h["params"][n] for h in hist]
    unit = "deg" if n.startswith("amp") else ("Hz" if n == "omega" else "-")
    ax.plot(its, [math.degrees(v) for v in values] if unit == "deg" else values, "o-")
    ax.set(xlabel="iteration", ylabel=f"{n} ({unit})")
  fig.tight_layout()
  save_figure(fig, path)
