"""`mjx-sidewind calibrate`: the unknown physical parameters from the source's flat-ground
data (`mjx_sidewind.calibrate`); exit 1 when the misfit exceeds --max-objective."""

from __future__ import annotations

import math
import sys

from mjx_sidewind.cli.common import EXIT_CHECK_FAILED

__all__ = ["add_parser", "execute"]


def add_parser(sub) -> None:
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


def execute(args) -> int:
  import dataclasses

  from mjx_sidewind import calibrate
  from mjx_sidewind.files import to_json, write_text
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
  text = to_json(result)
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
