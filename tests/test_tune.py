"""Gradient-based tuning: forward-mode gradients against finite differences (float64), the
parameter reparameterization, a short optimization, and input validation."""

import json
import math
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

from conftest import DIFFERENCE_STEPS, agrees_with_differences
from mjx_sidewind import cli, tune

# Runs in a subprocess: float64 (jax_enable_x64) is process-wide and must not leak into
# the other tests. The default profile, dt 2 ms, one initial condition. Two derivatives of
# the flat speed by forward mode, each against central differences at DIFFERENCE_STEPS:
#  * the tuner's own objective (flat_speed_cot, 100 steps from t = 0) in G. Its derivative
#    in A_H is the pathwise one and no difference confirms it: A_H sets the pose the body
#    starts and lands in, and the landing's contacts engage a step earlier or later as it
#    changes (differences of -1.37, -20 and -117 at steps 1e-4 to 1e-6, measured);
#  * the simulator's flat speed over 100 steps from the body settled for one tenth of a
#    cycle (the state held fixed), in A_H and in G, at (A_H, G) = (1.309 rad, 1.0): there
#    both have a plateau of differences (benchmarks/results/gradient_horizon_servo_spool.json);
#    at (1.2, 0.7) A_H's differences jump at every step but the smallest.
GRADIENT_CHECK = r"""
import json, jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp, numpy as np
import mjx_sidewind as ms
from mjx_sidewind import tune
from mjx_sidewind.rollout import flat_initial_conditions
STEPS = %r
cfg = tune.TuneConfig(objective="flat_speed_cot", params=("amp_h", "G"), n_ic=1, iterations=2,
                      horizon_cycles=100 * 0.002 * 0.066, settle_cycles=0.0, sample_every=25)
sim = ms.Simulator(terrain="flat")
tuner = tune.Tuner(cfg, sim=sim)
z = tune.to_unconstrained({"amp_h": 1.2, "G": 0.7}, cfg.params)
objective = jax.jit(lambda z: tuner.objective_of_params(tune.to_params(z, cfg.params)))

def differences(f, x, i):
  e = jnp.zeros(x.shape[0], jnp.float64).at[i].set(1.0)
  return {h: (float(f(x + h * e)) - float(f(x - h * e))) / (2 * h) for h in STEPS}

value, grad = tuner.value_and_grad(z)
out = {"value": float(value), "dtype": str(grad.dtype), "tuner_G": float(grad[1]),
       "tuner_G_fd": differences(objective, z, 1)}
run = tuner.run()
out.update(history=run["history"], params_final=run["params_final"])

SETTLED_POINT = (1.309, 1.0)  # (A_H rad, G)
gait = ms.GaitParams(*(jnp.float64(x) for x in ms.reference_gait(G=SETTLED_POINT[1])._replace(
    amp_h=SETTLED_POINT[0])))
ic = jax.tree.map(lambda x: x[0], flat_initial_conditions(np.array([0.3])))
settle = 760  # steps, a tenth of a cycle (gradient_horizon.py's)
with jax.default_matmul_precision("highest"):
  start = jax.jit(lambda: sim.episode_advance(sim.episode_start(gait, ic), gait, ic, 0, settle,
                                              1)[0])()

  def speed(theta):  # m/s, the centre of geometry over 100 steps from `start`
    g = gait._replace(amp_h=theta[0], G=theta[1])
    markers = sim.episode_advance(start, g, ic, settle, 100, 1)[1].markers
    d = markers[-1].mean(axis=0)[:2] - start.markers.mean(axis=0)[:2]
    return jnp.sqrt(d @ d) / (100 * sim.sim.dt)

  theta = jnp.asarray(SETTLED_POINT)
  f = jax.jit(speed)
  for i, name in enumerate(("amp_h", "G")):
    t = jnp.zeros(2).at[i].set(1.0)
    out[f"settled_{name}"] = float(jax.jit(lambda x: jax.jvp(speed, (x,), (t,))[1])(theta))
    out[f"settled_{name}_fd"] = differences(f, theta, i)
print(json.dumps(out))
""" % (DIFFERENCE_STEPS,)


@pytest.fixture(scope="module")
def gradient_check():
  """The float64 subprocess: about 5 minutes on a 2-core CPU, mostly compiling jacfwd."""
  proc = subprocess.run([sys.executable, "-c", GRADIENT_CHECK], capture_output=True, text=True,
                        timeout=1800)
  assert proc.returncode == 0, proc.stderr[-3000:]
  return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_forward_gradient_of_the_tuner_matches_central_differences(gradient_check):
  """d objective / d G (logit) of the tuner's own 100-step objective from t = 0: within 1e-4
  relative of central differences at two consecutive steps (measured 3e-9 and 7e-8)."""
  assert gradient_check["dtype"] == "float64"
  print(f"d objective / d G: forward mode {gradient_check['tuner_G']:.9g}, central differences "
        f"{gradient_check['tuner_G_fd']}")  # the measurement, for the run's log (-rA)
  assert abs(gradient_check["tuner_G"]) > 1e-6
  assert agrees_with_differences(gradient_check["tuner_G"], gradient_check["tuner_G_fd"], 1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["amp_h", "G"])
def test_forward_gradient_of_the_flat_speed_matches_central_differences(gradient_check, name):
  """d speed / d A_H and d G over 100 steps from a settled state: within 1e-4 relative of
  central differences at two consecutive steps (measured 6e-10 and 5e-9 in A_H, 4e-5 and
  4e-6 in G)."""
  derivative = gradient_check[f"settled_{name}"]
  print(f"d speed / d {name}: forward mode {derivative:.9g}, central differences "
        f"{gradient_check[f'settled_{name}_fd']}")  # the measurement, for the run's log (-rA)
  assert abs(derivative) > 1e-6
  assert agrees_with_differences(derivative, gradient_check[f"settled_{name}_fd"], 1e-4), (
      derivative, gradient_check[f"settled_{name}_fd"])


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
