"""Vertical compliance strategies (sweeps/vertical_flat.toml, vertical_posts.toml) as tables.

Prints markdown: per strategy and horizontal G, the flat-ground cell of lowest cost of
transport against G_v = 0 (speed, c_mt, contact-pattern error, with 95 % intervals of
the changes) and the post-row traverse probabilities; writes JSON and the Pareto
figure (speed vs c_mt per strategy).

  python benchmarks/vertical_report.py runs/vertical_flat runs/vertical_posts \
      --out benchmarks/results/vertical_H100.json --figure benchmarks/results/vertical_H100.png
"""

import argparse
import pathlib

import numpy as np
import xarray as xr

from mjx_sidewind import vertical
from mjx_sidewind.files import to_json


def _interval(x, digits=3):
  return f"{x[0]:.{digits}f} [{x[1]:.{digits}f}, {x[2]:.{digits}f}]"


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("flat", help="finished sweep directory of vertical_flat.toml")
  parser.add_argument("posts", nargs="?", help="finished sweep directory of vertical_posts.toml")
  parser.add_argument("--out", required=True, help="JSON file to write")
  parser.add_argument("--figure", help="PNG of the Pareto figure")
  args = parser.parse_args()
  flat = xr.load_dataset(pathlib.Path(args.flat) / "results.nc", engine="h5netcdf")
  rows = vertical.flat_table(flat)
  best = vertical.best_settings(rows)
  attrs = {k: np.asarray(flat.attrs.get(k)).tolist() for k in (
      "device", "backend", "dt_s", "n_ic", "omega_hz", "n_cycles")}
  result = {"flat_dataset": args.flat, "flat_attrs": attrs, "flat": rows, "best": best}
  print(f"flat ground: {flat.attrs.get('device')}, {flat.attrs.get('backend')}, dt "
        f"{flat.attrs.get('dt_s')} s, {flat.attrs.get('n_ic')} ICs per cell\n")
  print("| strategy | G | best G_v | speed (BL/cycle) | change | c_mt | change | "
        "contact-pattern error | change | saves energy, keeps speed |")
  print("|---|---|---|---|---|---|---|---|---|---|")
  for r in best:
    print(f"| {r['strategy']} | {r['G']:g} | {r['G_v']:g} | "
          f"{_interval(r['speed_bl_per_cycle'])} | {_interval(r['speed_bl_per_cycle_change'])} | "
          f"{_interval(r['cost_of_transport'], 2)} | {_interval(r['cost_of_transport_change'], 2)} | "
          f"{_interval(r['contact_pattern_error'])} | "
          f"{_interval(r['contact_pattern_error_change'])} | "
          f"{'yes' if r['saves_energy_keeps_speed'] else 'no'} |")
  if args.posts:
    posts = xr.load_dataset(pathlib.Path(args.posts) / "results.nc", engine="h5netcdf")
    result["posts_dataset"] = args.posts
    result["posts"] = vertical.posts_table(posts)
    print(f"\npost row: {posts.attrs.get('n_ic')} ICs per cell\n")
    print("| strategy | G | G_v | traverse probability (95 % Wilson) | successes | jammed | "
          "unstable |")
    print("|---|---|---|---|---|---|---|")
    for r in result["posts"]:
      print(f"| {r['strategy']} | {r['G']:g} | {r['G_v']:g} | "
            f"{_interval(r['traverse_probability'])} | {r['successes']}/{r['n']} | "
            f"{r['jammed']} | {r['unstable']} |")
  pathlib.Path(args.out).write_text(to_json(result))
  if args.figure:
    vertical.pareto_figure(rows).savefig(args.figure, dpi=130)


if __name__ == "__main__":
  main()
