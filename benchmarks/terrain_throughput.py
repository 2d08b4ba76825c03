"""Throughput of each terrain family against the post row, on the same hardware in one run.

For each scene (the model §5.2 post row of 5 posts, and each family of `terrain`:
`--families`), the reference gait at G = 1, dt = 2 ms, `--batch` episodes of
`--cycles` gait cycles from the terrain experiment's starts on each of `--backends`:
environment-steps/s of the rollout (`Simulator.run`; compile timed apart in a warm-up
run that is dropped; median of `--repeats`) and its ratio to the post row's on the
same backend. Post families step `TerrainLayout.n_slots` mocap posts refreshed every
sample; ground families a height field. Prints a table and writes
benchmarks/results/terrain_throughput_<device>.json.
"""

import argparse
import os
import pathlib
import statistics
import sys
import time

import jax

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from throughput import add_row, new_result, results_path  # noqa: E402

from mjx_sidewind import backends  # noqa: E402
from mjx_sidewind import experiments as ex  # noqa: E402
from mjx_sidewind import terrain as terrain_lib  # noqa: E402
from mjx_sidewind import terrain_experiment as te  # noqa: E402
from mjx_sidewind.gait import reference_gait  # noqa: E402
from mjx_sidewind.rollout import Simulator  # noqa: E402
from mjx_sidewind.types import ExperimentConfig  # noqa: E402


def episodes(scene: str, batch: int, gait, offset: float):
  """(Simulator, gaits, initial conditions) of `batch` episodes of `scene`."""
  sim = Simulator(terrain=scene)
  if scene == "posts":
    ic, phase, _ = ex.sample_initial_conditions(0, batch, 0.7, sim.n_posts, offset)
  else:
    ic, phase = te.sample_initial_conditions(0, batch, scene, terrain_lib.TerrainParams(),
                                             offset)
  return sim, ex.gait_batch(gait, phase), ic


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--families", nargs="+", default=list(terrain_lib.FAMILIES),
                      choices=terrain_lib.FAMILIES)
  parser.add_argument("--backends", nargs="+", default=["mujoco"],
                      choices=("mujoco", "mjx", "warp"))
  parser.add_argument("--batch", type=int, default=8)
  parser.add_argument("--cycles", type=int, default=1)
  parser.add_argument("--repeats", type=int, default=3)
  parser.add_argument("--out", default=None)
  args = parser.parse_args()

  gait = reference_gait(G=1.0)
  flat = ex.Experiment(Simulator(terrain="flat"), ExperimentConfig(terrain="flat"))
  offset = flat.travel_offset(gait)
  n_samples = args.cycles * ex.SAMPLES_PER_CYCLE
  sample_every = flat.horizon(gait)[1]
  steps = args.batch * n_samples * sample_every
  device = jax.devices()[0].device_kind if set(args.backends) - {"mujoco"} else "cpu"
  out = results_path(args.out, "terrain_throughput_{device}", device)
  result = new_result(batch=args.batch, cycles=args.cycles, dt=Simulator().sim.dt,
                      layout=terrain_lib.TerrainLayout().__dict__, cpu_count=os.cpu_count(),
                      rows=[])
  post_row = {}
  for backend in args.backends:
    for scene in ["posts", *args.families]:
      if backend == "warp" and scene in terrain_lib.GROUND_FAMILIES:
        continue  # per-episode height fields do not reach MuJoCo Warp (docs/terrain.md)
      sim, gaits, ic = episodes(scene, args.batch, gait, offset)
      start = time.perf_counter()
      backends.run(sim, backend, gaits, ic, n_samples, sample_every)
      first = time.perf_counter() - start
      walls = []
      for _ in range(args.repeats):
        start = time.perf_counter()
        backends.run(sim, backend, gaits, ic, n_samples, sample_every)
        walls.append(time.perf_counter() - start)
      rate = steps / statistics.median(walls)
      post_row.setdefault(backend, rate)
      add_row(result, {"backend": backend, "scene": scene,
                       "device": backends.get(backend).device_description(),
                       "mocap_posts": sim.n_posts, "contact_pairs": int(sim.mj_model.npair),
                       "first_call_s": first, "wall_s": walls, "env_steps_per_s": rate,
                       "relative_to_post_row": rate / post_row[backend]}, out)
  print(f"\n{'backend':8s} {'scene':7s} {'pairs':>5s} {'steps/s':>10s} {'vs row':>7s}")
  for row in result["rows"]:
    print(f"{row['backend']:8s} {row['scene']:7s} {row['contact_pairs']:5d} "
          f"{row['env_steps_per_s']:10.0f} {row['relative_to_post_row']:7.2f}")
  print(f"batch {args.batch}, {args.cycles} cycle(s) of {n_samples * sample_every} steps, "
        f"dt {result['dt']} s; written to {out}")


if __name__ == "__main__":
  main()
