"""Compile time and throughput of the core on this machine: MJX (jax CPU) vs CPU MuJoCo.

Prints a table and writes benchmarks/results/core_<device>.json. Measures:
  * compile time of jit(mjx.step) and of the batched rollout, with and without
    `--xla_cpu_use_fusion_emitters=false` (each in a fresh subprocess, since
    XLA flags are read once per process);
  * environment-steps per second of the batched MJX rollout and of CPU
    MuJoCo's rollout thread pool (all cores) on the same episodes, at several
    batch sizes, flat ground, reference gait, dt = 2 ms;
  * sidewinding speed of the reference gait at G = 0 in both backends.

Usage: python benchmarks/core_cpu.py [--batches 1 8 32] [--steps 2000]
"""

import argparse
import json
import os
import pathlib
import platform
import subprocess
import sys
import time

COMPILE_SNIPPET = r"""
import json, time, numpy as np, jax
import mjx_sidewind as ms
from mujoco import mjx
from mjx_sidewind import backends
from mjx_sidewind import physics
from mjx_sidewind.rollout import batch_gait, flat_initial_conditions
sim = ms.Simulator()
d = mjx.make_data(sim.mjx_model)
t0 = time.perf_counter(); jax.jit(mjx.step).lower(sim.mjx_model, d).compile(); step_s = time.perf_counter() - t0
g = batch_gait(ms.reference_gait(), 8); ic = flat_initial_conditions(np.zeros(8))
with jax.default_matmul_precision("highest"):
  p = physics.batch(sim.physical, 8)
  rollout = backends.get("mjx").batch_episodes(sim, 4, 50)
  t0 = time.perf_counter(); rollout.lower(g, ic, p).compile(); roll_s = time.perf_counter() - t0
print(json.dumps({"jit_mjx_step_s": step_s, "batch_rollout_s": roll_s}))
"""


def compile_times(keep_flags: bool) -> dict:
  env = dict(os.environ)
  if keep_flags:
    env["MJX_SIDEWIND_KEEP_XLA_FLAGS"] = "1"
    env.pop("XLA_FLAGS", None)
  out = subprocess.run([sys.executable, "-c", COMPILE_SNIPPET], env=env, capture_output=True,
                       text=True, check=True).stdout
  return json.loads(out.strip().splitlines()[-1])


def main() -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--batches", type=int, nargs="+", default=[1, 8, 32])
  parser.add_argument("--steps", type=int, default=2000, help="physics steps per episode timed")
  args = parser.parse_args()

  import jax
  import numpy as np

  import mjx_sidewind as ms
  from mjx_sidewind import backends, metrics
  from mjx_sidewind.rollout import batch_gait, flat_initial_conditions

  result = {"machine": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
            "jax": jax.__version__, "device": jax.devices()[0].device_kind,
            "dt": ms.SimConfig().dt, "command": " ".join(sys.argv)}
  import mujoco
  result["mujoco"] = mujoco.__version__
  result["compile_with_flag"] = compile_times(keep_flags=False)
  result["compile_without_flag"] = compile_times(keep_flags=True)

  sim = ms.Simulator()
  ref = ms.reference_gait()
  sample_every = 100
  n_samples = args.steps // sample_every
  rows = []
  for batch in args.batches:
    gaits = batch_gait(ref, batch)._replace(phase0=jax.numpy.linspace(0, 6, batch))
    ic = flat_initial_conditions(np.linspace(0, 6, batch))
    backends.run(sim, "mjx", gaits, ic, n_samples, sample_every)  # compile + warm-up
    t0 = time.perf_counter()
    backends.run(sim, "mjx", gaits, ic, n_samples, sample_every)
    mjx_s = time.perf_counter() - t0
    backends.run(sim, "mujoco", gaits, ic, n_samples, sample_every)  # jit the controller
    t0 = time.perf_counter()
    backends.run(sim, "mujoco", gaits, ic, n_samples, sample_every)
    mj_s = time.perf_counter() - t0
    steps = batch * n_samples * sample_every
    rows.append({"batch": batch, "steps": steps, "mjx_steps_per_s": steps / mjx_s,
                 "mujoco_steps_per_s": steps / mj_s, "mjx_over_mujoco": mj_s / mjx_s})

  # Sidewinding speed, 3 cycles, 2 episodes, both backends.
  spc = 20
  se = sim.steps_per_cycle(ref) // spc
  gaits = batch_gait(ref, 2)._replace(phase0=jax.numpy.array([0.0, 2.0]))
  ic = flat_initial_conditions(np.array([0.0, 1.0]))
  speeds = {}
  for backend in ("mujoco", "mjx"):
    traj = backends.run(sim, backend, gaits, ic, 3 * spc, se)
    speed, across = metrics.steady_speed(traj.time, traj.markers, 1 / ref.omega, spc - 1)
    speeds[backend] = {"speed_bl_per_cycle": (np.asarray(speed) / 1.31).tolist(),
                       "across_fraction": np.asarray(across).tolist()}
  result["throughput"] = rows
  result["reference_speed"] = speeds

  print(f"device {result['device']} ({result['cpu_count']} cores), jax {result['jax']}, "
        f"mujoco {result['mujoco']}, dt {result['dt']} s")
  for label in ("compile_with_flag", "compile_without_flag"):
    c = result[label]
    print(f"{label:22s} jit(mjx.step) {c['jit_mjx_step_s']:6.1f} s   "
          f"batch rollout {c['batch_rollout_s']:6.1f} s")
  print(f"{'batch':>6} {'MJX steps/s':>12} {'MuJoCo steps/s':>15} {'MJX/MuJoCo':>11}")
  for r in rows:
    print(f"{r['batch']:6d} {r['mjx_steps_per_s']:12.0f} {r['mujoco_steps_per_s']:15.0f} "
          f"{r['mjx_over_mujoco']:11.3f}")
  for backend, s in speeds.items():
    print(f"reference gait, G=0, {backend:6s}: "
          + ", ".join(f"{v:.3f}" for v in s["speed_bl_per_cycle"]) + " BL/cycle, across "
          + ", ".join(f"{v:.2f}" for v in s["across_fraction"]))
  out = pathlib.Path(__file__).parent / "results" / f"core_{result['device'].replace(' ', '_')}.json"
  out.write_text(json.dumps(result, indent=2))
  print(f"wrote {out}")


if __name__ == "__main__":
  main()
