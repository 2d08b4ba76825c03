"""Working memory of the episode metrics a sweep batch computes on the device, per episode.

XLA's memory analysis (temporaries) of the jitted, vmapped `episode_metrics` of a
post-row experiment (`--n-cycles` gait cycles, 20 samples per cycle) for a batch of
`--batch` trajectories, then one run of it on the default JAX device and JAX's peak
memory after it. Each call appends one row to `--out`, so two package versions (point
PYTHONPATH at the other) compare in one device call:

  python3 benchmarks/metrics_memory.py --batch 15360 --label current --out r.json
"""

import argparse
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import mjx_sidewind as ms
from mjx_sidewind import experiments as ex
from mjx_sidewind import physics
from mjx_sidewind.types import ExperimentConfig, Trajectory

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from startup import append_row  # noqa: E402


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--batch", type=int, default=1024, help="episodes")
  parser.add_argument("--n-cycles", type=int, default=10)
  parser.add_argument("--label", default="", help="names this package version in the row")
  parser.add_argument("--out", required=True, help="JSON file the row is appended to")
  args = parser.parse_args()
  sim = ms.Simulator(terrain="posts")
  cfg = ExperimentConfig(terrain="posts", n_cycles=args.n_cycles)
  exp = ex.Experiment(sim, cfg)
  n_samples, _ = exp.horizon(ms.reference_gait())
  ic, phase0, _ = ex.sample_initial_conditions(0, args.batch, 0.7, sim.n_posts, -1.0)
  gaits = ex.gait_batch(ms.reference_gait(), phase0)
  b, s, nm, nj = args.batch, n_samples, sim.robot.n_modules + 1, sim.robot.n_joints
  rng = np.random.default_rng(0)
  traj = Trajectory(
      time=jnp.broadcast_to(jnp.arange(1, s + 1, dtype=jnp.float32) * 0.75, (b, s)),
      markers=jnp.asarray(rng.normal(size=(b, s, nm, 3)), jnp.float32),
      joint_angles=jnp.zeros((b, s, nj)), tensions=jnp.zeros((b, s, nj, 2)),
      cable_work_abs=jnp.zeros((b, s)), cable_work_signed=jnp.zeros((b, s)),
      max_speed=jnp.zeros((b, s)), unstable=jnp.zeros((b, s), bool))
  t0 = time.perf_counter()
  physical = physics.batch(sim.physical, b, np.float32)
  compiled = jax.jit(jax.vmap(exp.episode_reduce)).lower(traj, gaits, ic, physical).compile()
  compile_s = time.perf_counter() - t0
  analysis = compiled.memory_analysis()
  temp = analysis.temp_size_in_bytes if analysis is not None else None
  t0 = time.perf_counter()
  jax.block_until_ready(compiled(traj, gaits, ic, physical))
  run_s = time.perf_counter() - t0
  device = jax.devices()[0]
  peak = (device.memory_stats() or {}).get("peak_bytes_in_use")
  row = {"label": args.label, "package": str(pathlib.Path(ms.__file__).parent),
         "device": device.device_kind, "jax": jax.__version__, "batch": b,
         "n_samples": s, "compile_s": compile_s, "run_s": run_s, "temp_bytes": temp,
         "temp_mib_per_episode": temp / 2**20 / b if temp is not None else None,
         "peak_bytes": peak}
  append_row(args.out, row)
  per = f"{row['temp_mib_per_episode']:.3f}" if temp is not None else "-"
  print(f"{args.label}: batch {b}, {s} samples: XLA temporaries {per} MiB per episode, "
        f"peak {peak / 2**30 if peak else float('nan'):.2f} GiB, compile {compile_s:.1f} s, "
        f"run {run_s:.2f} s on {device.device_kind}")


if __name__ == "__main__":
  main()
