"""`mjx-sidewind sweep FILE --out DIR --ray ADDRESS`: a sweep's shards as tasks on a Ray cluster.

Why Ray: its tasks claim GPUs as a resource (`num_gpus=1`: one shard per GPU,
CUDA_VISIBLE_DEVICES set by Ray, a fresh worker process per GPU task), it
reruns a task whose worker process or node died (`max_retries`), and the
same code runs on a laptop (`--ray local`), a cluster started by hand
(`ray start`) or one that Ray's launchers or KubeRay start on SLURM, clouds
or Kubernetes. Dask would need GPU resources declared per worker by hand,
and job-array schedulers (SLURM) need no engine at all (`--shard I/N`).

Each task runs one shard (`sweep.open_run(...).run(shard)`) in the worker process, so
a killed worker takes its shard with it; the retried task skips the batches
already on disk. This process (the driver) polls DIR/batches for one
progress bar over the whole sweep, then writes results.nc from the batch
files. DIR must be the same path on every node: a shared filesystem (docs/sweeps.md
"Sweeps on a cluster").
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import time

from tqdm import tqdm

from mjx_sidewind import store
from mjx_sidewind import sweep as sw
from mjx_sidewind.sweep_file import load_sweep, parse_recorded
from mjx_sidewind.validate import check_int_range

__all__ = ["MAX_RETRIES", "POLL_S", "run_ray"]

MAX_RETRIES = 3  # reruns of a shard whose worker or node died
POLL_S = 1.0  # progress-bar refresh, s


def _import_ray():
  try:
    import ray
  except ImportError:
    raise ValueError("--ray needs Ray, an optional extra: pip install "
                     "'mjx_sidewind[ray]'") from None
  return ray


def _run_shard(recorded: tuple[str, str, dict], out_dir: str, options: sw.SweepOptions,
               shard: tuple[int, int]) -> None:
  """A Ray task: shard (I, N) of the sweep `recorded` as (file text, source, the driver's
  command-line overrides: `Sweep.overrides`) into out_dir."""
  sweep = parse_recorded(*recorded)
  sw.open_run(sweep, out_dir, options).run(shard)


def run_ray(path, out_dir, address: str, options: sw.SweepOptions = sw.SweepOptions(), *,
            n_shards: int | None = None, n_ic: int | None = None,
            physical: dict[str, float] | None = None, profile: str | None = None):
  """Runs the sweep file at `path` into `out_dir` as shards on the Ray cluster at `address`,
  every shard with `options` (`sweep.SweepOptions`; the shards run quietly).

  Each shard is a task claiming one GPU (one CPU where the cluster has no GPU);
  n_shards defaults to the cluster's GPUs, else its CPUs. `n_ic`, `physical` ({name:
  value}) and `profile` replace the file's settings (`sweep_file.parse_sweep`), in every
  shard alike. Returns the dataset.
  """
  if n_shards is not None:
    check_int_range("--shards", n_shards, 1, sw.MAX_SHARDS)
  ray = _import_ray()
  sweep = load_sweep(path, n_ic, physical, profile)  # refuse bad input before the cluster
  out = store.results_dir(out_dir)
  n_episodes = len(sweep.cells()) * sweep.n_ic
  quietly = dataclasses.replace(options, quiet=True)
  ray.init(address=address, logging_level=logging.WARNING)
  try:
    gpus = int(ray.cluster_resources().get("GPU", 0))
    n = n_shards or gpus or int(ray.cluster_resources().get("CPU", 0))
    if not n:
      raise ValueError(f"the Ray cluster at {address} has no GPU or CPU to run shards on")
    task = ray.remote(_run_shard).options(num_gpus=1 if gpus else 0, max_retries=MAX_RETRIES)
    refs = [task.remote((sweep.text, sweep.source, sweep.overrides), str(out), quietly, (i, n))
            for i in range(n)]
    start, waiting = time.perf_counter(), refs
    with tqdm(total=n_episodes, unit="ep", disable=options.quiet, dynamic_ncols=True,
              desc=f"{sweep.source}, {n} shards on Ray") as bar:
      while waiting:
        ready, waiting = ray.wait(waiting, num_returns=len(waiting), timeout=POLL_S)
        for ref in ready:
          try:
            ray.get(ref)
          except ray.exceptions.RayTaskError as err:  # the shard raised: no retry helps
            shard = refs.index(ref)
            if isinstance(err.cause, ValueError):
              raise ValueError(f"shard {shard}/{n}: {err.cause}") from None
            raise
        bar.set_postfix_str(f"{n - len(waiting)}/{n} shards done", refresh=False)
        bar.update(store.episodes_on_disk(out, n_episodes) - bar.n)
  finally:
    ray.shutdown()
  ds = sw.open_run(sweep, out, quietly).run()
  if not options.quiet:
    print(f"{n} shards in {time.perf_counter() - start:.1f} s on Ray; {n_episodes} episodes "
          f"in {out / store.RESULTS}", file=sys.stderr)
  return ds
