"""`mjx-sidewind plot DIR`: a finished sweep's figures (PNG and SVG)."""

from __future__ import annotations

from mjx_sidewind.cli.common import COMMANDS

__all__ = ["add_parser", "execute"]


def add_parser(sub) -> None:
  p = sub.add_parser("plot", help=COMMANDS["plot"],
                     description="Draws the figures of a finished sweep from DIR/results.nc "
                     "(PNG and SVG), once it verifies against the manifest and batch files "
                     "beside it (as `show` and `crosscheck` read it).")
  p.add_argument("dir", help="results directory of `mjx-sidewind sweep`")
  p.add_argument("--out", default=None, help="figure directory (default DIR/figures)")


def execute(args) -> int:
  import pathlib

  from mjx_sidewind.plots import plot_sweep
  from mjx_sidewind.store import check_writable
  from mjx_sidewind.sweep import open_sweep

  _, ds = open_sweep(args.dir)
  out = pathlib.Path(args.out or pathlib.Path(args.dir) / "figures")
  check_writable(out, "--out")
  for f in plot_sweep(ds, out):
    print(f)
  return 0
