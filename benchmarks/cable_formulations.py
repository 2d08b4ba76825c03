"""The cable's formulation, measured: each candidate against its own dt 0.25 ms run.

A candidate is the package on the path (this checkout's, or another revision's: run the
script with `PYTHONPATH=OTHER_CHECKOUT` from outside this folder's parent, e.g. main at
de6f166 for the explicit spring) and a `--variant` of it:

  as_is          the package's own cable. In this checkout: the line a one-sided
                 tendon-length constraint, its spool a degree of freedom driven by the servo
                 (mjx_sidewind/model.py). Before it: a position actuator on the tendon,
                 its stiffness explicit ("spring").
  be_damping     (spring only) the actuator's damping raised by kp dt: backward Euler of
                 the spring through implicitfast's implicit damping.
  capped         (spring only) cable_stiffness capped at `--cap` N/m, what the 2 ms step
                 resolves (set with --set cable_stiffness=CAP; named here for the table).

For each dt of `--dts` (the first is the reference, 0.25 ms) on CPU MuJoCo, implicitfast,
Newton with the package's default iterations (`--iterations` replaces them): flat ground at each G of `--flat-G` (2 episodes each, 2 cycles: unstable, speed
and its error against the reference) and the post row at `--spacing` (`--n-ic` episodes at
each G of `--posts-G`, 10 cycles: success, jams, unstable, episodes whose success and
failure match the reference's, cycles to traverse; the same episodes at every dt),
CPU time per simulated second (`benchmarks/stability.py` runs both). Writes
benchmarks/results/`--out`; `--table A.json B.json ...` prints the comparison table of such
runs instead.
"""

import argparse
import json
import math
import pathlib
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

VARIANTS = ("as_is", "be_damping", "capped")


def _install_variant(stability, variant: str) -> None:
  """Wraps `stability.simulator` so every simulator it builds carries `variant`."""
  if variant in ("as_is", "capped"):
    return
  build = stability.simulator

  def with_variant(dt, integrator, iterations, terrain, physical):
    from mjx_sidewind import model as model_lib  # noqa: PLC0415 (the package on the path)
    sim = build(dt, integrator, iterations, terrain, physical)
    m = sim.mj_model
    if m.actuator_trntype[0] != 3:  # mjTRN_TENDON: the spring acts on the tendon
      raise SystemExit("--variant be_damping needs the spring formulation (a checkout of "
                       "de6f166 on PYTHONPATH)")
    m.actuator_biasprm[:, 2] -= m.actuator_gainprm[:, 0] * dt
    sim.index = model_lib.model_index(m, sim.robot, sim.physical)
    return sim
  stability.simulator = with_variant


def _revision(package: pathlib.Path) -> str:
  """The git revision of the package's checkout (with "-dirty" for uncommitted changes)."""
  import subprocess  # noqa: PLC0415

  run = lambda *a: subprocess.run(["git", "-C", str(package), *a], capture_output=True,  # noqa: E731
                                  text=True).stdout.strip()
  return run("rev-parse", "--short", "HEAD") + ("-dirty" if run("status", "--porcelain") else "")


def measure(args) -> None:
  import mjx_sidewind  # noqa: PLC0415
  import stability  # noqa: PLC0415 (benchmarks/stability.py)
  from mjx_sidewind import experiments as ex  # noqa: PLC0415
  from mjx_sidewind import physics  # noqa: PLC0415
  from mjx_sidewind.types import ExperimentConfig  # noqa: PLC0415

  _install_variant(stability, args.variant)
  base = physics.profile()._replace(**physics.parse_assignments(args.set))
  out = HERE / "results" / args.out
  iterations = args.iterations or mjx_sidewind.SimConfig().iterations
  rows, refs, offsets = [], {}, {}
  for dt in args.dts:
    case = (dt, "implicitfast", iterations)
    tag = {"dt": dt, "integrator": "implicitfast", "iterations": iterations}
    try:
      physics.validate(base, dt=dt)
    except ValueError as err:
      rows.append(dict(tag, kind="flat", G=math.nan, error=str(err)))
      stability.print_row(rows[-1])
      continue
    case_rows = stability.flat_case(case, base, args.flat_G, 2)
    for G in args.posts_G:
      if G not in offsets:  # the reference's travel offset, for every dt
        sim = stability.simulator(*case, "posts", base)
        offsets[G] = ex.Experiment(sim, ExperimentConfig(terrain="posts")).travel_offset(
            mjx_sidewind.reference_gait(base, G=G))
      case_rows.append(stability.posts_case(case, base, G, args.n_ic, 10, args.spacing,
                                            args.seed, offsets[G]))
    for r in case_rows:
      r = stability.compare(dict(tag, **r), refs.get((r["kind"], r["G"])))
      refs.setdefault((r["kind"], r["G"]), r)
      rows.append(r)
      stability.print_row(r)
    out.write_text(json.dumps({
        "command": " ".join(sys.argv), "package": str(pathlib.Path(mjx_sidewind.__file__).parent),
        "revision": _revision(pathlib.Path(mjx_sidewind.__file__).parent),
        "variant": args.variant, "label": args.label, "backend": "mujoco (CPU, C)",
        "physical": physics.as_dict(base), "rows": rows}, indent=1))
  print(f"wrote {out}")


MOVING_BL_PER_CYCLE = 0.05  # a flat-ground reference speed below this is no gait to compare


def table(paths) -> list[str]:
  """The comparison table's lines (markdown), one row per formulation and dt: unstable
  episodes, flat speed error (largest over the episodes whose reference moves,
  MOVING_BL_PER_CYCLE), post-row episodes whose success is the reference's, the largest
  mean |difference| of cycles to traverse, CPU time per simulated second."""
  lines = ["| formulation | dt, ms | unstable (flat + posts) | flat speed, BL/cycle (G 0 / 1) "
           "| flat speed error, max (moving G) | post-row successes (G 0 / 1) "
           "| post-row success as the reference | mean abs diff cycles to traverse "
           "| CPU s per sim s |", "| --- " * 9 + "|"]
  for path in paths:
    run = json.loads(pathlib.Path(path).read_text())
    by_dt = {}
    for r in run["rows"]:
      by_dt.setdefault(r["dt"], []).append(r)
    refs = {r["G"]: r for r in by_dt[min(by_dt)] if r["kind"] == "flat"}
    for dt, rows in by_dt.items():
      if any("error" in r for r in rows):
        lines.append(f"| {run['label']} | {dt * 1e3:g} | refused: {rows[0]['error']} | | | | | | |")
        continue
      flat = [r for r in rows if r["kind"] == "flat"]
      posts = [r for r in rows if r["kind"] == "posts"]
      unstable = sum(2 - 2 * r["stable"] for r in flat) + sum(r["n_unstable"] for r in posts)
      # Relative speed errors where the reference gait moves (G = 1.5 loses it: 0.01 BL/cycle).
      errors = [e for r in flat for e, v in zip(r.get("speed_rel_error", []),
                                                refs[r["G"]]["speed_bl_per_cycle"])
                if v >= MOVING_BL_PER_CYCLE]
      err = f"{max(errors):.1%}" if errors else "reference"
      same = sum(r.get("same_success", r["n_episodes"]) for r in posts)
      total = sum(r["n_episodes"] for r in posts)
      cycles = [r.get("cycles_abs_diff_mean", 0.0) for r in posts]
      cyc = ("-" if not posts or "same_success" not in posts[0] else
             f"{np.nanmax(cycles):.2f}" if np.isfinite(cycles).any() else "none crossed")
      cpu = sum(r["cpu_s_per_sim_s"] for r in rows) / len(rows)
      speeds = " / ".join(f"{np.mean(r['speed_bl_per_cycle']):.3f}" for r in flat
                          if r["G"] in (0.0, 1.0))
      wins = " / ".join(f"{r['n_success']}" for r in posts)
      lines.append(f"| {run['label']} | {dt * 1e3:g} | {unstable} of {2 * len(flat) + total} | "
                   f"{speeds} | {err} | {wins} of {posts[0]['n_episodes'] if posts else 0} | "
                   f"{same} of {total} | {cyc} | {cpu:.3f} |")
  return lines


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--table", nargs="+", metavar="JSON", help="print the table of runs")
  parser.add_argument("--variant", default="as_is", choices=VARIANTS)
  parser.add_argument("--label", default=None, help="the formulation's name in the table")
  parser.add_argument("--dts", type=float, nargs="+", default=[0.00025, 0.002, 0.003, 0.004])
  parser.add_argument("--flat-G", type=float, nargs="+", default=[0.0, 1.0, 1.5])
  parser.add_argument("--posts-G", type=float, nargs="+", default=[0.0, 1.0])
  parser.add_argument("--n-ic", type=int, default=16)
  parser.add_argument("--spacing", type=float, default=0.7)
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--iterations", type=int, default=None,
                      help="Newton iterations (default: the package's SimConfig)")
  parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
  parser.add_argument("--out", default="cable_formulation.json")
  args = parser.parse_args()
  if args.table:
    print("\n".join(table(args.table)))
    return
  args.label = args.label or args.variant
  measure(args)


if __name__ == "__main__":
  main()
