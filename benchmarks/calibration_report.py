"""A calibration result as docs/calibration.md's tables: targets, unknowns, trade-offs.

  python benchmarks/calibration_report.py results/calibration_cpu_64x2.json \
      --against results/calibration_calibrated_v1_profile_eval.json

Prints, in markdown: every target, source vs the identified model (and, with --against,
the model of another profile evaluated by `calibration_baseline.py` under the same
objective), with residuals; every unknown's range, value, plausible interval and
linearized standard error, whether it is pinned down and where it sits in its range; the
pairs of unknowns whose linearized correlation exceeds 0.7 in magnitude.
"""

import argparse
import json
import pathlib

import numpy as np


def _fmt(x: float) -> str:
  return "-" if x is None or not np.isfinite(x) else f"{x:.4g}"


def targets_table(result: dict, against: dict | None) -> list[str]:
  head = "| target | source | model | residual |"
  rule = "| --- | --- | --- | --- |"
  if against:
    head = f"| target | source | {against['profile']} | residual | identified | residual |"
    rule = "| --- | --- | --- | --- | --- | --- |"
  lines = [head, rule]
  other = {t["name"]: t for t in against["targets"]} if against else {}
  for t in result["targets"]:
    cells = [t["name"], _fmt(t["source"])]
    if against:
      o = other[t["name"]]
      cells += [_fmt(o["model"]), f"{o['residual']:.2f}"]
    cells += [_fmt(t["model"]), f"{t['residual']:.2f}"]
    lines.append("| " + " | ".join(cells) + " |")
  unstable = sum(c["unstable_fraction"] for c in result["conditions"])
  misfit = "| misfit (sum of squared residuals) | | "
  if against:
    misfit += f"{against['objective']:.1f} | | "
  lines.append(misfit + f"{result['objective']:.1f} | |")
  lines.append("| unstable fraction, summed over conditions | 0 | "
               + (f"{np.sum(against['conditions']['unstable']):.3f} | | " if against else "")
               + f"{unstable:.3f} | |")
  return lines


def unknowns_table(result: dict) -> list[str]:
  lines = ["| unknown | range | identified | plausible interval | linearized s.e. | pinned down |"
           " place in range |", "| --- | --- | --- | --- | --- | --- | --- |"]
  for u in result["unknowns"]:
    lo, hi = u["range"]
    place = (u["value"] - lo) / (hi - lo)
    where = "at its lower bound" if place < 0.02 else "at its upper bound" if place > 0.98 \
        else f"{place:.0%}"
    p_lo, p_hi = u["plausible_interval"]
    lines.append(f"| {u['name']} | {_fmt(lo)} - {_fmt(hi)} | {_fmt(u['value'])} | "
                 f"{_fmt(p_lo)} - {_fmt(p_hi)} | {_fmt(u['linearized_stderr'])} | "
                 f"{'yes' if u['pinned_down'] else 'no'} | {where} |")
  return lines


def tradeoffs(result: dict, threshold: float = 0.7) -> list[str]:
  names = result["correlation"]["unknowns"]
  corr = np.array(result["correlation"]["matrix"], dtype=float)
  pairs = [(abs(corr[i, j]), names[i], names[j], corr[i, j]) for i in range(len(names))
           for j in range(i + 1, len(names)) if np.isfinite(corr[i, j])
           and abs(corr[i, j]) > threshold]
  if not pairs:
    return [f"No pair of unknowns correlates beyond {threshold} in magnitude."]
  return [f"- {a} and {b}: {c:+.2f}" for _, a, b, c in sorted(pairs, reverse=True)]


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("result", help="a calibrate --out JSON")
  parser.add_argument("--against", default=None,
                      help="a calibration_baseline.py JSON of another profile")
  args = parser.parse_args()
  result = json.loads(pathlib.Path(args.result).read_text())
  against = json.loads(pathlib.Path(args.against).read_text()) if args.against else None
  cfg = result["config"]
  print(f"{result['device']}, {result['backend']}, dt {result['dt_s'] * 1e3:g} ms, "
        f"{cfg['n_design']} design points x {len(result['conditions'])} conditions x "
        f"{cfg['n_ic']} ICs, {cfg['n_cycles']} cycles at {result['omega_hz']:.4f} Hz, "
        f"{result['refinement']['iterations']} refinement iterations: "
        f"{result['n_evaluations']} parameter sets, {result['n_episodes']} episodes "
        f"({result['n_unstable_episodes']} unstable), {result['wall_s'] / 60:.0f} min\n")
  print("\n".join(targets_table(result, against)), end="\n\n")
  print("\n".join(unknowns_table(result)), end="\n\n")
  print("\n".join(tradeoffs(result)))


if __name__ == "__main__":
  main()
