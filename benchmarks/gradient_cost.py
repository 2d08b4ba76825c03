"""Cost of one tuning gradient against the forward rollout it differentiates.

For the flat-ground speed objective over (A_H, G) and each horizon (physics
steps, dt = 2 ms) on the default JAX device: compile time, run time (median of
`--repeats` after a warm-up) and XLA's memory estimate (temporaries + outputs of
the compiled executable) of the jitted objective alone and of the forward-mode
value-and-gradient `tune.Tuner.value_and_grad` uses. Prints a table and writes
benchmarks/results/gradient_cost_<device>.json.
"""

import argparse
import pathlib
import sys

import jax

from mjx_sidewind import tune

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from throughput import add_row, compile_and_time, new_result, results_path  # noqa: E402


def measure(fn, z, repeats):
  """Compile s, median run s and XLA's temporaries + outputs (bytes) of jit(fn) at z."""
  compiled, compile_s, run_s, _ = compile_and_time(fn, (z,), repeats)
  mem = compiled.memory_analysis()
  bytes_ = (mem.temp_size_in_bytes + mem.output_size_in_bytes) if mem is not None else None
  return {"compile_s": compile_s, "run_s": run_s, "bytes": bytes_}


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--horizons", type=int, nargs="+", default=[250, 1000],
                      help="physics steps per rollout")
  parser.add_argument("--n-ic", type=int, default=64, help="initial conditions per evaluation")
  parser.add_argument("--repeats", type=int, default=3)
  parser.add_argument("--out", default=None)
  args = parser.parse_args()
  result = new_result(n_ic=args.n_ic, objective="flat_speed", params=["amp_h", "G"], dt=0.002,
                      rows=[])
  out = results_path(args.out, "gradient_cost_{device}", result["device"])
  for steps in args.horizons:
    sample_every = 50 if steps % 50 == 0 else steps
    cfg = tune.TuneConfig(objective="flat_speed", n_ic=args.n_ic, settle_cycles=0.0,
                          horizon_cycles=steps * 0.002 * 0.0660, sample_every=sample_every)
    tuner = tune.Tuner(cfg)
    z = tune.to_unconstrained({"amp_h": float(tuner.start.amp_h), "G": 0.5}, cfg.params)
    names = cfg.params
    with jax.default_matmul_precision(tuner.sim.sim.matmul_precision):
      forward = measure(lambda z: tuner.objective_of_params(tune.to_params(z, names)), z,
                        args.repeats)
      grad = measure(tuner.value_and_grad, z, args.repeats)
    row = {"steps": tuner.n_samples * cfg.sample_every, "forward": forward, "gradient": grad,
           "time_ratio": grad["run_s"] / forward["run_s"],
           "memory_ratio": (grad["bytes"] / forward["bytes"]
                            if forward["bytes"] and grad["bytes"] else None)}
    add_row(result, row, out)
  print(f"\n{result['device']}, flat_speed over (A_H, G), {args.n_ic} initial conditions, "
        f"forward-mode gradient")
  print(f"{'steps':>6} {'fwd s':>8} {'grad s':>8} {'ratio':>6} {'fwd MiB':>8} {'grad MiB':>8} "
        f"{'fwd cmp s':>9} {'grad cmp s':>10}")
  for r in result["rows"]:
    f, g = r["forward"], r["gradient"]
    mib = lambda b: f"{b / 2**20:8.1f}" if b else f"{'-':>8}"  # noqa: E731
    print(f"{r['steps']:6d} {f['run_s']:8.3f} {g['run_s']:8.3f} {r['time_ratio']:6.2f} "
          f"{mib(f['bytes'])} {mib(g['bytes'])} {f['compile_s']:9.1f} {g['compile_s']:10.1f}")
  print(f"wrote {out}")


if __name__ == "__main__":
  main()
