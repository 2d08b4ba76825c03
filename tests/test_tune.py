"""Gradient-based tuning: forward-mode gradients against finite differences (float64), the
parameter reparameterization, a short optimization, and input validation."""

import json
import math
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

from mjx_sidewind import cli, tune

# Runs in a subprocess: float64 (jax_enable_x64) is process-wide and must not leak into
# the other tests. Horizon 100 steps (0.2 s) at dt = 2 ms, 1 initial condition. On the
# `calibrated_v1` profile: on the identified default, whose servo loop (341 kN/m) dt 2 ms
# integrates only at slow gaits (docs/numerics.md), forward mode gave (586, 238) against
# central differences of (3503, 4377) and reverse mode (-1322, -20628) against (3005,
# 10786), before the backends moved as after: the objective is not smooth at the
# differences' scale there, so the check would test the physics' conditioning, not the
# differentiation.
GRADIENT_CHECK = r"""
import json, jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, numpy as np
from mjx_sidewind import tune
cfg = tune.TuneConfig(objective="flat_speed_cot", params=("amp_h", "G"), n_ic=1, iterations=2,
                      horizon_cycles=100 * 0.002 * 0.066, settle_cycles=0.0, sample_every=25)
import mjx_sidewind as ms
from mjx_sidewind import physics
V1 = physics.profile("calibrated_v1")
tuner = tune.Tuner(cfg, sim=ms.Simulator(terrain="flat", physical=V1))
z = tune.to_unconstrained({"amp_h": 1.2, "G": 0.7}, cfg.params)
value, grad = tuner.value_and_grad(z)
fd = []
for eps in (1e-4, 1e-5):
  row = []
  for i in range(2):
    e = jnp.zeros(2, jnp.float64).at[i].set(eps)
    row.append((float(tuner.value_and_grad(z + e)[0]) - float(tuner.value_and_grad(z - e)[0]))
               / (2 * eps))
  fd.append(row)
run = tuner.run()
# Reverse mode (jax.grad) needs MJX's solver without its while_loop: one Newton iteration,
# stable over this 0.2 s horizon (not over whole episodes at 2 ms: benchmarks/stability.py).
one = tune.Tuner(cfg, sim=ms.Simulator(sim=ms.SimConfig(iterations=1), terrain="flat",
                                      physical=V1))
f = jax.jit(lambda z: one.objective_of_params(tune.to_params(z, cfg.params)))
reverse = jax.grad(f)(z)
fd_reverse = [(float(f(z + e)) - float(f(z - e))) / 2e-6
              for e in (jnp.zeros(2, jnp.float64).at[i].set(1e-6) for i in range(2))]
print(json.dumps({"value": float(value), "grad": np.asarray(grad).tolist(), "fd": fd,
                  "dtype": str(grad.dtype), "history": run["history"],
                  "params_final": run["params_final"], "reverse": np.asarray(reverse).tolist(),
                  "fd_reverse": fd_reverse}))
"""


@pytest.fixture(scope="module")
def gradient_check():
  """The float64 subprocess: about 4 minutes on a 2-core CPU, mostly compiling jacfwd."""
  proc = subprocess.run([sys.executable, "-c", GRADIENT_CHECK], capture_output=True, text=True,
                        timeout=1200)
  assert proc.returncode == 0, proc.stderr[-3000:]
  return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_forward_gradient_matches_central_differences(gradient_check):
  """d objective / d (A_H, G) in logit space, float64, 100-step horizon: within 1e-3 relative
  of central differences at eps = 1e-5 (eps = 1e-4 shows the truncation error, ~1e-3)."""
  grad = np.asarray(gradient_check["grad"])
  fd = np.asarray(gradient_check["fd"][1])
  assert gradient_check["dtype"] == "float64"
  assert np.all(np.abs(grad) > 1e-6)  # both parameters move the objective
  np.testing.assert_allclose(grad, fd, rtol=1e-3, atol=1e-9)


@pytest.mark.slow
def test_reverse_mode_gradient_matches_central_differences(gradient_check):
  """jax.grad of the same 100-step objective (float64) with one Newton iteration: within
  1e-4 relative of central differences at eps = 1e-6 (measured 4e-6).

  With one iteration the objective has a kink in G within 1e-4 of this point (a contact
  switching): central differences in G gave -194, -1533, 164.5, 166.7437, 166.7438 at
  eps = 1e-3 ... 1e-7, while jax.grad and jax.jacfwd agree to ten digits (166.7430866).
  """
  reverse, fd = np.asarray(gradient_check["reverse"]), np.asarray(gradient_check["fd_reverse"])
  assert np.all(np.isfinite(reverse)) and np.all(np.abs(reverse) > 1e-6)
  np.testing.assert_allclose(reverse, fd, rtol=1e-4, atol=1e-9)


@pytest.mark.slow
def test_short_tuning_run_stays_in_bounds(gradient_check):
  hist = gradient_check["history"]
  assert len(hist) == 3 and all(h["finite"] for h in hist)
  for h in hist:
    for name, value in h["params"].items():
      lo, hi = tune.BOUNDS[name]
      assert lo < value < hi
  assert hist[-1]["params"] != hist[0]["params"]  # the optimizer moved


def test_reparameterization_round_trip():
  names = ("amp_h", "G", "omega")
  params = {"amp_h": math.radians(60), "G": 0.3, "omega": 0.05}
  back = tune.to_params(tune.to_unconstrained(params, names), names)
  for n in names:
    assert float(back[n]) == pytest.approx(params[n], rel=1e-5)
  extreme = tune.to_params(jnp.array([50.0, -50.0, 0.0]), names)
  assert float(extreme["amp_h"]) <= tune.BOUNDS["amp_h"][1]
  assert float(extreme["G"]) >= tune.BOUNDS["G"][0]


@pytest.mark.parametrize("kwargs, field", [
    ({"objective": "fastest"}, "objective"),
    ({"params": ("amp_h", "colour")}, "params"),
    ({"params": ("G", "G")}, "params"),
    ({"iterations": 0}, "iterations"),
    ({"horizon_cycles": 1.0, "settle_cycles": 1.0}, "settle_cycles"),
])
def test_bad_tune_config(kwargs, field):
  with pytest.raises(ValueError, match=field):
    tune.TuneConfig(**kwargs)


def test_start_outside_bounds_is_rejected_and_on_bound_moved_inside():
  with pytest.raises(ValueError, match="G"):
    tune.to_unconstrained({"G": 2.0}, ("G",))
  z = tune.to_unconstrained({"G": 0.0}, ("G",))
  assert 0.0 < float(tune.to_params(z, ("G",))["G"]) < 0.01


def test_cli_tune_bad_input_exits_nonzero(capsys):
  assert cli.main(["tune", "--iterations", "0"]) == 2
  assert "iterations" in capsys.readouterr().err


def test_smoothing_estimator_recovers_a_known_gradient():
  """The antithetic estimator on a quadratic stand-in for the rollouts: unbiased, with a
  per-component standard deviation of sqrt((g_i^2 + |g|^2) / pairs) = 0.024 at 10000
  pairs, so within 0.08 (3.3 sigma) of the exact gradient (1, -2)."""
  cfg = tune.TuneConfig(estimator="smoothing", backend="mujoco", smoothing_pairs=10000,
                        smoothing_sigma=0.3, n_ic=1)
  tuner = tune.Tuner(cfg)
  centre = np.array([0.5, -1.0])
  tuner.evaluate = lambda zs: -np.sum((np.asarray(zs) - centre) ** 2, axis=1)
  z = np.array([0.0, 0.0])
  value, grad = tuner.smoothed_value_and_grad(z, np.random.default_rng(0))
  assert value == pytest.approx(-1.25)
  np.testing.assert_allclose(grad, -2 * (z - centre), atol=0.08)


def test_smoothing_tunes_on_cpu_mujoco():
  """One smoothed step on CPU MuJoCo (2 initial conditions, 0.05 cycles): finite, in bounds,
  the logged objective equals a direct evaluation at the start."""
  cfg = tune.TuneConfig(estimator="smoothing", backend="mujoco", n_ic=2, iterations=1,
                        horizon_cycles=0.05, settle_cycles=0.0, sample_every=25,
                        smoothing_pairs=2)
  tuner = tune.Tuner(cfg)
  result = tuner.run()
  assert [h["finite"] for h in result["history"]] == [True, True]
  z0 = tune.to_unconstrained(result["params_initial"], cfg.params)
  assert result["history"][0]["objective"] == pytest.approx(float(tuner.evaluate(z0[None])[0]),
                                                            rel=1e-6)
  assert result["steps_per_iteration"] == tuner.steps_per_evaluation * 5
  for name, v in result["params_final"].items():
    assert tune.BOUNDS[name][0] < v < tune.BOUNDS[name][1]


def test_forward_estimator_refuses_the_cpu_backend():
  with pytest.raises(ValueError, match="backend"):
    tune.TuneConfig(estimator="forward", backend="mujoco")


def test_cma_es_finds_a_known_maximum_and_ranks_unstable_candidates_last():
  """CMA-ES on a quadratic stand-in for the rollouts (maximum 0 at (0.5, -1) in logit
  space) whose candidates with z_0 > 2 are unstable (NaN): 20 generations of 6 come within
  0.1 of the maximum, never report a NaN candidate as best, and count their steps."""
  cfg = tune.TuneConfig(estimator="smoothing", backend="mujoco", n_ic=1)
  tuner = tune.Tuner(cfg)
  centre = np.array([0.5, -1.0])

  def evaluate(zs):
    zs = np.asarray(zs)
    return np.where(zs[:, 0] > 2.0, np.nan, -np.sum((zs - centre) ** 2, axis=1))
  tuner.evaluate = evaluate
  found = tune.cma_es(tuner, 120, seed=3)
  assert found["population"] == 6 and found["generations"] == 20
  assert len(found["objectives"]) == 120 and found["steps"] == 120 * tuner.steps_per_evaluation
  assert -0.1 < found["best_objective"] <= 0.0
  z = tune.to_unconstrained(found["params"], cfg.params, inset=0.0)
  np.testing.assert_allclose(z, centre, atol=0.35)
  start = evaluate(tune.to_unconstrained(
      {n: float(getattr(tuner.start, n)) for n in cfg.params}, cfg.params)[None])[0]
  assert found["best_objective"] > start
