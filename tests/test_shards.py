"""Sweeps split into shards (`--shard I/N`) and run on a Ray cluster (`--ray`): same dataset.

A tiny post-row sweep (2 G x 2 spacings x 2 ICs, 3 cycles of a 0.25 Hz gait)
on CPU MuJoCo in batches of 1, so that every shard owns several batches and
can be killed between two of them. Every run sets a physical value on the command
line (--set): a shard, or a Ray task, without it would be refused as another sweep.
"""

import json
import signal
import subprocess
import sys
import time

import pytest
import xarray as xr

from mjx_sidewind import cli, provenance, store, sweep
from mjx_sidewind.sweep_file import parse_sweep

TINY = """
description = "post row, a 0.25 Hz gait: shard tests"
terrain = "posts"
n_cycles = 3
[initial_conditions]
n = 2
distance = [0.3, 0.35]
[fixed]
omega = 0.25
[grid]
G = [0.0, 1.0]
spacing = [0.60, 0.80]
"""
N_BATCHES = 8  # 8 episodes in batches of 1
SET = ("--set", "ground_friction=0.6")
RUN = ("--batch-size", "1", "--backend", "mujoco", "--quiet", *SET)
LOOPBACK = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}  # Ray: this host's loopback address only


def _sweep_cmd(*args) -> list[str]:
  return [sys.executable, "-m", "mjx_sidewind.cli", "sweep", *map(str, args)]


def _batches(out) -> set[int]:
  return {int(p.stem.removeprefix("batch_")) for p in (out / store.BATCHES).glob("*.npz")}


def _assert_same_dataset(path, single: xr.Dataset) -> None:
  """Identical to the single-process dataset, attributes included but those of the process
  and moment (provenance.PROCESS_ATTRS: start time, command line, ...; git_revision: a commit
  made while the suite runs moves a working checkout's HEAD between the two runs)."""
  ds, ref = xr.load_dataset(path), single.copy()
  for d in (ds, ref):
    d.attrs = {k: v for k, v in d.attrs.items() if k not in provenance.PROCESS_ATTRS}
  xr.testing.assert_identical(ds, ref)


def _wait_for_batch(out, proc, k: int | None = None, timeout: float = 600) -> None:
  """Until batch k (any batch if None) is on disk; fails if proc ends first."""
  end = time.monotonic() + timeout
  while not (_batches(out) & {k} if k is not None else _batches(out)):
    assert proc.poll() is None, proc.communicate()[1]
    assert time.monotonic() < end, "no batch file in time"
    time.sleep(0.02)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
  path = tmp_path_factory.mktemp("tiny") / "tiny.toml"
  path.write_text(TINY)
  return path


@pytest.fixture(scope="module")
def single(tiny):
  """The tiny sweep in one process: the dataset every sharded run must reproduce."""
  out = tiny.parent / "single"
  assert cli.main(["sweep", str(tiny), "--out", str(out), *RUN]) == 0
  ds = xr.load_dataset(out / store.RESULTS)
  assert json.loads(ds.attrs["physical_params"])["ground_friction"] == 0.6
  return ds


def test_shard_option_is_validated(tiny, tmp_path, capsys):
  for args, word in ((["--shard", "3/3"], "--shard I"), (["--shard", "0/0"], "--shard N"),
                     (["--shard", "1"], "--shard"), (["--shard", "a/2"], "--shard"),
                     (["--shards", "2"], "--shards needs --ray"),
                     (["--shard", "0/2", "--ray", "auto"], "exclude each other")):
    assert cli.main(["sweep", str(tiny), "--out", str(tmp_path / "out"), *args]) == 2
    assert word in capsys.readouterr().err
  assert not (tmp_path / "out").exists()
  assert cli.main(["sweep", str(tiny), "--out", "s3://bucket/run"]) == 2
  assert "object-store URLs are not supported" in capsys.readouterr().err


@pytest.mark.slow  # 66 s on 2 cores; a SIGKILLed sweep resumed bit for bit stays in the CPU lane (test_sweep)
def test_three_concurrent_shards_one_killed_match_single_process(tiny, single, tmp_path):
  """Shards 0-2 of 3 start together (racing for the manifest); shard 0 is SIGKILLed after its
  first batch and rerun while the others still run; the last to end writes results.nc."""
  out = tmp_path / "sharded"
  procs = [subprocess.Popen(_sweep_cmd(tiny, "--out", out, *RUN, "--shard", f"{i}/3"),
                            stderr=subprocess.PIPE, text=True) for i in range(3)]
  try:
    _wait_for_batch(out, procs[0], k=0)
    procs[0].send_signal(signal.SIGKILL)
    assert procs[0].wait(timeout=60) == -signal.SIGKILL
    assert 6 not in _batches(out)  # shard 0 (batches 0, 3, 6) was killed mid-way
    rerun = subprocess.run(_sweep_cmd(tiny, "--out", out, *RUN, "--shard", "0/3"),
                           capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    for proc in procs[1:]:
      assert proc.wait(timeout=600) == 0, proc.stderr.read()
  finally:
    for proc in procs:
      proc.kill()
  assert _batches(out) == set(range(N_BATCHES))
  _assert_same_dataset(out / store.RESULTS, single)


def test_other_settings_into_a_shard_dir_are_refused(tiny, single, capsys):
  out = tiny.parent / "single"
  assert cli.main(["sweep", str(tiny), "--out", str(out), "--batch-size", "2",
                   "--shard", "1/2", *SET]) == 2
  assert "--batch-size 1" in capsys.readouterr().err
  assert cli.main(["sweep", str(tiny), "--out", str(out), "--shard", "1/2"]) == 2  # no --set
  assert "settings differ in fixed.ground_friction" in capsys.readouterr().err


def test_mjx_batches_on_other_devices_are_refused(tmp_path):
  """A shard on another GPU kind (here: a manifest edited to claim one) must not add batches."""
  flat = parse_sweep('terrain = "flat"\nn_cycles = 2\n[initial_conditions]\nn = 1\n'
                     '[grid]\nG = [0.0]\n')
  sweep.open_run(flat, tmp_path, sweep.SweepOptions(backend="mjx", batch_size=1, quiet=True))
  path = tmp_path / store.MANIFEST
  manifest = json.loads(path.read_text())
  path.write_text(json.dumps(store.seal_manifest(dict(manifest, device="1 x Other GPU"))))
  with pytest.raises(ValueError, match=f"started on 1 x Other GPU.*has {manifest['device']}"):
    sweep.open_run(flat, tmp_path, sweep.SweepOptions(quiet=True)).run((0, 2))
  assert not _batches(tmp_path)


# A Ray head and two worker nodes on a 2-core CPU: 402 s in the suite of 2026-12-17 (other
# work running), most of it Ray's start-up; the kill-and-rerun logic it checks is also that
# of test_three_concurrent_shards_one_killed_match_single_process, which runs in CI.
@pytest.mark.slow
def test_ray_cluster_with_a_killed_worker_matches_single_process(tiny, single, tmp_path,
                                                                 monkeypatch):
  """A Ray head (no CPUs) and 2 one-CPU worker nodes on loopback run 2 shards; one worker
  node is killed (SIGKILL, all its processes) after the first batch, and its shard is rerun
  on the other node."""
  pytest.importorskip("ray")
  from ray.cluster_utils import Cluster
  for key, value in LOOPBACK.items():
    monkeypatch.setenv(key, value)
  cluster = Cluster(initialize_head=True, enable_token_auth=False, head_node_args={
      "num_cpus": 0, "node_ip_address": "127.0.0.1", "include_dashboard": False})
  out, proc = tmp_path / "ray", None
  try:
    workers = [cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1") for _ in range(2)]
    proc = subprocess.Popen(_sweep_cmd(tiny, "--out", out, *RUN, "--ray", cluster.address),
                            stderr=subprocess.PIPE, text=True)
    _wait_for_batch(out, proc)
    cluster.remove_node(workers[0], allow_graceful=False)
    done = _batches(out)  # neither shard had all its batches: the killed one must be rerun
    assert not {0, 2, 4, 6} <= done and not {1, 3, 5, 7} <= done
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
  finally:
    if proc is not None:
      proc.kill()
    cluster.shutdown()
  _assert_same_dataset(out / store.RESULTS, single)
