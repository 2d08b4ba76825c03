"""`mjx-sidewind sweep` and `plot`: sweep files, the results store, resume, compile-once, sharding.

Small on purpose: the posts CI sweep (2 G x 2 spacings x 2 ICs, 3 cycles) on CPU
MuJoCo, and a flat sweep on MJX with a 2 Hz gait (2 cycles of 240 steps) whose
cost is the compile; its cells zip G with the ground friction, so that one
compile serves episodes of other physical values too.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import jax
import numpy as np
import pytest
import xarray as xr

from conftest import EXECUTABLE_EVENTS
from mjx_sidewind import cli, provenance, store, sweep
from mjx_sidewind.sweep_file import load_sweep, parse_sweep
from mjx_sidewind.schema import EPISODE_METRICS
from mjx_sidewind.types import EpisodeMetrics

SWEEPS = Path(__file__).resolve().parents[1] / "sweeps"
POSTS_CI = SWEEPS / "posts_G_spacing_ci.toml"
DIMS = {row.name: row.dims for row in EPISODE_METRICS}  # beyond (grid..., ic)
CI_BATCH = "3"  # 8 episodes: batches of 3, 3 and 2 (+1 padding)
MJX_SWEEP = """
description = "flat ground, a 2 Hz gait: a tiny MJX horizon"
terrain = "flat"
n_cycles = 2
[initial_conditions]
n = 3
[fixed]
omega = 2.0
[grid]
cell = {G = [0.0, 0.5, 1.0], ground_friction = [0.7, 0.6, 0.5]}
"""
# On two host devices (XLA CPU pool enlarged, see SweepRun._device_batch_fn): compiles per
# batch, then batch 0 again with the two devices' halves swapped, which must give each
# episode back bit for bit.
TWO_DEVICES = """
import json, sys
import jax, numpy as np
from mjx_sidewind import sweep
from mjx_sidewind.sweep_file import load_sweep
compiles = []
jax.monitoring.register_event_duration_secs_listener(lambda e, *a, **k: compiles.append(e)
    if e in EVENTS else None)
run = sweep.open_run(load_sweep(sys.argv[1]), sys.argv[2],
                     sweep.SweepOptions(backend="mjx", batch_size=4, quiet=True))
per_batch = []
for k in range(run.n_batches):
  n = len(compiles)
  run.run_batch(k)
  per_batch.append(len(compiles) - n)
n = len(compiles)
order = run.episodes(0)
first, swapped = run.metrics(order), run.metrics(order[[2, 3, 0, 1]])
run.run()
print(json.dumps({"devices": jax.device_count(), "compiles_per_batch": per_batch,
                  "compiles_after": len(compiles) - n,
                  "swap_exact": all(np.array_equal(a[[2, 3, 0, 1]], b, equal_nan=True)
                                    for a, b in zip(first, swapped))}))
"""


def _sweep_cmd(*args) -> list[str]:
  return [sys.executable, "-m", "mjx_sidewind.cli", "sweep", *map(str, args)]


@pytest.fixture(scope="module")
def posts_run(tmp_path_factory):
  """The posts CI sweep, uninterrupted, in this process."""
  out = tmp_path_factory.mktemp("posts_ci")
  assert cli.main(["sweep", str(POSTS_CI), "--out", str(out), "--batch-size", CI_BATCH,
                   "--quiet"]) == 0
  return out


@pytest.fixture(scope="module", autouse=True)
def killed_run(tmp_path_factory):
  """The posts CI sweep in a subprocess, SIGKILLed as soon as its first batch file exists."""
  out = tmp_path_factory.mktemp("killed")
  proc = subprocess.Popen(_sweep_cmd(POSTS_CI, "--out", out, "--batch-size", CI_BATCH,
                                     "--quiet"), stderr=subprocess.PIPE, text=True)

  def watch():
    while proc.poll() is None and not list((out / store.BATCHES).glob("*.npz")):
      time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)

  watcher = threading.Thread(target=watch, daemon=True)
  watcher.start()
  yield out, proc, watcher
  proc.kill()


@pytest.fixture(scope="module", autouse=True)
def two_devices(tmp_path_factory):
  """The MJX sweep on 2 host devices in a subprocess, started with the module to overlap it."""
  root = tmp_path_factory.mktemp("mjx")
  (root / "tiny.toml").write_text(MJX_SWEEP)
  env = dict(os.environ, PJRT_NPROC="8", XLA_FLAGS=(
      os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip())
  script = f"EVENTS = {EXECUTABLE_EVENTS!r}\n" + TWO_DEVICES
  proc = subprocess.Popen([sys.executable, "-c", script, root / "tiny.toml", root / "two"],
                          env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
  yield root, proc
  proc.kill()


@pytest.fixture(scope="module")
def mjx_runs(two_devices):
  root, proc = two_devices
  out, err = proc.communicate(timeout=900)
  assert proc.returncode == 0, err
  return root, json.loads(out), xr.load_dataset(root / "two" / store.RESULTS)


@pytest.mark.parametrize("path", sorted(SWEEPS.glob("*.toml")), ids=lambda p: p.name)
def test_sweep_files_are_valid(path):
  s = load_sweep(path)
  assert s.description and s.n_ic >= 1
  if not path.stem.endswith("_ci"):
    assert (SWEEPS / f"{path.stem}_ci.toml").exists() or path.stem.startswith("large")


def test_paper_protocols():
  flat = load_sweep(SWEEPS / "flat_G.toml")
  assert flat.terrain == "flat" and flat.dims[0].values["G"] == (0.0, 0.25, 0.5, 0.75, 1.0,
                                                                   1.25, 1.5)
  posts = load_sweep(SWEEPS / "posts_G_spacing.toml")
  assert posts.dim_names == ("G", "spacing") and posts.n_cycles == 10
  assert posts.dims[1].values["spacing"] == (0.60, 0.65, 0.70, 0.75, 0.80)
  wave = load_sweep(SWEEPS / "posts_G_wavelength.toml")
  assert wave.dims[0].values == {"amp_h_deg": (82.5, 75.0, 67.5), "xi_h": (1.1, 1.0, 0.9)}
  assert wave.fixed["spacing"] == 0.70 and wave.dims[1].values["G"] == (0.0, 1.0)
  large = load_sweep(SWEEPS / "large_G_spacing.toml")
  g, d = (v for dim in large.dims for v in dim.values.values())
  assert (g[0], g[-1], d[0], d[-1]) == (0.0, 1.5, 0.5, 1.0) and len(g) * len(d) > 300
  assert large.n_ic >= 1000


@pytest.mark.parametrize("old, new, key", [
    ("[grid]\nG =", "[grid]\nGx =", "grid.Gx"),
    ("seed = 0", "sed = 0", "initial_conditions.sed"),
    ("n_cycles = 3", "n_cycle = 3", "'n_cycle'"),
    ("G = [0.0, 1.0]", "G = [0.0, 4.0]", "grid.G[1]"),
    ("spacing = [0.60, 0.80]", "spacing = {start = 0.6, stop = 0.8}", "grid.spacing"),
    ("distance = [0.3, 0.35]", "distance = [0.3]", "initial_conditions.distance"),
    ('terrain = "posts"', 'terrain = "sand"', "terrain"),
    ("n_cycles = 3", "n_cycles = 3\ndt = 0.008", "dt"),
])
def test_bad_key_is_rejected_naming_it(old, new, key, tmp_path, capsys):
  text = POSTS_CI.read_text()
  assert old in text
  bad = tmp_path / "bad.toml"
  bad.write_text(text.replace(old, new))
  with pytest.raises(ValueError, match=f"bad.toml: .*{key}".replace("[", r"\[")):
    parse_sweep(bad.read_text(), "bad.toml")
  assert cli.main(["sweep", str(bad), "--out", str(tmp_path / "out")]) == 2
  assert key in capsys.readouterr().err
  assert not (tmp_path / "out").exists()


def test_time_step_from_the_file_or_the_command_line():
  """A sweep's dt (file key or --dt) reaches its numerics, its identity and its record."""
  text = POSTS_CI.read_text()
  default, from_file = parse_sweep(text), parse_sweep(
      text.replace("n_cycles = 3", "n_cycles = 3\ndt = 0.003"))
  flag = parse_sweep(text, dt=0.003)
  assert default.sim_config().dt == 0.002 and from_file.sim_config().dt == 0.003
  assert flag.sim_config().dt == 0.003 and flag.overrides == {"dt": 0.003}
  assert store.physics_record(flag)["sim"]["dt"] == 0.003
  assert len({store.sweep_identity(s) for s in (default, from_file, flag)}) == 3
  with pytest.raises(ValueError, match=r"--dt = 0.01 is outside the allowed range \(0, 0.003\]"):
    parse_sweep(text, dt=0.01)


def test_end_to_end_dataset_and_figures(posts_run, capsys):
  ds = xr.open_dataset(posts_run / store.RESULTS)
  assert dict(ds.sizes) == {"G": 2, "spacing": 2, "ic": 2, "cycle": 2, "module": 12}
  np.testing.assert_array_equal(ds["G"], [0.0, 1.0])
  np.testing.assert_array_equal(ds["spacing"], [0.6, 0.8])
  np.testing.assert_array_equal(ds["cycle"], [2, 3])
  for name in EpisodeMetrics._fields:
    assert ds[name].dims == ("G", "spacing", "ic", *DIMS[name])
    assert "units" in ds[name].attrs
  for name in ("ic_distance", "ic_attack_angle_deg", "ic_lattice_offset", "ic_phase"):
    assert ds[name].dims == ("G", "spacing", "ic")
  assert float(ds["ic_distance"].min()) >= 0.3 and float(ds["ic_distance"].max()) <= 0.35
  for name in ("cell_traverse_probability", "cell_traverse_probability_ci_low",
               "cell_cycles_to_traverse_mean", "cell_speed_bl_per_cycle", "travel_offset_deg"):
    assert ds[name].dims == ("G", "spacing")
  np.testing.assert_array_equal(ds["cell_n_success"], ds["success"].sum("ic"))
  assert ds.attrs["sweep_file"] == POSTS_CI.read_text()
  for key in ("mjx_sidewind_version", "jax_version", "mujoco_version", "device",
              "git_revision", "omega_hz", "backend"):
    assert ds.attrs[key] != ""
  assert ds.attrs["batch_size"] == int(CI_BATCH)
  assert len(list((posts_run / store.BATCHES).glob("*.npz"))) == 3

  assert cli.main(["plot", str(posts_run)]) == 0
  for name in ("traverse_heatmap", "traverse_vs_spacing", "speed_cot_vs_G",
               "traverse_distributions"):
    for fmt in ("png", "svg"):
      assert (posts_run / "figures" / f"{name}.{fmt}").stat().st_size > 1000
  assert "traverse_heatmap.png" in capsys.readouterr().out


def test_sigkill_then_resume_matches_uninterrupted(killed_run, posts_run, capsys):
  out, proc, watcher = killed_run
  watcher.join(timeout=600)
  assert proc.wait(timeout=60) == -signal.SIGKILL, proc.stderr.read()
  done = len(list((out / store.BATCHES).glob("*.npz")))
  assert 1 <= done < 3 and not (out / store.RESULTS).exists()

  assert cli.main(["sweep", str(POSTS_CI), "--out", str(out)]) == 0  # batch size recorded
  assert "steps/s" in capsys.readouterr().err  # the progress bar
  resumed, ref = xr.load_dataset(out / store.RESULTS), xr.load_dataset(posts_run / store.RESULTS)
  for ds in (resumed, ref):  # the start time and command line (--out) differ
    ds.attrs = {k: v for k, v in ds.attrs.items() if k not in provenance.PROCESS_ATTRS}
  xr.testing.assert_identical(resumed, ref)


def test_other_sweep_into_same_dir_is_refused(posts_run, capsys):
  before = sorted(p.name for p in (posts_run / store.BATCHES).iterdir())
  for args, message in (
      ([str(SWEEPS / "flat_G_ci.toml")], "holds a different sweep"),
      ([str(POSTS_CI), "--n-ic", "3"], "was started with no overrides, this command gives "
       "--n-ic 3 (settings differ in n_ic): resume with the flags it was started with"),
      ([str(POSTS_CI), "--batch-size", "4"], "was started with --batch-size 3")):
    assert cli.main(["sweep", *args, "--out", str(posts_run)]) == 2
    err = capsys.readouterr().err
    assert f"{posts_run} {message}" in err
  assert sorted(p.name for p in (posts_run / store.BATCHES).iterdir()) == before


def test_batch_out_of_device_memory_names_batch_size(tmp_path, capsys, monkeypatch):
  """XLA's out-of-memory error becomes an exit 2 that names --batch-size and a smaller one."""
  def out_of_memory(self, *args, **kwargs):
    raise jax.errors.JaxRuntimeError("RESOURCE_EXHAUSTED: Out of memory while trying to "
                                     "allocate 158.59GiB")
  monkeypatch.setattr(sweep.ex.Experiment, "run", out_of_memory)
  (tmp_path / "tiny.toml").write_text(MJX_SWEEP)
  args = ["sweep", str(tmp_path / "tiny.toml"), "--backend", "mjx", "--batch-size", "8",
          "--out", str(tmp_path / "run"), "--quiet"]
  assert cli.main(args) == 2
  err = capsys.readouterr().err
  assert "--batch-size = 8" in err and "smaller --batch-size, e.g. 2" in err
  assert "158.59GiB" in err


def test_other_solver_settings_refused_while_batches_are_pending(posts_run, tmp_path, capsys):
  """A DIR whose manifest records other model/solver settings (here 8 line-search steps)
  only warns once finished, and refuses to add batches while any is missing."""
  finished = tmp_path / "finished"
  shutil.copytree(posts_run, finished)
  manifest = json.loads((finished / store.MANIFEST).read_text())
  manifest["physics"]["sim"]["ls_iterations"] = 8
  (finished / store.MANIFEST).write_text(json.dumps(store.seal_manifest(manifest)))
  with pytest.warns(UserWarning, match="sim.ls_iterations"):
    assert cli.main(["sweep", str(POSTS_CI), "--out", str(finished), "--quiet"]) == 0
  next(iter(sorted((finished / store.BATCHES).glob("*.npz")))).unlink()
  assert cli.main(["sweep", str(POSTS_CI), "--out", str(finished), "--quiet"]) == 2
  assert "sim.ls_iterations" in capsys.readouterr().err
  # the dataset names the settings its batches ran with, not this version's
  assert json.loads(xr.load_dataset(finished / store.RESULTS).attrs["sim_config"])[
      "ls_iterations"] == 8


@pytest.mark.slow  # with test_sharded_over_two_devices, an MJX sweep's 46 s on 2 cores; values that compile nothing stay in the CPU lane (test_physical, test_sweep_physical)
def test_batch_function_compiles_once(mjx_runs):
  _, info, ds = mjx_runs
  assert info["compiles_per_batch"] == [1, 0, 0]  # 9 episodes of 3 cells in batches of 4
  assert info["compiles_after"] == 0
  assert ds.attrs["n_samples"] == 40 and ds.attrs["sample_every"] == 12


@pytest.mark.slow  # the MJX sweep of test_batch_function_compiles_once
def test_sharded_over_two_devices(mjx_runs):
  """2 devices: each device's slice runs alone and comes back in order; same inputs as 1 device.

  The episodes are not compared with a 1-device run: XLA compiles the 2-device
  program differently (last-bit float32 differences from the first step), which
  contact dynamics amplify (see sweep.py).
  """
  root, info, two = mjx_runs
  assert info["devices"] == 2 and two.attrs["n_devices"] == 2 and info["swap_exact"]
  one = sweep.open_run(load_sweep(root / "tiny.toml"), root / "one",
                       sweep.SweepOptions(backend="mjx", batch_size=4, quiet=True))
  assert one.n_devices == 1
  for name, draws in one.draws.items():
    np.testing.assert_array_equal(two[f"ic_{name}"].values.reshape(draws.shape), draws)
  assert np.all(np.isfinite(two["speed_m_per_cycle"])) and not np.any(two["unstable"])
