"""Command line: `mjx-sidewind run` (a batch of episodes on flat ground or at a post row),
`sweep` (a sweep file into a results directory), `plot` (figures from one), `crosscheck`
(a sample of one re-run on the other backend), `tune` (gradient-based tuning of the gait),
`calibrate` (the unknown physical parameters from the source's flat-ground data) and
`show` (one episode as a video, its trajectory and model).

Exit status (docs/cli.md "Exit codes"): 0 done; 1 a check ran and failed (crosscheck
disagreement, calibration misfit); 2 bad input (a flag, a sweep file, a directory or file
that holds something else); 3 an environment or I/O failure (a destination not
writable, a full disk, an unreachable cluster); 4 an unexpected error (a bug); 130
interrupted. Failures print one line naming what and where; --debug adds the traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import traceback

DEFAULT_CYCLES = {"flat": 3, "posts": 10}  # flat: cycle 1 settles, 2.. are measured
TERRAIN_CYCLES = 10  # a terrain family's band, model §5.2's cycle limit (terrain_experiment)
EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT, EXIT_ENVIRONMENT, EXIT_BUG = 0, 1, 2, 3, 4
EXIT_INTERRUPTED = 130


def _add_run_parser(sub) -> None:
  p = sub.add_parser("run", help="run a batch of episodes and print the per-cell summary",
                     description="Runs episodes of the reference gait (or the one given) "
                     "from sampled initial conditions and prints the per-cell summary.")
  from mjx_sidewind import terrain_params as terrain
  add_run_arguments(p, ("flat", "posts", *terrain.FAMILIES))
  group = p.add_argument_group("terrain families (docs/terrain.md)")
  for name, row in terrain.PARAMETERS.items():
    group.add_argument(f"--{name.replace('_', '-')}", type=float, default=None,
                       help=f"{name} {row.range_text()}, default "
                       f"{getattr(terrain.TerrainParams(), name):g}".replace("%", "%%"))
  p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def _terrain_values(args):
  """The terrain values of `run`'s flags (`terrain.TerrainParams`), validated; a flag that
  --terrain does not use is refused. Errors name the flag."""
  from mjx_sidewind import terrain_params as terrain
  given = {name: getattr(args, name) for name in terrain.PARAMETERS
           if getattr(args, name, None) is not None}
  terrain.check_used(args.terrain, given, prefix="--")
  return terrain.validate(terrain.TerrainParams(**given), prefix="--")


def add_run_arguments(p, terrains: tuple[str, ...] = ("flat", "posts")) -> None:
  """The episode flags of `run` (`show` takes them too, on `terrains` flat and posts);
  defaults: params.GAIT_PARAMETERS, SCENE_PARAMETERS."""
  from mjx_sidewind.params import (ASYMMETRIC_DROOP_RATIO, GAIT_PARAMETERS, SCENE_PARAMETERS,
                                   VERTICAL_STRATEGIES)
  from mjx_sidewind.backends import AUTO_HELP, NAMES
  from mjx_sidewind.params import MAX_DT

  def gait_flag(flag: str, name: str, text: str) -> None:
    row = GAIT_PARAMETERS[name]
    p.add_argument(flag, type=float, default=row.default,
                   help=f"{text} {row.range_text()}".replace("%", "%%"))
  p.add_argument("--terrain", default="flat", choices=terrains,
                 help="flat, posts (model §5.2's row) or a terrain family (docs/terrain.md)")
  p.add_argument("--spacing", type=float, default=SCENE_PARAMETERS["spacing"].default,
                 help="post spacing, m (posts only)")
  gait_flag("--G", "G", "compliance of horizontal joints")
  gait_flag("--G-v", "G_v", "compliance of vertical joints")
  p.add_argument("--vertical-strategy", default="source", choices=tuple(VERTICAL_STRATEGIES),
                 help="how G_v loosens the vertical joints' cables "
                 "(docs/vertical_compliance.md); source: model §4's law")
  p.add_argument("--droop-ratio", type=float, default=ASYMMETRIC_DROOP_RATIO,
                 help="asymmetric strategy: looseness toward drooping / G_v "
                 f"{GAIT_PARAMETERS['droop_ratio'].range_text()}")
  gait_flag("--amp-h", "amp_h_deg", "horizontal amplitude A_H,")
  gait_flag("--xi-h", "xi_h", "horizontal waves per body")
  gait_flag("--amp-v", "amp_v_deg", "vertical amplitude A_V,")
  gait_flag("--xi-v", "xi_v", "vertical waves per body")
  p.add_argument("--omega", type=float, default=None,
                 help="gait frequency, Hz (default: the fastest the servo tracks, see "
                 "docs/model_values.md)")
  p.add_argument("--cycles", type=int, default=None,
                 help="gait cycles per episode [2, 1000] (default 3 flat, 10 posts)")
  p.add_argument("--n-ic", "--n-episodes", dest="n_ic", type=int, default=2,
                 help="initial conditions (episodes) [1, 100000]")
  p.add_argument("--backend", default="auto", choices=("auto", *NAMES),
                 help="auto: " + AUTO_HELP)
  p.add_argument("--seed", type=int, default=0, help="seed of the initial conditions")
  p.add_argument("--dt", type=float, default=None,
                 help=f"time step, s, in (0, {MAX_DT:g}] (default 0.002; docs/numerics.md "
                 "gives the accuracy of 3-5 ms)")
  p.add_argument("--work", default="absolute", choices=("absolute", "signed"),
                 help="cable work in the cost of transport")
  p.add_argument("--phase-reference", default=None, choices=("body_position", "plane_index"))
  _add_physical_arguments(p)
  p.add_argument("--force", action="store_true", help="run a job of more than 1e11 steps")


def _add_physical_arguments(p) -> None:
  p.add_argument("--profile", default=None,
                 help="physical parameter profile: calibrated (default) or uncalibrated")
  p.add_argument("--set", dest="set_values", action="append", default=[], metavar="NAME=VALUE",
                 help="set a physical parameter, e.g. --set yaw_limit_deg=60 (repeatable; "
                 "names and ranges: docs/physical_parameters.md)")


def _physical(args):
  """The profile with the --set values, validated."""
  from mjx_sidewind import physics
  return physics.with_values(physics.profile(args.profile),
                             physics.parse_assignments(args.set_values))


def _json(result: dict) -> str:
  """`result` as strict JSON (`calibrate.to_json`: NaN and infinities become null); a spread
  (`*_std`) of fewer than experiments.MIN_SPREAD_N episodes whose mean exists says "n < 3"."""
  from mjx_sidewind.calibrate import to_json  # noqa: PLC0415 (jax is loaded by then)
  from mjx_sidewind.experiments import MIN_SPREAD_N  # noqa: PLC0415

  def mean_of(key):
    base = key.removesuffix("_std")
    return result.get(base, result.get(base + "_mean"))
  small = {k: f"n < {MIN_SPREAD_N}" for k, v in result.items()
           if k.endswith("_std") and isinstance(v, float) and math.isnan(v)
           and isinstance(mean_of(k), float) and math.isfinite(mean_of(k))}
  return to_json({**result, **small}, indent=2)


def _scene(terrain: str) -> str:
  """The scene's name in a table's first line."""
  return {"flat": "flat ground", "posts": "post row"}.get(terrain, f"{terrain} terrain")


def _print_table(result: dict, per_cycle) -> None:
  from mjx_sidewind.experiments import spread_text  # noqa: PLC0415
  print(f"{_scene(result['terrain'])}, backend {result['backend']} ({result['device']}), "
        f"dt {result['dt_s'] * 1e3:g} ms, gait period {result['gait_period_s']:.2f} s, "
        f"G {result['gait']['G']:g}, {result['n_episodes']} episodes x {result['cycles']} cycles "
        f"in {result['wall_s']:.1f} s")
  if result["terrain"] == "flat":
    print("centre-of-geometry displacement per cycle (cycles 2.., m; cycle 1 settles):")
    print("episode " + " ".join(f"{'c' + str(c + 2):>7}" for c in range(per_cycle.shape[1])))
    for e, row in enumerate(per_cycle):
      print(f"{e:7d} " + " ".join(f"{x:7.3f}" for x in row))
  speed_bl = result["speed_bl_per_cycle"]
  rows = [("speed", spread_text(result["speed_m_per_cycle"], result["speed_m_per_cycle_std"], 3,
                                "m/cycle") + (f" = {speed_bl:.3f} body lengths/cycle"
                                              if math.isfinite(speed_bl) else "")),
          ("cost of transport", spread_text(result["cost_of_transport"],
                                            result["cost_of_transport_std"], 2)
           + f" ({result['work']} work)"),
          ("body wavelength", f"{result['wavelength_per_wave_m']:.3f} m per commanded wave "
           f"({result['wavelength_m']:.3f} m per fitted wave)"),
          ("contact-pattern error", f"{result['contact_pattern_error']:.3f} of module-samples "
           f"({result['contact_patches']:.2f} patches, slip {result['slip_speed_m_per_s']:.3f} "
           "m/s)")]
  if result["terrain"] == "posts":
    lo, hi = result["traverse_probability_ci"]
    rows += [("spacing", f"{result['spacing_m']:.3f} m (spacing/wavelength "
              f"{result['spacing_m'] / result['wavelength_per_wave_m']:.2f})"),
             ("traverse probability", f"{result['traverse_probability']:.3f} "
              f"(95% Wilson {lo:.3f}-{hi:.3f}), {result['n_success']}/{result['n_episodes']}, "
              f"{result['n_jammed']} jammed"),
             ("cycles to traverse", spread_text(result["cycles_to_traverse_mean"],
                                                result["cycles_to_traverse_std"], 2)),
             ("reorientation", spread_text(result["reorientation_deg_mean"],
                                           result["reorientation_deg_std"], 1, "deg")
              + " (circular mean and s.d.)")]
  rows.append(("unstable episodes", str(result["n_unstable"])))
  for name, value in rows:
    print(f"  {name:22s} {value}")


def _check_run_flags(args) -> tuple[int, dict]:
  """`run`'s (and `show`'s) flags, each checked against its range (params.GAIT_PARAMETERS,
  SCENE_PARAMETERS, terrain_params.PARAMETERS) before jax or MuJoCo is imported, so that
  a bad flag is refused at once: (cycles, SimConfig keyword arguments)."""
  from mjx_sidewind.params import GAIT_PARAMETERS, SCENE_PARAMETERS, SimConfig
  from mjx_sidewind.validate import check_int_range, check_range

  family = args.terrain not in DEFAULT_CYCLES
  _terrain_values(args)  # validated before any simulation; unused flags refused
  cycles = ((TERRAIN_CYCLES if family else DEFAULT_CYCLES[args.terrain]) if args.cycles is None
            else args.cycles)
  check_int_range("--cycles", cycles, 2, 1000)
  check_int_range("--n-ic", args.n_ic, 1, 100_000)
  check_int_range("--seed", args.seed, 0, 2**32 - 1)
  flags = {"--G": ("G", args.G), "--G-v": ("G_v", args.G_v),
           "--droop-ratio": ("droop_ratio", args.droop_ratio),
           "--amp-h (deg)": ("amp_h_deg", args.amp_h), "--xi-h": ("xi_h", args.xi_h),
           "--amp-v (deg)": ("amp_v_deg", args.amp_v), "--xi-v": ("xi_v", args.xi_v),
           "--omega (Hz)": ("omega", args.omega)}
  rows = dict(GAIT_PARAMETERS, spacing=SCENE_PARAMETERS["spacing"])
  if args.terrain == "posts":
    flags["--spacing"] = ("spacing", args.spacing)
  for flag, (name, value) in flags.items():
    row = rows[name]
    if value is not None:
      check_range(flag, value, row.low, row.high, low_inclusive=row.low_inclusive)
  sim_kwargs = {k: v for k, v in (("dt", args.dt), ("phase_reference", args.phase_reference))
                if v is not None}
  SimConfig(**sim_kwargs)  # checks --dt
  return cycles, sim_kwargs


def _episode_batch(args):
  """The episodes `run` (and `show`) runs from its flags (`_check_run_flags`):
  (experiments.EpisodeBatch, backend)."""
  cycles, sim_kwargs = _check_run_flags(args)  # before the imports of jax and MuJoCo
  from mjx_sidewind import experiments as ex
  from mjx_sidewind.gait import trackable_frequency
  from mjx_sidewind.params import (GAIT_PARAMETERS, REEL_SPEED_MARGIN, SimConfig,
                                   gait_from_values, vertical_strategy)
  from mjx_sidewind import backends
  from mjx_sidewind.rollout import step_progress
  from mjx_sidewind.sweep import compiles_of, job_size
  from mjx_sidewind import terrain_experiment as te
  from mjx_sidewind.validate import check_range

  family = args.terrain not in DEFAULT_CYCLES
  land = _terrain_values(args) if family else None
  physical = _physical(args)
  if args.dt is not None:
    _check_dt(args.dt, physical)
  values = {"amp_h_deg": args.amp_h, "xi_h": args.xi_h, "amp_v_deg": args.amp_v,
            "xi_v": args.xi_v, "G": args.G, "G_v": args.G_v,
            **vertical_strategy(args.vertical_strategy, args.droop_ratio)}
  gait = gait_from_values(values, 1.0 if args.omega is None else args.omega)
  if args.omega is None:
    omega = trackable_frequency(physical, gait, REEL_SPEED_MARGIN)
    check_range("the gait frequency derived from the amplitudes and the reel speed (give "
                "--omega to choose one), Hz", omega, 0.0, GAIT_PARAMETERS["omega"].high,
                low_inclusive=False)
    gait = gait._replace(omega=omega)
  backend = backends.auto() if args.backend == "auto" else args.backend
  # The post row's travel direction is calibrated here (CPU MuJoCo, its steps counted).
  with step_progress("travel direction (CPU MuJoCo)", disable=args.terrain != "posts"):
    if family:
      batch = te.terrain_batch(gait, args.terrain, land, args.n_ic, args.seed, cycles,
                               physical, SimConfig(**sim_kwargs))
    else:
      batch = ex.episode_batch(gait, args.terrain, args.n_ic, args.seed, cycles, args.spacing,
                               physical, SimConfig(**sim_kwargs), args.work)
  steps = batch.horizon[0] * batch.horizon[1]
  print(job_size(args.n_ic, steps, backend, args.force, 0,
                 compiles_of(backend, batch.experiment.stops_decided)), file=sys.stderr)
  if args.terrain == "posts":
    warning = ex.reach_warning(cycles, ex.InitialConditionRanges().distance[0], "--cycles")
    if warning:
      print(warning, file=sys.stderr)
  return batch, backend


def _check_dt(dt: float, physical) -> None:
  """--dt in (0, params.MAX_DT], and small enough for the time constants of `physical`;
  errors name --dt."""
  from mjx_sidewind import physics
  from mjx_sidewind.params import MAX_DT
  from mjx_sidewind.validate import check_range

  check_range("--dt", dt, 0.0, MAX_DT, low_inclusive=False)
  try:
    physics.validate(physical, dt=dt)
  except ValueError as err:
    raise ValueError(f"--dt {dt:g} is too large for these physical values: {err}") from None


def _run(args) -> int:
  batch, backend = _episode_batch(args)  # the flags checked first, then jax and MuJoCo loaded
  import numpy as np

  from mjx_sidewind import physics
  from mjx_sidewind import terrain_experiment as te
  from mjx_sidewind.experiments import summarize
  from mjx_sidewind.params import gait_values
  from mjx_sidewind import backends
  from mjx_sidewind.rollout import step_progress

  gait, horizon, cycles = batch.gait, batch.horizon, batch.experiment.cfg.n_cycles
  start = time.perf_counter()
  with step_progress(f"run ({backend})", args.n_ic * horizon[0] * horizon[1]):
    m = batch.experiment.run(batch.gaits(), batch.ic, backend, horizon)
  wall = time.perf_counter() - start
  family = args.terrain not in DEFAULT_CYCLES
  summary = te.summarize(m) if family else summarize(m, args.terrain)
  result = {"terrain": args.terrain, "backend": backend,
            "device": backends.get(backend).device_description(),
            "dt_s": batch.simulator.sim.dt, "cycles": cycles, "seed": args.seed,
            "work": args.work, "gait": gait_values(gait),
            "gait_period_s": 1.0 / gait.omega,
            "profile": args.profile or physics.DEFAULT_PROFILE,
            "set": physics.parse_assignments(args.set_values),
            "physical": physics.as_dict(batch.simulator.physical),
            **summary,
            "wall_s": wall, "env_steps_per_s": args.n_ic * horizon[0] * horizon[1] / wall}
  if family:
    result.update(terrain_params=_terrain_values(args)._asdict(),
                  travel_offset_deg=math.degrees(batch.travel_offset))
    print(_json(result) if args.json else te.format_summary(result))
    return 0
  if args.terrain == "posts":
    result["spacing_m"] = args.spacing
    result["travel_offset_deg"] = math.degrees(batch.travel_offset)
  else:
    result["per_cycle_displacement_m"] = m.per_cycle_displacement_m.tolist()
  if args.json:
    print(_json(result))
  else:
    _print_table(result, np.asarray(m.per_cycle_displacement_m))
  return 0


def _add_tune_parser(sub) -> None:
  from mjx_sidewind.backends import NAMES
  from mjx_sidewind.tune import BOUNDS, ESTIMATORS as tune_estimators, OBJECTIVES, TuneConfig
  d = TuneConfig()
  p = sub.add_parser("tune", help="tune gait parameters by gradient ascent through the simulation",
                     description="Optimizes gait parameters and compliance with optax, by "
                     "forward-mode gradients through MJX or randomized smoothing on any "
                     "backend; reports the true metric on held-out initial conditions.")
  p.add_argument("--objective", default=d.objective, choices=tuple(OBJECTIVES))
  p.add_argument("--params", nargs="+", default=list(d.params), choices=tuple(BOUNDS))
  p.add_argument("--iterations", type=int, default=d.iterations)
  p.add_argument("--learning-rate", type=float, default=d.learning_rate)
  p.add_argument("--n-ic", type=int, default=d.n_ic, help="initial conditions per gradient")
  p.add_argument("--horizon-cycles", type=float, default=d.horizon_cycles)
  p.add_argument("--settle-cycles", type=float, default=d.settle_cycles)
  p.add_argument("--start-amp-h", type=float, default=None, help="starting A_H, deg")
  p.add_argument("--start-G", type=float, default=None, help="starting G")
  p.add_argument("--heldout-n", type=int, default=d.heldout_n)
  p.add_argument("--estimator", default=None, choices=tune_estimators,
                 help="forward: forward-mode gradients through MJX; smoothing: randomized "
                 "smoothing from batched rollouts on --backend (default: forward on a GPU or "
                 "TPU, smoothing on a CPU, where forward mode compiles for minutes)")
  p.add_argument("--smoothing-sigma", type=float, default=d.smoothing_sigma,
                 help="std of the smoothing perturbations (logit space)")
  p.add_argument("--smoothing-pairs", type=int, default=d.smoothing_pairs,
                 help="antithetic pairs per smoothed gradient")
  p.add_argument("--backend", default="auto", choices=("auto", *NAMES),
                 help="backend of the held-out evaluation and of the smoothing rollouts "
                 "(forward-mode gradients always run MJX)")
  p.add_argument("--baseline", action="store_true",
                 help="also run random search and CMA-ES, each with the same simulated-step "
                 "budget")
  p.add_argument("--figure", default=None, help="write the objective/parameter figure here")
  p.add_argument("--seed", type=int, default=0)
  _add_physical_arguments(p)
  p.add_argument("--json", action="store_true")


def _tune(args) -> int:
  from mjx_sidewind import tune
  from mjx_sidewind import backends
  from mjx_sidewind.rollout import Simulator
  from mjx_sidewind.validate import check_int_range, check_output_file

  backend = backends.auto() if args.backend == "auto" else args.backend
  estimator = args.estimator or tune.default_estimator()
  cfg = tune.TuneConfig(objective=args.objective, params=tuple(args.params),
                        iterations=args.iterations, learning_rate=args.learning_rate,
                        n_ic=args.n_ic, horizon_cycles=args.horizon_cycles,
                        settle_cycles=args.settle_cycles, heldout_n=args.heldout_n,
                        seed=args.seed, estimator=estimator,
                        backend=backends.GRADIENT if estimator == "forward" else backend,
                        smoothing_sigma=args.smoothing_sigma,
                        smoothing_pairs=args.smoothing_pairs)
  check_int_range("--seed", args.seed, 0, 2**32 - 2)  # random search takes seed + 1
  check_output_file("--figure", args.figure, (".png", ".svg", ".pdf"))
  physical = _physical(args)
  start = tune.start_gait(physical, args.start_amp_h, args.start_G, cfg.params)
  tuner = tune.Tuner(cfg, sim=Simulator(terrain=cfg.terrain, physical=physical), start=start)

  def log(r):
    if not args.json:
      params = " ".join(f"{k}={v:.4g}" for k, v in r["params"].items())
      print(f"iter {r['iteration']:3d}  objective {r['objective']:.5g}  |grad| "
            f"{r['grad_norm']:.3g}  {params}  ({r['wall_s']:.1f} s)", flush=True)

  result = tuner.run(log)
  initial, name = tuner.heldout_metric(result["params_initial"], backend)
  final, _ = tuner.heldout_metric(result["params_final"], backend)
  result.update({"heldout_metric": name, "heldout_metric_initial": initial,
                 "heldout_metric_final": final, "heldout_backend": backend,
                 "heldout_n": cfg.heldout_n})
  if args.baseline:
    budget = result["steps_per_iteration"] * len(result["history"])
    candidates = max(1, budget // tuner.steps_per_evaluation)
    for key, search in (("random_search", tune.random_search), ("cma_es", tune.cma_es)):
      found = search(tuner, candidates, args.seed + 1)
      found["heldout_metric"] = (tuner.heldout_metric(found["params"], backend)[0]
                                 if found["params"] is not None else float("nan"))
      result[key] = found
  if args.json:
    print(_json(result), flush=True)
  else:
    print(f"held-out {name}: {initial:.4g} (initial) -> {final:.4g} (tuned), "
          f"{cfg.heldout_n} initial conditions on {backend}")
    if args.baseline:
      for key, label in (("random_search", "random search"), ("cma_es", "CMA-ES")):
        s = result[key]
        print(f"{label}, {len(s['objectives'])} candidates ({s['steps']} env-steps): best "
              f"objective {s['best_objective']:.4g}, held-out {name} {s['heldout_metric']:.4g}")
  if args.figure:  # after the result is printed: a failure here loses nothing
    sys.stdout.flush()
    tune.plot_history(result, args.figure)
  return 0


def _add_calibrate_parser(sub) -> None:
  from mjx_sidewind.calibrate import CalibrationConfig
  from mjx_sidewind.backends import AUTO_HELP, NAMES
  d = CalibrationConfig()
  p = sub.add_parser("calibrate", help="identify the unknown physical parameters from the "
                     "source's flat-ground data",
                     description="Sobol design over the unknowns (model §7) then least-squares "
                     "refinement against the source's flat-ground speeds, cost-of-transport "
                     "trend and body wavelengths; prints the identified values, their "
                     "uncertainty and every target, source vs model. Exit 1 when the best "
                     "misfit exceeds --max-objective.")
  p.add_argument("--quick", action="store_true",
                 help="a CI-sized run (4 design points, 1 IC, 2 cycles, 1 refinement step)")
  p.add_argument("--n-design", type=int, default=None, help=f"Sobol points ({d.n_design})")
  p.add_argument("--n-ic", type=int, default=None,
                 help=f"initial conditions per parameter set and condition ({d.n_ic})")
  p.add_argument("--cycles", type=int, default=None, help=f"gait cycles per episode "
                 f"({d.n_cycles}: the first settles)")
  p.add_argument("--refine-iterations", type=int, default=None,
                 help=f"least-squares iterations after the design ({d.refine_iterations})")
  p.add_argument("--points-per-batch", type=int, default=None,
                 help=f"parameter sets per batch ({d.points_per_batch})")
  p.add_argument("--backend", default="auto", choices=("auto", *NAMES),
                 help="auto: " + AUTO_HELP)
  p.add_argument("--seed", type=int, default=0, help="seed of the design and the ICs")
  p.add_argument("--max-objective", type=float, default=None,
                 help="exit 1 if the best misfit (sum of squared residuals) is larger; "
                 "finite, > 0")
  p.add_argument("--figure", default=None, help="model vs source figure (.png/.svg/.pdf)")
  p.add_argument("--out", default=None, help="write the full result (JSON) here")
  p.add_argument("--checkpoint", default=None,
                 help="keep the design stage in this file (JSON); a rerun with the same "
                 "settings resumes from it, one with others is refused")
  p.add_argument("--quiet", action="store_true", help="no progress messages")
  p.add_argument("--json", action="store_true", help="print the result as JSON")


def _calibrate(args) -> int:
  import dataclasses

  from mjx_sidewind import calibrate
  from mjx_sidewind.files import write_text
  from mjx_sidewind.validate import check_output_file, check_range

  sizes = dict(calibrate.QUICK) if args.quick else {}
  for name in ("n_design", "n_ic", "refine_iterations", "points_per_batch"):
    if getattr(args, name) is not None:
      sizes[name] = getattr(args, name)
  if args.cycles is not None:
    sizes["n_cycles"] = args.cycles
  cfg = dataclasses.replace(calibrate.CalibrationConfig(backend=args.backend, seed=args.seed),
                            **sizes)
  if args.max_objective is not None:
    check_range("--max-objective", args.max_objective, 0.0, math.inf, low_inclusive=False,
                high_inclusive=False)
  # Every destination before any work (the checkpoint's contents too: `calibrate`).
  check_output_file("--figure", args.figure, (".png", ".svg", ".pdf"))
  check_output_file("--out", args.out)
  check_output_file("--checkpoint", args.checkpoint)
  from mjx_sidewind.rollout import step_progress
  with step_progress("calibrate: simulated steps (CPU MuJoCo)", disable=args.quiet):
    result = calibrate.calibrate(cfg, quiet=args.quiet, checkpoint=args.checkpoint)
  text = calibrate.to_json(result)
  if args.json:
    print(text, flush=True)
  else:
    calibrate.print_summary(result)
    sys.stdout.flush()
  if args.out is not None:
    write_text(args.out, text)
  if args.figure:
    calibrate.plot(result, args.figure)
  if args.max_objective is not None and result["objective"] > args.max_objective:
    print(f"mjx-sidewind: calibration misfit {result['objective']:.3g} exceeds "
          f"--max-objective {args.max_objective:g}", file=sys.stderr)
    return EXIT_CHECK_FAILED
  return 0


def _add_sweep_parser(sub) -> None:
  from mjx_sidewind import physics
  from mjx_sidewind.backends import AUTO_HELP, NAMES
  from mjx_sidewind.sweep import MAX_SHARDS, MAX_STEPS
  from mjx_sidewind.params import MAX_DT
  p = sub.add_parser("sweep", help=COMMANDS["sweep"],
                     description="Runs a sweep file's grid x initial conditions in fixed-size "
                     "batches into DIR (results.nc); rerun the same command to resume.")
  p.add_argument("file", nargs="+", help="sweep file (TOML), e.g. sweeps/posts_G_spacing.toml, "
                 "or the name of a packaged one, e.g. posts_demo_ci (docs/sweeps.md lists "
                 "them); several run one after another in this process (one start-up)")
  p.add_argument("--out", required=True, help="results directory; with several files, "
                 "DIR/<file name without .toml> for each")
  p.add_argument("--backend", default="auto", choices=("auto", *NAMES),
                 help="auto: " + AUTO_HELP)
  p.add_argument("--batch-size", type=int, default=None,
                 help="episodes per compiled batch (default: from the device)")
  p.add_argument("--n-ic", type=int, default=None,
                 help="initial conditions per cell, replacing the file's initial_conditions.n")
  p.add_argument("--set", dest="set_values", action="append", default=[], metavar="NAME=VALUE",
                 help="replace a fixed physical value, e.g. --set ground_friction=0.5 "
                 "(repeatable; names, units and ranges: physics.PARAMETERS; not of a "
                 "parameter in [grid])")
  p.add_argument("--profile", default=None,
                 help=f"physical profile of the values not named ({', '.join(physics.PROFILES)}),"
                 f" replacing the file's (default: the file's, else {physics.DEFAULT_PROFILE})")
  p.add_argument("--dt", type=float, default=None,
                 help=f"physics and control step, s, in (0, {MAX_DT:g}], replacing the file's "
                 "(default: the file's, else 0.002; docs/numerics.md gives the accuracy "
                 "of 3-5 ms)")
  p.add_argument("--quiet", action="store_true", help="no progress bar or messages")
  p.add_argument("--force", action="store_true",
                 help=f"start a sweep of more than {MAX_STEPS:.0e} simulated steps")
  p.add_argument("--run-decided", action="store_true",
                 help="keep stepping episodes whose outcome is decided (by default they stop: "
                 "the metrics are the same, bit for bit on CPU MuJoCo and MuJoCo Warp; "
                 "docs/experiments.md, \"Decided episodes\"); recorded in the manifest")
  p.add_argument("--shard", default=None, metavar="I/N",
                 help="run only batches k with k %% N == I (0 <= I < N) into the shared DIR, "
                 "e.g. $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT")
  p.add_argument("--ray", default=None, metavar="ADDRESS",
                 help="run the shards as tasks on this Ray cluster ('auto', 'HOST:PORT', or "
                 "'local' for one on this host); needs the 'ray' extra")
  p.add_argument("--shards", type=int, default=None,
                 help="with --ray: number of shards [1, %d] (default: the cluster's GPUs, "
                 "else its CPUs)" % MAX_SHARDS)


def _parse_shard(text: str) -> tuple[int, int]:
  """`--shard I/N` as (I, N), 0 <= I < N."""
  from mjx_sidewind.sweep import MAX_SHARDS
  from mjx_sidewind.validate import check_int_range
  try:
    i, n = (int(x) for x in text.split("/"))
  except ValueError:
    raise ValueError(f"--shard must be I/N, two integers with 0 <= I < N, got {text!r}") from None
  check_int_range("--shard N", n, 1, MAX_SHARDS)
  check_int_range("--shard I", i, 0, n - 1)
  return i, n


def _sweep(args) -> int:
  import pathlib

  from mjx_sidewind import physics
  from mjx_sidewind.resources import resolve_sweep

  paths = [str(resolve_sweep(f)) for f in args.file]
  outs = ([args.out] if len(paths) == 1 else
          [str(pathlib.Path(args.out) / pathlib.Path(p).stem) for p in paths])
  if len(set(outs)) < len(outs):
    raise ValueError("two sweep files of one name would share an --out directory: "
                     f"{', '.join(args.file)}")
  physical = physics.parse_assignments(args.set_values)
  if args.ray is not None:
    if args.shard is not None:
      raise ValueError("--shard and --ray exclude each other: with --ray, Ray runs every shard")
    if args.run_decided or args.dt is not None:
      raise ValueError("--run-decided and --dt are not offered with --ray")
  elif args.shards is not None:
    raise ValueError("--shards needs --ray (one shard alone is --shard I/N)")
  shard = None if args.shard is None else _parse_shard(args.shard)
  from mjx_sidewind.sweep_file import load_sweep
  # Every file parsed and checked before any of them runs.
  sweeps = [load_sweep(p, args.n_ic, physical, args.profile, args.dt) for p in paths]
  if args.ray is not None:
    from mjx_sidewind import cluster
    for path, out in zip(paths, outs):
      cluster.run_ray(path, out, args.ray, args.backend, args.batch_size, args.n_ic,
                      args.shards, args.quiet, physical, args.profile, args.force)
    return 0
  from mjx_sidewind.dataset import cell_table
  from mjx_sidewind.sweep import open_run
  try:
    for sweep, out in zip(sweeps, outs):
      ds = open_run(sweep, out, args.backend, args.batch_size, args.quiet, args.force,
                    not args.run_decided).run(shard)
      if ds is not None and not args.quiet:
        print(cell_table(ds), flush=True)
  except KeyboardInterrupt:
    print("interrupted: rerun the same command to resume", file=sys.stderr)
    return EXIT_INTERRUPTED
  return 0


def _add_plot_parser(sub) -> None:
  p = sub.add_parser("plot", help=COMMANDS["plot"],
                     description="Draws the figures of a sweep from DIR/results.nc "
                     "(PNG and SVG).")
  p.add_argument("dir", help="results directory of `mjx-sidewind sweep`")
  p.add_argument("--out", default=None, help="figure directory (default DIR/figures)")


def _plot(args) -> int:
  import pathlib

  from mjx_sidewind.dataset import load_results
  from mjx_sidewind.plots import plot_sweep
  from mjx_sidewind.store import RESULTS, check_writable

  ds = load_results(pathlib.Path(args.dir) / RESULTS)
  out = pathlib.Path(args.out or pathlib.Path(args.dir) / "figures")
  check_writable(out, "--out")
  for f in plot_sweep(ds, out):
    print(f)
  return 0


def _add_crosscheck_parser(sub) -> None:
  from mjx_sidewind.crosscheck import DEFAULT_SAMPLES
  p = sub.add_parser("crosscheck", help=COMMANDS["crosscheck"],
                     description="Re-runs a seeded random sample of a finished sweep's episodes "
                     "on the other backend (MJX or Warp <-> C MuJoCo), compares outcomes and "
                     "statistics, writes DIR/crosscheck.md and .json. Exit status: 0 "
                     "agreement, 1 disagreement, 2 bad input, 3 an I/O failure.")
  p.add_argument("dir", help="results directory of a finished sweep")
  p.add_argument("--samples", type=int, default=None,
                 help=f"episodes to re-run (default: min({DEFAULT_SAMPLES}, all))")
  p.add_argument("--seed", type=int, default=0, help="seed of the sample")
  p.add_argument("--override", "--set", dest="override", action="append", default=None,
                 metavar="NAME=VALUE",
                 help="change a physical value on the re-run side only, e.g. "
                 "ground_friction=0.3 (a negative control: the check should fail); repeatable")
  p.add_argument("--batch-size", type=int, default=None,
                 help="episodes per re-run batch (default: from the backend)")
  p.add_argument("--cell", default=None, metavar="NAME=VALUE,...",
                 help="sample only this grid cell, e.g. 'G=0,spacing=0.6' (report: "
                 "crosscheck_cell_*.md)")
  p.add_argument("--json", action="store_true", help="print the summary as JSON")
  p.add_argument("--quiet", action="store_true", help="no progress messages")


def _crosscheck(args) -> int:
  import json

  from mjx_sidewind import crosscheck, physics

  result = crosscheck.crosscheck(args.dir, args.samples, args.seed,
                                 physics.parse_assignments(args.override or (), "--override"),
                                 args.batch_size, quiet=args.quiet, cell=args.cell)
  if args.json:
    print(json.dumps(crosscheck.summary(result), indent=2, allow_nan=False, default=str))
  else:
    print(crosscheck.report(result))
  return 0 if result["passed"] else EXIT_CHECK_FAILED


def _add_show_parser(sub) -> None:
  from mjx_sidewind import show
  p = sub.add_parser("show", help=COMMANDS["show"],
                     description=show.__doc__.split("\n\n", 1)[1].split("\n\nOutputs")[0]
                     .replace("%", "%%"))
  add_run_arguments(p)
  p.add_argument("--episode", type=int, default=0,
                 help="which of run's --n-ic episodes [0, n_ic - 1] (default 0)")
  p.add_argument("--sweep", default=None, metavar="DIR",
                 help="replay an episode of this finished sweep instead (its flags only)")
  p.add_argument("--cell", default=None, help="with --sweep: the cell, an index or "
                 "NAME=VALUE,... of every swept parameter, e.g. 'G=1,spacing=0.6'")
  p.add_argument("--ic", type=int, default=0, help="with --sweep: the cell's IC index")
  p.add_argument("--out", default=None, metavar="FILE.gif",
                 help="write the video (GIF) here")
  p.add_argument("--save", default=None, metavar="FILE.nc",
                 help="write the full trajectory (netCDF) here")
  p.add_argument("--mjcf", default=None, metavar="FILE.xml",
                 help="write the episode's model (MJCF) here")
  p.add_argument("--every", type=int, default=1,
                 help="one frame per this many samples [1, 1000] (20 samples per cycle)")
  p.add_argument("--fps", type=float, default=20.0, help="frames per second (1, 100]")
  p.add_argument("--size", default="320x240", metavar="WxH", help="frame size, pixels")
  p.add_argument("--camera", default="auto", choices=show.CAMERAS,
                 help="follow: the camera follows the body; row: fixed over the post row, "
                 "looking down, framing the whole path; auto (default): row at a post row, "
                 "else follow")
  p.add_argument("--json", action="store_true", help="print the result as JSON")


def _parse_size(text: str) -> tuple[int, int]:
  """`--size WxH` as (height, width), each in [16, show.MAX_PIXELS]."""
  from mjx_sidewind.show import MAX_PIXELS
  from mjx_sidewind.validate import check_int_range
  try:
    w, h = (int(x) for x in text.lower().split("x"))
  except ValueError:
    raise ValueError(f"--size must be WxH in pixels, e.g. 320x240, got {text!r}") from None
  check_int_range("--size width", w, 16, MAX_PIXELS)
  check_int_range("--size height", h, 16, MAX_PIXELS)
  return h, w


def _show(args) -> int:
  import json

  import numpy as np

  from mjx_sidewind import backends, physics
  from mjx_sidewind import show
  from mjx_sidewind.files import write_netcdf, write_text
  from mjx_sidewind.params import gait_values
  from mjx_sidewind.validate import check_int_range, check_output_file, check_range

  for flag, path, suffix in (("--out", args.out, ".gif"), ("--save", args.save, ".nc"),
                             ("--mjcf", args.mjcf, ".xml")):
    check_output_file(flag, path, (suffix,))
  if not (args.out or args.save or args.mjcf or args.json):
    raise ValueError("show writes --out FILE.gif, --save FILE.nc or --mjcf FILE.xml (or "
                     "prints --json): name at least one")
  if args.backend not in ("auto", backends.HOST):
    raise ValueError(f"--backend {args.backend}: show runs episodes on CPU MuJoCo "
                     "(mujoco), which records qpos")
  check_int_range("--every", args.every, 1, 1000)
  check_range("--fps", args.fps, 1.0, 100.0, low_inclusive=False)
  size = _parse_size(args.size)
  if args.sweep is None and args.cell is not None:
    raise ValueError("--cell and --ic need --sweep DIR")
  try:
    platform = show.gl_platform() if args.out else None  # fail before simulating
  except RuntimeError as err:
    print(f"mjx-sidewind: error: {err}", file=sys.stderr)
    return EXIT_CHECK_FAILED
  if args.sweep is None:
    batch, _ = _episode_batch(args)
    source = {"kind": "run", "terrain": args.terrain, "seed": args.seed, "n_ic": args.n_ic,
              "cycles": batch.experiment.cfg.n_cycles,
              "gait": gait_values(batch.gait),
              "spacing_m": args.spacing if args.terrain == "posts" else None,
              "profile": args.profile or physics.DEFAULT_PROFILE,
              "set": physics.parse_assignments(args.set_values)}
    ep = show.from_batch(batch, args.episode, source)
  else:
    ep = show.from_sweep(args.sweep, args.cell if args.cell is not None else "0", args.ic)
  from mjx_sidewind.rollout import step_progress
  with step_progress("episode (CPU MuJoCo)", ep.horizon[0] * ep.horizon[1]):
    traj, metrics = show.simulate(ep)
  result = {"source": ep.source, "n_samples": int(len(traj.time)),
            "metrics": {k: show.json_float(v) for k, v in metrics._asdict().items()
                        if np.ndim(v) == 0}}
  if ep.stored is not None:
    same = show.metrics_equal(ep.stored, metrics)
    result["matches_sweep"] = bool(same)
    if not same and ep.sweep_backend == backends.HOST:
      print("mjx-sidewind: warning: the replay's metrics differ from the sweep's stored ones "
            "(was the sweep run by another version?)", file=sys.stderr)
  if args.save:
    write_netcdf(args.save, show.trajectory_dataset(ep, traj, metrics))
    result["save"] = args.save
  if args.mjcf:
    write_text(args.mjcf, show.model_xml(ep))
    result["mjcf"] = args.mjcf
  if args.out:
    posts = show.post_positions(ep)
    camera = args.camera if args.camera != "auto" else ("row" if len(posts) else "follow")
    frames = show.render_frames(show.episode_model(ep), traj.qpos, posts, traj.markers,
                                traj.time, platform, size, args.every, camera=camera)
    show.write_gif(frames, args.out, args.fps)
    result.update(out=args.out, frames=int(len(frames)), gl_platform=platform, camera=camera)
  if args.json:
    print(json.dumps(result, indent=2))
  else:
    for key in ("out", "save", "mjcf"):
      if key in result:
        print(result[key])
    if "out" in result:
      print(f"{result['frames']} frames, {size[1]}x{size[0]}, OpenGL platform {platform}")
    if "matches_sweep" in result:
      print("metrics equal the sweep's stored ones" if result["matches_sweep"] else
            f"metrics differ from the sweep's ({ep.sweep_backend} there, CPU MuJoCo here)")
  return 0


def _add_terrain_sweep_parser(sub) -> None:
  from mjx_sidewind import terrain_sweep
  from mjx_sidewind.backends import HOST, NAMES
  p = sub.add_parser("terrain-sweep", help=COMMANDS["terrain-sweep"],
                     description=terrain_sweep.__doc__.splitlines()[0])
  p.add_argument("file", help="terrain sweep file (TOML), e.g. sweeps/terrain/field_ci.toml, "
                 "or the name of a packaged one, e.g. field_ci")
  p.add_argument("--out", required=True, help="results directory (created); rerun the same "
                 "command to resume")
  p.add_argument("--backend", default=HOST, choices=NAMES)
  p.add_argument("--n-ic", type=int, default=None,
                 help="episodes per cell [1, 1000000] (replaces the file's)")
  p.add_argument("--force", action="store_true", help="run a job of more than 1e11 steps")
  p.add_argument("--quiet", action="store_true")


def _terrain_sweep(args) -> int:
  import numpy as np

  from mjx_sidewind import terrain_sweep
  from mjx_sidewind.dataset import IC_DIM
  from mjx_sidewind.resources import resolve_sweep
  from mjx_sidewind.validate import check_int_range

  sweep = terrain_sweep.load(resolve_sweep(args.file, terrain=True))
  if args.n_ic is not None:
    sweep["n_ic"] = check_int_range("--n-ic", args.n_ic, 1, 10**6)
  ds = terrain_sweep.run(sweep, args.out, args.backend, args.quiet, args.force)
  n = ds.sizes[IC_DIM]
  for c, cell in enumerate(sweep["cells"]):
    k = int(np.asarray(ds["success"]).reshape(-1, n)[c].sum())
    print(f"{cell}: success {k}/{n}")
  sys.stdout.flush()
  terrain_sweep.plot(ds, args.out)  # after the results are written and printed
  return 0


# One line per command for the top-level --help, which imports none of their modules.
COMMANDS = {
    "run": "run a batch of episodes and print the per-cell summary",
    "sweep": "run (or resume) a sweep file into a results directory",
    "plot": "draw a finished sweep's figures",
    "crosscheck": "re-run a sample of a sweep on the other backend and compare outcomes",
    "tune": "tune gait parameters by gradient ascent through the simulation",
    "calibrate": "identify the unknown physical parameters from the source's flat-ground data",
    "show": "one episode as a video, its trajectory and model",
    "terrain-sweep": "run a terrain sweep file (docs/terrain.md)",
}


def _command(name: str):
  """(add its parser to `sub`, handler) of a command."""
  return {"run": (_add_run_parser, _run), "sweep": (_add_sweep_parser, _sweep),
          "plot": (_add_plot_parser, _plot), "crosscheck": (_add_crosscheck_parser, _crosscheck),
          "tune": (_add_tune_parser, _tune), "calibrate": (_add_calibrate_parser, _calibrate),
          "show": (_add_show_parser, _show),
          "terrain-sweep": (_add_terrain_sweep_parser, _terrain_sweep)}[name]


def version() -> str:
  """This package's version from the installed distribution's metadata (the checkout's
  `mjx_sidewind.__version__` where it is not installed)."""
  import importlib.metadata  # noqa: PLC0415

  try:
    return importlib.metadata.version("mjx_sidewind")
  except importlib.metadata.PackageNotFoundError:
    import mjx_sidewind  # noqa: PLC0415

    return mjx_sidewind.__version__


def _parser(command: str | None) -> argparse.ArgumentParser:
  """The command line with `command`'s full parser, the others as one-line entries."""
  parser = argparse.ArgumentParser(prog="mjx-sidewind", description=__doc__)
  parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
  sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
  for name, text in COMMANDS.items():
    if name == command:
      _command(name)[0](sub)
      sub.choices[name].add_argument("--debug", action="store_true",
                                     help="on a failure, print its traceback too")
    else:
      sub.add_parser(name, help=text, add_help=False)
  return parser


def _failure(err: BaseException) -> tuple[int, str]:
  """The exit status of an exception escaping a command and its one-line message."""
  if isinstance(err, KeyboardInterrupt):
    return EXIT_INTERRUPTED, "interrupted"
  if isinstance(err, ValueError):
    return EXIT_BAD_INPUT, f"error: {err}"
  if isinstance(err, OSError):
    where = f": {err.filename}" if err.filename else ""
    return EXIT_ENVIRONMENT, f"error: {err.strerror or err}{where}"
  return EXIT_BUG, (f"unexpected error (a bug, please report it): {type(err).__name__}: "
                    f"{str(err).splitlines()[0] if str(err) else ''} (--debug shows the "
                    "traceback)")


def main(argv: list[str] | None = None) -> int:
  argv = sys.argv[1:] if argv is None else list(argv)
  # The command is the first word that is not an option; --help and --version before it
  # (or no command) need none of the simulator's modules.
  command = next((a for a in argv if not a.startswith("-")), None)
  args = _parser(command if command in COMMANDS else None).parse_args(argv)
  handler = _command(args.command)[1]
  try:
    return handler(args)
  except (Exception, KeyboardInterrupt) as err:  # noqa: BLE001 (each failure its exit status)
    status, message = _failure(err)
    if args.debug:
      traceback.print_exc()
    print(f"mjx-sidewind: {message}", file=sys.stderr)
    return status


if __name__ == "__main__":
  sys.exit(main())
