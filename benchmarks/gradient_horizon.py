"""Forward-mode derivatives of the flat speed against central differences, by horizon.

From the body settled for a tenth of a cycle at the reference gait's frequency (the state
held fixed: the landing from the initial pose is left out), the centre of geometry's speed
over the first H steps for each horizon H of `--horizons`, as a function of (A_H, G) at
`--point`s: its derivative by one `jax.jvp` per parameter through MJX (float64, dt 2 ms,
the default profile) and central differences at the steps of `--steps` (rad for A_H). A
derivative is confirmed where two consecutive steps' differences agree with it within
`--rtol` (a plateau: a difference whose interval holds a contact engaging one step earlier
or later jumps, the others agree); beyond the horizon where no plateau is left, the speed
is rough at every step size and differences cannot judge the derivative. The tangents'
growth: the largest |d marker / d parameter| over the markers at each horizon.

Run it with this checkout's package, or with another revision's (`PYTHONPATH=CHECKOUT`, from
outside this folder's parent) for a before/after. Prints a table, writes
benchmarks/results/`--out`.
"""

import argparse
import json
import pathlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import mjx_sidewind as ms  # noqa: E402
import report  # noqa: E402 (benchmarks/report.py: the table)
from mjx_sidewind.rollout import flat_initial_conditions  # noqa: E402

SAMPLE_EVERY = 20  # steps between the markers' samples: every horizon is a multiple of it


def confirmed(derivative: float, differences: dict, rtol: float) -> bool:
  """Two consecutive step sizes' differences within rtol of the derivative."""
  close = [abs(d - derivative) <= rtol * abs(derivative) for d in differences.values()]
  return any(a and b for a, b in zip(close, close[1:]))


def measure(point, horizons, steps, settle):
  sim = ms.Simulator(terrain="flat")
  amp_h, G = point
  gait = ms.GaitParams(*(jnp.float64(x) for x in ms.reference_gait(G=G)._replace(amp_h=amp_h)))
  ic = jax.tree.map(lambda x: x[0], flat_initial_conditions(np.array([0.3])))
  n = max(horizons) // SAMPLE_EVERY
  with jax.default_matmul_precision("highest"):
    start = jax.jit(lambda: sim.episode_advance(sim.episode_start(gait, ic), gait, ic, 0,
                                                settle // SAMPLE_EVERY, SAMPLE_EVERY)[0])()
    first = settle // SAMPLE_EVERY
    at = jnp.asarray([h // SAMPLE_EVERY - 1 for h in horizons])

    def markers(theta):
      g = gait._replace(amp_h=theta[0], G=theta[1])
      return sim.episode_advance(start, g, ic, first, n, SAMPLE_EVERY)[1].markers[at]

    def speeds(theta):  # m/s at each horizon
      d = markers(theta).mean(axis=1)[:, :2] - start.markers.mean(axis=0)[:2]
      return jnp.sqrt((d * d).sum(-1)) / (jnp.asarray(horizons) * sim.sim.dt)

    f = jax.jit(speeds)
    theta = jnp.asarray(point)
    t0 = time.perf_counter()
    value = np.asarray(f(theta))
    rows = []
    # Forward mode, both parameters in one pass (jacfwd: a jvp per parameter, vmapped).
    d_speed, d_markers = jax.jit(jax.jacfwd(lambda x: (speeds(x), markers(x))))(theta)
    d_speed, d_markers = np.asarray(d_speed), np.asarray(d_markers)
    for i, name in enumerate(("amp_h", "G")):
      e = jnp.zeros(2).at[i].set(1.0)
      fd = {h: (np.asarray(f(theta + h * e)) - np.asarray(f(theta - h * e))) / (2 * h)
            for h in steps}
      for k, horizon in enumerate(horizons):
        diffs = {str(h): float(fd[h][k]) for h in steps}
        ad = float(d_speed[k, i])
        rows.append({"point": list(point), "parameter": name, "horizon_steps": horizon,
                     "speed_m_per_s": float(value[k]), "forward_mode": ad,
                     "central_differences": diffs,
                     "confirmed": confirmed(ad, diffs, ARGS.rtol),
                     "tangent_max_m_per_unit": float(np.abs(d_markers[k, ..., i]).max())})
    wall = time.perf_counter() - t0
  return rows, wall


def main():
  global ARGS
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--point", type=float, nargs=2, action="append", metavar=("AMP_H", "G"),
                      help="(A_H rad, G); repeatable (default 1.2 0.7 and 1.309 1.0)")
  parser.add_argument("--horizons", type=int, nargs="+",
                      default=[100, 240, 500, 1000, 2000, 4000, 7580])
  parser.add_argument("--steps", type=float, nargs="+", default=[1e-3, 1e-4, 1e-5, 1e-6, 1e-7])
  parser.add_argument("--settle", type=int, default=760, help="steps before the horizons")
  parser.add_argument("--rtol", type=float, default=1e-3)
  parser.add_argument("--label", default="this checkout")
  parser.add_argument("--out", default="gradient_horizon.json")
  ARGS = parser.parse_args()
  points = ARGS.point or [[1.2, 0.7], [1.309, 1.0]]
  for h in (*ARGS.horizons, ARGS.settle):
    if h % SAMPLE_EVERY:
      raise SystemExit(f"horizons and --settle must be multiples of {SAMPLE_EVERY} steps")
  rows, walls = [], []
  for p in points:
    r, wall = measure(tuple(p), ARGS.horizons, ARGS.steps, ARGS.settle)
    rows += r
    walls.append(wall)
  out = pathlib.Path(__file__).resolve().parent / "results" / ARGS.out
  out.write_text(json.dumps({"command": " ".join(sys.argv), "label": ARGS.label,
                             "package": str(pathlib.Path(ms.__file__).parent),
                             "rtol": ARGS.rtol, "settle_steps": ARGS.settle,
                             "steps": ARGS.steps, "wall_s": walls, "rows": rows}, indent=1))
  print("\n".join(report.gradient_horizon_table(json.loads(out.read_text()))))
  print(f"wrote {out}")


if __name__ == "__main__":
  main()
