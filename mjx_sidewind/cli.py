"""Command line: `mjx-sidewind run` (a batch of episodes on flat ground or at a post row),
`sweep` (a sweep file into a results directory), `plot` (figures from one), `crosscheck`
(a sample of one re-run on the other backend), `tune` (gradient-based tuning of the gait),
`calibrate` (the unknown physical parameters from the source's flat-ground data) and
`show` (one episode as a video, its trajectory and model).

Exit status (README "Exit codes"): 0 done; 1 a check ran and failed (crosscheck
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
TERRAIN_CYCLES = 10  # a terrain family's band, SPEC §5.2's cycle limit (terrain_experiment)
EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT, EXIT_ENVIRONMENT, EXIT_BUG = 0, 1, 2, 3, 4
EXIT_INTERRUPTED = 130


def _add_run_parser(sub) -> None:
  p = sub.add_parser("run", help="run a batch of episodes and print the per-cell summary",
                     description="Runs episodes of the reference gait (or the one given) "
                     "from sampled initial conditions and prints the per-cell summary.")
  from mjx_sidewind.terrain import FAMILIES
  from mjx_sidewind.terrain_experiment import add_terrain_arguments
  add_run_arguments(p, ("flat", "posts", *FAMILIES))
  add_terrain_arguments(p)
  p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def add_run_arguments(p, terrains: tuple[str, ...] = ("flat", "posts")) -> None:
  """The episode flags of `run` (`show` takes them too, on `terrains` flat and posts)."""
  from mjx_sidewind.params import VERTICAL_STRATEGIES
  from mjx_sidewind.rollout import AUTO_BACKEND_HELP, BACKENDS
  p.add_argument("--terrain", default="flat", choices=terrains,
                 help="flat, posts (SPEC §5.2's row) or a terrain family (README "
                 "\"Heterogeneous terrain\")")
  p.add_argument("--spacing", type=float, default=0.70, help="post spacing, m (posts only)")
  p.add_argument("--G", type=float, default=0.0, help="compliance of horizontal joints [0, 3]")
  p.add_argument("--G-v", type=float, default=0.0, help="compliance of vertical joints [0, 3]")
  p.add_argument("--vertical-strategy", default="source", choices=tuple(VERTICAL_STRATEGIES),
                 help="how G_v loosens the vertical joints' cables (README \"Vertical "
                 "compliance\"); source: SPEC §4's law")
  p.add_argument("--droop-ratio", type=float, default=0.75,
                 help="asymmetric strategy: looseness toward drooping / G_v [0, 4]")
  p.add_argument("--amp-h", type=float, default=75.0, help="horizontal amplitude A_H, deg")
  p.add_argument("--xi-h", type=float, default=1.0, help="horizontal waves per body")
  p.add_argument("--amp-v", type=float, default=25.0, help="vertical amplitude A_V, deg")
  p.add_argument("--xi-v", type=float, default=1.0, help="vertical waves per body")
  p.add_argument("--omega", type=float, default=None,
                 help="gait frequency, Hz (default: the fastest the servo tracks, see README)")
  p.add_argument("--cycles", type=int, default=None,
                 help="gait cycles per episode [2, 1000] (default 3 flat, 10 posts)")
  p.add_argument("--n-ic", "--n-episodes", dest="n_ic", type=int, default=2,
                 help="initial conditions (episodes) [1, 100000]")
  p.add_argument("--backend", default="auto", choices=("auto", *BACKENDS),
                 help="auto: " + AUTO_BACKEND_HELP)
  p.add_argument("--seed", type=int, default=0, help="seed of the initial conditions")
  p.add_argument("--dt", type=float, default=None, help="time step, s (default 0.002)")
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
                 "names and ranges: README \"Physical parameters\")")


def _physical(args):
  """The profile with the --set values, validated."""
  from mjx_sidewind import physics
  return physics.with_values(physics.profile(args.profile),
                             physics.parse_assignments(args.set_values))


def _json(result: dict) -> str:
  """`result` as strict JSON (`calibrate.to_json`: NaN and infinities, e.g. the spread of
  one episode, become null)."""
  from mjx_sidewind.calibrate import to_json  # noqa: PLC0415 (jax is loaded by then)
  return to_json(result, indent=2)


def _print_table(result: dict, per_cycle, bl: float) -> None:
  print(f"{result['terrain']} ground, backend {result['backend']} ({result['device']}), "
        f"dt {result['dt'] * 1e3:g} ms, gait period {result['gait_period_s']:.2f} s, "
        f"G {result['gait']['G']:g}, {result['n_episodes']} episodes x {result['cycles']} cycles "
        f"in {result['wall_s']:.1f} s")
  if result["terrain"] == "flat":
    print("centre-of-geometry displacement per cycle (cycles 2.., m; cycle 1 settles):")
    print("episode " + " ".join(f"{'c' + str(c + 2):>7}" for c in range(per_cycle.shape[1])))
    for e, row in enumerate(per_cycle):
      print(f"{e:7d} " + " ".join(f"{x:7.3f}" for x in row))
  rows = [("speed", f"{result['speed_m_per_cycle']:.3f} +- {result['speed_m_per_cycle_std']:.3f} "
           f"m/cycle = {result['speed_bl_per_cycle']:.3f} body lengths/cycle"),
          ("cost of transport", f"{result['cost_of_transport']:.2f} +- "
           f"{result['cost_of_transport_std']:.2f} ({result['work']} work)"),
          ("body wavelength", f"{result['wavelength_m']:.3f} m"),
          ("contact-pattern error", f"{result['contact_pattern_error']:.3f} of module-samples "
           f"({result['contact_patches']:.2f} patches, slip {result['slip_speed_m_per_s']:.3f} "
           "m/s)")]
  if result["terrain"] == "posts":
    lo, hi = result["traverse_probability_ci"]
    rows += [("spacing", f"{result['spacing_m']:.3f} m (spacing/wavelength "
              f"{result['spacing_m'] / result['wavelength_m']:.2f})"),
             ("traverse probability", f"{result['traverse_probability']:.3f} "
              f"(95% Wilson {lo:.3f}-{hi:.3f}), {result['n_success']}/{result['n_episodes']}, "
              f"{result['n_jammed']} jammed"),
             ("cycles to traverse", f"{result['cycles_to_traverse_mean']:.2f} +- "
              f"{result['cycles_to_traverse_std']:.2f}"),
             ("reorientation", f"{result['reorientation_deg_mean']:.1f} +- "
              f"{result['reorientation_deg_std']:.1f} deg")]
  rows.append(("unstable episodes", str(result["n_unstable"])))
  for name, value in rows:
    print(f"  {name:22s} {value}")


def run_setup(args) -> dict:
  """The episodes `run` runs from its flags (validated): simulator, experiment, gait,
  backend, initial conditions (ic, phase0), horizon, physical values, cycles, offset."""
  from mjx_sidewind import experiments as ex
  from mjx_sidewind.gait import trackable_frequency
  from mjx_sidewind.params import (AMP_MAX_DEG, DROOP_RATIO_MAX, FREQUENCY_MAX_HZ, G_MAX,
                                   REEL_SPEED_MARGIN, GaitParams, RobotParams, SimConfig,
                                   vertical_strategy)
  from mjx_sidewind.rollout import Simulator, default_backend
  from mjx_sidewind.sweep import job_size
  from mjx_sidewind.validate import check_int_range, check_range

  from mjx_sidewind import terrain_experiment as te

  family = args.terrain not in DEFAULT_CYCLES
  land = te.terrain_params(args) if family else None  # validated before any simulation
  cycles = ((TERRAIN_CYCLES if family else DEFAULT_CYCLES[args.terrain]) if args.cycles is None
            else args.cycles)
  check_int_range("--cycles", cycles, 2, 1000)
  check_int_range("--n-ic", args.n_ic, 1, 100_000)
  check_int_range("--seed", args.seed, 0, 2**32 - 1)
  if args.terrain == "posts":
    check_range("--spacing", args.spacing, 0.1, 5.0)
  for flag, value, high, low_inclusive in (
      ("--amp-h (deg)", args.amp_h, AMP_MAX_DEG, True), ("--amp-v (deg)", args.amp_v,
                                                           AMP_MAX_DEG, True),
      ("--xi-h", args.xi_h, 10.0, False), ("--xi-v", args.xi_v, 10.0, False),
      ("--G", args.G, G_MAX, True), ("--G-v", args.G_v, G_MAX, True),
      ("--droop-ratio", args.droop_ratio, DROOP_RATIO_MAX, True),
      ("--omega (Hz)", args.omega, FREQUENCY_MAX_HZ, False)):
    if value is not None:
      check_range(flag, value, 0.0, high, low_inclusive=low_inclusive)
  sim_kwargs = {k: v for k, v in (("dt", args.dt), ("phase_reference", args.phase_reference))
                if v is not None}
  robot, sim_cfg = RobotParams(), SimConfig(**sim_kwargs)
  physical = _physical(args)
  gait = GaitParams(amp_h=math.radians(args.amp_h), xi_h=args.xi_h, amp_v=math.radians(args.amp_v),
                    xi_v=args.xi_v, omega=1.0, G=args.G, G_v=args.G_v,
                    **vertical_strategy(args.vertical_strategy, args.droop_ratio))
  if args.omega is None:
    omega = trackable_frequency(physical, gait, REEL_SPEED_MARGIN)
    check_range("the gait frequency derived from the amplitudes and the reel speed (give "
                "--omega to choose one), Hz", omega, 0.0, FREQUENCY_MAX_HZ, low_inclusive=False)
    gait = gait._replace(omega=omega)
  else:
    gait = gait._replace(omega=args.omega)
  backend = default_backend() if args.backend == "auto" else args.backend

  simulator = Simulator(robot, sim_cfg, args.terrain, physical)
  if family:
    experiment = te.TerrainExperiment(simulator, te.TerrainExperimentConfig(
        family=args.terrain, n_cycles=cycles))
    offset = experiment.travel_offset(gait)
    ic, phase0 = te.sample_initial_conditions(args.seed, args.n_ic, args.terrain, land,
                                              offset)
  else:
    experiment = ex.Experiment(simulator, ex.ExperimentConfig(terrain=args.terrain,
                                                              n_cycles=cycles, work=args.work))
    offset = experiment.travel_offset(gait) if args.terrain == "posts" else 0.0
    ic, phase0, _ = ex.sample_initial_conditions(args.seed, args.n_ic, args.spacing,
                                                 simulator.n_posts, offset)
  horizon = experiment.horizon(gait)
  print(job_size(args.n_ic, horizon[0] * horizon[1], backend, args.force), file=sys.stderr)
  return {"simulator": simulator, "experiment": experiment, "gait": gait, "backend": backend,
          "ic": ic, "phase0": phase0, "horizon": horizon,
          "physical": physical, "cycles": cycles, "offset": offset}


def _run(args) -> int:
  # Imports here keep `--help` and argument errors fast.
  import numpy as np

  from mjx_sidewind import experiments as ex
  from mjx_sidewind import physics
  from mjx_sidewind.rollout import device_description

  setup = run_setup(args)
  simulator, experiment, gait, backend, ic, phase0, horizon, physical, cycles, offset = (
      setup[k] for k in ("simulator", "experiment", "gait", "backend", "ic", "phase0",
                         "horizon", "physical", "cycles", "offset"))
  robot, sim_cfg = simulator.robot, simulator.sim
  start = time.perf_counter()
  m = experiment.run(ex.gait_batch(gait, phase0), ic, backend, horizon)
  wall = time.perf_counter() - start
  family = args.terrain not in DEFAULT_CYCLES
  if family:
    from mjx_sidewind import terrain_experiment as te
    summary = te.summarize(m)
  else:
    summary = ex.summarize(m, args.terrain)
  result = {"terrain": args.terrain, "backend": backend,
            "device": device_description(backend),
            "dt": sim_cfg.dt, "cycles": cycles, "seed": args.seed, "work": args.work,
            "gait": {k: float(v) for k, v in gait._asdict().items()},
            "gait_period_s": 1.0 / gait.omega,
            "profile": args.profile or physics.DEFAULT_PROFILE,
            "set": physics.parse_assignments(args.set_values),
            "physical": physics.as_dict(physical), **summary,
            "wall_s": wall, "env_steps_per_s": args.n_ic * horizon[0] * horizon[1] / wall}
  if family:
    result.update(terrain_params=te.terrain_params(args)._asdict(),
                  travel_offset_deg=math.degrees(offset))
    print(_json(result) if args.json else te.format_summary(result))
    return 0
  if args.terrain == "posts":
    result["spacing_m"] = args.spacing
    result["travel_offset_deg"] = math.degrees(offset)
  else:
    result["per_cycle_displacement_m"] = m.per_cycle_displacement_m.tolist()
  if args.json:
    print(_json(result))
  else:
    _print_table(result, np.asarray(m.per_cycle_displacement_m), robot.body_length)
  return 0


def _add_tune_parser(sub) -> None:
  from mjx_sidewind.rollout import BACKENDS
  from mjx_sidewind.tune import BOUNDS, ESTIMATORS as tune_estimators, OBJECTIVES
  p = sub.add_parser("tune", help="tune gait parameters by gradient ascent through the simulation",
                     description="Optimizes gait parameters and compliance with optax, by "
                     "forward-mode gradients through MJX or randomized smoothing on any "
                     "backend; reports the true metric on held-out initial conditions.")
  p.add_argument("--objective", default="flat_speed", choices=tuple(OBJECTIVES))
  p.add_argument("--params", nargs="+", default=["amp_h", "G"], choices=tuple(BOUNDS))
  p.add_argument("--iterations", type=int, default=10)
  p.add_argument("--learning-rate", type=float, default=0.05)
  p.add_argument("--n-ic", type=int, default=4, help="initial conditions per gradient")
  p.add_argument("--horizon-cycles", type=float, default=1.5)
  p.add_argument("--settle-cycles", type=float, default=0.5)
  p.add_argument("--start-amp-h", type=float, default=None, help="starting A_H, deg")
  p.add_argument("--start-G", type=float, default=None, help="starting G")
  p.add_argument("--heldout-n", type=int, default=8)
  p.add_argument("--estimator", default=None, choices=tune_estimators,
                 help="forward: forward-mode gradients through MJX; smoothing: randomized "
                 "smoothing from batched rollouts on --backend (default: forward on a GPU or "
                 "TPU, smoothing on a CPU, where forward mode compiles for minutes)")
  p.add_argument("--smoothing-sigma", type=float, default=0.2,
                 help="std of the smoothing perturbations (logit space)")
  p.add_argument("--smoothing-pairs", type=int, default=6,
                 help="antithetic pairs per smoothed gradient")
  p.add_argument("--backend", default="auto", choices=("auto", *BACKENDS),
                 help="backend of the held-out evaluation and of the smoothing rollouts "
                 "(forward-mode gradients always run MJX)")
  p.add_argument("--baseline", action="store_true",
                 help="also run random search with the same simulated-step budget")
  p.add_argument("--figure", default=None, help="write the objective/parameter figure here")
  p.add_argument("--seed", type=int, default=0)
  _add_physical_arguments(p)
  p.add_argument("--json", action="store_true")


def _tune(args) -> int:
  from mjx_sidewind import tune
  from mjx_sidewind.rollout import Simulator, default_backend
  from mjx_sidewind.validate import check_int_range, check_output_file

  backend = default_backend() if args.backend == "auto" else args.backend
  estimator = args.estimator or tune.default_estimator()
  cfg = tune.TuneConfig(objective=args.objective, params=tuple(args.params),
                        iterations=args.iterations, learning_rate=args.learning_rate,
                        n_ic=args.n_ic, horizon_cycles=args.horizon_cycles,
                        settle_cycles=args.settle_cycles, heldout_n=args.heldout_n,
                        seed=args.seed, estimator=estimator,
                        backend="mjx" if estimator == "forward" else backend,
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
    search = tune.random_search(tuner, max(1, budget // tuner.steps_per_evaluation), args.seed + 1)
    search["heldout_metric"], _ = tuner.heldout_metric(search["params"], backend)
    result["random_search"] = search
  if args.json:
    print(_json(result), flush=True)
  else:
    print(f"held-out {name}: {initial:.4g} (initial) -> {final:.4g} (tuned), "
          f"{cfg.heldout_n} initial conditions on {backend}")
    if args.baseline:
      s = result["random_search"]
      print(f"random search, {len(s['objectives'])} candidates ({s['steps']} env-steps): best "
            f"objective {s['best_objective']:.4g}, held-out {name} {s['heldout_metric']:.4g}")
  if args.figure:  # after the result is printed: a failure here loses nothing
    sys.stdout.flush()
    tune.plot_history(result, args.figure)
  return 0


def _add_calibrate_parser(sub) -> None:
  from mjx_sidewind.calibrate import CalibrationConfig
  from mjx_sidewind.rollout import AUTO_BACKEND_HELP, BACKENDS
  d = CalibrationConfig()
  p = sub.add_parser("calibrate", help="identify the unknown physical parameters from the "
                     "source's flat-ground data",
                     description="Sobol design over the unknowns (SPEC §7) then least-squares "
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
  p.add_argument("--backend", default="auto", choices=("auto", *BACKENDS),
                 help="auto: " + AUTO_BACKEND_HELP)
  p.add_argument("--seed", type=int, default=0, help="seed of the design and the ICs")
  p.add_argument("--max-objective", type=float, default=None,
                 help="exit 1 if the best misfit (sum of squared residuals) is larger")
  p.add_argument("--figure", default=None, help="model vs source figure (.png/.svg/.pdf)")
  p.add_argument("--out", default=None, help="write the full result (JSON) here")
  p.add_argument("--checkpoint", default=None,
                 help="keep the design stage here; a rerun with the same settings resumes")
  p.add_argument("--quiet", action="store_true", help="no progress messages")
  p.add_argument("--json", action="store_true", help="print the result as JSON")


def _calibrate(args) -> int:
  import dataclasses
  import pathlib

  from mjx_sidewind import calibrate
  from mjx_sidewind.validate import check_output_file

  sizes = dict(calibrate.QUICK) if args.quick else {}
  for name in ("n_design", "n_ic", "refine_iterations", "points_per_batch"):
    if getattr(args, name) is not None:
      sizes[name] = getattr(args, name)
  if args.cycles is not None:
    sizes["n_cycles"] = args.cycles
  cfg = dataclasses.replace(calibrate.CalibrationConfig(backend=args.backend, seed=args.seed),
                            **sizes)
  check_output_file("--figure", args.figure, (".png", ".svg", ".pdf"))
  check_output_file("--out", args.out)
  result = calibrate.calibrate(cfg, quiet=args.quiet, checkpoint=args.checkpoint)
  text = calibrate.to_json(result)
  if args.json:
    print(text)
  else:
    calibrate.print_summary(result)
  if args.out is not None:
    pathlib.Path(args.out).write_text(text)
  if args.figure:
    calibrate.plot(result, args.figure)
  if args.max_objective is not None and result["objective"] > args.max_objective:
    print(f"mjx-sidewind: calibration misfit {result['objective']:.3g} exceeds "
          f"--max-objective {args.max_objective:g}", file=sys.stderr)
    return EXIT_CHECK_FAILED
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
    "terrain-sweep": "run a terrain sweep file (README \"Heterogeneous terrain\")",
}


def _command(name: str):
  """(add its parser to `sub`, handler) of a command; imports that command's module only."""
  local = {"run": (_add_run_parser, _run), "tune": (_add_tune_parser, _tune),
           "calibrate": (_add_calibrate_parser, _calibrate)}
  if name in local:
    return local[name]
  import importlib  # noqa: PLC0415

  module = importlib.import_module(
      f"mjx_sidewind.{'plots' if name == 'plot' else name.replace('-', '_')}")
  if name == "show":
    return (lambda sub: module.add_parser(sub, add_run_arguments)), module.run_cli
  return module.add_parser, module.run_cli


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
