"""Throughput against batch size: MJX (and MuJoCo Warp) on the default JAX device vs CPU MuJoCo.

For the flat and the post scene, reference gait, dt = 2 ms, `--steps` physics
steps per episode: environment-steps/s of each of `--device-backends` (MJX's
JAX implementation, MuJoCo Warp through MJX) for batch sizes 1, 2, 4, ... up to
`--max-batch` (compile timed apart, one warm-up dropped, median of
`--repeats`; a batch that fails, e.g. out of device memory, is recorded with its
error and ends that backend's ascent), the device memory in use at each batch (where the device
reports it), and CPU MuJoCo's `mujoco.rollout` thread pool on every core for
`--cpu-batches` (with `--raw-pool`, also `mujoco.rollout` alone on
precomputed states and controls: the ceiling of the CPU backend, whose own
controller and bookkeeping run around it). Prints a table and writes benchmarks/results/throughput_<device>.json.
"""

import argparse
import json
import os
import pathlib
import platform
import subprocess
import sys
import time

import jax
import numpy as np
from mujoco import mjx

import mjx_sidewind as ms
from mjx_sidewind import backends
from mjx_sidewind import experiments as ex
from mjx_sidewind import physics
from mjx_sidewind.backends.cpu import mujoco_initial_states, mujoco_rollout_inputs


def git_revision():
  try:
    return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                          cwd=pathlib.Path(__file__).parent).stdout.strip() or "unknown"
  except OSError:
    return "unknown"


def new_result(**fields) -> dict:
  """A benchmark's JSON record: device, jax version, git revision, command line, fields."""
  return {"device": jax.devices()[0].device_kind, "jax": jax.__version__, "git": git_revision(),
          "command": " ".join(sys.argv), **fields}


def add_row(result: dict, row: dict, out: pathlib.Path) -> None:
  """Appends a row, prints it and rewrites `out`, so partial results survive a time-out."""
  result["rows"].append(row)
  print(json.dumps(row), flush=True)
  out.write_text(json.dumps(result, indent=2))


def results_path(out_arg, stem: str, device: str) -> pathlib.Path:
  """--out if given, else benchmarks/results/<stem>_<device>.json; its folder created."""
  name = f"{stem.format(device=device.replace(' ', '_'))}.json"
  out = pathlib.Path(out_arg) if out_arg else pathlib.Path(__file__).parent / "results" / name
  out.parent.mkdir(parents=True, exist_ok=True)
  return out


def compile_and_time(fn, args, repeats):
  """(compiled executable, compile s, median run s over `repeats` after a warm-up, the
  warm-up's output) of jit(fn)."""
  t0 = time.perf_counter()
  compiled = jax.jit(fn).lower(*args).compile()
  compile_s = time.perf_counter() - t0
  output = jax.block_until_ready(compiled(*args))  # warm-up, untimed
  runs = []
  for _ in range(repeats):
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    runs.append(time.perf_counter() - t0)
  return compiled, compile_s, float(np.median(runs)), output


def episodes(sim, batch):
  ic, phase0, _ = ex.sample_initial_conditions(0, batch, 0.7, sim.n_posts, -1.0)
  return ex.gait_batch(ms.reference_gait(), phase0), ic


def time_device(sim, backend, batch, n_samples, sample_every, repeats):
  """(compile s, median run s, peak device bytes, unstable episodes) of one batch."""
  gaits, ic = episodes(sim, batch)
  rollout = backends.get(backend).batch_episodes(sim, n_samples, sample_every)
  with jax.default_matmul_precision(sim.sim.matmul_precision):
    physical = physics.batch(sim.physical, batch, np.float32)
    _, compile_s, run_s, traj = compile_and_time(rollout, (gaits, ic, physical), repeats)
  unstable = int(np.sum(traj.unstable))
  stats = jax.devices()[0].memory_stats() or {}
  return compile_s, run_s, stats.get("peak_bytes_in_use"), unstable


def time_mujoco(sim, batch, n_samples, sample_every):
  gaits, ic = episodes(sim, batch)
  backends.run(sim, "mujoco", gaits, ic, n_samples, sample_every)  # jit the controller
  t0 = time.perf_counter()
  backends.run(sim, "mujoco", gaits, ic, n_samples, sample_every)
  return time.perf_counter() - t0


def time_raw_pool(sim, batch, n_samples, sample_every):
  """`mujoco.rollout` alone on precomputed states and controls: the CPU backend's ceiling."""
  import mujoco
  from mujoco import rollout as mj_rollout
  gaits, ic = episodes(sim, batch)
  m = sim.mj_model
  qpos = np.asarray(jax.vmap(sim.initial_qpos)(gaits, ic), np.float64)
  controls = np.asarray(jax.vmap(lambda g: sim.spool_sequence(g, n_samples * sample_every))(
      gaits), np.float64)
  mocap = np.asarray(jax.vmap(sim.mocap_pos)(ic), np.float64)
  inputs, control_spec = mujoco_rollout_inputs(m, controls, mocap)
  datas = [mujoco.MjData(m) for _ in range(os.cpu_count() or 1)]
  state0 = mujoco_initial_states(m, qpos)
  t0 = time.perf_counter()
  mj_rollout.rollout(m, datas, state0, inputs, control_spec=control_spec)
  return time.perf_counter() - t0


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--max-batch", type=int, default=64)
  parser.add_argument("--batches", type=int, nargs="*", default=None,
                      help="explicit device batch sizes (default: 1, 2, 4, ... up to "
                      "--max-batch; none given: CPU MuJoCo only)")
  parser.add_argument("--device-backends", nargs="+", default=["mjx"],
                      choices=[n for n in backends.NAMES if backends.get(n).on_device])
  parser.add_argument("--steps", type=int, default=1000)
  parser.add_argument("--repeats", type=int, default=3)
  parser.add_argument("--cpu-batches", type=int, nargs="*", default=[16, 64],
                      help="CPU MuJoCo batch sizes (none given: no CPU rows)")
  parser.add_argument("--scenes", nargs="+", default=["flat", "posts"])
  parser.add_argument("--raw-pool", action="store_true",
                      help="also time mujoco.rollout alone (precomputed controls) per CPU batch")
  parser.add_argument("--no-self-contact-culling", action="store_true",
                      help="keep every self-contact pair (RobotParams.self_contact_culling)")
  parser.add_argument("--out", default=None)
  args = parser.parse_args()
  result = new_result(platform=jax.devices()[0].platform, cpu_count=os.cpu_count(),
                      host=platform.processor() or platform.machine(), dt=ms.SimConfig().dt,
                      steps=args.steps, self_contact_culling=not args.no_self_contact_culling,
                      rows=[])
  import mujoco
  result["mujoco"] = mujoco.__version__
  out = results_path(args.out, "throughput_{device}", result["device"])
  batches = args.batches if args.batches is not None else [2**k for k in range(args.max_batch.bit_length())
                             if 2**k <= args.max_batch]
  sample_every = 100
  n_samples = max(1, args.steps // sample_every)
  steps = n_samples * sample_every
  for scene in args.scenes:
    sim = ms.Simulator(ms.RobotParams(self_contact_culling=result["self_contact_culling"]),
                       terrain=scene)
    impl = mjx.make_data(sim.mjx_model)._impl  # noqa: SLF001 -- MJX's JAX implementation
    result[f"{scene}_contact_slots"] = int(impl.ncon)
    result[f"{scene}_constraint_rows"] = int(impl.nefc)
    for backend in args.device_backends:
      for batch in batches:
        try:
          compile_s, run_s, peak, unstable = time_device(sim, backend, batch, n_samples,
                                                         sample_every, args.repeats)
        except Exception as err:  # noqa: BLE001 -- out of memory ends the ascent, recorded
          add_row(result, {"scene": scene, "backend": backend, "batch": batch,
                           "error": f"{type(err).__name__}: {str(err)[:400]}"}, out)
          print(f"{scene} {backend} batch {batch} failed ({type(err).__name__}); larger "
                "batches skipped", file=sys.stderr)
          break
        row = {"scene": scene, "backend": backend, "batch": batch, "compile_s": compile_s,
               "run_s": run_s, "steps_per_s": batch * steps / run_s,
               "episodes_per_s": batch / run_s, "peak_bytes": peak, "unstable": unstable}
        add_row(result, row, out)
    for batch in args.cpu_batches:
      run_s = time_mujoco(sim, batch, n_samples, sample_every)
      row = {"scene": scene, "backend": "mujoco", "threads": os.cpu_count(), "batch": batch,
             "run_s": run_s, "steps_per_s": batch * steps / run_s, "episodes_per_s": batch / run_s}
      add_row(result, row, out)
      if args.raw_pool:
        raw_s = time_raw_pool(sim, batch, n_samples, sample_every)
        row = {"scene": scene, "backend": "mujoco.rollout alone", "threads": os.cpu_count(),
               "batch": batch, "run_s": raw_s, "steps_per_s": batch * steps / raw_s,
               "episodes_per_s": batch / raw_s, "backend_over_raw_pool": raw_s / run_s}
        add_row(result, row, out)

  print(f"\n{result['device']} ({result['platform']}), jax {result['jax']}, mujoco "
        f"{result['mujoco']}, {result['cpu_count']} CPU cores, dt {result['dt']} s, {steps} steps")
  for scene in args.scenes:
    print(f"{scene}: {result[f'{scene}_contact_slots']} contact slots, "
          f"{result[f'{scene}_constraint_rows']} constraint rows per environment (MJX JAX)")
  print(f"{'scene':6} {'backend':7} {'batch':>6} {'steps/s':>11} {'episodes/s':>11} "
        f"{'compile s':>9} {'peak MiB':>9}")
  for r in result["rows"]:
    if "error" in r:
      print(f"{r['scene']:6} {r['backend']:7} {r['batch']:6d} failed: {r['error'][:60]}")
      continue
    peak = f"{r['peak_bytes'] / 2**20:9.0f}" if r.get("peak_bytes") else f"{'-':>9}"
    comp = f"{r['compile_s']:9.1f}" if "compile_s" in r else f"{'-':>9}"
    print(f"{r['scene']:6} {r['backend']:7} {r['batch']:6d} {r['steps_per_s']:11.0f} "
          f"{r['episodes_per_s']:11.3g} {comp} {peak}")
  def best(scene, backend):
    return max((r.get("steps_per_s", 0) for r in result["rows"]
                if r["scene"] == scene and r["backend"] == backend), default=0)
  for scene in args.scenes:
    for backend in args.device_backends:
      if best(scene, "mujoco") and best(scene, backend):
        ratio = best(scene, backend) / best(scene, "mujoco")
        result[f"{scene}_{backend}_over_mujoco"] = ratio
        print(f"{scene}: best {backend} / best CPU MuJoCo ({result['cpu_count']} threads) = "
              f"{ratio:.2f}")
  out.write_text(json.dumps(result, indent=2))
  print(f"wrote {out}")


if __name__ == "__main__":
  main()
