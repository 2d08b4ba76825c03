"""`mjx-sidewind terrain-sweep FILE --out DIR`: a terrain sweep file's cells, resumable, and
their figures (`mjx_sidewind.terrain_sweep`)."""

from __future__ import annotations

import sys

from mjx_sidewind.cli.common import COMMANDS

__all__ = ["add_parser", "execute"]


def add_parser(sub) -> None:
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


def execute(args) -> int:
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
