"""Why the real body is straighter than its template: candidate mechanisms vs the source.

The source's body wavelengths at G = 0 are 0.79 / 0.91 / 1.04 m at (A_H, xi_H) = (82.5 deg,
1.1), (75 deg, 1.0), (67.5 deg, 0.9); the template's own shape is far shorter. For each
candidate mechanism this prints the wavelength it gives at the three gaits, by both
definitions the model reports (metrics.wavelength_per_wave: projected length per commanded
wave; metrics.wavelength: per fitted wave), side by side with the source, and a chi^2 over
the three (assumed error 0.05 m each, as calibrate.TARGETS):

  kinematic  the template's joint angles transformed by the mechanism (clipped, scaled, or
             lagging by a constant angle), the body built from them (gait.body_points),
             averaged over 16 phases of a cycle;
  dynamic    (--dynamic) flat-ground episodes on CPU MuJoCo with the mechanism as a physical
             value (reference profile: the uncalibrated one with a hard stop), 3 cycles, the
             steady window as the experiments measure it, --n-ic starting phases.

Writes benchmarks/results/body_shape.json (or --out); docs/body_shape.md gives the table
and what it shows.
"""

import argparse
import json
import math
import pathlib
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_sidewind import experiments as ex
from mjx_sidewind import gait as gait_lib
from mjx_sidewind import metrics, physics
from mjx_sidewind.params import (HORIZONTAL, REEL_SPEED_MARGIN, GaitParams, RobotParams,
                                 SimConfig, gait_from_values)
from mjx_sidewind.rollout import Simulator, flat_initial_conditions
from mjx_sidewind.types import ExperimentConfig

SOURCE = ((82.5, 1.1, 0.79), (75.0, 1.0, 0.91), (67.5, 0.9, 1.04))  # A_H deg, xi_H, m
SIGMA = 0.05  # m, as calibrate.WAVELENGTH_SIGMA
ROBOT, SIM = RobotParams(), SimConfig()
PHASES = 16


def shape_wavelengths(transform, amp_deg: float, xi: float) -> tuple[float, float]:
  """(per commanded wave, per fitted wave) of the template at (amp_deg, xi) whose horizontal
  joint angles pass through `transform(alpha, amplitude)` (rad), m, over PHASES phases."""
  g = gait_from_values({"amp_h_deg": amp_deg, "xi_h": xi}, 1.0)
  yaw = np.array([p == HORIZONTAL for p in ROBOT.joint_planes])
  markers = []
  for t in np.arange(PHASES) / PHASES:
    alpha = np.asarray(gait_lib.commanded_angles(t, g, ROBOT, SIM.phase_reference))
    alpha = np.where(yaw, transform(alpha, math.radians(amp_deg)), alpha)
    markers.append(np.asarray(gait_lib.body_points(jnp.asarray(alpha), ROBOT)[0]))
  markers = jnp.asarray(np.array(markers))
  window = jnp.ones(PHASES, bool)
  return (float(metrics.wavelength_per_wave(markers, window, xi)),
          float(metrics.wavelength(markers, window)))


def rim_angle(alpha: np.ndarray, lateral: float, law=(0.0296, 0.0296)) -> tuple:
  """Joint angles (rad) and the cables' largest stretch (m) where the law computes lengths
  for anchors `law` (L1, L2) but the line bears at lateral offset `lateral` (m): each
  joint settles where its two cables' squared stretches are least (equal stiffness)."""
  def lengths(b, l1, l2):
    r, phi = math.hypot(l1, l2), math.atan2(l1, l2)
    return 2 * r * np.cos(phi - b / 2), 2 * r * np.cos(phi + b / 2)
  betas = np.radians(np.linspace(-90, 90, 3601))
  out, stretch = [], 0.0
  for a in np.atleast_1d(alpha):
    cl, cr = lengths(a, *law)
    hl, hr = lengths(betas, lateral, law[1])
    energy = np.maximum(hl - cl, 0) ** 2 + np.maximum(hr - cr, 0) ** 2
    i = int(np.argmin(energy))
    out.append(betas[i])
    stretch = max(stretch, float(max(hl[i] - cl, hr[i] - cr)))
  return np.array(out), stretch


def row(name: str, kind: str, parameter: str, per_wave, fitted, note: str = "") -> dict:
  src = np.array([s[2] for s in SOURCE])
  chi2 = lambda v: float(np.sum(((np.array(v) - src) / SIGMA) ** 2))  # noqa: E731
  return {"mechanism": name, "kind": kind, "parameter": parameter,
          "per_wave_m": [round(float(v), 4) for v in per_wave],
          "fitted_m": [round(float(v), 4) for v in fitted],
          "chi2_per_wave": round(chi2(per_wave), 2), "chi2_fitted": round(chi2(fitted), 2),
          "note": note}


def kinematic_rows() -> list[dict]:
  """Every rigid or kinematic candidate, over a range of its parameter."""
  rows = []

  def add(name, parameter, transform, note=""):
    values = [shape_wavelengths(transform, a, xi) for a, xi, _ in SOURCE]
    rows.append(row(name, "kinematic", parameter, [v[0] for v in values],
                    [v[1] for v in values], note))

  add("template (none)", "", lambda a, amp: a)
  for limit in (35, 40, 45, 50):
    add("bend limit (end faces)", f"{limit} deg", lambda a, amp, c=limit: np.clip(
        a, -math.radians(c), math.radians(c)))
  for scale in (0.65, 0.7, 0.75):
    add("uniform amplitude scale", f"x{scale}", lambda a, amp, s=scale: s * a,
        "what a linear tracking loss or a law/hardware moment-arm ratio would give")
  for lateral in (0.0325, 0.035):
    stretch = max(rim_angle(np.radians([a]), lateral)[1] for a, _, _ in SOURCE)
    add("line's path over the case rim", f"bearing at {lateral * 1e3:.1f} mm",
        lambda a, amp, l=lateral: rim_angle(a, l)[0],
        f"law at L1 = 29.6 mm; the two cables pull against each other by up to "
        f"{stretch * 1e3:.1f} mm ({stretch * physics.UNCALIBRATED_CABLE_STIFFNESS:.0f} N at "
        "228.5 kN/m, past the 295 N stall)")
  for scale in (1.04, 1.08):
    add("spool radius growth", f"x{scale}", lambda a, amp, s=scale: s * a,
        "the line reels on at 4.75 mm + its own radius and layers: more line per servo turn "
        "than commanded, so larger angles")
  for lag in (2, 22, 31):
    # A joint that lags its command by a constant angle (free play under the ground's
    # friction) swings amp - lag: the template's wave at that amplitude.
    add("amplitude less a constant angle", f"{lag} deg",
        lambda a, amp, d=lag: a * max(amp - math.radians(d), 0.0) / amp,
        "free play's signature; 2 deg: line stretch at the gait's peak tension (<= 70 N over "
        ">= 50 kN/m on a 41 mm arm)")
  return rows


def dynamic_rows(n_ic: int) -> list[dict]:
  """Flat-ground episodes on CPU MuJoCo for the candidates that need the dynamics."""
  base = physics.UNCALIBRATED._replace(stop_timeconst=0.006)
  variants = {
      ("template (none)", "datasheet cables, 83 deg stop", 1.0): base,
      ("bend limit (end faces)", "45 deg, hard", 1.0): base._replace(yaw_limit_deg=45.0,
                                                                       pitch_limit_deg=45.0),
      ("bend limit (end faces)", "60 deg, hard", 1.0): base._replace(yaw_limit_deg=60.0,
                                                                       pitch_limit_deg=60.0),
      ("skin bending stiffness", "0.3 N m/rad", 1.0): base._replace(joint_stiffness=0.3),
      ("servo tracking", "2x trackable frequency", 2.0): base,
      ("servo tracking", "3x trackable frequency", 3.0): base,
      ("free play (cable slack)", "10 mm", 1.0): base._replace(cable_slack=0.010),
      ("free play (cable slack)", "15 mm", 1.0): base._replace(cable_slack=0.015),
  }
  sim = Simulator(ROBOT, SIM, "flat", base)
  exp = ex.Experiment(sim, ExperimentConfig(terrain="flat", n_cycles=3))
  conditions = [(a, xi, 0.0) for a, xi, _ in SOURCE] + [(75.0, 1.0, 1.5)]
  omega0 = min(gait_lib.trackable_frequency(base, gait_from_values(
      {"amp_h_deg": a, "xi_h": xi}, 1.0), REEL_SPEED_MARGIN) for a, xi, _ in SOURCE)
  phase0 = (np.arange(n_ic) + 0.5) * 2 * math.pi / n_ic
  rows = []
  for factor in sorted({k[2] for k in variants}):
    chosen = {k: v for k, v in variants.items() if k[2] == factor}
    omega = omega0 * factor
    gaits, phys = [], []
    for p in chosen.values():
      for a, xi, G in conditions:
        for ph in phase0:
          gaits.append(gait_from_values({"amp_h_deg": a, "xi_h": xi, "G": G}, omega, ph))
          phys.append(p)
    batch = GaitParams(*(np.array([float(getattr(g, f)) for g in gaits])
                         for f in GaitParams._fields))
    ic = flat_initial_conditions(np.zeros(len(gaits)))
    start = time.perf_counter()
    m = exp.run(batch, ic, "mujoco", exp.horizon(batch._replace(
        omega=np.float64(omega))), physics.stack(phys))
    print(f"  {len(gaits)} episodes at {factor:g}x trackable: {time.perf_counter() - start:.0f} "
          "s", flush=True)
    per = len(conditions) * n_ic
    for i, (name, parameter, _) in enumerate(chosen):
      sl = slice(i * per, (i + 1) * per)
      mean = lambda x: np.nanmean(x[sl].reshape(len(conditions), n_ic), axis=1)  # noqa: E731
      wave, fit, speed = mean(m.wavelength_per_wave_m), mean(m.wavelength_m), mean(
          m.speed_m_per_cycle)
      r = row(name, "dynamic", parameter, wave[:3], fit[:3],
              f"speed G = 0 {speed[1]:.3f}, G = 1.5 {speed[3]:.3f} m/cycle (source 0.476, "
              f"0.351); {int(m.unstable[sl].sum())} unstable")
      rows.append(r)
  return rows


def print_table(rows: list[dict]) -> None:
  print("| mechanism | kind | parameter | per commanded wave, m | per fitted wave, m | chi2 "
        "(per wave / fitted) | note |")
  print("|---|---|---|---|---|---|---|")
  src = " / ".join(f"{s[2]:.2f}" for s in SOURCE)
  print(f"| source | | | {src} | {src} | | |")
  for r in rows:
    print(f"| {r['mechanism']} | {r['kind']} | {r['parameter']} | "
          f"{' / '.join(f'{v:.2f}' for v in r['per_wave_m'])} | "
          f"{' / '.join(f'{v:.2f}' for v in r['fitted_m'])} | {r['chi2_per_wave']:.1f} / "
          f"{r['chi2_fitted']:.1f} | {r['note']} |")


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--dynamic", action="store_true", help="also the CPU MuJoCo episodes")
  parser.add_argument("--n-ic", type=int, default=2, help="starting phases per condition")
  parser.add_argument("--out", default=None)
  args = parser.parse_args()
  rows = kinematic_rows()
  if args.dynamic:
    rows += dynamic_rows(args.n_ic)
  print_table(rows)
  out = pathlib.Path(args.out) if args.out else (pathlib.Path(__file__).parent / "results"
                                                 / "body_shape.json")
  out.write_text(json.dumps({"source": SOURCE, "sigma_m": SIGMA, "phase_reference":
                             SIM.phase_reference, "dt_s": SIM.dt, "n_ic": args.n_ic,
                             "device": "CPU MuJoCo" if args.dynamic else "kinematic only",
                             "jax": jax.__version__, "rows": rows}, indent=1))


if __name__ == "__main__":
  main()
