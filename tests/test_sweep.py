"""Sweeps: end-to-end on CPU, resume after SIGKILL, compile-once, and sweep-file validation."""

import argparse
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from conftest import count_compiles
from mjx_sidewind import plots, sweep
from mjx_sidewind.sweep_file import load_sweep, parse_sweep

POSTS_CI = "sweeps/posts_G_spacing_ci.toml"
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# A tiny MJX sweep: 2 G x 2 ICs, 2 cycles at omega = 2 Hz (250 steps each), batches of 2.
TINY_MJX = """
description = "tiny MJX sweep"
terrain = "flat"
n_cycles = 2
[initial_conditions]
n = 2
[fixed]
omega = 2.0
[grid]
G = [0.0, 1.0]
"""


def _open(path):
  with xr.open_dataset(path) as ds:
    return ds.load()


def test_posts_sweep_end_to_end(tmp_path):
  out = tmp_path / "posts"
  sweep.run_sweep(os.path.join(ROOT, POSTS_CI), out, backend="mujoco", quiet=True)
  ds = _open(out / "results.nc")
  assert dict(ds.sizes) == {"G": 2, "spacing": 2, "ic": 2, "cycle": 2}
  np.testing.assert_allclose(ds["G"], [0.0, 1.0])
  np.testing.assert_allclose(ds["spacing"], [0.6, 0.8])
  for var in ("success", "cycles_to_traverse", "reorientation_deg", "speed_bl_per_cycle",
              "cost_of_transport", "wavelength_m", "unstable"):
    assert ds[var].dims == ("G", "spacing", "ic")
  assert ds["cell_traverse_probability"].dims == ("G", "spacing")
  for attr in ("sweep_file", "mjx_sidewind_version", "jax_version", "mujoco_version", "device",
               "git_revision"):
    assert ds.attrs[attr]
  assert "posts_G_spacing_ci" in ds.attrs["sweep_source"]
  figures = tmp_path / "figures"
  assert plots.run_cli(argparse.Namespace(dir=str(out), out=str(figures))) == 0
  names = {p.name for p in figures.iterdir()}
  for stem in ("traverse_heatmap", "traverse_vs_spacing", "speed_cot_vs_G",
               "traverse_distributions"):
    assert f"{stem}.png" in names and f"{stem}.svg" in names


def _sweep_cmd(out):
  return [sys.executable, "-m", "mjx_sidewind.cli", "sweep", POSTS_CI, "--out", str(out),
          "--backend", "mujoco", "--batch-size", "2", "--quiet"]


def test_sigkill_then_resume_matches_uninterrupted(tmp_path):
  full, killed = tmp_path / "full", tmp_path / "killed"
  subprocess.run(_sweep_cmd(full), cwd=ROOT, check=True, timeout=600)
  proc = subprocess.Popen(_sweep_cmd(killed), cwd=ROOT)
  batches = killed / "batches"
  deadline = time.time() + 600
  while time.time() < deadline and proc.poll() is None:
    if batches.exists() and any(batches.glob("*.npz")):
      break
    time.sleep(0.2)
  assert proc.poll() is None, "the sweep finished before it could be killed"
  os.kill(proc.pid, signal.SIGKILL)
  proc.wait()
  done = len(list(batches.glob("*.npz")))
  assert 1 <= done < 4 and not (killed / "results.nc").exists()
  subprocess.run(_sweep_cmd(killed), cwd=ROOT, check=True, timeout=600)
  a, b = _open(full / "results.nc"), _open(killed / "results.nc")
  for name in a.data_vars:
    np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


def test_different_sweep_into_same_dir_is_refused(tmp_path):
  out = tmp_path / "run"
  first = tmp_path / "a.toml"
  first.write_text(TINY_MJX)
  sweep.run_sweep(first, out, backend="mujoco", quiet=True)
  second = tmp_path / "b.toml"
  second.write_text(TINY_MJX.replace("G = [0.0, 1.0]", "G = [0.0, 0.5]"))
  with pytest.raises(ValueError, match="different sweep"):
    sweep.run_sweep(second, out, backend="mujoco", quiet=True)


@pytest.mark.parametrize("text, key", [
    (TINY_MJX.replace("n_cycles = 2", "n_cycle = 2"), "n_cycle"),
    (TINY_MJX.replace("G = [0.0, 1.0]", "G = [0.0, -1.0]"), "G"),
    (TINY_MJX.replace('terrain = "flat"', 'terrain = "sand"'), "terrain"),
    (TINY_MJX.replace("n = 2", "n = 0"), "n"),
])
def test_bad_sweep_file_names_the_key(text, key):
  with pytest.raises(ValueError, match=key):
    parse_sweep(text, "test.toml")


def test_mjx_sweep_compiles_once(tmp_path):
  """Batch 0 compiles; batch 1 (another cell, other G and ICs) reuses it."""
  path = tmp_path / "tiny.toml"
  path.write_text(TINY_MJX)
  run = sweep.SweepRun(load_sweep(path), tmp_path / "out", backend="mjx", batch_size=2,
                       quiet=True)
  assert run.n_batches == 2
  run.run_batch(0)
  assert count_compiles(lambda: run.run_batch(1)) == 0
  ds = run.run()
  assert ds.sizes["G"] == 2 and ds.sizes["ic"] == 2
  assert bool(np.all(np.isfinite(ds["speed_bl_per_cycle"])))
