"""Markdown tables from benchmarks/results/*.json, for docs/performance.md ("Measured on this
machine").

Usage: python benchmarks/report.py > /tmp/tables.md (docs/performance.md embeds the output
between the `<!-- results -->` markers; `--write` replaces them in place).
"""

import json
import pathlib
import sys

import numpy as np

import cable_formulations

ROOT = pathlib.Path(__file__).resolve().parent
RESULTS = ROOT / "results"


def load(name):
  path = RESULTS / name
  return json.loads(path.read_text()) if path.exists() else None


def table(header, rows):
  out = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
  out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
  return out


def ablation(lines):
  abl = load("gait_ablation.json")
  if not abl:
    return
  lines.append(f"**Sidewinding at the reference gait, G = 0** (`gait_ablation.py`: CPU MuJoCo, "
               f"{abl['episodes']} episodes of {abl['cycles']} cycles, speed from the end of "
               "cycle 1):\n")
  lines += table(["configuration", "speed, BL/cycle", "RMS joint error, deg", "worst joint, deg",
                  "time at stop", "max tension, N"],
                 [[r["configuration"], f"{sum(r['speed_bl_per_cycle']) / len(r['speed_bl_per_cycle']):.3f}",
                   f"{r['rms_tracking_deg']:.1f}", f"{r['worst_joint_rms_deg']:.1f}",
                   f"{r['share_at_stop']:.1%}", f"{r['max_tension_n']:.0f}"] for r in abl["rows"]])
  lines.append("")


def core(lines):
  c = load("core_cpu.json")
  if not c:
    return
  rs = c["reference_speed"]
  fmt = lambda xs: ", ".join(f"{x:.3f}" for x in xs)  # noqa: E731
  lines.append(f"**Both backends, same two episodes** (`core_cpu.py`, 3 cycles): CPU MuJoCo "
               f"{fmt(rs['mujoco']['speed_bl_per_cycle'])}, MJX "
               f"{fmt(rs['mjx']['speed_bl_per_cycle'])} body lengths per cycle; "
               f"{fmt(rs['mujoco']['across_fraction'] + rs['mjx']['across_fraction'])} of the "
               "displacement across the mean body axis.\n")
  lines.append("**Compile time on this CPU** (`core_cpu.py`, fresh process each, "
               "`lower().compile()`; batched rollout of 8 environments):\n")
  lines += table(["XLA flags", "jit(mjx.step), s", "batched rollout, s"],
                 [["`--xla_cpu_use_fusion_emitters=false` (set by the package on jax 0.10)",
                   f"{c['compile_with_flag']['jit_mjx_step_s']:.1f}",
                   f"{c['compile_with_flag']['batch_rollout_s']:.1f}"],
                  ["none", f"{c['compile_without_flag']['jit_mjx_step_s']:.1f}",
                   f"{c['compile_without_flag']['batch_rollout_s']:.1f}"]])
  lines.append("")
  steps = c["throughput"][0]["steps"] // c["throughput"][0]["batch"]
  lines.append(f"**Throughput on this CPU** (flat ground, {steps} steps per episode, after "
               "warm-up; measured while other jobs shared the two cores, so compare the "
               "ratio, which comes from one run):\n")
  lines += table(["batch", "MJX (jax CPU), steps/s", f"CPU MuJoCo, {c['cpu_count']} threads, steps/s",
                  "MJX / MuJoCo"],
                 [[r["batch"], f"{r['mjx_steps_per_s']:.0f}", f"{r['mujoco_steps_per_s']:.0f}",
                   f"{r['mjx_over_mujoco']:.3f}"] for r in c["throughput"]])
  lines.append("")


def gpu(lines):
  for path in sorted(RESULTS.glob("throughput_*.json")):
    t = json.loads(path.read_text())
    if t.get("platform") != "gpu":
      continue
    lines.append(f"**Throughput on {t['device']}** (`{path.name}`; jax {t['jax']}, "
                 f"{t['steps']} steps per episode, dt {t['dt']} s; CPU MuJoCo on the same "
                 f"machine's {t['cpu_count']} cores){': ' + t['note'] if t.get('note') else ''}\n")
    lines += table(["scene", "backend", "batch", "steps/s", "episodes/s", "compile, s",
                    "peak device memory, MiB"],
                   [[r["scene"], r["backend"] + (f" ({r['threads']} threads)" if "threads" in r
                                                 else ""), r["batch"], f"{r['steps_per_s']:.0f}",
                     f"{r['episodes_per_s']:.1f}",
                     f"{r['compile_s']:.0f}" if "compile_s" in r else "-",
                     f"{r['peak_bytes'] / 2**20:.0f}" if r.get("peak_bytes") else "-"]
                    for r in t["rows"]])
    lines.append("")


FORMULATIONS = ("cable_formulation_servo_spool.json", "cable_formulation_spring.json",
                "cable_formulation_spring_be.json", "cable_formulation_spring_capped.json")


def formulations(lines):
  paths = [RESULTS / name for name in FORMULATIONS if (RESULTS / name).exists()]
  if not paths:
    return
  revisions = ", ".join(sorted({json.loads(p.read_text()).get("revision", "unrecorded") for p in paths}))
  lines.append("**The cable's formulation and the time step** (`cable_formulations.py`, CPU "
               "MuJoCo on a 2-core CPU, default profile, implicitfast, Newton at the package's "
               f"default iterations; revisions {revisions}; each formulation against its own "
               "dt 0.25 ms run; flat: the reference gait at G 0, 1, 1.5, 2 episodes of 2 "
               "cycles; post row: 16 episodes at each of G 0 and 1, spacing 0.7 m, 10 cycles; "
               "unstable = MuJoCo reset the state or a speed over 5 m/s):\n")
  lines += cable_formulations.table(paths)
  lines.append("")


def gradient_horizon_table(run) -> list[str]:
  """A `gradient_horizon.py` result as a markdown table, one row per point, parameter and
  horizon."""
  steps = run.get("steps") or list(run["rows"][0]["central_differences"])
  out = [f"{run['label']}: d speed / d parameter from a settled state (float64, dt 2 ms, "
         f"confirmed = two consecutive steps within {run['rtol']:g} relative)", ""]
  out += table(["point (A_H, G)", "parameter", "horizon, steps", "forward mode",
                "central differences (steps " + ", ".join(f"{float(h):g}" for h in steps) + ")",
                "confirmed", "max tangent, m per unit"],
               [[f"{r['point'][0]:g}, {r['point'][1]:g}", r["parameter"], r["horizon_steps"],
                 f"{r['forward_mode']:.6g}",
                 ", ".join(f"{v:.4g}" for v in r["central_differences"].values()),
                 "yes" if r["confirmed"] else "no", f"{r['tangent_max_m_per_unit']:.3g}"]
                for r in run["rows"]])
  return out


def gradients(lines):
  for name in ("gradient_horizon_servo_spool.json", "gradient_horizon_spring.json"):
    run = load(name)
    if run:
      lines.append(f"**Gradients by horizon** (`gradient_horizon.py`, `{name}`, MJX on a "
                   "2-core CPU):\n")
      lines += gradient_horizon_table(run)
      lines.append("")


def main():
  lines = []
  for section in (ablation, core, gpu, formulations, gradients):
    section(lines)
  text = "\n".join(lines)
  if "--write" in sys.argv:
    doc = ROOT.parent / "docs" / "performance.md"
    s = doc.read_text()
    start, end = "<!-- results -->", "<!-- /results -->"
    i, j = s.index(start) + len(start), s.index(end)
    doc.write_text(s[:i] + "\n" + text + "\n" + s[j:])
  else:
    print(text)


if __name__ == "__main__":
  main()
