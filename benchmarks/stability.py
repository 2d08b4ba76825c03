"""Which time step and integrator keep the robot stable and accurate (CPU MuJoCo, default profile).

For each (dt, integrator, Newton iterations), with the default physical profile
(`physics.profile()`; `--scale-stop` raises stop_timeconst to 2 dt where it is
smaller, `--set NAME=VALUE` overrides a value for the limit study) and the
reference gait's frequency at every dt:

  flat rows ("kind": "flat"): the reference gait at each G of `--flat-G`, 2
    episodes (phases 0 and 2 rad, headings 0 and 1 rad) of `--flat-cycles`
    cycles. stable: no episode reset by C MuJoCo (it resets a blown-up state to
    t = 0) nor faster than 5 m/s; speed_bl_per_cycle: `metrics.steady_speed` after
    cycle 1, body lengths per cycle, per episode; speed_rel_error: |v - v_ref| /
    v_ref per episode against the reference case (the first dt at the first
    integrator and iteration count); tension_mean_N / tension_max_N: cable
    tension over the samples after cycle 1, mean and largest over all cables;
    tension_saturated_share: share of those cable samples at 99 % of max_tension
    or more.
  post rows ("kind": "posts"): `--n-ic` episodes of `--n-cycles` cycles at each G
    of `--posts-G` at a row of `--spacing` m, the initial conditions drawn with
    `--seed` and headed by the travel offset measured once per G at the
    reference case, so every case runs the same episodes. n_success, n_crossed,
    n_jammed, n_unstable; same_success / same_failure: episodes whose success
    flag / `experiments.failure_codes` equal the reference's; cycles_to_traverse
    per episode (NaN where not crossed) and the mean difference and mean
    |difference| to the reference over episodes that crossed in both
    (cycles_diff_mean, cycles_abs_diff_mean). Post rows run only for
    `--posts-integrators` x `--posts-iterations`, and only where a flat episode
    of the case stayed stable.
  Every row: sample_every (`Experiment.horizon`: whole steps per cycle, rounded,
  over 20), sample_period_error (20 sample_every dt omega - 1: how far 20 samples
  drift from one cycle) and wall_s_per_sim_s (wall time of the rollout over
  simulated time summed over the batch's episodes, after a short warm-up that
  compiles the controls) and cpu_s_per_sim_s (the same with the process's CPU time
  over all threads: less sensitive to other jobs on the machine).

Integrator "implicit" is C MuJoCo's (and MuJoCo Warp's); MJX's JAX implementation
lacks it, so `SimConfig` does not list it: the script sets it on the compiled
model. A dt that `physics.validate` refuses gives a row with "error". Prints a
table, writes benchmarks/results/stability.json (or `--out`).
"""

import argparse
import json
import math
import pathlib
import sys
import time

import jax.numpy as jnp
import mujoco
import numpy as np

import mjx_sidewind as ms
from mjx_sidewind import backends
from mjx_sidewind import experiments as ex
from mjx_sidewind import metrics, physics
from mjx_sidewind.backends.cpu import CHUNK_STEPS
from mjx_sidewind.rollout import batch_gait, flat_initial_conditions, real_dtype
from mjx_sidewind.types import EpisodeMetrics, ExperimentConfig

SPC = ex.SAMPLES_PER_CYCLE
MJ_INTEGRATORS = {"implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                  "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                  "euler": mujoco.mjtIntegrator.mjINT_EULER}


def simulator(dt, integrator, iterations, terrain, physical):
  """A Simulator at dt (s) with `integrator` set on its compiled model (CPU MuJoCo)."""
  sim = ms.Simulator(ms.RobotParams(), ms.SimConfig(dt=dt, iterations=iterations), terrain,
                     physical)
  sim.mj_model.opt.integrator = MJ_INTEGRATORS[integrator]
  return sim


def timed_run(sim, gaits, ic, n_samples, sample_every):
  """(trajectory, wall s, CPU s of all threads) of `backends.run` on CPU MuJoCo, after a
  warm-up that compiles the controller for the same chunk sizes."""
  chunk = 1 if sim.uses_slots else max(1, round(CHUNK_STEPS / sample_every))
  backends.run(sim, "mujoco", gaits, ic, chunk + n_samples % chunk, sample_every)
  t0, c0 = time.perf_counter(), time.process_time()
  traj = backends.run(sim, "mujoco", gaits, ic, n_samples, sample_every)
  return traj, time.perf_counter() - t0, time.process_time() - c0


def horizon_fields(sim, gait, sample_every, wall, cpu, n_episodes, n_samples):
  sim_s = n_episodes * n_samples * sample_every * sim.sim.dt
  return {"sample_every": sample_every,
          "sample_period_error": SPC * sample_every * sim.sim.dt * float(gait.omega) - 1,
          "wall_s_per_sim_s": wall / sim_s, "cpu_s_per_sim_s": cpu / sim_s}


def flat_case(case, physical, Gs, cycles):
  sim = simulator(*case, "flat", physical)
  refs = [ms.reference_gait(physical, G=G) for G in Gs]
  se = ex.Experiment(sim, ExperimentConfig(n_cycles=cycles)).horizon(refs[0])[1]
  phases = np.tile([0.0, 2.0], len(Gs))
  gaits = batch_gait(refs[0], len(phases))._replace(
      G=jnp.repeat(jnp.asarray(Gs, real_dtype()), 2), phase0=jnp.asarray(phases, real_dtype()))
  traj, wall, cpu = timed_run(sim, gaits, flat_initial_conditions(np.tile([0.0, 1.0], len(Gs))),
                         cycles * SPC, se)
  speed, _ = metrics.steady_speed(traj.time, traj.markers, 1 / refs[0].omega, SPC - 1)
  speed = np.asarray(speed) / sim.robot.body_length
  bad = np.asarray(traj.unstable) | (np.asarray(traj.max_speed) > 5.0)
  tension, limit = np.asarray(traj.tensions)[:, SPC:], float(physical.max_tension)
  rows = []
  for i, G in enumerate(Gs):
    e = slice(2 * i, 2 * i + 2)
    rows.append({"kind": "flat", "G": G, "stable": bool(not bad[e].any()),
                 "speed_bl_per_cycle": speed[e].tolist(),
                 "tension_mean_N": float(tension[e].mean()),
                 "tension_max_N": float(tension[e].max()),
                 "tension_saturated_share": float(np.mean(tension[e] >= 0.99 * limit)),
                 **horizon_fields(sim, refs[0], se, wall, cpu, len(phases), cycles * SPC)})
  return rows


def posts_case(case, physical, G, n_ic, n_cycles, spacing, seed, offset):
  sim = simulator(*case, "posts", physical)
  gait = ms.reference_gait(physical, G=G)
  experiment = ex.Experiment(sim, ExperimentConfig(terrain="posts", n_cycles=n_cycles))
  ic, phase0, _ = ex.sample_initial_conditions(seed, n_ic, spacing, sim.n_posts, offset)
  gaits = ex.gait_batch(gait, phase0)
  n_samples, se = experiment.horizon(gait)
  traj, wall, cpu = timed_run(sim, gaits, ic, n_samples, se)
  m = experiment.trajectory_metrics(traj, gaits, ic, sim.episode_physical(None, n_ic))
  m = EpisodeMetrics(*(np.asarray(x) for x in m))
  return {"kind": "posts", "G": G, "stable": bool(not m.unstable.any()),
          "n_episodes": n_ic, "n_success": int(m.success.sum()),
          "n_crossed": int(m.crossed.sum()), "n_jammed": int(m.jammed.sum()),
          "n_unstable": int(m.unstable.sum()), "success": m.success.tolist(),
          "failure": ex.failure_codes(m).tolist(),
          "cycles_to_traverse": m.cycles_to_traverse.tolist(),
          **horizon_fields(sim, gait, se, wall, cpu, n_ic, n_samples)}


def compare(row, ref):
  """Adds the error against the reference row of the same kind and G."""
  if ref is None or "error" in row:
    return row
  if row["kind"] == "flat":
    v, v0 = np.array(row["speed_bl_per_cycle"]), np.array(ref["speed_bl_per_cycle"])
    row["speed_rel_error"] = (np.abs(v - v0) / np.abs(v0)).tolist()
  else:
    s, s0 = np.array(row["success"]), np.array(ref["success"])
    row["same_success"] = int((s == s0).sum())
    row["same_failure"] = int((np.array(row["failure"]) == np.array(ref["failure"])).sum())
    c, c0 = np.array(row["cycles_to_traverse"]), np.array(ref["cycles_to_traverse"])
    both = np.isfinite(c) & np.isfinite(c0)
    row["cycles_diff_mean"] = float((c - c0)[both].mean()) if both.any() else math.nan
    row["cycles_abs_diff_mean"] = float(np.abs(c - c0)[both].mean()) if both.any() else math.nan
  return row


def print_row(r):
  head = (f"{r['dt'] * 1e3:5g} {r['integrator']:>12} {r['iterations']:3d} {r['kind']:>5} "
          f"{r['G']:4g}")
  if "error" in r:
    print(f"{head}  {r['error']}")
  elif r["kind"] == "flat":
    bl = ", ".join(f"{v:.3f}" for v in r["speed_bl_per_cycle"])
    err = ", ".join(f"{v:.1%}" for v in r.get("speed_rel_error", []))
    print(f"{head} {str(r['stable']):>6} BL/cycle {bl} err [{err}] T mean/max "
          f"{r['tension_mean_N']:.1f}/{r['tension_max_N']:.1f} N sat "
          f"{r['tension_saturated_share']:.3f} wall/sim "
          f"{r['wall_s_per_sim_s']:.4f} cpu/sim {r['cpu_s_per_sim_s']:.4f}")
  else:
    print(f"{head} {str(r['stable']):>6} success {r['n_success']}/{r['n_episodes']} crossed "
          f"{r['n_crossed']} jammed {r['n_jammed']} unstable {r['n_unstable']} same success "
          f"{r.get('same_success', '-')} same failure {r.get('same_failure', '-')} "
          f"d cycles {r.get('cycles_diff_mean', math.nan):+.2f} |d cycles| "
          f"{r.get('cycles_abs_diff_mean', math.nan):.2f} wall/sim "
          f"{r['wall_s_per_sim_s']:.4f} cpu/sim {r['cpu_s_per_sim_s']:.4f}")
  sys.stdout.flush()


def save(out, args, base, rows):
  """Writes the rows so far (after every case: a long run leaves partial results)."""
  out.write_text(json.dumps({
      "command": " ".join(sys.argv), "backend": "mujoco (CPU, C)",
      "mujoco": mujoco.__version__, "physical": physics.as_dict(base),
      "scale_stop": args.scale_stop,
      "reference": {"dt": args.dts[0], "integrator": args.integrators[0],
                    "iterations": args.iterations[0]},
      "rows": rows}, indent=2))


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--dts", type=float, nargs="+", default=[0.001, 0.002, 0.003, 0.004])
  parser.add_argument("--integrators", nargs="+", default=["implicitfast", "implicit", "euler"],
                      choices=tuple(MJ_INTEGRATORS))
  parser.add_argument("--iterations", type=int, nargs="+", default=[8, 4])
  parser.add_argument("--flat-G", type=float, nargs="+", default=[0.0, 0.5, 1.0])
  parser.add_argument("--flat-cycles", type=int, default=3)
  parser.add_argument("--posts-G", type=float, nargs="+", default=[0.0, 1.0])
  parser.add_argument("--posts-integrators", nargs="*", default=["implicitfast", "implicit"],
                      choices=tuple(MJ_INTEGRATORS), help="post rows only for these")
  parser.add_argument("--posts-iterations", type=int, nargs="*", default=[8])
  parser.add_argument("--n-ic", type=int, default=16)
  parser.add_argument("--n-cycles", type=int, default=10)
  parser.add_argument("--spacing", type=float, default=0.7)
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--scale-stop", action="store_true",
                      help="stop_timeconst = max(profile value, 2 dt)")
  parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
  parser.add_argument("--out", default="stability.json")
  args = parser.parse_args()
  base = physics.profile()._replace(**physics.parse_assignments(args.set))
  out = pathlib.Path(__file__).parent / "results" / args.out
  rows, refs, offsets = [], {}, {}
  for dt in args.dts:
    physical = (base._replace(stop_timeconst=max(base.stop_timeconst, 2 * dt))
                if args.scale_stop else base)
    for integrator in args.integrators:
      for iterations in args.iterations:
        case = (dt, integrator, iterations)
        tag = {"dt": dt, "integrator": integrator, "iterations": iterations}
        try:
          physics.validate(physical, dt=dt)
        except ValueError as err:
          rows.append(dict(tag, kind="flat", G=math.nan, error=str(err)))
          print_row(rows[-1])
          save(out, args, base, rows)
          continue
        case_rows = flat_case(case, physical, args.flat_G, args.flat_cycles)
        if (integrator in args.posts_integrators and iterations in args.posts_iterations
            and any(r["stable"] for r in case_rows)):
          for G in args.posts_G:
            if G not in offsets:  # the reference case's travel offset, for every case
              sim = simulator(*case, "posts", physical)
              offsets[G] = ex.Experiment(sim, ExperimentConfig(terrain="posts")
                                         ).travel_offset(ms.reference_gait(physical, G=G))
            case_rows.append(posts_case(case, physical, G, args.n_ic, args.n_cycles,
                                        args.spacing, args.seed, offsets[G]))
        for r in case_rows:
          r = compare(dict(tag, **r), refs.get((r["kind"], r["G"])))
          refs.setdefault((r["kind"], r["G"]), r)
          rows.append(r)
          print_row(r)
        save(out, args, base, rows)
  print(f"wrote {out}")


if __name__ == "__main__":
  main()
