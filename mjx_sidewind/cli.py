"""Command line: `mjx-sidewind run` (flat-ground episodes)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

SAMPLES_PER_CYCLE = 20


def _add_run_parser(sub) -> None:
  p = sub.add_parser("run", help="run a small batch of episodes on flat ground",
                     description="Runs episodes of the reference gait (or the one given) "
                     "on flat ground and prints the centre-of-geometry displacement per cycle.")
  p.add_argument("--G", type=float, default=0.0, help="compliance of horizontal joints [0, 3]")
  p.add_argument("--G-v", type=float, default=0.0, help="compliance of vertical joints [0, 3]")
  p.add_argument("--amp-h", type=float, default=75.0, help="horizontal amplitude A_H, deg")
  p.add_argument("--xi-h", type=float, default=1.0, help="horizontal waves per body")
  p.add_argument("--amp-v", type=float, default=25.0, help="vertical amplitude A_V, deg")
  p.add_argument("--xi-v", type=float, default=1.0, help="vertical waves per body")
  p.add_argument("--omega", type=float, default=None,
                 help="gait frequency, Hz (default: the fastest the servo tracks, see README)")
  p.add_argument("--cycles", type=int, default=3, help="gait cycles per episode [2, 1000]")
  p.add_argument("--n-episodes", type=int, default=2, help="episodes in the batch [1, 100000]")
  p.add_argument("--backend", default="auto", choices=("auto", "mjx", "mujoco"),
                 help="auto: mjx on an accelerator, CPU MuJoCo otherwise")
  p.add_argument("--seed", type=int, default=0, help="seed of headings and starting phases")
  p.add_argument("--dt", type=float, default=None, help="time step, s (default 0.002)")
  p.add_argument("--phase-reference", default=None, choices=("body_position", "plane_index"))
  p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def _run(args) -> int:
  # Imports here keep `--help` and argument errors fast.
  import jax

  from mjx_sidewind import metrics
  from mjx_sidewind.gait import trackable_frequency
  from mjx_sidewind.params import (REEL_SPEED_MARGIN, GaitParams, RobotParams, SimConfig,
                                   validate_gait)
  from mjx_sidewind.rollout import Simulator, batch_gait, default_backend, flat_initial_conditions
  from mjx_sidewind.validate import check_int_range

  check_int_range("--cycles", args.cycles, 2, 1000)
  check_int_range("--n-episodes", args.n_episodes, 1, 100_000)
  sim_kwargs = {}
  if args.dt is not None:
    sim_kwargs["dt"] = args.dt
  if args.phase_reference is not None:
    sim_kwargs["phase_reference"] = args.phase_reference
  robot, sim_cfg = RobotParams(), SimConfig(**sim_kwargs)
  gait = GaitParams(amp_h=math.radians(args.amp_h), xi_h=args.xi_h, amp_v=math.radians(args.amp_v),
                    xi_v=args.xi_v, omega=1.0, G=args.G, G_v=args.G_v)
  if args.omega is None:
    validate_gait(gait, robot)  # amplitudes first: the derived frequency divides by them
    gait = gait._replace(omega=trackable_frequency(robot, gait, REEL_SPEED_MARGIN))
  else:
    gait = gait._replace(omega=args.omega)
  validate_gait(gait, robot)
  backend = default_backend() if args.backend == "auto" else args.backend

  simulator = Simulator(robot, sim_cfg, "flat")
  rng = np.random.default_rng(args.seed)
  headings = rng.uniform(0, 2 * math.pi, args.n_episodes)
  phases = rng.uniform(0, 2 * math.pi, args.n_episodes)
  gaits = batch_gait(gait, args.n_episodes)._replace(phase0=np.asarray(phases, np.float32))
  ic = flat_initial_conditions(headings)
  steps_per_cycle = simulator.steps_per_cycle(gait)
  sample_every = max(1, steps_per_cycle // SAMPLES_PER_CYCLE)
  n_samples = args.cycles * SAMPLES_PER_CYCLE
  period = 1.0 / gait.omega

  start = time.perf_counter()
  traj = simulator.run(gaits, ic, n_samples, sample_every, backend)
  wall = time.perf_counter() - start
  speed, across = metrics.steady_speed(traj.time, traj.markers, period, SAMPLES_PER_CYCLE - 1)
  per_cycle = metrics.per_cycle_displacement(traj.markers, SAMPLES_PER_CYCLE)
  speed, across, per_cycle = map(np.asarray, (speed, across, per_cycle))
  finite = np.all(np.isfinite(traj.markers), axis=(1, 2, 3))
  bl = robot.body_length
  result = {
      "backend": backend,
      "device": jax.devices()[0].device_kind if backend == "mjx" else "cpu (MuJoCo C)",
      "dt": sim_cfg.dt,
      "n_episodes": args.n_episodes,
      "cycles": args.cycles,
      "gait": {k: float(v) for k, v in gait._asdict().items()},
      "gait_period_s": period,
      "speed_m_per_cycle": float(np.mean(speed)),
      "speed_bl_per_cycle": float(np.mean(speed) / bl),
      "speed_m_per_cycle_episodes": speed.tolist(),
      "across_body_axis_fraction": float(np.mean(across)),
      "per_cycle_displacement_m": per_cycle.tolist(),
      "n_unstable": int(np.sum(~finite)),
      "wall_s": wall,
      "env_steps_per_s": args.n_episodes * n_samples * sample_every / wall,
  }
  if args.json:
    print(json.dumps(result, indent=2))
    return 0
  print(f"backend {backend} ({result['device']}), dt {sim_cfg.dt * 1e3:g} ms, "
        f"gait period {period:.2f} s, G {args.G:g}, {args.n_episodes} episodes x {args.cycles} "
        f"cycles in {wall:.1f} s")
  print("centre-of-geometry displacement per cycle (cycles 2.., m):")
  header = "episode " + " ".join(f"{'c' + str(c + 2):>7}" for c in range(per_cycle.shape[1]))
  print(header + "   steady m/cyc  BL/cyc  across")
  for e in range(args.n_episodes):
    cells = " ".join(f"{x:7.3f}" for x in per_cycle[e])
    print(f"{e:7d} {cells}   {speed[e]:12.3f} {speed[e] / bl:7.3f} {across[e]:7.2f}")
  print(f"mean: {result['speed_m_per_cycle']:.3f} m/cycle = {result['speed_bl_per_cycle']:.3f} "
        f"body lengths/cycle, {result['across_body_axis_fraction']:.0%} across the body axis")
  return 0


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(prog="mjx-sidewind", description=__doc__)
  sub = parser.add_subparsers(dest="command", required=True)
  _add_run_parser(sub)
  args = parser.parse_args(argv)
  try:
    return _run(args)
  except ValueError as err:
    print(f"mjx-sidewind: error: {err}", file=sys.stderr)
    return 2


if __name__ == "__main__":
  sys.exit(main())
