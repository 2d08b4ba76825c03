"""How fast forward-mode tangents grow along a rollout: where long-horizon gradients turn NaN.

One flat-ground episode of the reference gait at G = 0.5 (about one gait cycle, 7,600
steps of 2 ms, float32, MJX on the default device), d markers / d G by `jax.jvp`:
prints (and writes as one JSON line per variant to benchmarks/results/tangent_growth.jsonl)
the largest |tangent| in each block of 10 samples (1,000 steps) and the first sample
where it is not finite, with and without self-contact pairs.
"""

import json
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import mjx_sidewind as ms
from mjx_sidewind.rollout import flat_initial_conditions

VARIANTS = {"self_contact": ms.RobotParams(), "no_self_contact": ms.RobotParams(self_contact=False)}
N_SAMPLES, SAMPLE_EVERY = 76, 100


def growth(variant: str) -> dict:
  sim = ms.Simulator(VARIANTS[variant], terrain="flat")
  ref = ms.reference_gait()
  ic = jax.tree.map(lambda x: x[0], flat_initial_conditions(np.array([0.3])))

  def markers(G):
    return sim.rollout(ref._replace(G=G), ic, N_SAMPLES, SAMPLE_EVERY).markers

  with jax.default_matmul_precision(sim.sim.matmul_precision):
    t0 = time.perf_counter()
    primal, tangent = jax.jit(lambda G: jax.jvp(markers, (G,), (jnp.ones_like(G),)))(
        jnp.float32(0.5))
    primal, tangent = np.asarray(primal), np.asarray(tangent)
  bad = ~np.isfinite(tangent).all(axis=(1, 2))
  return {"variant": variant, "wall_s": time.perf_counter() - t0,
          "primal_finite": bool(np.isfinite(primal).all()),
          "first_nonfinite_sample": int(np.argmax(bad)) if bad.any() else None,
          "steps_per_sample": SAMPLE_EVERY,
          "max_abs_tangent_per_1000_steps": [float(np.nanmax(np.abs(tangent[i:i + 10])))
                                             for i in range(0, N_SAMPLES, 10)]}


if __name__ == "__main__":
  out = pathlib.Path(__file__).parent / "results" / "tangent_growth.jsonl"
  rows = [growth(v) for v in (sys.argv[1:] or VARIANTS)]
  out.write_text("".join(json.dumps(r) + "\n" for r in rows))
  for r in rows:
    print(json.dumps(r))
