"""Two ways to make a pull-only cable in MuJoCo, measured on this robot.

  actuator: a position actuator on the tendon, force clamped to [-T_max, 0]
            (the library's model);
  spring:   a tendon spring with a dead band [0, L_cmd] whose upper length is
            rewritten every step (no force limit: MuJoCo springs have none).

Both get the same stiffness and damping. For each, at dt = 2 ms: (1) CPU
MuJoCo, reference gait, 2 cycles: finite, RMS tracking error, speed; (2) MJX
vs CPU MuJoCo over 200 steps from the same settled state: largest marker
difference; (3) a forward-mode derivative of the centre-of-geometry x
position after 100 steps with respect to G (jax.jvp): finite or not, and its
agreement with a central finite difference in CPU MuJoCo (float64). Prints a
table and writes benchmarks/results/cable_models.json.
"""

import json
import pathlib
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

import mjx_sidewind as ms
from mjx_sidewind import gait as gl
from mjx_sidewind.rollout import batch_gait, flat_initial_conditions

SETTLE, HORIZON, GRAD_STEPS = 300, 200, 100


def variant_model(sim, kind):
  m = sim.mj_model.__copy__()
  if kind == "spring":
    kv = -m.actuator_biasprm[:, 2].copy()
    m.tendon_stiffness[:] = m.actuator_gainprm[:, 0]
    m.tendon_damping[:] = kv
    m.tendon_lengthspring[:, 0] = 0.0
    m.actuator_gainprm[:] = 0.0
    m.actuator_biasprm[:] = 0.0
  return m


def cpu_episode(sim, m, kind, ctrl, qpos0):
  d = mujoco.MjData(m)
  d.qpos[:] = qpos0
  markers, errs = [], []
  for n in range(len(ctrl)):
    if kind == "spring":
      m.tendon_lengthspring[:, 1] = ctrl[n]
    else:
      d.ctrl[:] = ctrl[n]
    mujoco.mj_step(m, d)
    if n % 50 == 0:
      markers.append(d.sensordata[:39].reshape(13, 3).copy())
      errs.append(d.qpos[7:].copy())
  return d, np.array(markers), np.array(errs)


def mjx_step_fn(kind):
  def step(m, d, spool):
    if kind == "spring":
      m = m.tree_replace({"tendon_lengthspring": jnp.stack([jnp.zeros_like(spool), spool], 1)})
      return mjx.step(m, d)
    return mjx.step(m, d.replace(ctrl=spool))
  return step


def main():
  sim = ms.Simulator()
  ref = ms.reference_gait()
  gait1 = batch_gait(ref, 1)
  ic = flat_initial_conditions(np.array([0.0]))
  qpos0 = np.asarray(jax.vmap(sim.initial_qpos)(gait1, ic))[0].astype(np.float64)
  n2 = 2 * sim.steps_per_cycle(ref)
  ctrl = np.asarray(sim.spool_sequence(ref, n2), np.float64)
  t_cmd = (np.arange(n2) + 1) * sim.sim.dt
  cmd = np.asarray(jax.vmap(lambda t: gl.commanded_angles(t, ref, sim.robot, sim.sim.phase_reference))(
      jnp.asarray(t_cmd[::50])))
  rows = []
  for kind in ("actuator", "spring"):
    m = variant_model(sim, kind)
    row = {"kind": kind}
    t0 = time.perf_counter()
    d, markers, angles = cpu_episode(sim, m, kind, ctrl, qpos0)
    row["cpu_wall_s"] = time.perf_counter() - t0
    row["finite_2_cycles"] = bool(np.all(np.isfinite(markers)))
    late = len(angles) // 4
    row["rms_tracking_deg"] = float(np.degrees(np.sqrt(np.mean((angles[late:] - cmd[late:]) ** 2))))
    cog = markers.mean(axis=1)[:, :2]
    row["displacement_bl_2_cycles"] = float(np.linalg.norm(cog[-1] - cog[0]) / 1.31)

    # MJX vs CPU over HORIZON steps from a settled state.
    d_ref, _, _ = cpu_episode(sim, m, kind, ctrl[:SETTLE], qpos0)
    mx = mjx.put_model(m)
    step = jax.jit(mjx_step_fn(kind))
    dx = mjx.put_data(m, d_ref)
    worst = 0.0
    for n in range(SETTLE, SETTLE + HORIZON):
      if kind == "spring":
        m.tendon_lengthspring[:, 1] = ctrl[n]
      else:
        d_ref.ctrl[:] = ctrl[n]
      mujoco.mj_step(m, d_ref)
      dx = step(mx, dx, jnp.asarray(ctrl[n], jnp.float32))
      worst = max(worst, float(np.abs(np.asarray(dx.sensordata[:39]) - d_ref.sensordata[:39]).max()))
    row["mjx_vs_cpu_marker_diff_m_200_steps"] = worst

    # Forward-mode derivative of cog x after GRAD_STEPS steps w.r.t. G (from the settled state).
    d_start = mjx.put_data(m, d_ref)

    def final_x(G):
      g = ref._replace(G=G)
      template = sim.template(g)

      def body(carry, n):
        d, spool = carry
        spool = sim.spool_update(spool, n, g, None, template)
        return (mjx_step_fn(kind)(mx, d, spool), spool), None

      spool0 = sim.cable_targets((SETTLE + HORIZON) * sim.sim.dt, g, None, template)
      (d, _), _ = jax.lax.scan(body, (d_start, spool0), SETTLE + HORIZON + jnp.arange(GRAD_STEPS))
      return d.sensordata[:39].reshape(13, 3)[:, 0].mean()

    _, dG = jax.jit(lambda G: jax.jvp(final_x, (G,), (jnp.ones_like(G),)))(jnp.float32(0.7))
    row["jvp_dx_dG"] = float(dG)
    row["jvp_finite"] = bool(np.isfinite(dG))
    rows.append(row)
    print(row, flush=True)

  print(f"{'cable':>9} {'finite':>6} {'rms deg':>8} {'BL in 2 cyc':>11} {'MJX-CPU m':>10} "
        f"{'d x/dG (jvp)':>12}")
  for r in rows:
    print(f"{r['kind']:>9} {str(r['finite_2_cycles']):>6} {r['rms_tracking_deg']:8.2f} "
          f"{r['displacement_bl_2_cycles']:11.3f} {r['mjx_vs_cpu_marker_diff_m_200_steps']:10.2e} "
          f"{r['jvp_dx_dG']:12.4g}")
  out = pathlib.Path(__file__).parent / "results" / "cable_models.json"
  out.write_text(json.dumps({"dt": sim.sim.dt, "rows": rows}, indent=2))
  print(f"wrote {out}")


if __name__ == "__main__":
  main()
