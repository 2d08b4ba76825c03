"""The calibration targets at the uncalibrated profile, with the calibration's protocol.

Evaluates `physics.UNCALIBRATED` exactly as `mjx-sidewind calibrate` evaluates a design
point (7 conditions x N initial conditions, 3 cycles, CPU MuJoCo by default) and writes
its model values and residuals: the "before" column of README's source-vs-model table.

  python benchmarks/calibration_baseline.py --n-ic 16 --out results/calibration_uncalibrated_profile_eval.json
"""

import argparse
import pathlib

import numpy as np

from mjx_sidewind import calibrate as cal
from mjx_sidewind import physics


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--n-ic", type=int, default=16)
  parser.add_argument("--backend", default="mujoco")
  parser.add_argument("--out", required=True)
  args = parser.parse_args()
  problem = cal.Calibration(cal.CalibrationConfig(n_ic=args.n_ic, backend=args.backend))
  u = physics.UNCALIBRATED
  unit = np.array([(getattr(u, k.name) - k.low) / (k.high - k.low) for k in cal.UNKNOWNS])
  summary = problem.run(unit[None])
  r, m = cal.residuals(summary)[0], cal.model_values(summary)[0]
  out = {"profile": "uncalibrated", "n_ic": args.n_ic, "backend": args.backend,
         "objective": float(r @ r),
         "targets": [{"name": t.name, "source": t.source, "model": float(m[j]),
                      "residual": float(r[j])} for j, t in enumerate(cal.TARGETS)],
         "conditions": {k: v[0].tolist() for k, v in summary.items()}}
  pathlib.Path(args.out).write_text(cal.to_json(out))
  for t in out["targets"]:
    print(f"{t['name']:34s} source {t['source']:.3f} model {t['model']:.3f} "
          f"residual {t['residual']:.2f}")


if __name__ == "__main__":
  main()
