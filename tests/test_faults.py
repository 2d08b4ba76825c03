"""Fault injection: damaged, swapped and foreign files, unwritable and full destinations,
wrong types. Each case asserts the exit status, the message (what failed and where) and
that no data was lost or mislabeled.

One tiny flat sweep (2 cells x 2 ICs, 2 cycles of a 2 Hz gait, CPU MuJoCo, batches of 2)
runs once per module; each test works on a copy of its directory. Read-only and full
destinations use a small tmpfs where the machine allows mounting one (root), chmod
otherwise, and are skipped with the reason where neither works.
"""

import ast
import concurrent.futures
import contextlib
import errno
import io
import json
import os
import shutil
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import xarray as xr

from mjx_sidewind import (cli, crosscheck, experiments, resources, show, sweep,
                          sweep_file, tune)
from mjx_sidewind import calibrate as calibrate_lib
from mjx_sidewind.cli import plot as plot_command
from mjx_sidewind import store as store_lib
from mjx_sidewind import terrain_experiment as te
from mjx_sidewind.types import EpisodeMetrics, TerrainMetrics

FLAT = """
description = "two flat cells"
terrain = "flat"
n_cycles = 2
[initial_conditions]
n = 2
[fixed]
omega = 2.0
[grid]
G = [0.0, 1.0]
"""
OTHER_G = FLAT.replace("G = [0.0, 1.0]", "G = [0.5, 1.5]")
SWEEP_ARGS = ("--backend", "mujoco", "--batch-size", "2")
PAGE = 4096


@pytest.fixture(scope="module")
def store(tmp_path_factory):
  """(sweep file, finished results directory, its dataset), made once."""
  root = tmp_path_factory.mktemp("store")
  (root / "flat.toml").write_text(FLAT)
  (root / "other.toml").write_text(OTHER_G)
  out = root / "D"
  assert cli.main(["sweep", str(root / "flat.toml"), "--out", str(out), *SWEEP_ARGS,
                   "--quiet"]) == 0
  return root / "flat.toml", out, xr.load_dataset(out / store_lib.RESULTS)


@pytest.fixture
def copy(store, tmp_path):
  """A copy of the finished store, and the sweep file beside it."""
  file, out, _ = store
  shutil.copy(file, tmp_path / file.name)
  shutil.copy(file.with_name("other.toml"), tmp_path / "other.toml")
  return tmp_path / file.name, Path(shutil.copytree(out, tmp_path / "D"))


def _sweep(file, out, *extra) -> int:
  return cli.main(["sweep", str(file), "--out", str(out), *SWEEP_ARGS, *extra])


def _batch(out: Path, k: int) -> Path:
  return out / store_lib.BATCHES / f"batch_{k:06d}.npz"


def _assert_same_data(out: Path, original: xr.Dataset) -> None:
  ds = xr.load_dataset(out / store_lib.RESULTS)
  np.testing.assert_array_equal(ds["G"].values, original["G"].values)
  for name in EpisodeMetrics._fields:
    np.testing.assert_array_equal(ds[name].values, original[name].values, err_msg=name)


def _mount(path: Path, size: int) -> Path:
  """A tmpfs of `size` bytes at `path`; skips the test where none can be mounted."""
  path.mkdir()
  if os.geteuid() != 0:
    pytest.skip("needs root to mount a small tmpfs")
  done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                        capture_output=True, text=True)
  if done.returncode:
    pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
  return path


@contextlib.contextmanager
def _read_only(directory: Path):
  """`directory` made read-only: a read-only tmpfs copy as root, chmod otherwise."""
  if os.geteuid() != 0:
    os.chmod(directory, 0o555)
    try:
      yield directory
    finally:
      os.chmod(directory, 0o755)
    return
  mount = _mount(directory.with_name(directory.name + "_ro"), 1 << 20)
  try:
    shutil.copytree(directory, mount, dirs_exist_ok=True)
    subprocess.run(["mount", "-o", "remount,ro", str(mount)], check=True)
    yield mount
  finally:
    subprocess.run(["umount", str(mount)], check=True)


# --- 1. silently wrong data ---------------------------------------------------------------
def test_missing_manifest_with_another_sweeps_batches_is_refused(copy, capsys):
  file, out = copy
  before = {p.name: p.read_bytes() for p in (out / store_lib.BATCHES).iterdir()}
  (out / store_lib.MANIFEST).unlink()
  (out / store_lib.RESULTS).unlink()
  assert _sweep(file.with_name("other.toml"), out, "--quiet") == 2
  err = capsys.readouterr().err
  assert f"{out} has no manifest.json" in err and "batch_000000.npz: of another sweep" in err
  assert not (out / store_lib.MANIFEST).exists() and not (out / store_lib.RESULTS).exists()
  assert {p.name: p.read_bytes() for p in (out / store_lib.BATCHES).iterdir()} == before


def test_missing_manifest_with_this_sweeps_batches_is_adopted(copy, store, capsys):
  file, out = copy
  (out / store_lib.MANIFEST).unlink()
  (out / store_lib.RESULTS).unlink()
  assert cli.main(["sweep", str(file), "--out", str(out)]) == 0  # batch size from the batches
  err = capsys.readouterr().err
  assert "its 2 batch files are of this sweep" in err and "0 new episodes" in err
  _assert_same_data(out, store[2])


def test_swapped_batch_file_is_refused_by_crosscheck_and_rerun_on_resume(copy, store, capsys):
  file, out = copy
  shutil.copy(_batch(out, 0), _batch(out, 1))
  with pytest.warns(UserWarning, match="batch_000001.npz: holds 2 episodes from 0"):
    assert cli.main(["crosscheck", str(out), "--samples", "2", "--quiet"]) == 2
  err = capsys.readouterr().err
  assert "batch_000001.npz: holds 2 episodes from 0, batch 1 is 2 from 2" in err
  assert "rerun its `mjx-sidewind sweep flat.toml" in err
  with pytest.warns(UserWarning, match="batch_000001.npz: holds 2 episodes from 0"):
    assert _sweep(file, out) == 0
  assert "2 new episodes" in capsys.readouterr().err
  _assert_same_data(out, store[2])


@pytest.mark.parametrize("command", ["crosscheck", "plot"])
def test_edited_results_are_refused_by_its_readers(copy, command, capsys):
  """Speeds edited x3 in results.nc: refused, never drawn (plot drew it, exit 0, at
  de6f166)."""
  _, out = copy
  ds = xr.load_dataset(out / store_lib.RESULTS)
  ds["speed_m_per_cycle"] *= 3
  ds.to_netcdf(out / store_lib.RESULTS, engine="h5netcdf")
  assert cli.main([command, str(out), "--quiet"] if command == "crosscheck"
                  else [command, str(out)]) == 2
  assert "results.nc was not made from the batch files beside it (speed_m_per_cycle" in (
      capsys.readouterr().err)
  assert not (out / "figures").exists()


def test_results_of_another_sweep_are_refused_by_plot(copy, tmp_path, capsys):
  """A results.nc copied from another sweep's directory into this one: refused, naming it
  (plot drew it as this sweep's, exit 0, at de6f166)."""
  file, out = copy
  other = tmp_path / "other"
  assert cli.main(["sweep", str(file.with_name("other.toml")), "--out", str(other),
                   *SWEEP_ARGS, "--quiet"]) == 0
  shutil.copy(other / store_lib.RESULTS, out / store_lib.RESULTS)
  assert cli.main(["plot", str(out)]) == 2
  assert f"{out / store_lib.RESULTS} was not made from the batch files beside it" in (
      capsys.readouterr().err)
  assert not (out / "figures").exists()


def test_edited_batch_metrics_fail_their_checksum(copy):
  _, out = copy
  with np.load(_batch(out, 1)) as z:
    arrays = dict(z)
  arrays["speed_m_per_cycle"] = arrays["speed_m_per_cycle"] + 1.0
  np.savez(_batch(out, 1), **arrays)
  with pytest.raises(store_lib.BatchFileError, match="batch_000001.npz: its metrics do not match"):
    store_lib.read_batch(_batch(out, 1))


# --- 2. corrupt batch files ---------------------------------------------------------------
def _truncate(path):
  path.write_bytes(path.read_bytes()[:len(path.read_bytes()) // 2])


def _field_less(path):
  np.savez(path, x=np.zeros(2))


def _metrics_only(path):  # a batch file of the earlier layout: no identity record
  with np.load(path) as z:
    np.savez(path, **{k: z[k] for k in z.files if k != store_lib.IDENTITY})


def _pickled(path):
  np.savez(path, identity=np.array([{"a": 1}], dtype=object))


@pytest.mark.parametrize("damage, message", [
    (_truncate, "not a readable batch file"),
    (lambda p: p.write_bytes(b""), "not a readable batch file"),
    (lambda p: p.write_bytes(np.random.default_rng(0).bytes(3000)), "not a readable batch"),
    (_field_less, "no identity record"),
    (_metrics_only, "no identity record"),
    (_pickled, "not a readable batch file"),
], ids=["truncated", "empty", "random", "field-less", "no-identity", "pickled"])
def test_corrupt_batch_file_is_named(copy, damage, message):
  _, out = copy
  damage(_batch(out, 1))
  with pytest.raises(store_lib.BatchFileError, match=f"batch_000001.npz: {message}"):
    store_lib.read_batch(_batch(out, 1))


def test_truncated_batch_file_is_rerun_on_resume(copy, store, capsys):
  file, out = copy
  _truncate(_batch(out, 0))
  with pytest.warns(UserWarning, match="batch_000000.npz: not a readable batch file.*re-run"):
    assert _sweep(file, out) == 0
  assert "2 new episodes" in capsys.readouterr().err
  _assert_same_data(out, store[2])


# --- 3. results lost at the last step -------------------------------------------------------
def test_show_save_under_a_file_is_exit_3_as_sweep_out_is(tmp_path, capsys):
  """`show --save afile/t.nc` with `afile` a file: exit 3, "a file is in the way", as
  `sweep --out` says it (at de6f166: exit 2, "folder ... does not exist")."""
  (tmp_path / "afile").write_text("x")
  assert cli.main(["show", "--save", str(tmp_path / "afile" / "t.nc"), "--cycles", "2"]) == 3
  assert (f"--save {tmp_path / 'afile' / 't.nc'}: a file is in the way of folder "
          f"{tmp_path / 'afile'}") in capsys.readouterr().err


def test_tune_figure_destination_is_checked_before_tuning(capsys):
  assert cli.main(["tune", "--iterations", "1", "--figure", "/nonexistent_dir/fig.png"]) == 2
  out = capsys.readouterr()
  assert "--figure /nonexistent_dir/fig.png: folder /nonexistent_dir does not exist" in out.err
  assert "iter" not in out.out


def test_tune_prints_its_result_before_drawing_the_figure(tmp_path, monkeypatch, capsys):
  """The tuning itself replaced by a canned result: the order is what is tested."""
  result = {"history": [], "steps_per_iteration": 0, "params_initial": {}, "params_final": {}}
  monkeypatch.setattr(tune.Tuner, "__init__", lambda self, *a, **k: None)
  monkeypatch.setattr(tune.Tuner, "run", lambda self, log: dict(result))
  monkeypatch.setattr(tune.Tuner, "heldout_metric", lambda self, p, b: (1.5, "speed"))

  def fail(*_):
    raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "fig.png"))
  monkeypatch.setattr(tune, "plot_history", fail)
  assert cli.main(["tune", "--json", "--figure", str(tmp_path / "fig.png")]) == 3
  out = capsys.readouterr()
  assert json.loads(out.out)["heldout_metric_final"] == 1.5
  assert f"No space left on device: {tmp_path / 'fig.png'}" in out.err


def test_crosscheck_of_a_read_only_sweep_fails_before_rerunning(copy, capsys):
  _, out = copy
  with _read_only(out) as ro:
    assert cli.main(["crosscheck", str(ro), "--samples", "2"]) == 3
  err = capsys.readouterr().err
  assert "cannot write there" in err and "re-running" not in err


# --- 4. exit codes ---------------------------------------------------------------------------
@pytest.mark.parametrize("error, status, message", [
    (ValueError("bad --x"), 2, "mjx-sidewind: error: bad --x"),
    (PermissionError(errno.EACCES, "Permission denied", "/x/y"), 3,
     "mjx-sidewind: error: Permission denied: /x/y"),
    (ConnectionError("no Ray cluster at 10.0.0.1:6379"), 3, "no Ray cluster at 10.0.0.1:6379"),
    (ZeroDivisionError("float division by zero"), 4,
     "unexpected error (a bug, please report it): ZeroDivisionError: float division by zero"),
    (KeyboardInterrupt(), 130, "mjx-sidewind: interrupted"),
])
def test_each_failure_has_its_exit_status_and_one_line(error, status, message, monkeypatch,
                                                       capsys, tmp_path):
  def fail(args):
    raise error
  monkeypatch.setattr(plot_command, "execute", fail)
  assert cli.main(["plot", str(tmp_path)]) == status
  err = capsys.readouterr().err
  assert message in err and "Traceback" not in err and err.count("\n") == 1
  assert cli.main(["plot", str(tmp_path), "--debug"]) == status
  assert "Traceback (most recent call last)" in capsys.readouterr().err


def test_crosscheck_disagreement_exits_1_and_crash_does_not(copy, monkeypatch, capsys):
  _, out = copy
  monkeypatch.setattr(crosscheck, "crosscheck", lambda *a, **k: {"passed": False})
  assert cli.main(["crosscheck", str(out), "--json"]) == 1
  assert json.loads(capsys.readouterr().out) == {"passed": False}

  def crash(*a, **k):
    raise KeyError("speed")
  monkeypatch.setattr(crosscheck, "crosscheck", crash)
  assert cli.main(["crosscheck", str(out)]) == 4


# --- 5. filesystem errors -----------------------------------------------------------------------
@pytest.mark.parametrize("where", ["file", "under a file"])
def test_out_that_cannot_be_a_directory_exits_3_before_calibrating(where, copy, monkeypatch,
                                                                    capsys):
  file, _ = copy
  blocker = file.with_name("blocker")
  blocker.write_text("")
  out = blocker if where == "file" else blocker / "D"
  monkeypatch.setattr(sweep, "travel_offsets",
                      lambda *a: pytest.fail("calibrated before checking --out"))
  assert _sweep(file, out, "--quiet") == 3
  err = capsys.readouterr().err
  assert f"error: a file is in the way of this directory: {out}\n" == err.removeprefix(
      "mjx-sidewind: ")


def test_out_read_only_exits_3_naming_it(copy, capsys):
  file, out = copy
  empty = out.with_name("empty")
  empty.mkdir()
  with _read_only(empty) as ro:
    assert _sweep(file, ro / "D", "--quiet") == 3
  assert f"--out {ro / 'D' / store_lib.BATCHES}: cannot write there" in capsys.readouterr().err


def test_plot_out_a_file_exits_3(copy, capsys):
  _, out = copy
  (out / "figs").write_text("")
  assert cli.main(["plot", str(out), "--out", str(out / "figs")]) == 3
  assert f"--out {out / 'figs'}: cannot write there" in capsys.readouterr().err


def test_full_disk_exits_3_naming_the_file_and_leaves_no_temporary_file(copy, store, tmp_path,
                                                                         capsys):
  file, out = copy
  assert (out / store_lib.RESULTS).stat().st_size > 2 * PAGE  # the results cannot fit
  (out / store_lib.RESULTS).unlink()
  pages = sum(-(-p.stat().st_size // PAGE) for p in out.rglob("*") if p.is_file())
  disk = _mount(tmp_path / "small", (pages + 2) * PAGE)
  try:
    shutil.copytree(out, disk / "D")
    assert _sweep(file, disk / "D", "--quiet") == 3
    assert f"No space left on device: {disk / 'D' / store_lib.RESULTS}\n" in (
        capsys.readouterr().err)
    left = sorted(p.name for p in (disk / "D").iterdir())
    assert left == ["batches", "manifest.json"]  # no results.nc.*.tmp
    for k in (0, 1):
      assert _batch(disk / "D", k).read_bytes() == _batch(out, k).read_bytes()
  finally:
    subprocess.run(["umount", str(disk)], check=True)


def test_failed_atomic_write_removes_its_temporary_file(tmp_path):
  def full(f):
    f.write(b"partial")
    raise OSError(errno.ENOSPC, "No space left on device")
  with pytest.raises(OSError, match="No space left"):
    store_lib.atomic_write(tmp_path / "results.nc", full)
  assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("damage, message", [
    (lambda p: p.write_bytes(p.read_bytes()[:1000]), "not a readable netCDF dataset"),
    (lambda p: xr.Dataset({"x": ("t", [1.0])}).to_netcdf(p, engine="h5netcdf"),
     "not a sweep dataset (no success, cell_n_episodes, terrain, n_ic, sweep_file)"),
], ids=["truncated", "foreign"])
def test_damaged_results_are_named_by_plot_and_crosscheck(damage, message, copy, capsys):
  _, out = copy
  damage(out / store_lib.RESULTS)
  for command in (["plot", str(out)], ["crosscheck", str(out), "--quiet"]):
    assert cli.main(command) == 2
    assert f"{out / store_lib.RESULTS}: {message}" in capsys.readouterr().err


@pytest.mark.parametrize("text, message", [
    ("[1, 2]", "not a sweep manifest (a JSON list, not an object)"),
    ("{not json", "not a sweep manifest (not UTF-8 JSON"),
    (b"\xff\xfe", "not a sweep manifest (not UTF-8 JSON"),
    ("drop sweep_id", "not a sweep manifest (no sweep_id)"),
], ids=["list", "not-json", "not-utf8", "key-missing"])
def test_damaged_manifest_is_named(text, message, copy, capsys):
  file, out = copy
  path = out / store_lib.MANIFEST
  if text == "drop sweep_id":
    manifest = json.loads(path.read_text())
    del manifest["sweep_id"]
    path.write_text(json.dumps(manifest))
  else:
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
  for command in (["sweep", str(file), "--out", str(out), "--quiet"],
                  ["crosscheck", str(out), "--quiet"]):
    assert cli.main(command) == 2
    assert f"{path}: {message}" in capsys.readouterr().err


def test_ctrl_c_in_run_exits_130(monkeypatch, capsys):
  def interrupt(*a, **k):
    raise KeyboardInterrupt
  monkeypatch.setattr(experiments.Experiment, "run", interrupt)
  assert cli.main(["run", "--backend", "mujoco", "--cycles", "2", "--n-ic", "1",
                   "--omega", "2"]) == 130
  err = capsys.readouterr().err
  assert "mjx-sidewind: interrupted" in err and "Traceback" not in err


# --- 6. crashes on allowed values ------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["--params", "amp_h", "--start-G", "nan"], "--start-G = nan is outside the allowed range"),
    (["--params", "G", "--start-amp-h", "200"],
     "--start-amp-h (deg) = 200.0 is outside the allowed range [0, 90]"),
    (["--params", "amp_h", "--start-amp-h", "10"],
     "--start-amp-h (deg) = 10.0 is outside the allowed range [20, 82.5]"),
    (["--params", "G", "--start-G", "5"], "--start-G = 5.0 is outside the allowed range [0, 1.5]"),
], ids=["G-nan", "amp-200", "amp-below-bounds", "G-5"])
def test_tune_start_is_validated_before_tuning(args, message, capsys):
  assert cli.main(["tune", "--iterations", "1", *args]) == 2
  assert message in capsys.readouterr().err


def test_sweep_with_zero_amplitudes_needs_omega(tmp_path, capsys):
  path = tmp_path / "still.toml"
  path.write_text(FLAT.replace("omega = 2.0", "amp_h_deg = 0\namp_v_deg = 0"))
  assert _sweep(path, tmp_path / "D", "--quiet") == 2
  err = capsys.readouterr().err
  assert "still.toml: the gait's amplitudes amp_h and amp_v are both 0" in err
  assert "fixed.omega" in err and not (tmp_path / "D" / store_lib.MANIFEST).exists()


# --- 7. coerced values ------------------------------------------------------------------------
@pytest.mark.parametrize("value, shown", [("true", "True"), ('"1.5"', "'1.5'")])
def test_sweep_file_omega_must_be_a_number(value, shown, tmp_path, capsys):
  path = tmp_path / "typed.toml"
  path.write_text(FLAT.replace("omega = 2.0", f"omega = {value}"))
  assert _sweep(path, tmp_path / "D", "--quiet") == 2
  assert f"typed.toml: fixed.omega must be a number, got {shown}" in capsys.readouterr().err


def test_batch_size_zero_is_refused(copy, capsys):
  file, out = copy
  assert cli.main(["sweep", str(file), "--out", str(out.with_name("new")), "--batch-size",
                   "0"]) == 2
  assert "batch_size (--batch-size) = 0 is outside the allowed range [1, 10000000]" in (
      capsys.readouterr().err)


def test_oversized_batch_is_said(copy, capsys):
  file, out = copy
  sweep.open_run(sweep_file.load_sweep(file), out.with_name("new"),
                 sweep.SweepOptions(backend="mujoco", batch_size=10))
  assert ("--batch-size 10 is larger than the sweep's 4 episodes: its one batch repeats the "
          "last episode 6 times") in capsys.readouterr().err


# --- 8. huge jobs ------------------------------------------------------------------------------
def test_huge_sweep_is_sized_and_refused_without_force(tmp_path, capsys):
  path = tmp_path / "huge.toml"
  path.write_text(FLAT.replace("n = 2", "n = 1000000").replace(
      "G = [0.0, 1.0]", "G = {start = 0.0, stop = 3.0, step = 0.003}"))
  assert _sweep(path, tmp_path / "D") == 2
  err = capsys.readouterr().err
  assert "1001000000 episodes x 480 steps = 4.8e+11 steps, about" in err
  assert "more than the 1e+11 steps started without --force" in err
  assert not (tmp_path / "D" / store_lib.MANIFEST).exists()


def test_huge_run_is_refused_without_force(capsys):
  assert cli.main(["run", "--backend", "mujoco", "--n-ic", "100000", "--cycles", "1000",
                   "--dt", "0.0005"]) == 2
  assert "steps started without --force" in capsys.readouterr().err


# --- 9. metadata ------------------------------------------------------------------------------
def test_rerun_with_new_description_and_old_dt_keeps_the_recorded_ones(copy, capsys):
  file, out = copy
  file.write_text(FLAT.replace("two flat cells", "a new title"))
  manifest = json.loads((out / store_lib.MANIFEST).read_text())
  manifest["physics"]["sim"]["dt"] = 0.004  # as if started under a version with another dt
  (out / store_lib.MANIFEST).write_text(json.dumps(store_lib.seal_manifest(manifest)))
  with pytest.warns(UserWarning, match="sim.dt"):
    assert _sweep(file, out) == 0
  assert "in its description or comments only" in capsys.readouterr().err
  ds = xr.load_dataset(out / store_lib.RESULTS)
  assert ds.attrs["title"] == "two flat cells" and "two flat cells" in ds.attrs["sweep_file"]
  assert ds.attrs["dt_s"] == json.loads(ds.attrs["sim_config"])["dt"] == 0.004


def test_empty_out_is_refused(copy, capsys):
  file, _ = copy
  assert cli.main(["sweep", str(file), "--out", ""]) == 2
  assert "--out must name a results directory, got an empty path" in capsys.readouterr().err


# --- 10. messages -----------------------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["--amp-h", "91"], "--amp-h (deg) = 91.0 is outside the allowed range [0, 90]"),
    (["--amp-h", "1", "--amp-v", "1"], "the gait frequency derived from the amplitudes and "
     "the reel speed (give --omega to choose one), Hz = "),
    (["--seed", "-1"], "--seed = -1 is outside the allowed range"),
], ids=["degrees", "derived-omega", "seed"])
def test_run_errors_name_the_flag(args, message, capsys):
  assert cli.main(["run", "--backend", "mujoco", *args]) == 2
  assert message in capsys.readouterr().err


def test_forgotten_n_ic_is_named(copy, capsys):
  file, out = copy
  new = out.with_name("new")
  sweep.open_run(sweep_file.load_sweep(file, n_ic=1), new,
                 sweep.SweepOptions(backend="mujoco", quiet=True))
  assert cli.main(["sweep", str(file), "--out", str(new), "--quiet"]) == 2
  err = capsys.readouterr().err
  assert f"{new} was started with --n-ic 1, this command gives none" in err
  assert "remove this one" not in err
  assert cli.main(["sweep", str(file), "--out", str(new), "--n-ic", "0"]) == 2
  assert "--n-ic = 0 is outside the allowed range" in capsys.readouterr().err


def test_non_utf8_sweep_file_is_named(tmp_path, capsys):
  path = tmp_path / "latin1.toml"
  path.write_bytes(FLAT.replace("two flat cells", "caf\xe9").encode("latin-1"))
  assert _sweep(path, tmp_path / "D") == 2
  assert f"sweep file {path}: not UTF-8 text" in capsys.readouterr().err


def test_run_json_is_strict_json():
  out = io.StringIO()
  with contextlib.redirect_stdout(out):
    assert cli.main(["run", "--backend", "mujoco", "--cycles", "2", "--n-ic", "1", "--omega",
                     "2", "--json"]) == 0

  def refuse(name):
    raise AssertionError(f"{name} in --json output")
  result = json.loads(out.getvalue(), parse_constant=refuse)
  assert result["speed_m_per_cycle_std"] == "n < 3"  # one episode: no spread


# --- 11. every write atomic, every destination checked first ------------------------------
def _direct_writes(path: Path) -> list[str]:
  """Calls in a module that write a file other than through `files.atomic_write`: open()
  and the writing methods of pathlib, matplotlib, xarray, numpy and Pillow, except inside a
  lambda handed to atomic_write (which writes into its temporary file)."""
  tree = ast.parse(path.read_text())
  handed = {id(node) for call in ast.walk(tree) if isinstance(call, ast.Call)
            and getattr(call.func, "id", getattr(call.func, "attr", None)) == "atomic_write"
            for arg in call.args if isinstance(arg, ast.Lambda) for node in ast.walk(arg)}
  return [f"{path.name}:{node.lineno} {name}" for node in ast.walk(tree)
          if isinstance(node, ast.Call) and id(node) not in handed
          and ((name := getattr(node.func, "attr", None)) in WRITING_METHODS
               or (name := getattr(node.func, "id", None)) == "open")]


WRITING_METHODS = ("write_text", "write_bytes", "savefig", "to_netcdf", "savez",
                   "savez_compressed", "save", "open")


def test_every_file_is_written_through_the_atomic_writer():
  package = Path(sweep.__file__).parent
  assert [w for p in sorted(package.rglob("*.py")) if p.name != "files.py"
          for w in _direct_writes(p)] == []


def test_show_save_onto_a_full_disk_exits_3_and_leaves_no_file(tmp_path, monkeypatch, capsys):
  """The episode's simulation replaced by a canned trajectory of 320 kB: the write is tested."""
  samples = np.random.default_rng(0).random((1000, 40))
  monkeypatch.setattr(show, "simulate", lambda ep: (
      SimpleNamespace(time=samples[:, 0]),
      EpisodeMetrics(*(np.zeros(()) for _ in EpisodeMetrics._fields))))
  monkeypatch.setattr(show, "trajectory_dataset", lambda ep, traj, metrics: xr.Dataset(
      {"qpos": (("sample", "qpos_index"), samples)}))
  disk = _mount(tmp_path / "small", 2 * PAGE)
  try:
    assert cli.main(["show", "--backend", "mujoco", "--cycles", "2", "--n-ic", "1", "--omega",
                     "2", "--save", str(disk / "ep.nc")]) == 3
    err = capsys.readouterr().err
    assert f"mjx-sidewind: error: No space left on device: {disk / 'ep.nc'}\n" in err
    assert list(disk.iterdir()) == []
  finally:
    subprocess.run(["umount", str(disk)], check=True)


def test_calibrate_checkpoint_destination_is_checked_before_any_work(tmp_path, monkeypatch,
                                                                      capsys):
  monkeypatch.setattr(calibrate_lib.Calibration, "__init__",
                      lambda *a, **k: pytest.fail("calibrated before checking --checkpoint"))
  empty = tmp_path / "empty"
  empty.mkdir()
  with _read_only(empty) as ro:
    assert cli.main(["calibrate", "--quick", "--checkpoint", str(ro / "ck.json")]) == 3
  assert f"--checkpoint {ro / 'ck.json'}: folder {ro} is not writable" in (
      capsys.readouterr().err)


@pytest.mark.parametrize("value", ["nan", "-5", "0", "inf"])
def test_calibrate_max_objective_must_be_finite_and_positive(value, monkeypatch, capsys):
  monkeypatch.setattr(calibrate_lib.Calibration, "__init__",
                      lambda *a, **k: pytest.fail("calibrated before checking --max-objective"))
  assert cli.main(["calibrate", "--quick", "--max-objective", value]) == 2
  assert (f"--max-objective = {float(value)!r} is outside the allowed range (0, inf)"
          in capsys.readouterr().err)


# --- 12. resume trusts only what verifies -------------------------------------------------
def test_edited_manifest_value_is_refused_naming_the_key(copy, capsys):
  file, out = copy
  path = out / store_lib.MANIFEST
  manifest = json.loads(path.read_text())
  manifest["travel_offset_rad"] = [x + 0.1 for x in manifest["travel_offset_rad"]]
  path.write_text(json.dumps(manifest))
  _batch(out, 1).unlink()
  (out / store_lib.RESULTS).unlink()
  kept = _batch(out, 0).read_bytes()
  assert _sweep(file, out, "--quiet") == 2
  err = capsys.readouterr().err
  assert f"{path}: travel_offset_rad does not match the manifest's checksums" in err
  assert _batch(out, 0).read_bytes() == kept and not _batch(out, 1).exists()
  assert not (out / store_lib.RESULTS).exists()


# --- 13. terrain sweeps -----------------------------------------------------------------------
STEP = """
description = "two step cells"
terrain = "step"
n_cycles = 2
[initial_conditions]
n = 2
[grid]
G = [0.0, 1.0]
"""


@pytest.fixture
def terrain_runs(monkeypatch, tmp_path):
  """`mjx-sidewind terrain-sweep T.toml --out D --quiet` (the same as `sweep`) in tmp_path
  with the simulation replaced by canned metrics (the store around it is what is tested):
  an episode's metrics follow from its gait's G and its index in the batch, so a swapped
  batch shows; the flat-ground travel calibration is skipped; a cell of more than 64
  episodes fails the test before its terrains are drawn. Returns
  run(*flags, text=STEP, out=tmp_path / "D") -> exit status."""
  draw = te.TerrainExperiment.cell_terrain

  def guarded(self, seed, n, values):
    assert n <= 64, "a huge terrain sweep was started"
    return draw(self, seed, n, values)

  def canned(self, gaits, ic, backend, horizon, *args, **kwargs):
    G = np.asarray(gaits.G, float)
    n, samples = len(G), horizon[0]
    x = G + np.arange(n) / 10
    ok = G > 0.5
    return TerrainMetrics(
        progress_m_per_cycle=np.repeat(x[:, None], samples // te.SAMPLES_PER_CYCLE - 1, 1),
        mean_progress_m_per_cycle=x, crossed=ok, jammed=~ok, success=ok,
        cycles_to_cross=np.where(ok, 1.5, np.nan), heading_deviation_deg=x,
        cable_work_j=x + 1, cost_of_transport=x + 2,
        compliance_share=np.repeat(x[:, None], 11, 1) / 10, obstacle_contact_share=x / 10,
        unstable=np.zeros(n, bool), left_terrain=np.zeros(n, bool),
        slot_miss=np.zeros(n, bool), slot_clearance_m=np.full(n, np.inf),
        path_xy=np.stack([np.zeros((n, samples)),
                          np.linspace(-0.5, 1.0, samples) * (1 + x[:, None])], axis=-1))
  monkeypatch.setattr(te.TerrainExperiment, "cell_terrain", guarded)
  monkeypatch.setattr(te.TerrainExperiment, "run", canned)
  monkeypatch.setattr(te.TerrainExperiment, "travel_offset", lambda self, *a, **k: 0.0)

  def run(*flags, text=STEP, out=tmp_path / "D"):
    (tmp_path / "T.toml").write_text(text)
    return cli.main(["terrain-sweep", str(tmp_path / "T.toml"), "--out", str(out), "--quiet",
                     "--backend", "mujoco", *flags])
  return run


def _batch_files(out: Path) -> dict[str, bytes]:
  return {p.name: p.read_bytes() for p in (out / store_lib.BATCHES).iterdir()}


def _assert_same_terrain_data(out: Path, original: xr.Dataset) -> None:
  ds = xr.load_dataset(out / "results.nc")
  for name in TerrainMetrics._fields:
    np.testing.assert_array_equal(ds[name].values, original[name].values, err_msg=name)


def test_swapped_terrain_batch_files_are_named_and_rerun(terrain_runs, tmp_path):
  out = tmp_path / "D"
  assert terrain_runs("--batch-size", "2") == 0  # one cell per batch
  clean = xr.load_dataset(out / "results.nc")
  first, second = store_lib.batch_path(out, 0), store_lib.batch_path(out, 1)
  swapped = first.read_bytes()
  first.write_bytes(second.read_bytes())
  second.write_bytes(swapped)
  with pytest.warns(UserWarning) as warned:
    assert terrain_runs() == 0
  assert [str(w.message) for w in warned] == [
      f"{first}: holds 2 episodes from 2, batch 0 is 2 from 0: batch 0 counts as not done "
      "(the sweep command re-runs it)",
      f"{second}: holds 2 episodes from 0, batch 1 is 2 from 2: batch 1 counts as not done "
      "(the sweep command re-runs it)"]
  _assert_same_terrain_data(out, clean)


def test_truncated_terrain_batch_file_is_named_and_rerun(terrain_runs, tmp_path):
  out = tmp_path / "D"
  assert terrain_runs("--batch-size", "2") == 0
  clean = xr.load_dataset(out / "results.nc")
  _truncate(store_lib.batch_path(out, 1))
  with pytest.warns(UserWarning, match=r"batch_000001.npz: not a readable batch file .*re-run"):
    assert terrain_runs() == 0
  _assert_same_terrain_data(out, clean)


def test_terrain_results_onto_a_full_disk_exit_3_naming_the_file(terrain_runs, tmp_path,
                                                                   capsys):
  out = tmp_path / "D"
  assert terrain_runs() == 0
  assert (out / "results.nc").stat().st_size > 2 * PAGE  # the results cannot fit
  kept = [out / store_lib.MANIFEST, *(out / store_lib.BATCHES).iterdir()]
  pages = sum(-(-p.stat().st_size // PAGE) for p in kept)
  disk = _mount(tmp_path / "small", (pages + 3) * PAGE)
  try:
    shutil.copytree(out / store_lib.BATCHES, disk / "D" / store_lib.BATCHES)
    shutil.copy(out / store_lib.MANIFEST, disk / "D")
    capsys.readouterr()
    assert terrain_runs(out=disk / "D") == 3
    assert f"No space left on device: {disk / 'D' / 'results.nc'}\n" in capsys.readouterr().err
    assert sorted(p.name for p in (disk / "D").iterdir()) == [store_lib.BATCHES,
                                                               store_lib.MANIFEST]
    assert _batch_files(disk / "D") == _batch_files(out)
  finally:
    subprocess.run(["umount", str(disk)], check=True)


def test_terrain_sweep_out_is_checked_before_any_work(terrain_runs, tmp_path, capsys):
  empty = tmp_path / "empty"
  empty.mkdir()
  with _read_only(empty) as ro:
    assert terrain_runs(out=ro / "D") == 3
  assert f"--out {ro / 'D' / store_lib.BATCHES}: cannot write there" in capsys.readouterr().err


def test_terrain_sweep_of_one_ic_draws_its_figures(terrain_runs, tmp_path, capsys):
  assert terrain_runs("--n-ic", "1") == 0
  assert cli.main(["plot", str(tmp_path / "D")]) == 0
  for name in ("success_heatmap.png", "terrains.png"):
    assert (tmp_path / "D" / "figures" / name).stat().st_size > 10_000
  assert "crossed  probability  95% Wilson" not in capsys.readouterr().out  # --quiet


def test_terrain_sweep_prints_its_cells_and_a_figure_failure_keeps_the_results(
    terrain_runs, tmp_path, monkeypatch, capsys):
  assert terrain_runs() == 0
  (tmp_path / "T.toml").write_text(STEP)
  capsys.readouterr()
  assert cli.main(["terrain-sweep", str(tmp_path / "T.toml"), "--out", str(tmp_path / "D"),
                   "--backend", "mujoco"]) == 0  # resumed: every batch on disk
  out = capsys.readouterr().out
  assert out.splitlines()[1:] == ["  G  crossed  probability  95% Wilson",
                                  "  0  0/2      0.000        0.000-0.658",
                                  "  1  2/2      1.000        0.342-1.000"]

  def full(ds, out_dir):
    raise OSError(errno.ENOSPC, "No space left on device", str(Path(out_dir) / "terrains.png"))
  monkeypatch.setattr("mjx_sidewind.plots.plot_sweep", full)
  assert cli.main(["plot", str(tmp_path / "D")]) == 3
  assert f"No space left on device: {tmp_path / 'D' / 'figures' / 'terrains.png'}" in (
      capsys.readouterr().err)
  assert xr.load_dataset(tmp_path / "D" / "results.nc")["cell_n_success"].values.tolist() == [
      0, 2]


def test_huge_terrain_sweep_is_sized_and_refused_without_force(terrain_runs, tmp_path, capsys):
  text = STEP.replace("n = 2", "n = 1000000").replace("n_cycles = 2", "n_cycles = 1000")
  assert terrain_runs(text=text) == 2
  err = capsys.readouterr().err
  assert "2000000 episodes x" in err and "steps started without --force" in err
  assert not (tmp_path / "D").exists()


def test_terrain_sweep_shards_fill_the_directory_of_one_run(terrain_runs, tmp_path):
  assert terrain_runs("--batch-size", "2") == 0
  whole = xr.load_dataset(tmp_path / "D" / "results.nc")
  shards = tmp_path / "S"
  assert terrain_runs("--batch-size", "2", "--shard", "1/2", out=shards) == 0
  assert not (shards / "results.nc").exists()  # batch 0 still to come
  assert terrain_runs("--batch-size", "2", "--shard", "0/2", out=shards) == 0
  _assert_same_terrain_data(shards, whole)
  assert _batch_files(shards) == _batch_files(tmp_path / "D")


def test_uneven_ground_on_warp_is_refused_before_any_work(terrain_runs, tmp_path, capsys):
  assert terrain_runs("--backend", "warp", text=STEP) == 2
  assert ("--backend warp: terrain 'step' (a per-episode height field) runs on backends "
          "'mjx' and 'mujoco', not 'warp'") in capsys.readouterr().err
  assert not (tmp_path / "D").exists()


def test_terrain_sweep_crosscheck_pairs_the_bands_quantities(terrain_runs, tmp_path):
  assert terrain_runs() == 0
  result = crosscheck.crosscheck(tmp_path / "D", quiet=True)
  assert list(result["paired"]) == list(te.TerrainExperiment.paired)
  assert set(result["differences"]) == set(te.TerrainExperiment.paired)
  assert result["outcomes"]["success_ref"] == result["outcomes"]["success_check"] == 2
  assert {"mean_progress_m_per_cycle_ref", "cycles_to_cross_check"} <= set(
      result["episodes"][0])
  assert "cycles to cross (both succeeded)" in (tmp_path / "D" / "crosscheck.md").read_text()


FIELD = STEP.replace('"step"', '"field"')
ROUGH = STEP.replace('"step"', '"rough"')


@pytest.mark.parametrize("text, message", [
    (FIELD.replace("[grid]", "[fixed]\nroughness = 0.01\n[grid]"),
     "fixed.roughness: terrain 'field' does not use it (it uses fixed.density, fixed.min_gap)"),
    (ROUGH.replace("G = [0.0, 1.0]", "G = [0.0]\ndensity = [1.0, 4.0]"),
     "grid.density: terrain 'rough' does not use it (it uses grid.roughness, "
     "grid.correlation_length)"),
    (STEP.replace("n_cycles = 2", "n_cycles = 2\nwork = \"signed\""),
     "work: terrain 'step' measures absolute cable work (terrain_experiment); leave work out"),
    (STEP.replace('"step"', '"posts"').replace("[grid]", "[fixed]\ndensity = 2.0\n[grid]"),
     "fixed.density: terrain 'posts' does not use it (it takes no terrain values)"),
], ids=["roughness-on-field", "density-on-rough", "work-on-a-band", "density-at-the-row"])
def test_terrain_value_the_family_ignores_is_refused(text, message, terrain_runs, tmp_path,
                                                     capsys):
  assert terrain_runs(text=text) == 2
  assert f"T.toml: {message}\n" in capsys.readouterr().err
  assert not (tmp_path / "D").exists()


@pytest.mark.parametrize("args, message", [
    (["--terrain", "flat", "--density", "nan", "--roughness", "99"],
     "--density: terrain 'flat' does not use it (it takes no terrain values)"),
    (["--terrain", "rough", "--density", "2"],
     "--density: terrain 'rough' does not use it (it uses --roughness, --correlation-length)"),
], ids=["flat", "rough"])
def test_run_refuses_a_terrain_flag_its_terrain_does_not_use(args, message, capsys):
  assert cli.main(["run", "--backend", "mujoco", "--n-ic", "1", "--cycles", "2", *args]) == 2
  assert message in capsys.readouterr().err


@pytest.mark.parametrize("change, message", [
    (("G = [0.0, 1.0]", 'G = [0.0]\ndensity = ["4"]'),
     "grid.density[0] must be a number, got '4'"),
    (("G = [0.0, 1.0]", "G = [0.0]\ndensity = [true]"),
     "grid.density[0] must be a number, got True"),
    (("[grid]", '[fixed]\nmin_gap = "0.1"\n[grid]'), "fixed.min_gap must be a number, got '0.1'"),
    (("[grid]", "[fixed]\nmin_gap = true\n[grid]"), "fixed.min_gap must be a number, got True"),
    (("G = [0.0, 1.0]", "G = [0.0, 0.0]"), "grid.G repeats a value: [0.0, 0.0]"),
    (("description", "fixed = 3\ndescription"), "'fixed' must be a table, got 3"),
    (("G = [0.0, 1.0]", "G = [0.0]\ndensity = [{a = 1}]"),
     "grid.density[0] must be a number, got {'a': 1}"),
], ids=["string", "bool", "fixed-string", "fixed-bool", "repeated", "fixed-not-a-table",
        "table-in-list"])
def test_terrain_sweep_file_types_are_strict(change, message, terrain_runs, tmp_path, capsys):
  assert terrain_runs(text=FIELD.replace(*change)) == 2
  err = capsys.readouterr().err
  assert f"T.toml: {message}\n" in err and err.count("\n") == 1
  assert not (tmp_path / "D").exists()


def test_terrain_sweep_finds_packaged_names_and_names_a_missing_file(tmp_path, capsys):
  assert cli.main(["terrain-sweep", "field_ci", "--out", str(tmp_path / "D"), "--n-ic",
                   "0"]) == 2
  assert "--n-ic = 0 is outside the allowed range" in capsys.readouterr().err  # found, read
  assert cli.main(["sweep", "no_such.toml", "--out", str(tmp_path / "D")]) == 2
  err = capsys.readouterr().err
  assert "sweep file 'no_such.toml' not found" in err and "field_ci" in err
  assert resources.resolve_sweep("sweeps/terrain/field_ci.toml").is_file()
  assert resources.resolve_sweep("field_ci") == resources.packaged_sweeps()["field_ci"]


def test_malformed_terrain_sweep_file_names_the_file(terrain_runs, capsys):
  assert terrain_runs(text='terrain = "step"\nn_cycles =\n') == 2
  assert "T.toml: not valid TOML" in capsys.readouterr().err


# --- 14. grids, flags and messages -----------------------------------------------------------
@pytest.mark.parametrize("grid, message", [
    ("{start = 0.0, stop = 1e308, step = 1e-10}",
     "grid.G (number of values) = inf is outside the allowed range [1, 1000000]"),
    ("{start = 0.0, stop = 3.0, step = 1e-300}",
     "grid.G (number of values) = 3e+300 is outside the allowed range [1, 1000000]"),
    ("{start = -inf, stop = 1.0, step = 0.5}", "grid.G.start must be a finite number, got -inf"),
    ("{start = nan, stop = 1.0, step = 0.5}", "grid.G.start must be a finite number, got nan"),
], ids=["overflow", "tiny-step", "minus-inf", "nan"])
def test_sweep_grid_range_too_long_or_not_finite_names_the_key(grid, message, tmp_path,
                                                               capsys):
  path = tmp_path / "range.toml"
  path.write_text(FLAT.replace("G = [0.0, 1.0]", f"G = {grid}"))
  assert _sweep(path, tmp_path / "D", "--quiet") == 2
  err = capsys.readouterr().err
  assert f"range.toml: {message}\n" in err and len(err) < 200


@pytest.mark.parametrize("grid", ["", "[grid]\n"], ids=["no-grid", "empty-grid"])
def test_sweep_without_a_grid_runs_one_cell_and_says_so(grid, tmp_path, capsys):
  """A sweep file with no [grid] or an empty one is a one-cell sweep, run with a note on
  stderr (at de6f166 it ran without a word)."""
  path = tmp_path / "one.toml"
  path.write_text(FLAT.replace("[grid]\nG = [0.0, 1.0]\n", grid))
  assert _sweep(path, tmp_path / "D", "--quiet") == 0
  assert ("note: one.toml has no [grid] (or an empty one): one cell, 2 initial conditions"
          in capsys.readouterr().err)
  assert xr.load_dataset(tmp_path / "D" / store_lib.RESULTS)["success"].size == 2


def test_run_dt_is_named_and_its_help_gives_the_range_that_runs(capsys):
  assert cli.main(["run", "--backend", "mujoco", "--dt", "0.05"]) == 2
  assert "--dt = 0.05 is outside the allowed range (0, 0.003]" in capsys.readouterr().err
  assert cli.main(["run", "--backend", "mujoco", "--dt", "0"]) == 2
  assert "--dt = 0.0 is outside the allowed range (0, 0.003]" in capsys.readouterr().err
  assert cli.main(["run", "--backend", "mujoco", "--dt", "0.003", "--profile",
                   "uncalibrated"]) == 2
  assert ("--dt 0.003 is too large for these physical values: stop_timeconst = 0.005 s"
          in capsys.readouterr().err)
  with pytest.raises(SystemExit):
    cli.main(["run", "--help"])
  assert "time step, s, in (0, 0.003]" in " ".join(capsys.readouterr().out.split())


def test_sweep_parses_every_file_before_running_any(copy, capsys):
  file, out = copy
  bad = file.with_name("bad.toml")
  bad.write_text(FLAT.replace('terrain = "flat"', 'terrain = "moon"'))
  both = out.with_name("both")
  assert cli.main(["sweep", str(file), str(bad), "--out", str(both), *SWEEP_ARGS,
                   "--quiet"]) == 2
  assert "bad.toml: terrain = 'moon' is not one of" in capsys.readouterr().err
  assert not both.exists()


def test_two_writers_of_one_sweep_split_its_batches(copy, monkeypatch):
  """Issue 42, case 6: a second writer of the same --out leaves the batch another holds to
  it (`store.claim_batch`), runs the others, then waits for that one instead of computing
  it again. Here this test holds batch 0's claim as the other writer would, writes batch 0
  meanwhile from its own run of the sweep, and releases it."""
  file, out = copy
  shutil.rmtree(out / store_lib.BATCHES)
  (out / store_lib.RESULTS).unlink()
  (out / store_lib.BATCHES).mkdir()
  sweep_obj = sweep_file.load_sweep(file)
  options = sweep.SweepOptions(backend="mujoco", batch_size=2, quiet=True)
  other, second = sweep.open_run(sweep_obj, out, options), sweep.open_run(sweep_obj, out, options)
  computed = []
  run_batch = sweep.SweepRun.run_batch
  monkeypatch.setattr(sweep.SweepRun, "run_batch",
                      lambda self, k: (computed.append((self is second, k)), run_batch(self, k)))
  with concurrent.futures.ThreadPoolExecutor(1) as pool:
    with store_lib.claim_batch(out, 0) as claimed:
      assert claimed
      finished = pool.submit(second.run)
      while not _batch(out, 1).exists():  # the second writer went on to batch 1
        assert not finished.done(), finished.exception()
        time.sleep(0.05)
      assert not _batch(out, 0).exists()
      other.run_batch(0)
    ds = finished.result(timeout=120)
  assert sorted(computed) == [(False, 0), (True, 1)]  # each batch computed once
  assert ds is not None and int(ds.cell_n_episodes.sum()) == 4


@pytest.mark.parametrize("flags, named", [(["--G", "2"], "--G with --sweep DIR"),
                                          (["--spacing", "0.7", "--seed", "3"],
                                           "--spacing, --seed with --sweep DIR")])
def test_show_of_a_sweep_episode_refuses_the_flags_of_a_new_one(copy, flags, named, capsys):
  """Issue 42, case 2: `show --sweep DIR --cell 0 --ic 0 --G 2` replayed G = 0, exit 0."""
  _, out = copy
  assert cli.main(["show", "--sweep", str(out), "--cell", "0", "--ic", "0", "--json",
                   *flags]) == 2
  assert named in capsys.readouterr().err
