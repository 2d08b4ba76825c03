"""MuJoCo Warp (backend "warp") against C MuJoCo on the same model and controller.

Warp runs its CPU kernels here (LLVM-compiled on first use, then cached in
~/.cache/warp; a few hundred env-steps/s), so horizons are short. Both
implementations solve the same contact problem (Newton, 8 iterations, 4
line-search steps); Warp in float32, C MuJoCo in float64. Tolerances are
those of tests/test_mjx.py for MJX's JAX implementation, which Warp meets with
room to spare (measured here: markers within 2.3 mm of C MuJoCo over 1 s with
a post row 5 cm ahead of the body, where MJX-JAX is within 9.9 mm).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_sidewind as ms
from conftest import post_through_the_body
from mjx_sidewind import backends
from mjx_sidewind import physics
from mjx_sidewind.rollout import batch_gait, flat_initial_conditions

WARP = backends.get("warp")
needs_warp = pytest.mark.skipif(not WARP.available(), reason="needs warp-lang")


@pytest.mark.slow  # 32 s on 2 cores (Warp's CPU kernels); Warp against CPU MuJoCo runs in the GPU lane (tests/test_gpu.py)
@needs_warp
def test_warp_posts_act_and_agree_with_cpu_mujoco(reference):
  """The twin of test_mjx.test_posts_act_on_both_backends_and_agree for Warp, on the
  uncalibrated profile like it (on the calibrated one the joints rest on their stops and
  the posts-far case parts by 6.4 mm in 50 steps, measured)."""
  posts_sim = ms.Simulator(terrain="posts", physical=physics.UNCALIBRATED)
  gaits = batch_gait(reference, 2)._replace(phase0=jnp.array([0.0, 1.0]))
  far, near = post_through_the_body(posts_sim, gaits)
  runs = {(where, b): backends.run(posts_sim, b, gaits, ic, 1, 50)
          for where, ic in (("far", far), ("near", near)) for b in ("mujoco", "warp")}
  effect = np.max(np.abs(runs["near", "mujoco"].markers - runs["far", "mujoco"].markers))
  assert effect > 5e-2, f"the post moved the CPU MuJoCo body by only {effect:.3g} m"
  for where, tol in (("far", 2e-3), ("near", 0.3 * effect)):
    err = np.max(np.abs(runs[where, "warp"].markers - runs[where, "mujoco"].markers))
    assert err <= tol, f"posts {where}: max |Warp - MuJoCo| marker = {err:.3g} m > {tol:.3g}"
    assert not np.any(runs[where, "warp"].unstable)


@needs_warp
@pytest.mark.slow  # 43 s on 2 cores; Warp against CPU MuJoCo runs in the GPU lane (tests/test_gpu.py)
def test_warp_episode_tracks_cpu_mujoco(flat_sim, reference):
  """1 s of the reference gait from two headings on the default profile, controller and
  sensors included: markers within 1 cm and cable work within 10 % of C MuJoCo (test_mjx's
  bounds for a 1.5 s MJX episode; measured 0.75 mm and 0.02 %). Before the servo-spool cable the
  default's explicit 341 kN/m servo spring parted the two by 7.5 cm in 1 s."""
  gaits = batch_gait(reference, 2)
  ic = flat_initial_conditions(np.array([0.3, 2.0]))
  warp, mj = (backends.run(flat_sim, b, gaits, ic, 5, 100) for b in ("warp", "mujoco"))
  err = np.max(np.abs(warp.markers - mj.markers))
  assert err < 1e-2, f"max |Warp - MuJoCo| marker over 1 s = {err:.3g} m"
  np.testing.assert_allclose(warp.cable_work_abs[:, -1], mj.cable_work_abs[:, -1], rtol=0.1)
  np.testing.assert_allclose(warp.joint_angles, mj.joint_angles, atol=0.05)


@needs_warp
@pytest.mark.slow  # 41 s on 2 cores (a second Warp model)
def test_warp_buffer_overflow_is_reported_unstable(flat_sim, reference):
  """Two contact slots per environment cannot hold a body at rest on the ground, which
  needs three or more support points: the batch must come back unstable, not silently
  wrong; with the default slots the same episodes are stable."""
  ic = flat_initial_conditions(np.zeros(2))
  short = ms.Simulator(sim=ms.SimConfig(warp_contacts_per_env=2), terrain="flat")
  assert np.all(backends.run(short, "warp", batch_gait(reference, 2), ic, 1, 100).unstable)
  assert not np.any(backends.run(flat_sim, "warp", batch_gait(reference, 2), ic, 1, 100).unstable)


def test_warp_backend_errors_name_the_fix(monkeypatch):
  import mujoco.mjx.warp as mjx_warp
  monkeypatch.setattr(mjx_warp, "WARP_INSTALLED", False)
  with pytest.raises(RuntimeError, match="warp-lang"):
    WARP.model(ms.Simulator(terrain="flat"))
  with pytest.raises(ValueError, match="backend"):
    backends.get("cuda")


@needs_warp
def test_warp_refuses_float64():
  jax.config.update("jax_enable_x64", True)
  try:
    with pytest.raises(RuntimeError, match="float32"):
      WARP.model(ms.Simulator(terrain="flat"))
  finally:
    jax.config.update("jax_enable_x64", False)


def test_sim_config_checks_warp_contacts():
  with pytest.raises(ValueError, match="warp_contacts_per_env"):
    ms.SimConfig(warp_contacts_per_env=0)


def test_auto_backend_prefers_warp_on_an_nvidia_gpu(monkeypatch):
  monkeypatch.setattr(backends, "_has_cuda", lambda: True)
  monkeypatch.setattr(WARP, "available", lambda: True)
  assert backends.auto() == "warp"
  monkeypatch.setattr(WARP, "available", lambda: False)
  monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
  assert backends.auto() == "mjx"
  monkeypatch.setattr(backends, "_has_cuda", lambda: False)
  monkeypatch.setattr(jax, "default_backend", lambda: "cpu")
  assert backends.auto() == "mujoco"


def test_warp_sweep_opens_where_warp_is_missing(tmp_path, monkeypatch):
  """A Warp sweep's directory (say, from a GPU cluster) opens for crosscheck and plots on
  a machine without warp-lang: its device function is built only for a batch."""
  import mujoco.mjx.warp as mjx_warp
  from mjx_sidewind import sweep
  from mjx_sidewind.sweep_file import parse_sweep
  text = """
description = "warp sweep, opened only"
terrain = "flat"
n_cycles = 2
[initial_conditions]
n = 2
seed = 0
[grid]
G = [0.0]
"""
  monkeypatch.setattr(mjx_warp, "WARP_INSTALLED", False)
  run = sweep.open_run(parse_sweep(text, "w.toml"), tmp_path,
                       sweep.SweepOptions(backend="warp", quiet=True))
  assert run.backend == "warp" and run.pending() == [0]
  again = sweep.open_run(parse_sweep(text, "w.toml"), tmp_path, sweep.SweepOptions(quiet=True))
  with pytest.raises(RuntimeError, match="warp-lang"):
    again.run_batch(0)
