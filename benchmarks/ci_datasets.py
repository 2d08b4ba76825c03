"""Runs every CI sweep (sweeps/*_ci.toml, sweeps/terrain/*_ci.toml) on CPU MuJoCo, or compares
two such runs bit for bit.

The evidence that a change of code leaves behaviour alone: run the CI sweeps
before and after it and compare the datasets. Every data variable and
coordinate must be identical (same dtype, same bits, NaN where NaN); of the
attributes, only provenance (revision, software versions, times, command line)
may differ.

  python3 benchmarks/ci_datasets.py run DIR        # DIR/<sweep name>/results.nc
  python3 benchmarks/ci_datasets.py compare OLD NEW  # table; JSON in NEW/comparison.json
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

import numpy as np
import xarray as xr

ROOT = pathlib.Path(__file__).resolve().parent.parent
# Attributes of the process and moment of a run, not of its results.
PROVENANCE_ATTRS = ("git_revision", "started_utc", "started_command_line", "started_xla_flags",
                    "written_utc")


def ci_sweeps() -> list[pathlib.Path]:
  return sorted((ROOT / "sweeps").glob("*_ci.toml")) + sorted(
      (ROOT / "sweeps" / "terrain").glob("*_ci.toml"))


def run(out: pathlib.Path) -> None:
  out.mkdir(parents=True, exist_ok=True)
  for path in ci_sweeps():
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "mjx_sidewind.cli", "sweep",
                    str(path.relative_to(ROOT)), "--out", str(out.resolve() / path.stem),
                    "--backend", "mujoco", "--quiet"],
                   check=True, cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    print(f"{path.stem}: {time.perf_counter() - start:.1f} s", flush=True)


def _identical(a: xr.DataArray, b: xr.DataArray) -> bool:
  x, y = np.asarray(a.values), np.asarray(b.values)
  if x.dtype != y.dtype or x.shape != y.shape:
    return False
  if x.dtype.kind in "fc":
    return bool(np.array_equal(x.view(np.uint8), y.view(np.uint8)))
  return bool(np.array_equal(x, y))


def differences(old: xr.Dataset, new: xr.Dataset) -> list[str]:
  """Names of the variables, coordinates and non-provenance attributes that differ."""
  found = []
  for kind, a, b in (("variable", old.data_vars, new.data_vars), ("coordinate", old.coords, new.coords)):
    for name in sorted(set(a) | set(b)):
      if name not in a or name not in b:
        found.append(f"{kind} {name}: only in {'new' if name in b else 'old'}")
      elif not _identical(a[name], b[name]):
        x, y = np.asarray(a[name].values), np.asarray(b[name].values)
        same = x.shape == y.shape and np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
        found.append(f"{kind} {name}: " + (f"dtype {x.dtype} -> {y.dtype}, values equal"
                                           if x.dtype != y.dtype and same else "values differ"))
  for name in sorted(set(old.attrs) | set(new.attrs)):
    if name in PROVENANCE_ATTRS:
      continue
    if str(old.attrs.get(name)) != str(new.attrs.get(name)):
      found.append(f"attribute {name} differs")
  return found


def compare(old_dir: pathlib.Path, new_dir: pathlib.Path) -> int:
  rows = {}
  for path in ci_sweeps():
    old_file = old_dir / path.stem / "results.nc"
    new_file = new_dir / path.stem / "results.nc"
    if not (old_file.exists() and new_file.exists()):
      rows[path.stem] = {"identical": False, "differences": ["missing results.nc"]}
      continue
    with xr.open_dataset(old_file) as old, xr.open_dataset(new_file) as new:
      found = differences(old.load(), new.load())
      rows[path.stem] = {"identical": not found, "differences": found,
                         "variables": len(new.data_vars), "episodes": int(new["success"].size)}
  width = max(len(name) for name in rows)
  for name, row in rows.items():
    verdict = "identical" if row["identical"] else "; ".join(row["differences"])
    print(f"{name:<{width}}  {verdict}")
  (new_dir / "comparison.json").write_text(json.dumps(rows, indent=1) + "\n")
  return 0 if all(row["identical"] for row in rows.values()) else 1


def main() -> int:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  sub = parser.add_subparsers(dest="command", required=True)
  sub.add_parser("run").add_argument("out", type=pathlib.Path)
  comparing = sub.add_parser("compare")
  comparing.add_argument("old", type=pathlib.Path)
  comparing.add_argument("new", type=pathlib.Path)
  args = parser.parse_args()
  if args.command == "run":
    run(args.out)
    return 0
  return compare(args.old, args.new)


if __name__ == "__main__":
  sys.exit(main())
