"""`mjx-sidewind crosscheck DIR`: a sample of a finished sweep re-run on the other backend;
exit 1 unless it shows the backends agree (a disagreement, or a sample too small to tell)."""

from __future__ import annotations

from mjx_sidewind.cli.common import COMMANDS, EXIT_CHECK_FAILED

__all__ = ["add_parser", "execute"]


def add_parser(sub) -> None:
  from mjx_sidewind.crosscheck import DEFAULT_SAMPLES
  p = sub.add_parser("crosscheck", help=COMMANDS["crosscheck"],
                     description="Re-runs a seeded random sample of a finished sweep's episodes "
                     "on the other backend (MJX or Warp <-> C MuJoCo), tests the equivalence of "
                     "their statistics within physical margins, writes DIR/crosscheck.md and "
                     ".json. Exit status: 0 agreement shown, 1 a disagreement or a sample too "
                     "small to show agreement (the report says which), 2 bad input, 3 an I/O "
                     "failure.")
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


def execute(args) -> int:
  import json

  from mjx_sidewind import crosscheck, physics

  result = crosscheck.crosscheck(
      args.dir, samples=args.samples, seed=args.seed,
      overrides=physics.parse_assignments(args.override or (), "--override"),
      batch_size=args.batch_size, quiet=args.quiet, cell=args.cell)
  if args.json:
    print(json.dumps(crosscheck.summary(result), indent=2, allow_nan=False, default=str))
  else:
    print(crosscheck.report(result))
  return 0 if result["passed"] else EXIT_CHECK_FAILED
