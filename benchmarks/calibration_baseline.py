"""The calibration targets at a named profile, with the calibration's protocol.

Evaluates a profile (`physics.PROFILES`) exactly as `mjx-sidewind calibrate` evaluates a
design point (its conditions x N initial conditions, 3 cycles, CPU MuJoCo by default; the
values outside the unknowns' ranges as they are) and writes its model values and
residuals: the columns of docs/calibration.md's source-vs-model table. It also prints the
spread of each targeted metric over the initial conditions and the fewest initial
conditions whose standard error stays under half the target's assumed error.

  python benchmarks/calibration_baseline.py --profile calibrated_v1 --n-ic 16 --out results/calibration_calibrated_v1_profile_eval.json
  python benchmarks/calibration_baseline.py --set cable_stiffness=228500 --n-ic 2 --out x.json
"""

import argparse
import math
import pathlib

from mjx_sidewind import calibrate as cal
from mjx_sidewind import physics
from mjx_sidewind.files import to_json


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--profile", default="uncalibrated", choices=tuple(physics.PROFILES))
  parser.add_argument("--n-ic", type=int, default=16)
  parser.add_argument("--backend", default="mujoco")
  parser.add_argument("--set", dest="set_values", action="append", default=[],
                      metavar="NAME=VALUE", help="a physical value replacing the profile's")
  parser.add_argument("--out", required=True)
  args = parser.parse_args()
  overrides = physics.parse_assignments(args.set_values)
  values = physics.with_values(physics.profile(args.profile), overrides)
  problem = cal.Calibration(cal.CalibrationConfig(n_ic=args.n_ic, backend=args.backend))
  summary = problem.run_sets([values])
  r, m = cal.residuals(summary)[0], cal.model_values(summary)[0]
  out = {"profile": args.profile, "overrides": overrides, "values": physics.as_dict(values),
         "n_ic": args.n_ic, "backend": args.backend,
         "objective": float(r @ r),
         "targets": [{"name": t.name, "source": t.source, "model": float(m[j]),
                      "residual": float(r[j])} for j, t in enumerate(cal.TARGETS)],
         "conditions": {k: v[0].tolist() for k, v in summary.items()}}
  pathlib.Path(args.out).write_text(to_json(out))
  for t in out["targets"]:
    print(f"{t['name']:34s} source {t['source']:.3f} model {t['model']:.3f} "
          f"residual {t['residual']:.2f}")
  print("spread over initial conditions (sd), and the ICs for a standard error under half "
        "the assumed error:")
  for i, c in enumerate(cal.CONDITIONS):
    speed, wave = summary["speed_sd"][0, i], summary["wavelength_sd"][0, i]
    cot = summary["cot_sd"][0, i] / summary["cot"][0, i]
    need = [(sd / (sigma / 2)) ** 2 for sd, sigma in ((speed, cal.SPEED_SIGMA),
                                                      (wave, cal.WAVELENGTH_SIGMA),
                                                      (cot, cal.COT_RATIO_SIGMA))]
    print(f"  {c.name:14s} speed {speed:.3f} m/cycle, wavelength {wave:.3f} m, c_mt "
          f"{cot:.1%}: {max(1, math.ceil(max(need)))} ICs")


if __name__ == "__main__":
  main()
