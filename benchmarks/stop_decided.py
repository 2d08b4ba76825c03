"""What stopping decided episodes saves: one sweep run with and without it, in one process.

Runs the sweep file into two temporary directories on one backend, first with decided
episodes stepped to the end (`--run-decided`), then stopped (the default), `--repeats`
times alternating, and reports each run's wall time (opening the sweep excluded, the
first batch's compile included in both, so the first pair also shows compile cost), the
physics steps the episodes needed (`decided_cycles`: stepping ends with the cycle in
which an episode was decided) against the steps of full episodes, and whether the two
datasets hold the same per-episode metrics (bit for bit, or how many episodes' outcomes
differ). Appends a row per pair to `--out`:

  python3 benchmarks/stop_decided.py sweeps/posts_G_spacing_ci.toml --backend mujoco \\
      --out benchmarks/results/stop_decided_cpu.json
"""

import argparse
import json
import pathlib
import platform
import sys
import tempfile
import time

import jax
import numpy as np

from mjx_sidewind import backends
from mjx_sidewind import experiments as ex
from mjx_sidewind import sweep as sweep_lib
from mjx_sidewind.sweep_file import load_sweep
from mjx_sidewind.types import EpisodeMetrics

OUTCOMES = ("success", "crossed", "jammed", "unstable")


def run_once(path: str, n_ic, backend: str, batch_size, stop: bool) -> dict:
  """One sweep into a temporary directory: its wall time (batches and results.nc), steps
  and the dataset (loaded)."""
  with tempfile.TemporaryDirectory() as out:
    run = sweep_lib.open_run(load_sweep(path, n_ic), out, sweep_lib.SweepOptions(
        backend=backend, batch_size=batch_size, quiet=True, stop_decided=stop))
    start = time.perf_counter()
    ds = run.run()
    wall = time.perf_counter() - start
    return {"wall_s": wall, "dataset": ds.load(), "run": run}


def stepped_share(ds, run) -> float:
  """Physics steps the episodes need when decided ones stop (to the end of the cycle in
  which each was decided, `decided_cycles`), over the steps of full episodes."""
  n_cycles = run.horizon[0] // ex.SAMPLES_PER_CYCLE
  needed = np.minimum(np.ceil(ds["decided_cycles"].values - 1e-6), n_cycles)
  return float(needed.mean() / n_cycles)


def compare(a, b) -> dict:
  """Per-episode agreement of two datasets of one sweep."""
  same = all(np.array_equal(a[name].values, b[name].values, equal_nan=True)
             for name in EpisodeMetrics._fields if name in a)
  differ = {name: int(np.sum(a[name].values != b[name].values)) for name in OUTCOMES}
  return {"identical": bool(same), "episodes_whose_outcome_differs": differ}


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("sweep", help="sweep file (TOML)")
  parser.add_argument("--n-ic", type=int, default=None, help="initial conditions per cell")
  parser.add_argument("--backend", default="mujoco", choices=backends.NAMES)
  parser.add_argument("--batch-size", type=int, default=None)
  parser.add_argument("--repeats", type=int, default=2, help="pairs of runs (default 2)")
  parser.add_argument("--out", required=True, help="JSON file the rows are appended to")
  args = parser.parse_args()
  rows = []
  for repeat in range(args.repeats):
    full = run_once(args.sweep, args.n_ic, args.backend, args.batch_size, False)
    stopped = run_once(args.sweep, args.n_ic, args.backend, args.batch_size, True)
    run = stopped["run"]
    row = {"sweep": args.sweep, "repeat": repeat, "backend": run.backend,
           "device": run.manifest["device"], "batch_size": run.batch_size,
           "episodes": run.n_episodes, "steps_per_episode": run.horizon[0] * run.horizon[1],
           "dt_s": run.sim.sim.dt, "wall_s_run_decided": full["wall_s"],
           "wall_s_stop_decided": stopped["wall_s"],
           "speedup": full["wall_s"] / stopped["wall_s"],
           "stepped_share": stepped_share(stopped["dataset"], run),
           **compare(full["dataset"], stopped["dataset"])}
    rows.append(row)
    print(f"{row['sweep']} {row['backend']} batch {row['batch_size']}: run decided "
          f"{row['wall_s_run_decided']:.1f} s, stop decided {row['wall_s_stop_decided']:.1f} s "
          f"({row['speedup']:.2f}x; {row['stepped_share']:.2f} of the steps); identical: "
          f"{row['identical']}, outcomes differing: {row['episodes_whose_outcome_differs']}")
  out = pathlib.Path(args.out)
  old = json.loads(out.read_text())["rows"] if out.exists() else []
  out.parent.mkdir(parents=True, exist_ok=True)
  out.write_text(json.dumps({"command": " ".join(sys.argv), "machine": platform.machine(),
                             "jax": jax.__version__, "rows": [*old, *rows]}, indent=2))
  print(f"wrote {out}")


if __name__ == "__main__":
  main()
