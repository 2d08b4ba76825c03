"""`mjx-sidewind sweep FILE --out DIR`: a sweep's episodes in fixed-size batches, resumable.

The grid (see `sweep_file`) times `n_ic` initial conditions per cell is laid
out as episodes in C order (cell-major, then IC). Episode inputs depend only on
(seed, cell index, IC index), never on batching: cell c draws its ICs with
seed SeedSequence([seed, c]). Every episode of a sweep shares one gait
frequency (the file's `omega`, else the smallest trackable one over the
sweep's gaits at its profile's values), hence one horizon, so batch k
(episodes k*B .. k*B+B-1, the last one padded by repeating the final episode)
always goes through the same compiled functions: the sweep compiles once (on MJX and
Warp, once per batch size decided episodes are moved into,
`backends.device.compacting_rollout`).
Physical values (`physics.PhysicalParams`) are inputs of those functions like
the gait: each episode carries its cell's, so a physical parameter in [grid]
compiles nothing more. On the device backends (MJX, MuJoCo Warp) each batch is
split over every device along its batch axis (`backends.device.batch_fn`). Decided
episodes stop stepping unless the manifest says otherwise (`experiments`, "Decided
episodes"; `--run-decided`).

The pieces: `sweep_inputs` (the plan and every episode's inputs), `store` (the results
directory: manifest, batch files, their checks), `dataset` (results.nc), and here the
runner: `open_run` checks or starts a results directory (the only step that writes the
manifest, after the travel-direction calibration), `SweepRun` runs its pending batches.

Results are bitwise reproducible for a given backend, batch size and device
count: XLA compiles a different float32 program for another batch or device
count, and contact dynamics grow its last-bit differences into different
episodes (the statistics agree; single episodes do not). A resumed sweep
therefore keeps the recorded backend, batch size and device count.

DIR holds:
  manifest.json        the sweep (file text, command-line overrides, parsed settings with
                       every cell's physical values), backend, batch size, devices,
                       software versions, the profile's values and the travel-direction
                       calibration;
                       written first, once: the first writer wins (`files.atomic_write`)
  batches/batch_K.npz  per-episode metrics of batch K, each written atomically, with its
                       identity (`store.BatchFileError` lists what is verified): the sweep's
                       identity `sweep_id`, backend, batch size, episode range and a
                       checksum of the metrics
  results.nc           the labeled dataset (`dataset.build_dataset`), written once every
                       batch is on disk; its attributes carry sweep_id and the checksum of
                       the batches it was made from
Rerunning the same command skips the batch files that verify and re-runs the others,
naming each (an interrupted batch is lost, nothing else); a different sweep into the
same DIR is refused, and so is a DIR without manifest.json whose batch files are not
all of this sweep.

Shards (`--shard I/N`): shard I runs batches k with k % N == I. Batches are
the same whatever the shard count, so any mix of shards, in any order or at
once, on one host or several sharing DIR, fills DIR with the batch files of a
single-process run. Shards that start together each calibrate and race to
write the manifest; the losers adopt the winner's (refusing one whose sweep or
explicitly asked settings differ). The shard that finds every batch on disk
when it ends writes results.nc; so does the command without --shard, which
also runs whatever batches are missing. Workers on MJX or Warp must all have the
recorded devices (kind and count); CPU MuJoCo's float64 episodes do not
depend on the thread count.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import pathlib
import sys
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from tqdm import tqdm

from mjx_sidewind import backends, store
from mjx_sidewind import experiments as ex
from mjx_sidewind.dataset import IC_DIM, build_dataset, load_results
from mjx_sidewind.files import atomic_write, differences, write_netcdf
from mjx_sidewind.provenance import invocation, software
from mjx_sidewind.rollout import step_progress
from mjx_sidewind.store import BATCHES, MANIFEST, MANIFEST_FORMAT, RESULTS, BatchFileError
from mjx_sidewind.sweep_file import Sweep, load_sweep, parse_recorded
from mjx_sidewind.sweep_inputs import (SweepPlan, episode_inputs, plan_sweep, travel_offsets,
                                       travel_steps)
from mjx_sidewind.validate import check_bool, check_choice, check_instance, check_int_range
from mjx_sidewind.types import EpisodeMetrics, TerrainMetrics

__all__ = ["BATCH_AXIS", "MAX_STEPS", "MAX_SHARDS", "MAX_BATCH_SIZE", "CPU_POOL_PER_DEVICE",
           "job_size", "compiles_of", "SweepOptions", "open_run", "SweepRun", "run_sweep",
           "swept_values", "cell_label", "find_cell", "open_sweep", "saved_metrics"]

BATCH_AXIS = "batch"
# Largest job (episodes x physics steps per episode) started without --force: 1e11 steps is
# about 5 h for MuJoCo Warp on an H100 at its 5.6 M steps/s (docs/backends.md).
MAX_STEPS = 10**11
MAX_SHARDS = 100_000
MAX_BATCH_SIZE = 10**7
CPU_POOL_PER_DEVICE = 4  # XLA CPU threads (PJRT_NPROC) per host device, see _device_mesh


def job_size(n_episodes: int, steps_per_episode: int, backend: str, force: bool, *,
             travel_steps: int = 0, compiles: int = 1) -> str:
  """The job's size and an estimate of its whole wall time (one line): start-up, the
  travel-direction calibration (`travel_steps`, with its own compile: on CPU MuJoCo, or
  on a device `backend` in one batch, `sweep_inputs.travel_offsets`),
  `compiles` programs on `backend` (one per horizon; `compiles_of`) and the stepping, from
  the backends' measured figures (`Backend.estimate`). Refuses beyond MAX_STEPS unless
  `force`."""
  steps = n_episodes * steps_per_episode
  figures, host = backends.get(backend).estimate(), backends.get(backends.HOST).estimate()
  rate = figures.steps_per_s
  travel = host if backend == backends.HOST else figures  # where `travel_offsets` runs
  parts = [("start-up", figures.startup_s, ""),
           ("travel direction", travel_steps / travel.steps_per_s + travel.compile_s
            if travel_steps else 0.0, f" ({travel.key})"),
           ("compile", compiles * figures.compile_s,
            f" ({compiles} x {figures.compile_s:g} s)"),
           ("stepping", steps / rate, f" at {rate:.3g} steps/s")]
  line = (f"{n_episodes} episodes x {steps_per_episode} steps = {steps:.3g} steps, about "
          f"{_duration(sum(t for _, t, _ in parts))} in all: " + ", ".join(
              f"{name} {_duration(t)}{detail}" for name, t, detail in parts if t)
          + f" ({figures.key}; measured figures: Backend.estimate)")
  if steps > MAX_STEPS and not force:
    raise ValueError(f"{line}: more than the {MAX_STEPS:.0e} steps started without --force; "
                     "make the job smaller or pass --force")
  return line


def compiles_of(backend: str, stops_decided: bool) -> int:
  """Programs a job of one horizon compiles on `backend`: one; where decided episodes stop,
  one more per batch size they move into (the backend's `compaction_levels`: MJX one,
  Warp two, CPU MuJoCo none: `backends.device.compacting_rollout`)."""
  return 1 + (backends.get(backend).compaction_levels if stops_decided else 0)


def _duration(seconds: float) -> str:
  for unit, size in (("d", 86400), ("h", 3600), ("min", 60)):
    if seconds >= size:
      return f"{seconds / size:.3g} {unit}"
  return f"{seconds:.2g} s"


@dataclasses.dataclass(frozen=True)
class SweepOptions:
  """How a sweep runs (`open_run`, `run_sweep`, `cluster.run_ray`), each field checked here.

  backend: "auto" (`backends.auto`) or one of `backends.NAMES`; a started
    results directory takes only its recorded one (or "auto").
  batch_size: episodes per compiled batch, [1, MAX_BATCH_SIZE]; None: the backend's
    `default_batch_size` (a multiple of the device count on MJX and Warp), or the
    recorded one.
  quiet: no progress bar or messages.
  force: start a job of more than MAX_STEPS physics steps.
  stop_decided: decided episodes stop stepping (`Experiment.run`); None: True for a new
    directory, else the recorded choice, and a started directory refuses the other one.
  """
  backend: str = "auto"
  batch_size: int | None = None
  quiet: bool = False
  force: bool = False
  stop_decided: bool | None = None

  def __post_init__(self):
    check_choice("backend (--backend)", self.backend, ("auto", *backends.NAMES))
    if self.batch_size is not None:
      check_int_range("batch_size (--batch-size)", self.batch_size, 1, MAX_BATCH_SIZE)
    check_bool("quiet (--quiet)", self.quiet)
    check_bool("force (--force)", self.force)
    if self.stop_decided is not None:
      check_bool("stop_decided", self.stop_decided)


def check_shard(shard, name: str = "shard") -> tuple[int, int] | None:
  """`shard` as (I, N) if None or two integers with 0 <= I < N <= MAX_SHARDS, else
  ValueError naming `name` (the command line's --shard)."""
  if shard is None:
    return None
  if not isinstance(shard, (tuple, list)) or len(shard) != 2:
    raise ValueError(f"{name} must be (I, N), two integers with 0 <= I < N, got {shard!r}")
  n = check_int_range(f"{name} N", shard[1], 1, MAX_SHARDS)
  return check_int_range(f"{name} I", shard[0], 0, n - 1), n


def open_run(sweep: Sweep, out_dir, options: SweepOptions = SweepOptions()) -> SweepRun:
  """The sweep bound to its results directory, ready to `run()`.

  A new directory is checked writable, then the sweep's travel direction is calibrated
  and its manifest written (the first writer wins: a shard started at the same time may
  have written it, and its manifest is then checked as on resume). An existing one must
  hold this sweep and the recorded `options` (`SweepOptions`: backend, batch size and
  stop_decided as recorded or left out).
  """
  check_instance("sweep", sweep, Sweep, "mjx_sidewind.load_sweep(PATH) reads a sweep file")
  check_instance("options", options, SweepOptions, "e.g. SweepOptions(backend='mujoco')")
  backend, batch_size, quiet = options.backend, options.batch_size, options.quiet
  force, stop_decided = options.force, options.stop_decided
  out_dir = store.results_dir(out_dir)
  say = (lambda message: None) if quiet else (  # noqa: E731
      lambda message: print(message, file=sys.stderr))
  manifest = store.check_manifest(out_dir, sweep, backend, batch_size)
  plan, here = plan_sweep(sweep), software()  # software(): runs git, once
  if manifest is None:
    backend, batch_size, orphans = store.orphan_batches(out_dir, sweep, backend, batch_size)
    if orphans:
      say(f"{out_dir} has no {MANIFEST}; its {orphans} batch files are of this sweep: "
          "writing the manifest again")
    chosen = backends.auto(sweep.terrain) if backend == "auto" else backend
    reason = backends.get(chosen).refuses(sweep.terrain)
    if reason:
      raise ValueError(f"--backend {chosen}: {reason}")
    stop = plan.experiment.stops_decided and (True if stop_decided is None else stop_decided)
    say(job_size(plan.n_episodes, plan.steps_per_episode, chosen, force,
                 travel_steps=travel_steps(plan), compiles=compiles_of(chosen, stop)))
    _warn_reach(plan, say)
    # The backend and batch size asked, or those the orphan batch files were written with.
    asked = dataclasses.replace(options, backend=backend, batch_size=batch_size)
    manifest = _publish_manifest(plan, out_dir, asked, chosen=chosen, software_versions=here,
                                 say=say)
  else:
    say(job_size(plan.n_episodes, plan.steps_per_episode, manifest["backend"], True,
                 compiles=compiles_of(manifest["backend"], plan.experiment.stops_decided
                                      and manifest["stop_decided"])))
  if stop_decided not in (None, manifest["stop_decided"]):
    raise ValueError(f"{out_dir} was started {'without' if manifest['stop_decided'] else 'with'}"
                     " --run-decided; resume it the same way")
  run = SweepRun(plan, out_dir, manifest, quiet)
  if manifest["software"] != here:
    warnings.warn(f"{out_dir} was started under {manifest['software']}, resumed under {here}")
  if sweep.text != manifest["text"]:
    say(f"{sweep.source} differs from the sweep file {out_dir} was started with in "
        "its description or comments only: the dataset keeps the recorded file")
  run.check_physics()
  return run


def _warn_reach(plan: SweepPlan, say) -> None:
  """Says where the sweep's cycles cannot reach its post row (`experiments.reach_warning`)."""
  if plan.sweep.terrain == "posts":
    warning = ex.reach_warning(plan.sweep.n_cycles, plan.sweep.ranges.distance[0],
                               "the sweep file's n_cycles to")
    if warning:
      say(warning)


def _publish_manifest(plan: SweepPlan, out_dir: pathlib.Path, options: SweepOptions, *,
                      chosen: str, software_versions: dict, say) -> dict:
  """Calibrates and writes the manifest of a new sweep on backend `chosen` (`options.backend`
  as asked: "auto" or one; `software_versions`: `provenance.software()`); returns the one on
  disk."""
  backend, batch_size, quiet = options.backend, options.batch_size, options.quiet
  stop_decided = True if options.stop_decided is None else options.stop_decided
  runner = backends.get(chosen)
  n_devices = jax.device_count() if runner.on_device else 1
  size = runner.default_batch_size(plan.n_episodes) if batch_size is None else batch_size
  if size % n_devices:
    raise ValueError(f"--batch-size = {size} must be a multiple of the {n_devices} devices "
                     "it is sharded over")
  if size > plan.n_episodes:
    say(f"--batch-size {size} is larger than the sweep's {plan.n_episodes} episodes: "
        f"its one batch repeats the last episode {size - plan.n_episodes} times "
        "(padding, dropped from the results)")
  store.check_writable(out_dir / BATCHES, "--out")  # before the calibration
  s = plan.sweep
  manifest = store.seal_manifest({
      "format": MANIFEST_FORMAT, "source": s.source, "text": s.text, "overrides": s.overrides,
      "config": s.config(), "sweep_id": store.sweep_identity(s), "backend": chosen,
      "batch_size": size, "n_devices": n_devices, "device": runner.device_description(),
      "stop_decided": stop_decided, "software": software_versions, "started": invocation(),
      "physics": store.physics_record(s), "travel_offset_rad": travel_offsets(plan, quiet, chosen)})
  if atomic_write(out_dir / MANIFEST, lambda f: f.write(json.dumps(manifest, indent=1).encode()),
                  first_wins=True):
    return manifest
  return store.check_manifest(out_dir, s, backend, batch_size)


class SweepRun:
  """A sweep bound to its results directory and manifest (`open_run`); `run()` does the
  pending batches. Building one reads and writes nothing: its episode inputs come from the
  sweep file and the manifest's calibration alone."""

  def __init__(self, plan: SweepPlan, out_dir: pathlib.Path, manifest: dict,
               quiet: bool = False):
    self.plan, self.sweep, self.dir, self.manifest, self.quiet = (
        plan, plan.sweep, pathlib.Path(out_dir), manifest, quiet)
    self.sim, self.exp, self.omega, self.horizon = (
        plan.simulator, plan.experiment, plan.omega, plan.horizon)
    self.n_episodes = plan.n_episodes
    self.backend, self.batch_size, self.n_devices, self.travel = (manifest[k] for k in (
        "backend", "batch_size", "n_devices", "travel_offset_rad"))
    self.n_batches = -(-self.n_episodes // self.batch_size)
    self.inputs = episode_inputs(plan, self.travel)
    self.gait, self.ic, self.physical, self.draws = (  # a band's ic without its terrains
        self.inputs.gait, self.inputs.ic, self.inputs.physical, self.inputs.draws)
    self._verified: set[int] = set()  # batch files that verified
    self._failures: dict[int, str] = {}  # batch files that did not: why
    self._mesh = None  # made on the first device batch: opening a sweep needs no GPU

  def _device_mesh(self) -> Mesh:
    """A 1-D mesh of every device, which each batch is split over (`device.batch_fn`)."""
    if jax.default_backend() == "cpu" and self.n_devices > 1 and (
        int(os.environ.get("PJRT_NPROC", "0")) < CPU_POOL_PER_DEVICE * self.n_devices):
      warnings.warn(f"{self.n_devices} CPU devices: set PJRT_NPROC >= "
                    f"{CPU_POOL_PER_DEVICE * self.n_devices} before starting Python; jaxlib "
                    "0.10's batched LAPACK kernels can deadlock XLA's CPU thread pool when "
                    "several devices call them at once")
    return Mesh(np.array(jax.devices()), (BATCH_AXIS,))

  def check_physics(self) -> None:
    """Refuses to add batches under other model/solver settings or profile values; warns
    for a finished sweep. Parts an older manifest lacks are not compared."""
    recorded, here = self.manifest["physics"], store.physics_record(self.sweep)
    diff = [f"{part}.{k}" for part in here if part in recorded
            for k in differences(recorded[part], here[part])]
    if not diff:
      return
    msg = (f"{self.dir} was run with other model or solver settings than this version's "
           f"defaults, or other values of profile {self.sweep.profile!r} ({', '.join(diff)})")
    if self.pending():
      raise ValueError(msg + ": new batches would not match its others; use another --out "
                       "directory")
    warnings.warn(msg + "; episodes re-run from it (crosscheck) use the current settings")

  def _check_device(self) -> None:
    """Refuses to run device-backend batches on devices other than the recorded ones."""
    runner = backends.get(self.backend)
    here = runner.device_description()
    if runner.on_device and self.manifest["device"] != here:
      raise ValueError(f"{self.dir} was started on {self.manifest['device']}; run its batches "
                       f"on the same (this process has {here}): float32 results differ "
                       "between device kinds and counts")

  def pending(self, shard: tuple[int, int] | None = None) -> list[int]:
    """Batches without a batch file that verifies: all, or shard (I, N)'s, those k with
    k % N == I. A file that fails is named (once) and left to be re-run."""
    i, n = check_shard(shard) or (0, 1)
    return [k for k in range(i, self.n_batches, n) if not self._verifies(k)]

  def _verifies(self, k: int) -> bool:
    if k in self._verified:
      return True
    if not store.batch_path(self.dir, k).exists():
      return False
    try:
      self._read_verified(k)
    except BatchFileError as err:
      if k not in self._failures:
        warnings.warn(f"{err}: batch {k} counts as not done (the sweep command re-runs it)")
      self._failures[k] = str(err)
      return False
    self._verified.add(k)
    return True

  def _read_verified(self, k: int) -> tuple[str, EpisodeMetrics | TerrainMetrics]:
    """Batch k's checksum and metrics, its identity checked against this sweep's."""
    path = store.batch_path(self.dir, k)
    identity, metrics = store.read_batch(path, self.exp.metrics_type)
    recorded = {key: identity.get(key) for key in ("sweep_id", "backend", "batch_size")}
    expected = {"sweep_id": self.manifest["sweep_id"], "backend": self.backend,
                "batch_size": self.batch_size}
    if recorded != expected:
      raise BatchFileError(f"{path}: of another sweep, backend or batch size ({recorded}, "
                           f"this directory's: {expected})")
    span = (identity.get("first_episode"), identity.get("n_episodes"))
    if span != (k * self.batch_size, self._count(k)):
      raise BatchFileError(f"{path}: holds {span[1]} episodes from {span[0]}, batch {k} is "
                           f"{self._count(k)} from {k * self.batch_size}")
    return identity["checksum"], metrics

  # --- running ----------------------------------------------------------------
  def episodes(self, k: int) -> np.ndarray:
    """Episode indices of batch k, padded to the batch size by repeating the last episode."""
    first = k * self.batch_size
    return np.minimum(np.arange(first, first + self.batch_size), self.n_episodes - 1)

  def metrics(self, episodes: np.ndarray) -> EpisodeMetrics | TerrainMetrics:
    """Per-episode metrics (numpy) of `batch_size` episode indices, through the batch function
    (decided episodes stopped where the manifest says so, `Experiment.run`)."""
    stop = self.manifest["stop_decided"]
    gait, ic, physical = self.inputs.take(episodes)
    if backends.get(self.backend).on_device:
      if self._mesh is None:
        self._mesh = self._device_mesh()
      sharding = NamedSharding(self._mesh, PartitionSpec(BATCH_AXIS))
      put = lambda a: jax.device_put(a, sharding)  # noqa: E731
      try:
        return self.exp.run(jax.tree.map(put, gait), jax.tree.map(put, ic), self.backend,
                            self.horizon, jax.tree.map(put, physical), stop_decided=stop,
                            mesh=self._mesh)
      except jax.errors.JaxRuntimeError as err:
        if "RESOURCE_EXHAUSTED" not in str(err):
          raise
        raise ValueError(
            f"--batch-size = {self.batch_size}: a batch does not fit in the memory of "
            f"{self.manifest['device']} ({str(err).splitlines()[0][:160]}); run the sweep "
            f"into a new --out directory with a smaller --batch-size, e.g. "
            f"{max(self.n_devices, self.batch_size // 4 // self.n_devices * self.n_devices)} "
            f"({self.dir} keeps the batch size it was started with)") from err
    # Physical values stay float64 numpy: CPU MuJoCo's per-episode models take them exactly.
    return self.exp.run(jax.tree.map(jnp.asarray, gait), jax.tree.map(jnp.asarray, ic),
                        self.backend, self.horizon, physical, stop_decided=stop)

  def _count(self, k: int) -> int:
    return min(self.batch_size, self.n_episodes - k * self.batch_size)

  def run_batch(self, k: int) -> None:
    """Runs batch k and saves its episodes' metrics (the padding dropped) and identity."""
    m = self.metrics(self.episodes(k))
    arrays = {name: np.asarray(x[:self._count(k)]) for name, x in m._asdict().items()}
    store.write_batch(store.batch_path(self.dir, k), arrays, {
        "sweep_id": self.manifest["sweep_id"], "backend": self.backend,
        "batch_size": self.batch_size, "first_episode": k * self.batch_size,
        "n_episodes": self._count(k)})
    self._verified.add(k)
    self._failures.pop(k, None)

  def run(self, shard: tuple[int, int] | None = None) -> xr.Dataset | None:
    """Runs the pending batches (all, or shard (I, N)'s) with a progress bar.

    Then, if every batch of the sweep is on disk, writes and returns the dataset;
    else (other shards' batches missing) returns None.
    """
    todo, steps = self.pending(shard), self.horizon[0] * self.horizon[1]
    if todo:
      self._check_device()
    store.check_writable(self.dir / BATCHES, "--out")
    i, n = shard or (0, 1)
    total = sum(self._count(k) for k in range(i, self.n_batches, n))
    start, new = time.perf_counter(), 0
    with tqdm(total=total, initial=total - sum(self._count(k) for k in todo), unit="ep",
              disable=self.quiet, dynamic_ncols=True,
              desc=self.sweep.source + (f" shard {i}/{n}" if shard else "")) as bar:
      def claim_and_run(k: int, wait: bool) -> bool:
        """Runs batch k unless another writer of this directory holds it (then False;
        `wait`: until it is done) or it is done (`store.claim_batch`)."""
        nonlocal new
        with store.claim_batch(self.dir, k, wait=wait) as claimed:
          if not claimed:
            return False
          if not self._verifies(k):
            with step_progress(f"batch {k}", self._count(k) * steps, leave=False,
                               disable=self.quiet or backends.get(self.backend).on_device):
              self.run_batch(k)
            new += self._count(k)
        bar.update(self._count(k))
        bar.set_postfix_str(f"{new * steps / (time.perf_counter() - start):.3g} steps/s")
        return True

      # Another writer's batches are left to it, then waited for and run here only if it
      # left them undone.
      for k in [k for k in todo if not claim_and_run(k, wait=False)]:
        claim_and_run(k, wait=True)
    wall, missing = time.perf_counter() - start, self.pending()
    ds = None if missing else self.dataset()
    if ds is not None:
      write_netcdf(self.dir / RESULTS, ds)
    if not self.quiet:
      rate = f"{new / wall:.3g} episodes/s, {new * steps / wall:.3g} steps/s" if new else "none"
      where = (f"{len(missing)} of {self.n_batches} batches still to come from other shards: "
               "the last shard to end, or the command without --shard, writes results.nc"
               if missing else f"{self.n_episodes} in {self.dir / RESULTS}")
      print(f"{new} new episodes in {wall:.1f} s ({rate}; batch {self.batch_size}, "
            f"{self.backend}); {where}", file=sys.stderr)
    return ds

  # --- results ----------------------------------------------------------------
  def _load_batches(self) -> tuple[EpisodeMetrics | TerrainMetrics, str]:
    """Every batch's metrics, concatenated, and a checksum of the batch files' checksums."""
    parts, digest = [], hashlib.sha256()
    for k in range(self.n_batches):
      checksum, metrics = self._read_verified(k)
      digest.update(checksum.encode())
      parts.append(metrics)
    return (self.exp.metrics_type(*(np.concatenate(x) for x in zip(*parts))),
            digest.hexdigest())

  def dataset(self) -> xr.Dataset:
    """The labeled results of a finished sweep (every batch on disk)."""
    metrics, checksum = self._load_batches()
    return build_dataset(self.sweep, self.manifest, metrics, experiment=self.exp,
                         draws=self.draws, travel=self.travel, omega=self.omega,
                         horizon=self.horizon, n_modules=self.sim.robot.n_modules,
                         batches_checksum=checksum)

  def results(self) -> xr.Dataset:
    """results.nc of a finished sweep, once every batch file verifies and the dataset holds
    their episodes (the same checksum of the batches, the same metrics); else refuses,
    naming the file."""
    path = self.dir / RESULTS
    command = (f"rerun its `mjx-sidewind sweep {self.manifest['source']} --out {self.dir}` "
               "command to re-run it and rewrite " + RESULTS)
    for k in self.pending():
      raise ValueError(f"{self._failures.get(k, f'{store.batch_path(self.dir, k)}: missing')}: {command}")
    ds = load_results(path)
    metrics, checksum = self._load_batches()
    order = (*self.sweep.dim_names, IC_DIM)
    for name, x in metrics._asdict().items():
      saved = ds[name].transpose(*order, ...).values if name in ds else None
      if (ds.attrs.get("batches_checksum") != checksum or saved is None or saved.size != x.size
          or not np.array_equal(saved.reshape(x.shape), x, equal_nan=True)):
        raise ValueError(f"{path} was not made from the batch files beside it ({name} "
                         f"differs): {command}")
    return ds


def run_sweep(path, out_dir, options: SweepOptions = SweepOptions(), *,
              shard: tuple[int, int] | None = None, n_ic: int | None = None,
              physical: dict[str, float] | None = None, profile: str | None = None,
              dt: float | None = None) -> xr.Dataset | None:
  """Runs (or resumes) the sweep file at `path`, or one shard (I, N) of it, into `out_dir`
  with `options` (`SweepOptions`, as `open_run`).

  `n_ic`, `physical` ({name: value}), `profile` and `dt` (s) replace the file's
  initial_conditions.n, fixed physical values, profile and time step
  (`sweep_file.parse_sweep`). Returns the dataset, or None while other shards' batches are
  missing.
  """
  shard = check_shard(shard)  # before the sweep's travel directions are measured
  return open_run(load_sweep(path, n_ic, physical, profile, dt), out_dir, options).run(shard)


# --- a finished sweep, read back (`crosscheck`, `show`) ---------------------------------
def swept_values(run: SweepRun) -> list[dict]:
  """Each grid cell's swept parameters, {name: value}, in cell order."""
  return [{p: cell[p] for d in run.sweep.dims for p in d.values} for cell in run.sweep.cells()]


def cell_label(values: dict) -> str:
  """A cell's swept values as text, e.g. "G=0, spacing=0.6"."""
  return ", ".join(f"{p}={v:g}" for p, v in values.items())


def find_cell(text: str, cells: list[dict]) -> int:
  """Index of the grid cell named by `NAME=VALUE,...` (every swept parameter, any order)."""
  labels = "; ".join(map(cell_label, cells))
  want = {}
  for item in text.split(","):
    name, sep, value = item.partition("=")
    try:
      if not sep:
        raise ValueError(item)
      want[name.strip()] = float(value)
    except ValueError:
      raise ValueError(f"--cell {text!r}: expected NAME=VALUE,... naming one of: "
                       f"{labels}") from None
  for c, swept in enumerate(cells):
    if set(swept) == set(want) and all(math.isclose(swept[p], want[p], abs_tol=1e-9)
                                       for p in want):
      return c
  raise ValueError(f"--cell {text!r} is not a cell of this sweep; its cells: {labels}")


def open_sweep(out_dir) -> tuple[SweepRun, xr.Dataset]:
  """The finished sweep in `out_dir` (inputs rebuilt from its manifest) and its dataset,
  every batch file and the dataset verified (`SweepRun.results`)."""
  out_dir = pathlib.Path(out_dir)
  if not (out_dir / MANIFEST).is_file():
    raise ValueError(f"{out_dir}: no {MANIFEST}: not a sweep directory (made by "
                     "`mjx-sidewind sweep FILE --out DIR`)")
  if not (out_dir / RESULTS).is_file():
    raise ValueError(f"{out_dir}: no {RESULTS}: the sweep has not finished; rerun its "
                     "`mjx-sidewind sweep` command to complete it")
  manifest = store.read_manifest(out_dir)
  sweep = parse_recorded(manifest["text"], manifest["source"], manifest["overrides"])
  run = SweepRun(plan_sweep(sweep), out_dir, manifest, quiet=True)
  run.check_physics()
  return run, run.results()


def saved_metrics(run: SweepRun, ds: xr.Dataset, episodes: np.ndarray
                  ) -> EpisodeMetrics | TerrainMetrics:
  """The dataset's per-episode metrics of the given episode indices (cell-major, then IC)."""
  order = (*run.sweep.dim_names, IC_DIM)
  out = []
  for name in run.exp.metrics_type._fields:
    x = ds[name].transpose(*order, ...).values
    out.append(x.reshape(run.n_episodes, *x.shape[len(order):])[episodes])
  return run.exp.metrics_type(*out)
