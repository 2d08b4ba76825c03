"""The GPU lane (`pytest -m gpu`; skipped where JAX sees no GPU): a GPU install end to end.

The backends a GPU install should have are there (JAX on CUDA, MuJoCo Warp through MJX,
"auto" choosing Warp), and a small post-row sweep on the default profile on each device
backend, 128 episodes, every one re-run on CPU MuJoCo, shows no disagreement by the
cross-check's checks (`crosscheck.Thresholds`: equivalence of the pooled and per-cell
traverse probability and of the paired speed, cycles and reorientation, McNemar) and no
unstable episode; the report, printed, says which checks 128 episodes resolve.

Run it against the installed package, not a checkout (docs/backends.md "GPU"):
  pytest -m gpu tests/test_gpu.py -v
"""

import jax
import pytest

from mjx_sidewind import backends, crosscheck, physics, resources, sweep

pytestmark = pytest.mark.gpu

# 2 G x 2 spacings x N_IC episodes, 3 cycles, starting 0.30-0.35 m from the row, on the
# default profile (the file names none).
SWEEP, N_IC = "posts_G_spacing_ci", 32


def test_gpu_backends_are_there():
  assert jax.default_backend() == "gpu", jax.devices()
  assert jax.devices("cuda"), "JAX sees no CUDA device"
  assert backends.get("warp").available(), ("warp-lang missing: install mjx_sidewind[gpu] "
                                             "(or [warp])")
  assert backends.auto() == "warp"
  kind = jax.devices()[0].device_kind
  assert backends.get("warp").device_description() == f"{jax.device_count()} x {kind}"


@pytest.mark.parametrize("backend", ["mjx", "warp"])
def test_small_sweep_agrees_with_cpu_mujoco(backend, tmp_path):
  out = tmp_path / backend
  ds = sweep.run_sweep(resources.resolve_sweep(SWEEP), out,
                       sweep.SweepOptions(backend=backend, quiet=True), n_ic=N_IC)
  assert ds.attrs["backend"] == backend and int(ds["unstable"].sum()) == 0
  n = ds["success"].size
  assert n >= 128
  result = crosscheck.crosscheck(out, samples=n, quiet=True)
  print(crosscheck.report(result))  # the table, for the run's log (pytest -s or -rA)
  assert result["check_backend"] == "mujoco" and result["n_samples"] == n
  assert result["profile"] == physics.DEFAULT_PROFILE
  failed = [c for c in result["checks"] if c["verdict"] == "fail"]
  assert not failed, f"{backend} vs CPU MuJoCo: {failed}"
  assert result["outcomes"]["unstable_check"] == 0
