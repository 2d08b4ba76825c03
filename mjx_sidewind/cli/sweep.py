"""`mjx-sidewind sweep`: sweep files into results directories, resumable, one shard of
one (--shard I/N) or its shards on a Ray cluster (--ray)."""

from __future__ import annotations

import sys

from mjx_sidewind.cli.common import COMMANDS, EXIT_INTERRUPTED

__all__ = ["add_parser", "execute"]


def add_parser(sub) -> None:
  from mjx_sidewind import physics
  from mjx_sidewind.backends import AUTO_HELP, NAMES
  from mjx_sidewind.sweep import MAX_SHARDS, MAX_STEPS
  from mjx_sidewind.params import MAX_DT
  p = sub.add_parser("sweep", help=COMMANDS["sweep"],
                     description="Runs a sweep file's grid x initial conditions in fixed-size "
                     "batches into DIR (results.nc); rerun the same command to resume. "
                     "Flat ground, the post row and the terrain families alike; "
                     "`mjx-sidewind plot DIR` draws the figures.")
  p.add_argument("file", nargs="+", help="sweep file (TOML), e.g. sweeps/posts_G_spacing.toml "
                 "or sweeps/terrain/field.toml, or the name of a packaged one, e.g. "
                 "posts_demo_ci or field_ci (docs/sweeps.md lists them); several run one "
                 "after another in this process (one start-up)")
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
                 "of each)")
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
  from mjx_sidewind.sweep import check_shard
  try:
    i, n = (int(x) for x in text.split("/"))
  except ValueError:
    raise ValueError(f"--shard must be I/N, two integers with 0 <= I < N, got {text!r}") from None
  return check_shard((i, n), "--shard")


def execute(args) -> int:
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
  for path, sweep in zip(paths, sweeps):
    if not sweep.dims:  # a one-cell sweep is legitimate (its values all [fixed]): said, not refused
      print(f"note: {pathlib.Path(path).name} has no [grid] (or an empty one): one cell, "
            f"{sweep.n_ic} initial conditions", file=sys.stderr)
  from mjx_sidewind.sweep import SweepOptions, open_run
  options = SweepOptions(backend=args.backend, batch_size=args.batch_size, quiet=args.quiet,
                         force=args.force,
                         stop_decided=None if args.ray is not None else not args.run_decided)
  if args.ray is not None:
    from mjx_sidewind import cluster
    for path, out in zip(paths, outs):
      cluster.run_ray(path, out, args.ray, options, n_shards=args.shards, n_ic=args.n_ic,
                      physical=physical, profile=args.profile)
    return 0
  from mjx_sidewind.dataset import cell_table
  try:
    for sweep, out in zip(sweeps, outs):
      ds = open_run(sweep, out, options).run(shard)
      if ds is not None and not args.quiet:
        print(cell_table(ds), flush=True)
  except KeyboardInterrupt:
    print("interrupted: rerun the same command to resume", file=sys.stderr)
    return EXIT_INTERRUPTED
  return 0
