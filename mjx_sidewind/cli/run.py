"""`mjx-sidewind run`: a batch of episodes on flat ground, at a post row or on a terrain
family, and its per-cell summary (a table or JSON). Its episode flags serve `show` too."""

from __future__ import annotations

import math
import sys
import time

from mjx_sidewind.cli.common import add_physical_arguments, json_text, physical_values

__all__ = ["DEFAULT_CYCLES", "TERRAIN_CYCLES", "add_parser", "add_run_arguments",
           "episode_batch", "execute"]

DEFAULT_CYCLES = {"flat": 3, "posts": 10}  # flat: cycle 1 settles, 2.. are measured
TERRAIN_CYCLES = 10  # a terrain family's band, model §5.2's cycle limit (terrain_experiment)


def add_parser(sub) -> None:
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
  p.add_argument("--spacing", type=float, default=None,
                 help="post spacing, m (--terrain posts only; default "
                 f"{SCENE_PARAMETERS['spacing'].default:g})")
  gait_flag("--G", "G", "compliance of horizontal joints")
  gait_flag("--G-v", "G_v", "compliance of vertical joints")
  p.add_argument("--vertical-strategy", default="source", choices=tuple(VERTICAL_STRATEGIES),
                 help="how G_v loosens the vertical joints' cables "
                 "(docs/vertical_compliance.md); source: model §4's law")
  p.add_argument("--droop-ratio", type=float, default=None,
                 help="--vertical-strategy asymmetric only: looseness toward drooping / G_v "
                 f"{GAIT_PARAMETERS['droop_ratio'].range_text()} (default "
                 f"{ASYMMETRIC_DROOP_RATIO:g})".replace("%", "%%"))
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
                 "gives the accuracy of each)")
  p.add_argument("--work", default="absolute", choices=("absolute", "signed"),
                 help="cable work in the cost of transport")
  p.add_argument("--phase-reference", default=None, choices=("body_position", "plane_index"))
  add_physical_arguments(p)
  p.add_argument("--force", action="store_true", help="run a job of more than 1e11 steps")


def _scene(terrain: str) -> str:
  """The scene's name in a table's first line."""
  return {"flat": "flat ground", "posts": "post row"}.get(terrain, f"{terrain} terrain")


def _print_table(result: dict, per_cycle) -> None:
  from mjx_sidewind.schema import EPISODE_METRICS  # noqa: PLC0415
  from mjx_sidewind.stats import spread_text  # noqa: PLC0415
  units = {m.name: m.units for m in EPISODE_METRICS}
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
                                units["speed_m_per_cycle"])
            + (f" = {speed_bl:.3f} {units['speed_bl_per_cycle']}" if math.isfinite(speed_bl)
               else "")),
          ("cost of transport", spread_text(result["cost_of_transport"],
                                            result["cost_of_transport_std"], 2)
           + f" ({result['work']} work)"),
          ("body wavelength", f"{result['wavelength_per_wave_m']:.3f} m per commanded wave "
           f"({result['wavelength_m']:.3f} m per fitted wave)"),
          ("contact-pattern error", f"{result['contact_pattern_error']:.3f} of module-samples "
           f"({result['contact_patches']:.2f} patches, slip {result['slip_speed_m_per_s']:.3f} "
           f"{units['slip_speed_m_per_s']})")]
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
                                           result["reorientation_deg_std"], 1,
                                           units["reorientation_deg"])
              + " (circular mean and s.d.)")]
  rows.append(("unstable episodes", str(result["n_unstable"])))
  for name, value in rows:
    print(f"  {name:22s} {value}")


def _check_run_flags(args) -> tuple[int, dict]:
  """`run`'s (and `show`'s) flags, each checked against its range (params.GAIT_PARAMETERS,
  SCENE_PARAMETERS, terrain_params.PARAMETERS) before jax or MuJoCo is imported, so that
  a bad flag is refused at once, and a flag the scene or the vertical strategy does not use
  is refused naming both; fills in --spacing's and --droop-ratio's defaults. Returns
  (cycles, SimConfig keyword arguments)."""
  from mjx_sidewind.params import (ASYMMETRIC_DROOP_RATIO, GAIT_PARAMETERS, MAX_DT,
                                   SCENE_PARAMETERS, SimConfig)
  from mjx_sidewind.validate import check_int_range, check_range

  family = args.terrain not in DEFAULT_CYCLES
  _terrain_values(args)  # validated before any simulation; unused flags refused
  if args.spacing is not None and args.terrain != "posts":
    raise ValueError(f"--spacing applies to --terrain posts only, not --terrain {args.terrain}")
  if args.droop_ratio is not None and args.vertical_strategy != "asymmetric":
    raise ValueError("--droop-ratio applies to --vertical-strategy asymmetric only, not "
                     f"--vertical-strategy {args.vertical_strategy}")
  if args.spacing is None:
    args.spacing = SCENE_PARAMETERS["spacing"].default
  if args.droop_ratio is None:
    args.droop_ratio = ASYMMETRIC_DROOP_RATIO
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
  if args.dt is not None:
    check_range("--dt", args.dt, 0.0, MAX_DT, low_inclusive=False)
  sim_kwargs = {k: v for k, v in (("dt", args.dt), ("phase_reference", args.phase_reference))
                if v is not None}
  SimConfig(**sim_kwargs)
  return cycles, sim_kwargs


def episode_batch(args):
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
  from mjx_sidewind.types import InitialConditionRanges
  from mjx_sidewind.validate import check_range

  family = args.terrain not in DEFAULT_CYCLES
  land = _terrain_values(args) if family else None
  physical = physical_values(args)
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
  backend = backends.auto(args.terrain) if args.backend == "auto" else args.backend
  # The post row's travel direction is calibrated here (CPU MuJoCo, its steps counted).
  with step_progress("travel direction (CPU MuJoCo)", disable=args.terrain != "posts"):
    if family:
      batch = te.terrain_batch(gait, args.terrain, land, n_ic=args.n_ic, seed=args.seed,
                               n_cycles=cycles, physical=physical,
                               sim_cfg=SimConfig(**sim_kwargs))
    else:
      batch = ex.episode_batch(gait, args.terrain, n_ic=args.n_ic, seed=args.seed,
                               n_cycles=cycles, spacing=args.spacing, physical=physical,
                               sim_cfg=SimConfig(**sim_kwargs), work=args.work)
  steps = batch.horizon[0] * batch.horizon[1]
  print(job_size(args.n_ic, steps, backend, args.force,
                 compiles=compiles_of(backend, batch.experiment.stops_decided)), file=sys.stderr)
  if args.terrain == "posts":
    warning = ex.reach_warning(cycles, InitialConditionRanges().distance[0], "--cycles")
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


def execute(args) -> int:
  batch, backend = episode_batch(args)  # the flags checked first, then jax and MuJoCo loaded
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
    print(json_text(result) if args.json else te.format_summary(result))
    return 0
  if args.terrain == "posts":
    result["spacing_m"] = args.spacing
    result["travel_offset_deg"] = math.degrees(batch.travel_offset)
  else:
    result["per_cycle_displacement_m"] = m.per_cycle_displacement_m.tolist()
  if args.json:
    print(json_text(result))
  else:
    _print_table(result, np.asarray(m.per_cycle_displacement_m))
  return 0
