"""Why the model sidewinds at the reference gait: the design choices one at a time.

Starts from a model like the first probe's (model §3's phi = 45 deg anchors, a
stretchy 5 kN line, a soft stop at 86 deg, the plane-index phase reference)
and applies the library's choices one by one. For each: steady speed
(cycles 2-4, 4 episodes, CPU MuJoCo, dt = 2 ms, reference gait, G = 0), RMS
joint tracking error, share of time a joint sits at its stop, largest cable
tension. Prints a table, writes benchmarks/results/gait_ablation.json.
"""

import json
import math
import pathlib

import jax.numpy as jnp
import numpy as np

import mjx_sidewind as ms
from mjx_sidewind import backends
from mjx_sidewind import gait as gl
from mjx_sidewind import metrics, physics
from mjx_sidewind.rollout import batch_gait, flat_initial_conditions

SPC, CYCLES, EPISODES = 20, 4, 4
ROBOT = ms.RobotParams()
BASE = physics.profile("uncalibrated")
PHI45 = {"anchor_angle_deg": 45.0}  # same radius r = l0: L1 = L2 = 0.0418 / sqrt(2)
LINE_EA = 5e3  # N: the stretchy line of the probe


def line_in_series(values, line_ea=LINE_EA):
  """`values` with the cable stiffness of a line of axial rigidity `line_ea` (N) in series with
  the servo loop: 1 / (1/k_servo + free_length/EA), the line stretching from the spool (module
  centre) to the next module's anchor, free_length = pitch/2 + L2."""
  l2 = physics.with_values(BASE, values).cable_axial_offset
  free_length = ROBOT.pitch / 2 + l2
  k = 1.0 / (1.0 / physics.UNCALIBRATED_CABLE_STIFFNESS + free_length / line_ea)
  return dict(values, cable_stiffness=k)


STEPS = [
    ("probe-like: phi 45, 5 kN line, soft stop 86, plane index",
     line_in_series(dict(PHI45, yaw_limit_deg=86.0, pitch_limit_deg=86.0, stop_timeconst=0.02)),
     "plane_index"),
    ("+ hard stop at 83 deg", line_in_series(PHI45), "plane_index"),
    ("+ inextensible line (servo loop only)", dict(PHI45), "plane_index"),
    ("+ anchors at phi = 48 deg", {}, "plane_index"),
    ("+ body-position phase (library default)", {}, "body_position"),
    ("library default but phi = 45 deg", dict(PHI45), "body_position"),
    ("library default but 5 kN line", line_in_series({}), "body_position"),
]


def measure(physical_values, phase_reference):
  robot = ROBOT
  physical = physics.with_values(BASE, physical_values)
  sim = ms.Simulator(robot, ms.SimConfig(phase_reference=phase_reference), physical=physical)
  ref = ms.reference_gait(physical)
  se = sim.steps_per_cycle(ref) // SPC
  gaits = batch_gait(ref, EPISODES)._replace(
      phase0=jnp.linspace(0, 2 * math.pi, EPISODES, endpoint=False))
  ic = flat_initial_conditions(np.linspace(0, 6, EPISODES))
  traj = backends.run(sim, "mujoco", gaits, ic, CYCLES * SPC, se)
  speed, across = metrics.steady_speed(traj.time, traj.markers, 1 / ref.omega, SPC - 1)
  cmd = np.stack([
      np.stack([np.asarray(gl.commanded_angles(t, ref._replace(phase0=float(gaits.phase0[e])),
                                               robot, phase_reference)) for t in traj.time[e]])
      for e in range(EPISODES)])
  err = traj.joint_angles[:, SPC:] - cmd[:, SPC:]
  limit = np.radians([physical.yaw_limit_deg if p == "yaw" else physical.pitch_limit_deg
                       for p in robot.joint_planes])
  at_stop = np.abs(traj.joint_angles) > limit - 0.02
  return {"speed_bl_per_cycle": (np.asarray(speed) / robot.body_length).tolist(),
          "across_fraction": np.asarray(across).tolist(),
          "rms_tracking_deg": float(np.degrees(np.sqrt(np.mean(err**2)))),
          "worst_joint_rms_deg": float(np.degrees(np.sqrt(np.mean(err**2, axis=(0, 1)))).max()),
          "share_at_stop": float(at_stop.mean()),
          "max_tension_n": float(traj.tensions.max())}


def main():
  rows = []
  print(f"{'configuration':58s} {'BL/cycle':>9} {'rms deg':>8} {'worst':>6} {'at stop':>8} "
        f"{'T max N':>8}")
  for label, kwargs, phase_reference in STEPS:
    r = {"configuration": label, "physical": kwargs, "phase_reference": phase_reference,
         **measure(kwargs, phase_reference)}
    rows.append(r)
    print(f"{label:58s} {np.mean(r['speed_bl_per_cycle']):9.3f} {r['rms_tracking_deg']:8.1f} "
          f"{r['worst_joint_rms_deg']:6.1f} {r['share_at_stop']:8.1%} {r['max_tension_n']:8.0f}",
          flush=True)
  out = pathlib.Path(__file__).parent / "results" / "gait_ablation.json"
  out.write_text(json.dumps({"backend": "mujoco (CPU)", "dt": ms.SimConfig().dt,
                             "episodes": EPISODES, "cycles": CYCLES, "rows": rows}, indent=2))
  print(f"wrote {out}")


if __name__ == "__main__":
  main()
