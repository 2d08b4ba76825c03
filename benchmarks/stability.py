"""Which time step and solver settings keep the robot stable and accurate (CPU MuJoCo).

For each (dt, Newton iterations) runs the reference gait for `--cycles` cycles
at G in {0, 1.5} on flat ground and reports: stable or not (C MuJoCo resets a
blown-up state to t = 0; that counts as unstable), the largest body
speed after the first cycle (a blow-up shows as m/s, the gait moves cm/s),
the steady sidewinding speed, and the wall time per simulated second. dt = 1
ms with 4 iterations is the accuracy reference. Prints a table, writes
benchmarks/results/stability.json.
"""

import argparse
import json
import pathlib
import sys
import time

import jax.numpy as jnp
import numpy as np

import mjx_sidewind as ms
from mjx_sidewind import metrics, physics
from mjx_sidewind.rollout import batch_gait, flat_initial_conditions

SPC = 20


def run_case(dt, iterations, G, cycles):
  robot = ms.RobotParams()
  physical = physics.profile()._replace(stop_timeconst=max(0.005, 2 * dt))
  sim_cfg = ms.SimConfig(dt=dt, iterations=iterations)
  try:
    sim = ms.Simulator(robot, sim_cfg, physical=physical)
  except ValueError as err:
    return {"dt": dt, "iterations": iterations, "G": G, "error": str(err)}
  ref = ms.reference_gait(physical, G=G)
  se = sim.steps_per_cycle(ref) // SPC
  gaits = batch_gait(ref, 2)._replace(phase0=jnp.array([0.0, 2.0]))
  ic = flat_initial_conditions(np.array([0.0, 1.0]))
  t0 = time.perf_counter()
  traj = sim.run(gaits, ic, cycles * SPC, se, backend="mujoco")
  wall = time.perf_counter() - t0
  stable = bool(not np.any(traj.unstable))
  speed, _ = metrics.steady_speed(traj.time, traj.markers, 1 / ref.omega, SPC - 1)
  cog = traj.markers.mean(axis=2)
  later_speed = np.linalg.norm(np.diff(cog[:, SPC:], axis=1), axis=2).max() / (se * dt)
  return {"dt": dt, "iterations": iterations, "G": G, "stable": stable,
          "max_sampled_cog_speed_after_cycle1": float(later_speed),
          "speed_bl_per_cycle": (np.asarray(speed) / robot.body_length).tolist(),
          "wall_s_per_sim_s": wall / (2 * cycles / ref.omega)}


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--dts", type=float, nargs="+", default=[0.001, 0.002, 0.004])
  parser.add_argument("--iterations", type=int, nargs="+", default=[1, 2, 4])
  parser.add_argument("--cycles", type=int, default=3)
  args = parser.parse_args()
  rows = [run_case(dt, it, G, args.cycles) for dt in args.dts for it in args.iterations
          for G in (0.0, 1.5)]
  print(f"{'dt ms':>6} {'iters':>5} {'G':>4} {'stable':>6} {'max v m/s':>9} "
        f"{'BL/cycle (2 episodes)':>22} {'wall s / sim s':>14}")
  for r in rows:
    if "error" in r:
      print(f"{r['dt'] * 1e3:6g} {r['iterations']:5d} {r['G']:4g}  {r['error']}")
      continue
    bl = ", ".join(f"{v:.3f}" for v in r["speed_bl_per_cycle"])
    print(f"{r['dt'] * 1e3:6g} {r['iterations']:5d} {r['G']:4g} {str(r['stable']):>6} "
          f"{r['max_sampled_cog_speed_after_cycle1']:9.3f} {bl:>22} {r['wall_s_per_sim_s']:14.3f}")
  out = pathlib.Path(__file__).parent / "results" / "stability.json"
  out.write_text(json.dumps({"command": " ".join(sys.argv), "backend": "mujoco (CPU, C)",
                             "rows": rows}, indent=2))
  print(f"wrote {out}")


if __name__ == "__main__":
  main()
