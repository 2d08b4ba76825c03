"""Where the time of one batched MJX step goes, and what solver and contact settings buy.

For one scene and batch size on the default JAX device: settles a batch of
reference-gait episodes (`--settle` MJX steps from the sampled initial
conditions), then times each stage of `mjx.step` as its own jit(vmap(stage))
on those states — kinematics/inertia/tendons, collision, constraint assembly,
velocity and actuation terms, the constraint solver, integration, sensors —
against the whole step. Then, for each variant of the solver settings
(Newton iterations, line-search iterations) and of the contact set (every
self-contact pair kept, self-contact off), it times the stages that change and
measures the solver's accuracy: the relative error of qacc against a converged
solve (50 iterations, 50 line-search iterations) on the same states. Prints a table and writes
benchmarks/results/profile_<device>_<scene>.json.

Uses MJX's private stage functions (mujoco.mjx._src), pinned by the tested
mujoco-mjx version; the whole-step time uses the public `mjx.step`.
"""

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
from mujoco import mjx
from mujoco.mjx._src import collision_driver, constraint, forward, sensor, smooth, solver

import mjx_sidewind as ms
from mjx_sidewind import experiments as ex
from mjx_sidewind import physics
from mjx_sidewind.rollout import DeviceModel

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from throughput import compile_and_time, new_result, results_path  # noqa: E402


def stage_functions():
  """Stage name -> (m, d) -> d, in the order mjx.step runs them (camlight left out)."""
  def smooth_terms(m, d):
    for f in (smooth.kinematics, smooth.com_pos, smooth.tendon, smooth.crb,
              smooth.tendon_armature, smooth.factor_m):
      d = f(m, d)
    return d

  def velocity_actuation(m, d):
    d = smooth.transmission(m, d)
    d = forward.fwd_velocity(m, d)
    d = forward.fwd_actuation(m, d)
    return forward.fwd_acceleration(m, d)

  def sensors(m, d):
    return sensor.sensor_acc(m, sensor.sensor_vel(m, sensor.sensor_pos(m, d)))

  return {"kinematics+inertia+tendons": smooth_terms, "collision": collision_driver.collision,
          "constraint assembly": constraint.make_constraint,
          "velocity+actuation": velocity_actuation, "solver": solver.solve,
          "integration": forward.implicit, "sensors": sensors, "whole step": mjx.step}


def timed(fn, args, repeats):
  """(compile s, median run s) of jit(fn) on args."""
  return compile_and_time(fn, args, repeats)[1:3]


def stepped_model(sim):
  """The mjx.Model a rollout steps: the simulator's, carrying its physical values
  (`sim.mjx_model` holds placeholders where episodes write theirs)."""
  return physics.mjx_model_with(sim.mjx_model, sim.index, sim.physical)


def settled_states(sim, batch, settle):
  """MJX data of `batch` reference-gait episodes after `settle` steps (forward() applied)."""
  ic, phase0, _ = ex.sample_initial_conditions(0, batch, 0.7, sim.n_posts, -1.0)
  gaits = ex.gait_batch(ms.reference_gait(), phase0)
  m = stepped_model(sim)

  def settle_one(g, c):
    template = sim.template(g)

    def body(i, carry):
      d, spool = carry
      spool = sim.spool_update(spool, i, g, None, template)
      return mjx.step(m, d.replace(ctrl=spool)), spool
    d, _ = jax.lax.fori_loop(0, settle, body, (sim.initial_data(g, c, DeviceModel(m)),
                                               sim.cable_targets(0., g, None, template)))
    return mjx.forward(m, d)
  return jax.jit(jax.vmap(settle_one))(gaits, ic)


def profile(scene, batch, settle, repeats, variants, save):
  """Times the stages; `save(partial_result)` after every row, so a time-out keeps them."""
  base = ms.Simulator(terrain=scene)
  base_model = stepped_model(base)
  with jax.default_matmul_precision(base.sim.matmul_precision):
    t0 = time.perf_counter()
    d = jax.block_until_ready(settled_states(base, batch, settle))
    settle_s = time.perf_counter() - t0
    stages = stage_functions()
    rows = []
    result = {"nefc_default": int(d._impl.efc_J.shape[-2]),
              "ncon_default": int(d._impl.contact.dist.shape[-1]), "settle_s": settle_s,
              "rows": rows}
    for name, f in stages.items():
      compile_s, run_s = timed(jax.vmap(lambda dd, f=f: f(base_model, dd)), (d,), repeats)
      rows.append({"variant": "default", "stage": name, "compile_s": compile_s,
                   "ms_per_step": 1e3 * run_s})
      print(json.dumps(rows[-1]), flush=True)
      save(result)

    def qacc(sim):
      model = stepped_model(sim)
      return jax.jit(jax.vmap(lambda dd: solver.solve(model, dd).qacc))(d)
    converged = ms.Simulator(sim=dataclasses.replace(base.sim, iterations=50, ls_iterations=50),
                             terrain=scene)
    reference = qacc(converged)
    scale = jnp.linalg.norm(reference, axis=-1)
    for label, robot_kw, sim_kw in variants:
      sim = ms.Simulator(dataclasses.replace(base.robot, **robot_kw),
                         dataclasses.replace(base.sim, **sim_kw), scene)
      sim_model = stepped_model(sim)
      changed = ["solver", "whole step"] if not robot_kw else ["whole step"]
      dv = d if not robot_kw else jax.jit(jax.vmap(
          lambda dd: mjx.forward(sim_model, mjx.make_data(sim_model).replace(
              qpos=dd.qpos, qvel=dd.qvel, ctrl=dd.ctrl, mocap_pos=dd.mocap_pos,
              act=dd.act))))(d)
      row_err = None
      if not robot_kw:
        err = jnp.linalg.norm(qacc(sim) - reference, axis=-1) / jnp.maximum(scale, 1e-9)
        row_err = {"qacc_rel_err_median": float(jnp.median(err)),
                   "qacc_rel_err_p95": float(jnp.percentile(err, 95))}
      for name in changed:
        compile_s, run_s = timed(jax.vmap(lambda dd, f=stages[name]: f(sim_model, dd)),
                                 (dv,), repeats)
        rows.append({"variant": label, "stage": name, "compile_s": compile_s,
                     "ms_per_step": 1e3 * run_s, "nefc": int(dv._impl.efc_J.shape[-2]),
                     **(row_err or {})})
        print(json.dumps(rows[-1]), flush=True)
        save(result)
  return result


VARIANTS = [  # label, RobotParams changes, SimConfig changes
    ("newton 2 iter", {}, {"iterations": 2}),
    ("ls 4 iter", {}, {"ls_iterations": 4}),
    ("newton 2, ls 4", {}, {"iterations": 2, "ls_iterations": 4}),
    ("newton 1 iter", {}, {"iterations": 1}),
    ("all self pairs", {"self_contact_culling": False}, {}),
    ("no self-contact", {"self_contact": False}, {}),
]


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--scene", default="posts", choices=("flat", "posts"))
  parser.add_argument("--batch", type=int, default=4096)
  parser.add_argument("--settle", type=int, default=500, help="MJX steps before timing")
  parser.add_argument("--repeats", type=int, default=5)
  parser.add_argument("--out", default=None)
  args = parser.parse_args()
  result = new_result(scene=args.scene, batch=args.batch, dt=ms.SimConfig().dt,
                      settle_steps=args.settle)
  out = results_path(args.out, "profile_{device}_" + args.scene, result["device"])
  result.update(profile(args.scene, args.batch, args.settle, args.repeats, VARIANTS,
                        lambda partial: out.write_text(json.dumps({**result, **partial},
                                                                  indent=2))))
  out.write_text(json.dumps(result, indent=2))
  whole = next(r["ms_per_step"] for r in result["rows"]
               if r["variant"] == "default" and r["stage"] == "whole step")
  print(f"\n{result['device']}, {args.scene}, batch {args.batch}, nefc {result['nefc_default']}, "
        f"contacts {result['ncon_default']}, dt {result['dt']} s")
  print(f"{'variant':16} {'stage':28} {'ms/step':>8} {'share':>6} {'compile s':>9} {'qacc err':>9}")
  for r in result["rows"]:
    err = f"{r['qacc_rel_err_median']:9.1e}" if "qacc_rel_err_median" in r else f"{'':9}"
    print(f"{r['variant']:16} {r['stage']:28} {r['ms_per_step']:8.3f} "
          f"{r['ms_per_step'] / whole:6.1%} {r['compile_s']:9.1f} {err}")
  print(f"wrote {out}")


if __name__ == "__main__":
  main()
