"""What G means, held still: joint deflections under a lateral force at G = 0, 0.5 and 1.

The body of a profile (default: the default profile) in the reference gait's template pose
at one phase, a lateral force of +-F at a mid-body module, the head held (mjx_sidewind.
statics): every joint's deflection at rest, beside the servo loop's prediction
(`statics.servo_deflection`: the stretched cable's kp a^2 and the skin; NaN where the
cables alone do not hold the joint). Prints a table, writes benchmarks/results/
static_stiffness.json and the figure docs/figures/static_stiffness.png (or --out, --figure).

  python benchmarks/static_stiffness.py --force 2 --module 6
"""

import argparse
import json
import pathlib

import numpy as np
from matplotlib.figure import Figure

from mjx_sidewind import physics, statics
from mjx_sidewind.params import RobotParams, SimConfig

ROOT = pathlib.Path(__file__).resolve().parent.parent
G_VALUES = (0.0, 0.5, 1.0)


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--profile", default=physics.DEFAULT_PROFILE,
                      choices=tuple(physics.PROFILES))
  parser.add_argument("--force", type=float, default=2.0, help="N")
  parser.add_argument("--module", type=int, default=6)
  parser.add_argument("--phase", type=float, default=0.0, help="rad")
  parser.add_argument("--out", default=str(ROOT / "benchmarks/results/static_stiffness.json"))
  parser.add_argument("--figure", default=str(ROOT / "docs/figures/static_stiffness.png"))
  args = parser.parse_args()
  p = physics.profile(args.profile)
  planes = RobotParams().joint_planes
  rows = []
  for G in G_VALUES:
    for sign in (1, -1):
      case = statics.hold(G, sign * args.force, args.module, args.phase, physical=p)
      servo = statics.servo_deflection(case, p)
      rows.append({"G": G, "force_N": sign * args.force,
                   "commanded_deg": np.degrees(case.commanded).round(3).tolist(),
                   "held_deg": np.degrees(case.held).round(3).tolist(),
                   "deflection_deg": np.degrees(case.deflection).round(4).tolist(),
                   "servo_prediction_deg": [None if not np.isfinite(x) else round(x, 4)
                                            for x in np.degrees(servo)],
                   "torque_Nm": case.torque.round(5).tolist(),
                   "residual_speed_rad_s": case.residual_speed})
  print(f"profile {args.profile}: cable stiffness {float(p.cable_stiffness) / 1e3:.1f} kN/m, "
        f"tension limit {float(p.max_tension):.1f} N, anchors r = "
        f"{float(p.anchor_radius) * 1e3:.1f} mm, phi = {float(p.anchor_angle_deg):.2f} deg; "
        f"force {args.force:g} N at module {args.module}, phase {args.phase:g} rad")
  print("joint  plane  held deg " + " ".join(f"G={r['G']:g},F={r['force_N']:+g}".rjust(15)
                                             for r in rows))
  for j in range(len(planes)):
    cells = []
    for r in rows:
      pred = r["servo_prediction_deg"][j]
      cells.append(f"{r['deflection_deg'][j]:7.3f}/{'   -   ' if pred is None else f'{pred:7.3f}'}")
    print(f"{j + 1:5d}  {planes[j]:5s}  {rows[0]['held_deg'][j]:8.2f} " + " ".join(cells))
  print("(deflection at rest / servo prediction, deg)")
  out = pathlib.Path(args.out)
  out.write_text(json.dumps({"profile": args.profile, "values": physics.as_dict(p),
                             "force_N": args.force, "module": args.module,
                             "phase_rad": args.phase, "dt_s": SimConfig().dt,
                             "device": "CPU MuJoCo", "rows": rows}, indent=1))
  fig = Figure(figsize=(11, 3.6), layout="constrained")
  joints = np.arange(1, len(planes) + 1)
  for k, G in enumerate(G_VALUES):
    ax = fig.add_subplot(1, len(G_VALUES), k + 1)
    for r, colour in zip([r for r in rows if r["G"] == G], ("C0", "C3")):
      bend = np.sign(r["held_deg"])
      ax.bar(joints + (0.2 if r["force_N"] > 0 else -0.2), np.array(r["deflection_deg"]) * bend,
             width=0.4, color=colour, label=f"F = {r['force_N']:+g} N")
      pred = np.array([np.nan if x is None else x for x in r["servo_prediction_deg"]]) * bend
      ax.plot(joints + (0.2 if r["force_N"] > 0 else -0.2), pred, "k_", ms=9)
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set(xlabel="joint (head to tail)", xticks=joints,
           title=f"G = {G:g}", ylabel="deflection toward a larger bend, deg" if k == 0 else "")
    ax.legend(loc="upper right", fontsize=8)
  fig.suptitle(f"lateral force at module {args.module}, head held ({args.profile} profile); "
               "black: servo loop's prediction", fontsize=10)
  pathlib.Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(args.figure, dpi=120)


if __name__ == "__main__":
  main()
