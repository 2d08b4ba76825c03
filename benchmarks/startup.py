"""Seconds from a fresh process to a sweep's first batch, by phase.

Imports (JAX, MuJoCo, the package), the JAX backend's start, and opening the sweep
(`sweep.open_run`: model build, the post-row travel-direction calibration on CPU MuJoCo, the
initial-condition draws), in a temporary results directory; no batch is run. Each call
appends one row to `--out`, so two package versions can be compared in one device call:

  python3 benchmarks/startup.py sweeps/posts_G_spacing.toml --n-ic 1024 --label new --out r.json
  PYTHONPATH=/path/to/old python3 benchmarks/startup.py ... --label old --out r.json
"""

import time

_T0 = time.perf_counter()

import argparse  # noqa: E402
import json  # noqa: E402
import pathlib  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402


def append_row(path, row: dict) -> None:
  """Adds `row` to the JSON file at `path` ({"command", "rows"}; created if missing)."""
  out = pathlib.Path(path)
  rows = json.loads(out.read_text())["rows"] if out.exists() else []
  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_text(json.dumps({"command": " ".join(sys.argv), "rows": [*rows, row]}, indent=2))


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("sweep", help="sweep file (TOML)")
  parser.add_argument("--n-ic", type=int, default=None, help="initial conditions per cell")
  parser.add_argument("--backend", default="mjx", help="the sweep's backend (default mjx)")
  parser.add_argument("--label", default="", help="names this package version in the row")
  parser.add_argument("--out", required=True, help="JSON file the row is appended to")
  args = parser.parse_args()

  import jax
  import mujoco

  import mjx_sidewind
  from mjx_sidewind import sweep as sweep_lib
  from mjx_sidewind.sweep_file import load_sweep
  imported = time.perf_counter()
  device = jax.devices()[0]
  backend_up = time.perf_counter()
  sweep = load_sweep(args.sweep, n_ic=args.n_ic)
  with tempfile.TemporaryDirectory() as out_dir:
    if hasattr(sweep_lib, "SweepOptions"):  # this version
      run = sweep_lib.open_run(sweep, out_dir,
                               sweep_lib.SweepOptions(backend=args.backend, quiet=True))
    else:  # open_run's keywords, or the SweepRun constructor (versions before open_run)
      open_run = getattr(sweep_lib, "open_run", None) or sweep_lib.SweepRun
      run = open_run(sweep, out_dir, backend=args.backend, quiet=True)
    opened = time.perf_counter()
  row = {"label": args.label, "package": str(pathlib.Path(mjx_sidewind.__file__).parent),
         "sweep": args.sweep, "n_ic": sweep.n_ic, "backend": run.backend,
         "device": device.device_kind, "jax": jax.__version__, "mujoco": mujoco.__version__,
         "import_s": imported - _T0, "backend_start_s": backend_up - imported,
         "open_sweep_s": opened - backend_up, "total_s": opened - _T0}
  append_row(args.out, row)
  print(f"{args.label or run.backend}: import {row['import_s']:.1f} s, JAX backend "
        f"{row['backend_start_s']:.1f} s, open sweep (calibration) {row['open_sweep_s']:.1f} s, "
        f"total {row['total_s']:.1f} s on {row['device']}")


if __name__ == "__main__":
  main()
