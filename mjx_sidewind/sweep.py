"""`mjx-sidewind sweep FILE --out DIR`: a sweep's episodes in fixed-size batches, resumable.

The grid (see `sweep_file`) times `n_ic` initial conditions per cell is laid
out as episodes in C order (cell-major, then IC). Episode inputs depend only on
(seed, cell index, IC index), never on batching: cell c draws its ICs with
seed SeedSequence([seed, c]). Every episode of a sweep shares one gait
frequency (the file's `omega`, else the smallest trackable one over the
sweep's gaits at its profile's values), hence one horizon, so batch k
(episodes k*B .. k*B+B-1, the last one padded by repeating the final episode)
always goes through the same compiled function: the sweep compiles once.
Physical values (`physics.PhysicalParams`) are inputs of that function like
the gait: each episode carries its cell's, so a physical parameter in [grid]
compiles nothing more. On the device backends (MJX, MuJoCo Warp) each batch is
split over every device along its batch axis
(`SweepRun._device_batch_fn`).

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
                       written first, once: the first writer wins (`_atomic_write`)
  batches/batch_K.npz  per-episode metrics of batch K, each written atomically, with its
                       identity (`BatchFileError` lists what is verified): the sweep's
                       identity `sweep_id`, backend, batch size, episode range and a
                       checksum of the metrics
  results.nc           the labeled dataset (`SweepRun.dataset`), written once every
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
import datetime
import errno
import hashlib
import importlib.metadata
import json
import math
import os
import pathlib
import platform
import shlex
import socket
import subprocess
import sys
import tempfile
import time
import tomllib
import warnings
import zipfile
import zlib

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from tqdm import tqdm

import mjx_sidewind
from mjx_sidewind import experiments as ex
from mjx_sidewind import physics
from mjx_sidewind.gait import trackable_frequency
from mjx_sidewind.params import (FREQUENCY_MAX_HZ, REEL_SPEED_MARGIN, GaitParams,
                                  RobotParams, SimConfig, validate_gait)
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.rollout import (AUTO_BACKEND_HELP, BACKENDS, DEVICE_BACKENDS, InitialCondition,
                                   Simulator, default_backend, device_description, real_dtype)
from mjx_sidewind.sweep_file import (OMEGA_KEY, PARAMS, PHYSICAL, Sweep, load_sweep,
                                     parse_recorded)
from mjx_sidewind.validate import check_choice, check_int_range, check_range

IC_DIM, CYCLE_DIM, MODULE_DIM, BATCH_AXIS = "ic", "cycle", "module", "batch"
# The dimension of each per-episode metric with one (the others are scalars per episode).
METRIC_DIMS = {"per_cycle_displacement_m": CYCLE_DIM, "ground_contact_fraction": MODULE_DIM,
               "template_contact_fraction": MODULE_DIM}
RESULTS, MANIFEST, BATCHES = "results.nc", "manifest.json", "batches"
# 2: records the device count; 3: the model and solver settings; 4: the sweep identity
# (batch files carry it, their episode range and a checksum); 5: ground-contact metrics
MANIFEST_FORMAT = 5
MANIFEST_KEYS = ("format", "source", "text", "overrides", "config", "sweep_id", "backend",
                 "batch_size", "n_devices", "device", "software", "physics", "travel_offset_rad")
IDENTITY = "identity"  # the batch file entry of its JSON identity record
# Largest job (episodes x physics steps per episode) started without --force: 1e11 steps is
# about 5 h for MuJoCo Warp on an H100 at its 5.6 M steps/s (README "Backends").
MAX_STEPS = 10**11
# Steps per second assumed by the estimate printed before a job, as measured (README
# "Measured on this machine"): CPU MuJoCo on a 2-core CPU (batches of 4-16), MJX on that
# CPU, MJX and MuJoCo Warp on an H100 (batches of 4096 and 16384).
ESTIMATED_STEPS_PER_S = {"mujoco": 4e4, "mjx on cpu": 3e3, "mjx": 7e5, "warp": 5.6e6}
# Episodes per device when the batch size is not given: MJX on CPU peaks near
# 4 (README throughput table); on an accelerator the batch should fill the
# device: MuJoCo Warp on an H100 ran the post scene at 3.2 M steps/s at 4096 and
# 5.6 M at 16384 (benchmarks/results/throughput_H100_posts_warp.json); CPU MuJoCo
# gives each thread a few episodes.
MJX_CPU_PER_DEVICE, MJX_ACCELERATOR_PER_DEVICE, MUJOCO_PER_THREAD = 4, 2048, 4
WARP_PER_DEVICE = 16384
MAX_SHARDS = 100_000
MAX_BATCH_SIZE = 10**7
CPU_POOL_PER_DEVICE = 4  # XLA CPU threads (PJRT_NPROC) per host device, see _device_batch_fn
# variable: (long name, units); flags have units "1"
VARIABLES = {
    "speed_m_per_cycle": ("speed", "m/cycle"),
    "speed_bl_per_cycle": ("speed", "body lengths/cycle"),
    "cost_of_transport": ("mechanical cost of transport c_mt", "1"),
    "wavelength_m": ("measured body wavelength", "m"),
    "crossed": ("whole body crossed the row", "1"),
    "jammed": ("jammed between posts", "1"),
    "success": ("traversed (crossed, not jammed, stable)", "1"),
    "cycles_to_traverse": ("cycles to traverse", "cycles"),
    "reorientation_deg": ("reorientation", "deg"),
    "unstable": ("simulation unstable", "1"),
    "per_cycle_displacement_m": ("centre-of-geometry displacement per cycle", "m"),
    "ground_contact_fraction": ("share of the steady window in ground contact", "1"),
    "template_contact_fraction": ("share of the steady window the template rests on the ground",
                                  "1"),
    "contact_pattern_error": ("share of module-samples whose contact differs from the template's",
                              "1"),
    "contact_patches": ("mean number of separate ground-contact patches", "1"),
    "slip_speed_m_per_s": ("mean speed of modules in ground contact", "m/s"),
    "ic_distance": ("initial distance from the row line", "m"),
    "ic_attack_angle_deg": ("initial attack angle", "deg"),
    "ic_lattice_offset": ("post-lattice offset", "fraction of spacing"),
    "ic_phase": ("initial gait phase", "rad"),
    "travel_offset_deg": ("flat-ground travel direction minus heading", "deg"),
}
_DRAWS = ("distance", "attack_angle_deg", "lattice_offset", "phase")
_GAIT_KEYS = ("amp_h_deg", "xi_h", "amp_v_deg", "xi_v", "G", "G_v", "droop_ratio",
              "vertical_phased")  # the cells' gait values


def _cell_attrs(key: str) -> dict:
  """Attributes of a per-cell summary variable (a key of experiments.summarize)."""
  base = key.removesuffix("_std").removesuffix("_mean")
  return {"long_name": f"{key.replace('_', ' ')} per cell (experiments.summarize)",
          "units": VARIABLES[base][1] if base in VARIABLES else "1"}


def _cell_seed(seed: int, cell: int) -> int:
  return int(np.random.SeedSequence([seed, cell]).generate_state(1)[0])


def _host_gait(cell: dict, omega: float) -> GaitParams:
  """The gait of a cell's values (floats), or of every cell's (arrays, `Sweep.values`)."""
  return GaitParams(amp_h=np.radians(cell["amp_h_deg"]), xi_h=cell["xi_h"],
                    amp_v=np.radians(cell["amp_v_deg"]), xi_v=cell["xi_v"], omega=omega,
                    G=cell["G"], G_v=cell["G_v"], droop_ratio=cell["droop_ratio"],
                    vertical_phased=cell["vertical_phased"])


def _atomic_write(path: pathlib.Path, write, first_wins: bool = False) -> bool:
  """write(file) into a temporary file, then moves it to path; True if it did.

  Readers see no file or a whole one, never a partial one. The temporary file is
  named after this host and process, so concurrent writers (shards on several
  hosts, a retried task beside a stale one) never share it; a failed write (a full
  disk) removes it. first_wins: link instead of replace, so that an existing path is
  kept (and False returned).
  """
  tmp = path.with_name(f"{path.name}.{socket.gethostname()}-{os.getpid()}.tmp")
  try:
    with open(tmp, "wb") as f:
      write(f)
      f.flush()
      os.fsync(f.fileno())
  except BaseException:
    tmp.unlink(missing_ok=True)
    raise
  if not first_wins:
    os.replace(tmp, path)
    return True
  try:
    os.link(tmp, path)
    return True
  except FileExistsError:
    return False
  finally:
    tmp.unlink()


def _git_revision() -> str:
  """HEAD (+"-dirty") of the source checkout this package runs from (a clone, an editable
  install); "not a source checkout" for an installed wheel, whose version says what it is
  (the git repository around a site-packages folder is the user's, not this package's);
  "unknown" without git. Never writes."""
  root = pathlib.Path(__file__).resolve().parents[1]
  pyproject = root / "pyproject.toml"
  if not (pyproject.is_file() and 'name = "mjx_sidewind"' in pyproject.read_text()):
    return "not a source checkout"
  env = dict(os.environ, GIT_OPTIONAL_LOCKS="0")  # git status leaves the index alone

  def git(*cmd: str) -> str:
    return subprocess.run(["git", "-C", str(root), *cmd], capture_output=True, text=True,
                          check=True, env=env).stdout.strip()
  try:
    if pathlib.Path(git("rev-parse", "--show-toplevel")).resolve() != root:
      return "not a source checkout"
    rev, dirty = git("rev-parse", "HEAD"), git("status", "--porcelain", "-uno")
  except (OSError, subprocess.CalledProcessError):
    return "unknown"
  return rev + ("-dirty" if dirty else "")


# Software whose version the manifest and dataset record (distribution names).
RECORDED_PACKAGES = ("mjx_sidewind", "jax", "jaxlib", "mujoco", "mujoco-mjx", "warp-lang",
                     "numpy")
# Dataset attributes of the process and moment rather than of the results: two runs of one
# sweep differ in these only.
PROCESS_ATTRS = ("git_revision", "started_utc", "started_command_line", "started_xla_flags",
                 "written_utc")


def _software() -> dict:
  """Versions (the installed distributions' metadata), Python and device libraries of this
  process, and the source revision, as the dataset's attributes name them."""
  def version(package: str) -> str:
    try:
      return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:  # e.g. run from a checkout on PYTHONPATH
      return mjx_sidewind.__version__ if package == "mjx_sidewind" else "not installed"
  out = {f"{p.replace('-', '_')}_version": version(p) for p in RECORDED_PACKAGES}
  return dict(out, python_version=platform.python_version(), git_revision=_git_revision())


def _invocation() -> dict:
  """When (UTC, ISO 8601) and how this process was started: command line and XLA_FLAGS."""
  return {"utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
          "command_line": shlex.join(sys.argv), "xla_flags": os.environ.get("XLA_FLAGS", "")}


def _physics(profile: str) -> dict:
  """The model and solver settings sweeps run with (this version's defaults) and the named
  physical profile's values (the compiled model's), JSON-ready."""
  return json.loads(json.dumps({"robot": dataclasses.asdict(RobotParams()),
                                "sim": dataclasses.asdict(SimConfig()),
                                "physical": physics.as_dict(physics.profile(profile)),
                                "profile": {"name": profile}}))


def _differences(old: dict, new: dict) -> list[str]:
  """Keys whose values differ, `key.sub` where both values are tables."""
  out = []
  for k in sorted({*old, *new}):
    a, b = old.get(k), new.get(k)
    if isinstance(a, dict) and isinstance(b, dict):
      out += [f"{k}.{sub}" for sub in sorted({*a, *b}) if a.get(sub) != b.get(sub)]
    elif a != b:
      out.append(k)
  return out


def check_writable(directory: pathlib.Path, flag: str) -> None:
  """Creates `directory` (and its parents) and a file in it, removed again: a destination
  that cannot be written fails here, before a long run, as an OSError naming it."""
  try:
    directory.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryFile(dir=directory):
      pass
  except OSError as err:
    raise OSError(err.errno, f"{flag} {directory}: cannot write there ({err.strerror})") from None


def job_size(n_episodes: int, steps_per_episode: int, backend: str, force: bool) -> str:
  """The job's size and a time estimate (one line); refuses beyond MAX_STEPS unless `force`."""
  steps = n_episodes * steps_per_episode
  key = "mjx on cpu" if backend == "mjx" and jax.default_backend() == "cpu" else backend
  rate = ESTIMATED_STEPS_PER_S[key]
  line = (f"{n_episodes} episodes x {steps_per_episode} steps = {steps:.3g} steps, about "
          f"{_duration(steps / rate)} of stepping at {rate:.3g} steps/s ({key}, README "
          "\"Measured on this machine\"; compile time excluded)")
  if steps > MAX_STEPS and not force:
    raise ValueError(f"{line}: more than the {MAX_STEPS:.0e} steps started without --force; "
                     "make the job smaller or pass --force")
  return line


def _duration(seconds: float) -> str:
  for unit, size in (("d", 86400), ("h", 3600), ("min", 60)):
    if seconds >= size:
      return f"{seconds / size:.3g} {unit}"
  return f"{seconds:.2g} s"


def _flags(overrides: dict) -> str:
  """Command-line overrides (`Sweep.overrides`) as the flags that give them."""
  flags = {"initial_conditions.n": "--n-ic {}", "profile": "--profile {}"}
  return " ".join(flags[k].format(v) if k in flags else f"--set {k.removeprefix('fixed.')}={v}"
                  for k, v in overrides.items())


def read_manifest(out_dir: pathlib.Path) -> dict | None:
  """DIR/manifest.json, or None where there is none; refuses one that is not a manifest of
  this version (not UTF-8 JSON, not an object, a key missing, another format), naming it."""
  path = out_dir / MANIFEST
  try:
    manifest = json.loads(path.read_text())
  except FileNotFoundError:
    return None
  except NotADirectoryError:
    raise NotADirectoryError(errno.ENOTDIR, "a file is in the way of this directory",
                             str(out_dir)) from None
  except (UnicodeDecodeError, json.JSONDecodeError) as err:
    raise ValueError(f"{path}: not a sweep manifest (not UTF-8 JSON: {err})") from None
  if not isinstance(manifest, dict):
    raise ValueError(f"{path}: not a sweep manifest (a JSON {type(manifest).__name__}, not an "
                     "object)")
  if manifest.get("format") != MANIFEST_FORMAT:
    raise ValueError(f"{path}: manifest format {manifest.get('format')!r}, this version reads "
                     f"{MANIFEST_FORMAT}: run the sweep into another --out directory")
  missing = [k for k in MANIFEST_KEYS if k not in manifest]
  if missing:
    raise ValueError(f"{path}: not a sweep manifest (no {', '.join(missing)})")
  return manifest


def load_results(path) -> xr.Dataset:
  """A sweep's results.nc, loaded; refuses, naming it, one that is missing, not netCDF
  (truncated, foreign) or not a sweep dataset."""
  path = pathlib.Path(path)
  if not path.is_file():
    raise ValueError(f"{path} not found: run (or finish) `mjx-sidewind sweep FILE --out "
                     f"{path.parent}` first")
  try:
    ds = xr.load_dataset(path, engine="h5netcdf")
  except PermissionError:
    raise
  except (OSError, ValueError) as err:
    raise ValueError(f"{path}: not a readable netCDF dataset ({type(err).__name__}: "
                     f"{str(err).splitlines()[0][:120]})") from None
  missing = [v for v in ("speed_m_per_cycle", "success") if v not in ds]
  missing += [a for a in ("terrain", "n_ic", "sweep_file") if a not in ds.attrs]
  if missing:
    raise ValueError(f"{path}: not a sweep dataset (no {', '.join(missing)})")
  return ds


def results_dir(out_dir) -> pathlib.Path:
  """--out as an absolute path; object-store URLs are refused (the layout needs rename and link)."""
  if not str(out_dir).strip():
    raise ValueError("--out must name a results directory, got an empty path")
  if "://" in str(out_dir):
    raise ValueError(f"--out = {str(out_dir)!r} must be a filesystem path, local or shared by "
                     "the hosts (object-store URLs are not supported: README \"Sweeps on a "
                     "cluster\")")
  return pathlib.Path(out_dir).absolute()


def sweep_identity(sweep: Sweep) -> str:
  """sha256 (hex) of what determines a sweep's episodes: its parsed file (`Sweep.config`:
  every setting; the description and comments excluded), its command-line overrides and
  the model, solver and profile values (`_physics`)."""
  record = {"config": sweep.config(), "overrides": sweep.overrides,
            "physics": _physics(sweep.profile)}
  return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def _checksum(arrays: dict[str, np.ndarray]) -> str:
  """sha256 (hex) of the metrics of a batch: each field's name, dtype, shape and bytes."""
  digest = hashlib.sha256()
  for name in ex.EpisodeMetrics._fields:
    x = np.ascontiguousarray(arrays[name])
    digest.update(f"{name} {x.dtype.str} {x.shape}".encode())
    digest.update(x.tobytes())
  return digest.hexdigest()


class BatchFileError(ValueError):
  """A batch file that does not verify; the message names it and what failed: unreadable
  (truncated, empty, not an .npz), no identity record (another program or version), another
  sweep, backend or batch size, another episode range, a missing metric, or metrics that
  do not match their checksum."""


def read_batch(path: pathlib.Path) -> tuple[dict, ex.EpisodeMetrics]:
  """A batch file's identity record and metrics, checked against each other (episode
  count, checksum); raises BatchFileError naming the file."""
  try:
    with np.load(path, allow_pickle=False) as z:
      arrays = {name: z[name] for name in z.files}
  except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as err:
    raise BatchFileError(f"{path}: not a readable batch file ({type(err).__name__}: "
                         f"{str(err)[:120]})") from None
  try:
    identity = json.loads(str(arrays.pop(IDENTITY)))
    count = identity["n_episodes"]
    missing = [f for f in ex.EpisodeMetrics._fields if f not in arrays]
  except (KeyError, ValueError, TypeError):
    raise BatchFileError(f"{path}: no identity record (written by another program or "
                         "version)") from None
  if missing:
    raise BatchFileError(f"{path}: no {', '.join(missing)}")
  if any(x.shape[:1] != (count,) for x in arrays.values()) or (
      _checksum(arrays) != identity.get("checksum")):
    raise BatchFileError(f"{path}: its metrics do not match the checksum of its identity "
                         "record (changed or damaged)")
  return identity, ex.EpisodeMetrics(*(arrays[f] for f in ex.EpisodeMetrics._fields))


def default_batch_size(backend: str, n_episodes: int) -> int:
  """Episodes per batch for this machine, no more than the sweep needs (whole devices)."""
  if backend == "mujoco":
    return min(MUJOCO_PER_THREAD * (os.cpu_count() or 1), n_episodes)
  n_dev = jax.device_count()
  if jax.default_backend() == "cpu":
    per = MJX_CPU_PER_DEVICE
  else:
    per = WARP_PER_DEVICE if backend == "warp" else MJX_ACCELERATOR_PER_DEVICE
  return n_dev * min(per, -(-n_episodes // n_dev))


class SweepRun:
  """A sweep bound to its results directory; `run()` does the pending batches.

  Args:
    sweep: the parsed sweep file.
    out_dir: results directory (created; may hold this sweep's earlier progress).
    backend: "auto", "mjx", "warp" or "mujoco"; on resume "auto" takes the recorded one.
    batch_size: episodes per compiled batch (default: `default_batch_size`, or the
      recorded one on resume); a multiple of the device count for MJX and Warp.
  """

  def __init__(self, sweep: Sweep, out_dir, backend: str = "auto",
               batch_size: int | None = None, quiet: bool = False, force: bool = False):
    check_choice("--backend", backend, ("auto", *BACKENDS))
    if batch_size is not None:
      check_int_range("--batch-size", batch_size, 1, MAX_BATCH_SIZE)
    self.sweep, self.dir, self.quiet = sweep, results_dir(out_dir), quiet
    self._verified: set[int] = set()  # batch files that verified
    self._failures: dict[int, str] = {}  # batch files that did not: why
    manifest = self._check_manifest(backend, batch_size)
    self.sim = Simulator(RobotParams(), SimConfig(), sweep.terrain,
                         physics.profile(sweep.profile))
    self.exp = ex.Experiment(self.sim, ex.ExperimentConfig(
        terrain=sweep.terrain, n_cycles=sweep.n_cycles, work=sweep.work))
    cells, physical = sweep.cells(), sweep.physical()
    every_cell = _host_gait({k: sweep.values(k) for k in _GAIT_KEYS}, 1.0)
    validate_gait(every_cell)  # amplitudes first: the frequency divides by them
    self.omega = sweep.omega or self._derived_omega(cells, every_cell)
    self.horizon = self.exp.horizon(_host_gait(cells[0], self.omega))
    self.n_episodes = len(cells) * sweep.n_ic
    software = _software()
    if manifest is None:
      backend, batch_size = self._check_orphan_batches(backend, batch_size)
      chosen = default_backend() if backend == "auto" else backend
      self._say(job_size(self.n_episodes, self.horizon[0] * self.horizon[1], chosen, force))
      manifest = self._publish_manifest(backend, chosen, batch_size, cells, physical,
                                        software)
    else:
      self._say(job_size(self.n_episodes, self.horizon[0] * self.horizon[1],
                         manifest["backend"], True))
    gaits = [_host_gait(cell, self.omega) for cell in cells]
    self.manifest = manifest
    self.backend, self.batch_size, self.n_devices, self.travel = (manifest[k] for k in (
        "backend", "batch_size", "n_devices", "travel_offset_rad"))
    self.n_batches = -(-self.n_episodes // self.batch_size)
    if manifest["software"] != software:
      warnings.warn(f"{self.dir} was started under {manifest['software']}, resumed under "
                    f"{software}")
    if sweep.text != manifest["text"]:
      self._say(f"{sweep.source} differs from the sweep file {self.dir} was started with in "
                "its description or comments only: the dataset keeps the recorded file")
    self._check_physics()
    self._inputs(cells, gaits, physical)
    self._device_fn = None  # built on the first device batch: opening a sweep needs no GPU

  def _say(self, message: str) -> None:
    if not self.quiet:
      print(message, file=sys.stderr)

  def _derived_omega(self, cells: list[dict], every_cell: GaitParams) -> float:
    """The smallest trackable frequency over the cells' gaits, Hz, checked against its range:
    that of the cell with the largest amplitude (the frequency falls with the larger of
    A_H and A_V, `gait.max_cable_rate_per_hz`)."""
    widest = int(np.argmax(np.maximum(every_cell.amp_h, every_cell.amp_v)))
    try:
      omega = trackable_frequency(self.sim.physical, _host_gait(cells[widest], 1.0),
                                  REEL_SPEED_MARGIN)
    except ValueError as err:
      raise ValueError(f"{self.sweep.source}: {err} as fixed.{OMEGA_KEY}") from None
    return check_range(f"{self.sweep.source}: the gait frequency derived from the amplitudes "
                       f"and the reel speed (set fixed.{OMEGA_KEY} to choose one), Hz", omega,
                       0.0, FREQUENCY_MAX_HZ, low_inclusive=False)

  def _device_batch_fn(self):
    """jit(shard_map(batch of episodes)) over a 1-D mesh of every device, inputs NamedSharded.

    shard_map keeps each device's slice independent: under plain jit the vmapped
    solver loops of mjx.step would all-reduce their stop condition across devices
    at every iteration.
    """
    if jax.default_backend() == "cpu" and self.n_devices > 1 and (
        int(os.environ.get("PJRT_NPROC", "0")) < CPU_POOL_PER_DEVICE * self.n_devices):
      warnings.warn(f"{self.n_devices} CPU devices: set PJRT_NPROC >= "
                    f"{CPU_POOL_PER_DEVICE * self.n_devices} before starting Python; jaxlib "
                    "0.10's batched LAPACK kernels can deadlock XLA's CPU thread pool when "
                    "several devices call them at once")
    mesh = Mesh(np.array(jax.devices()), (BATCH_AXIS,))
    self._sharding = NamedSharding(mesh, PartitionSpec(BATCH_AXIS))

    local = self.sim.batch_episodes(*self.horizon, self.backend, self.exp.episode_reduce)
    spec = PartitionSpec(BATCH_AXIS)
    # check_vma=False: MJX's scans start from constants that shard_map's varying-axis
    # type check rejects; every value here is per episode anyway.
    return jax.jit(jax.shard_map(local, mesh=mesh, in_specs=(spec, spec, spec), out_specs=spec,
                                 check_vma=False))

  def _check_physics(self) -> None:
    """Refuses to add batches under other model/solver settings or profile values; warns
    for a finished sweep. Parts an older manifest lacks are not compared."""
    recorded, here = self.manifest["physics"], _physics(self.sweep.profile)
    diff = [f"{part}.{k}" for part in here if part in recorded
            for k in _differences(recorded[part], here[part])]
    if not diff:
      return
    msg = (f"{self.dir} was run with other model or solver settings than this version's "
           f"defaults, or other values of profile {self.sweep.profile!r} ({', '.join(diff)})")
    if self.pending():
      raise ValueError(msg + ": new batches would not match its others; use another --out "
                       "directory")
    warnings.warn(msg + "; episodes re-run from it (crosscheck) use the current settings")

  # --- directory ------------------------------------------------------------
  def _check_manifest(self, backend: str, batch_size: int | None) -> dict | None:
    manifest = read_manifest(self.dir)
    if manifest is None:
      return None
    if manifest["config"] != self.sweep.config():
      keys = _differences(manifest["config"], self.sweep.config())
      started = manifest["overrides"]
      if started != self.sweep.overrides and self._config_with(started) == manifest["config"]:
        raise ValueError(f"{self.dir} was started with {_flags(started) or 'no overrides'}, "
                         f"this command gives {_flags(self.sweep.overrides) or 'none'} (settings "
                         f"differ in {', '.join(keys)}): resume with the flags it was started "
                         "with, or use another --out directory")
      raise ValueError(f"{self.dir} holds a different sweep ({manifest['source']}; settings "
                       f"differ in {', '.join(keys)}): use another --out directory or remove "
                       "this one")
    for name, asked, recorded in (("--backend", backend, manifest["backend"]),
                                  ("--batch-size", batch_size, manifest["batch_size"])):
      if asked not in (None, "auto", recorded):
        raise ValueError(f"{self.dir} was started with {name} {recorded}; resume with that "
                         f"(or leave {name} out), not {asked}")
    return manifest

  def _config_with(self, overrides: dict) -> dict | None:
    """This sweep file's settings under other command-line overrides (None: they do not
    apply to it)."""
    try:
      return parse_recorded(self.sweep.text, self.sweep.source, overrides).config()
    except ValueError:
      return None

  def _check_orphan_batches(self, backend: str, batch_size: int | None
                            ) -> tuple[str, int | None]:
    """A DIR without manifest whose batches/ holds batch files: refused unless every one
    verifies as this sweep's; then their backend and batch size, else the ones asked."""
    paths = sorted((self.dir / BATCHES).glob("batch_*.npz"))
    if not paths:
      return backend, batch_size
    sweep_id, recorded = sweep_identity(self.sweep), set()
    for path in paths:
      try:
        identity, _ = read_batch(path)
        if identity["sweep_id"] != sweep_id:
          raise BatchFileError(f"{path}: of another sweep")
        first = int(path.stem.removeprefix("batch_")) * identity["batch_size"]
        if identity["first_episode"] != first:
          raise BatchFileError(f"{path}: holds episodes from {identity['first_episode']}, its "
                               f"name says {first}")
      except (ValueError, KeyError, TypeError) as err:  # BatchFileError is a ValueError
        raise ValueError(f"{self.dir} has no {MANIFEST}, and its {BATCHES}/ holds "
                         f"{len(paths)} batch files that are not all of this sweep ({err}): use "
                         f"another --out directory, or remove {self.dir / BATCHES}") from None
      recorded.add((identity["backend"], identity["batch_size"]))
    if len(recorded) > 1:
      raise ValueError(f"{self.dir} has no {MANIFEST}, and its batch files were run with "
                       f"several backends or batch sizes {sorted(recorded)}: use another --out "
                       "directory")
    (chosen, size), = recorded
    for name, asked, was in (("--backend", backend, chosen), ("--batch-size", batch_size, size)):
      if asked not in (None, "auto", was):
        raise ValueError(f"{self.dir}: its batch files were run with {name} {was}; resume "
                         f"with that (or leave {name} out), not {asked}")
    self._say(f"{self.dir} has no {MANIFEST}; its {len(paths)} batch files are of this sweep: "
              "writing the manifest again")
    return chosen, size

  def _publish_manifest(self, backend: str, chosen: str, batch_size: int | None,
                        cells: list[dict], physical: PhysicalParams, software: dict) -> dict:
    """Calibrates and writes the manifest of a new sweep on backend `chosen` (`backend` as
    asked: "auto" or one); returns the one on disk. The directory is checked writable
    first, before the calibration.

    A shard started at the same time may have written it first: then its manifest
    is checked against what was asked (as on resume) and returned.
    """
    n_devices = jax.device_count() if chosen in DEVICE_BACKENDS else 1
    size = default_batch_size(chosen, self.n_episodes) if batch_size is None else batch_size
    if size % n_devices:
      raise ValueError(f"--batch-size = {size} must be a multiple of the {n_devices} devices "
                       "it is sharded over")
    if size > self.n_episodes:
      self._say(f"--batch-size {size} is larger than the sweep's {self.n_episodes} episodes: "
                f"its one batch repeats the last episode {size - self.n_episodes} times "
                "(padding, dropped from the results)")
    check_writable(self.dir / BATCHES, "--out")
    s = self.sweep
    manifest = {"format": MANIFEST_FORMAT, "source": s.source, "text": s.text,
                "overrides": s.overrides, "config": s.config(), "sweep_id": sweep_identity(s),
                "backend": chosen, "batch_size": size, "n_devices": n_devices,
                "device": device_description(chosen), "software": software,
                "started": _invocation(), "physics": _physics(s.profile),
                "travel_offset_rad": self._calibrate(
                    [_host_gait(cell, self.omega) for cell in cells], physical)}
    if _atomic_write(self.dir / MANIFEST, lambda f: f.write(json.dumps(manifest, indent=1)
                                                            .encode()), first_wins=True):
      return manifest
    return self._check_manifest(backend, batch_size)

  def _check_device(self) -> None:
    """Refuses to run device-backend batches on devices other than the recorded ones."""
    here = device_description(self.backend)
    if self.backend in DEVICE_BACKENDS and self.manifest["device"] != here:
      raise ValueError(f"{self.dir} was started on {self.manifest['device']}; run its batches "
                       f"on the same (this process has {here}): float32 results differ "
                       "between device kinds and counts")

  def _batch_path(self, k: int) -> pathlib.Path:
    return self.dir / BATCHES / f"batch_{k:06d}.npz"

  def pending(self, shard: tuple[int, int] | None = None) -> list[int]:
    """Batches without a batch file that verifies: all, or shard (I, N)'s, those k with
    k % N == I. A file that fails is named (once) and left to be re-run."""
    i, n = shard or (0, 1)
    return [k for k in range(i, self.n_batches, n) if not self._verifies(k)]

  def _verifies(self, k: int) -> bool:
    if k in self._verified:
      return True
    if not self._batch_path(k).exists():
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

  def _read_verified(self, k: int) -> tuple[str, ex.EpisodeMetrics]:
    """Batch k's checksum and metrics, its identity checked against this sweep's."""
    path = self._batch_path(k)
    identity, metrics = read_batch(path)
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

  # --- inputs ---------------------------------------------------------------
  def _calibrate(self, gaits: list[GaitParams], physical: PhysicalParams) -> list[float]:
    """Per cell: travel direction minus heading (rad), so post-row ICs head at the row;
    measured once per distinct (gait, physical values) of the cells (`physical`: per cell)."""
    if self.sweep.terrain != "posts":
      return [0.0] * len(gaits)
    points = [(g, PhysicalParams(*(float(x[c]) for x in physical)))
              for c, g in enumerate(gaits)]
    if not self.quiet:
      print(f"calibrating the travel direction of {len(set(points))} gaits and physical "
            "values (CPU MuJoCo)", file=sys.stderr)
    return [self.exp.travel_offset(g, p) for g, p in points]

  def _inputs(self, cells: list[dict], gaits: list[GaitParams], physical: PhysicalParams
              ) -> None:
    """Every episode's gait, IC and physical values (host arrays, leading episode axis;
    physical values float64) and the IC draws; `physical`: per cell."""
    n, ics, phases, draws = self.sweep.n_ic, [], [], []
    for c, cell in enumerate(cells):
      ic, phase0, draw = ex.sample_initial_conditions(
          _cell_seed(self.sweep.seed, c), n, cell.get("spacing", 1.0), self.sim.n_posts,
          self.travel[c], self.sweep.ranges)
      ics.append(ic), phases.append(phase0), draws.append(draw)
    self.ic = InitialCondition(*(None if getattr(ics[0], f) is None  # heights: terrain only
                                 else np.concatenate([np.asarray(getattr(ic, f)) for ic in ics])
                                 for f in InitialCondition._fields))
    fields = {f: np.repeat(np.array([getattr(g, f) for g in gaits], real_dtype()), n)
              for f in GaitParams._fields[:-1]}
    self.gait = GaitParams(**fields, phase0=np.concatenate([np.asarray(p) for p in phases]))
    self.draws = {k: np.stack([d[k] for d in draws]) for k in _DRAWS}  # (cells, n_ic)
    self.physical = PhysicalParams(*(np.repeat(x, n) for x in physical))

  # --- running ----------------------------------------------------------------
  def episodes(self, k: int) -> np.ndarray:
    """Episode indices of batch k, padded to the batch size by repeating the last episode."""
    first = k * self.batch_size
    return np.minimum(np.arange(first, first + self.batch_size), self.n_episodes - 1)

  def metrics(self, episodes: np.ndarray) -> ex.EpisodeMetrics:
    """Per-episode metrics (numpy) of `batch_size` episode indices, through the batch function."""
    if self.backend in DEVICE_BACKENDS:
      if self._device_fn is None:
        self._device_fn = self._device_batch_fn()
      put = lambda a: jax.device_put(a[episodes], self._sharding)  # noqa: E731
      try:
        with jax.default_matmul_precision(self.sim.sim.matmul_precision):
          out = self._device_fn(jax.tree.map(put, self.gait), jax.tree.map(put, self.ic),
                                jax.tree.map(put, self.physical))
        return ex.EpisodeMetrics(*(np.asarray(x) for x in out))
      except jax.errors.JaxRuntimeError as err:
        if "RESOURCE_EXHAUSTED" not in str(err):
          raise
        raise ValueError(
            f"--batch-size = {self.batch_size}: a batch does not fit in the memory of "
            f"{self.manifest['device']} ({str(err).splitlines()[0][:160]}); run the sweep "
            f"into a new --out directory with a smaller --batch-size, e.g. "
            f"{max(self.n_devices, self.batch_size // 4 // self.n_devices * self.n_devices)} "
            f"({self.dir} keeps the batch size it was started with)") from err
    take = lambda a: jnp.asarray(a[episodes])  # noqa: E731
    # Physical values stay float64 numpy: CPU MuJoCo's per-episode models take them exactly.
    return self.exp.run(jax.tree.map(take, self.gait), jax.tree.map(take, self.ic), "mujoco",
                        self.horizon, jax.tree.map(lambda a: a[episodes], self.physical))

  def _count(self, k: int) -> int:
    return min(self.batch_size, self.n_episodes - k * self.batch_size)

  def run_batch(self, k: int) -> None:
    """Runs batch k and saves its episodes' metrics (the padding dropped) and identity."""
    m = self.metrics(self.episodes(k))
    arrays = {name: np.asarray(x[:self._count(k)]) for name, x in m._asdict().items()}
    identity = {"sweep_id": self.manifest["sweep_id"], "backend": self.backend,
                "batch_size": self.batch_size, "first_episode": k * self.batch_size,
                "n_episodes": self._count(k), "checksum": _checksum(arrays)}
    _atomic_write(self._batch_path(k), lambda f: np.savez(
        f, **arrays, **{IDENTITY: np.array(json.dumps(identity))}))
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
    check_writable(self.dir / BATCHES, "--out")
    i, n = shard or (0, 1)
    total = sum(self._count(k) for k in range(i, self.n_batches, n))
    start, new = time.perf_counter(), 0
    with tqdm(total=total, initial=total - sum(self._count(k) for k in todo), unit="ep",
              disable=self.quiet, dynamic_ncols=True,
              desc=self.sweep.source + (f" shard {i}/{n}" if shard else "")) as bar:
      for k in todo:
        self.run_batch(k)
        new += self._count(k)
        bar.update(self._count(k))
        bar.set_postfix_str(f"{new * steps / (time.perf_counter() - start):.3g} steps/s")
    wall, missing = time.perf_counter() - start, self.pending()
    ds = None if missing else self.dataset()
    if ds is not None:
      _atomic_write(self.dir / RESULTS, lambda f: f.write(ds.to_netcdf(engine="h5netcdf")))
    if not self.quiet:
      rate = f"{new / wall:.3g} episodes/s, {new * steps / wall:.3g} steps/s" if new else "none"
      where = (f"{len(missing)} of {self.n_batches} batches still to come from other shards: "
               "the last shard to end, or the command without --shard, writes results.nc"
               if missing else f"{self.n_episodes} in {self.dir / RESULTS}")
      print(f"{new} new episodes in {wall:.1f} s ({rate}; batch {self.batch_size}, "
            f"{self.backend}); {where}", file=sys.stderr)
    return ds

  # --- results ----------------------------------------------------------------
  def _load_batches(self) -> tuple[ex.EpisodeMetrics, str]:
    """Every batch's metrics, concatenated, and a checksum of the batch files' checksums."""
    parts, digest = [], hashlib.sha256()
    for k in range(self.n_batches):
      checksum, metrics = self._read_verified(k)
      digest.update(checksum.encode())
      parts.append(metrics)
    return ex.EpisodeMetrics(*(np.concatenate(x) for x in zip(*parts))), digest.hexdigest()

  def results(self) -> xr.Dataset:
    """results.nc of a finished sweep, once every batch file verifies and the dataset holds
    their episodes (the same checksum of the batches, the same metrics); else refuses,
    naming the file."""
    path = self.dir / RESULTS
    command = (f"rerun its `mjx-sidewind sweep {self.manifest['source']} --out {self.dir}` "
               "command to re-run it and rewrite " + RESULTS)
    for k in self.pending():
      raise ValueError(f"{self._failures.get(k, f'{self._batch_path(k)}: missing')}: {command}")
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

  def _attrs(self) -> dict:
    """Dataset attributes; device and software as recorded when the sweep started.

    physical_params: JSON of the physical values every cell shares (the profile's, with the
    file's [fixed] and --set values applied); swept ones are coordinates instead.
    """
    manifest, s = self.manifest, self.sweep
    recorded = tomllib.loads(manifest["text"])
    attrs = {
        "title": recorded.get("description", ""), "sweep_file": manifest["text"],
        "sweep_source": manifest["source"], "sweep_id": manifest["sweep_id"],
        "overrides": json.dumps(s.overrides), "terrain": s.terrain, "n_cycles": s.n_cycles,
        "n_ic": s.n_ic, "seed": s.seed, "work": s.work, "omega_hz": self.omega,
        "omega_rule": ("fixed.omega of the sweep file" if s.omega else "smallest trackable "
                       f"frequency over the sweep's gaits (margin {REEL_SPEED_MARGIN})"),
        "n_samples": self.horizon[0], "sample_every": self.horizon[1],
        "dt_s": manifest["physics"]["sim"]["dt"],
        "backend": self.backend, "batch_size": self.batch_size, "device": manifest["device"],
        "n_devices": self.n_devices, "robot_params": json.dumps(manifest["physics"]["robot"]),
        "sim_config": json.dumps(manifest["physics"]["sim"]), "physical_profile": s.profile,
        "physical_params": json.dumps({p: s.fixed[p] for p in PHYSICAL if p in s.fixed}),
        **manifest["software"]}
    started = manifest.get("started", {})
    attrs.update({f"started_{k}": started.get(k, "not recorded")
                   for k in ("utc", "command_line", "xla_flags")},
                  written_utc=_invocation()["utc"])
    return dict(attrs, **{f"fixed_{p}": v for p, v in s.fixed.items() if p not in PHYSICAL})

  def dataset(self) -> xr.Dataset:
    """The labeled results of a finished sweep (every batch on disk)."""
    s, (m, batches_checksum) = self.sweep, self._load_batches()
    grid, shape = s.dim_names, s.shape
    ep_dims, ep_shape = (*grid, IC_DIM), (*shape, s.n_ic)
    data = {}
    for name, x in m._asdict().items():
      extra = (METRIC_DIMS[name],) if name in METRIC_DIMS else ()
      data[name] = ((*ep_dims, *extra), x.reshape(*ep_shape, *x.shape[1:]))
    for name, x in self.draws.items():
      data[f"ic_{name}"] = (ep_dims, x.reshape(ep_shape))
    if s.terrain == "posts":  # failures are NaN in the metrics; their reason, a code
      data["failure"] = (ep_dims, ex.failure_codes(m).reshape(ep_shape), {
          "long_name": "why the episode did not traverse", "units": "1",
          "flag_values": np.array(list(ex.FAILURES), np.int8),
          "flag_meanings": " ".join(ex.FAILURES.values())})
    data["travel_offset_deg"] = (grid, np.degrees(np.reshape(self.travel, shape)))
    n = s.n_ic
    cells = [ex.summarize(ex.EpisodeMetrics(*(x[c * n:(c + 1) * n] for x in m)), s.terrain)
             for c in range(math.prod(shape))]
    for key in cells[0]:
      values = np.array([cell[key] for cell in cells]).reshape(*shape, -1)
      for suffix, column in zip(("_low", "_high") if values.shape[-1] == 2 else ("",),
                                np.moveaxis(values, -1, 0)):
        data[f"cell_{key}{suffix}"] = (grid, column, _cell_attrs(key + suffix))
    coords = {IC_DIM: np.arange(n), CYCLE_DIM: np.arange(2, s.n_cycles + 1),
              MODULE_DIM: np.arange(self.sim.robot.n_modules)}
    for d in s.dims:
      if list(d.values) != [d.name]:
        coords[d.name] = np.arange(len(d))
      for p, v in d.values.items():
        coords[p] = ((d.name,), np.array(v), {"long_name": PARAMS[p][0], "units": PARAMS[p][1]})
    ds = xr.Dataset(data, coords=coords, attrs=dict(self._attrs(),
                                                    batches_checksum=batches_checksum))
    for name, (long_name, units) in VARIABLES.items():
      if name in ds:
        ds[name].attrs.update(long_name=long_name, units=units)
    for name in ("cycles_to_traverse", "reorientation_deg"):
      if "failure" in ds:
        ds[name].attrs["comment"] = "NaN where the row was not crossed (variable failure)"
    return ds


def run_sweep(path, out_dir, backend: str = "auto", batch_size: int | None = None,
              n_ic: int | None = None, quiet: bool = False,
              shard: tuple[int, int] | None = None, physical: dict[str, float] | None = None,
              profile: str | None = None, force: bool = False) -> xr.Dataset | None:
  """Runs (or resumes) the sweep file at `path`, or one shard (I, N) of it, into `out_dir`.

  `n_ic`, `physical` ({name: value}) and `profile` replace the file's initial_conditions.n,
  fixed physical values and profile (`sweep_file.parse_sweep`); `force` starts a sweep of
  more than MAX_STEPS steps. Returns the dataset, or None while other shards' batches are
  missing.
  """
  return SweepRun(load_sweep(path, n_ic, physical, profile), out_dir, backend, batch_size,
                  quiet, force).run(shard)


def parse_shard(text: str) -> tuple[int, int]:
  """`--shard I/N` as (I, N), 0 <= I < N."""
  try:
    i, n = (int(x) for x in text.split("/"))
  except ValueError:
    raise ValueError(f"--shard must be I/N, two integers with 0 <= I < N, got {text!r}") from None
  check_int_range("--shard N", n, 1, MAX_SHARDS)
  check_int_range("--shard I", i, 0, n - 1)
  return i, n


def episodes_on_disk(out_dir, n_episodes: int) -> int:
  """Episodes of a sweep of n_episodes whose batch files are in out_dir (from any process)."""
  out_dir = pathlib.Path(out_dir)
  try:
    size = json.loads((out_dir / MANIFEST).read_text())["batch_size"]
  except FileNotFoundError:
    return 0
  ks = (int(p.stem.removeprefix("batch_")) for p in (out_dir / BATCHES).glob("batch_*.npz"))
  return sum(min(size, n_episodes - k * size) for k in ks)


def add_parser(sub) -> None:
  p = sub.add_parser("sweep", help="run (or resume) a sweep file into a results directory",
                     description="Runs a sweep file's grid x initial conditions in fixed-size "
                     "batches into DIR (results.nc); rerun the same command to resume.")
  p.add_argument("file", help="sweep file (TOML), e.g. sweeps/posts_G_spacing.toml, or the "
                 "name of a packaged one, e.g. posts_demo_ci (README \"Sweeps\" lists them)")
  p.add_argument("--out", required=True, help="results directory")
  p.add_argument("--backend", default="auto", choices=("auto", *BACKENDS),
                 help="auto: " + AUTO_BACKEND_HELP)
  p.add_argument("--batch-size", type=int, default=None,
                 help="episodes per compiled batch (default: from the device)")
  p.add_argument("--n-ic", type=int, default=None,
                 help="initial conditions per cell, replacing the file's initial_conditions.n")
  p.add_argument("--set", dest="set_values", action="append", default=[], metavar="NAME=VALUE",
                 help="replace a fixed physical value, e.g. --set ground_friction=0.5 "
                 "(repeatable; names, units and ranges: physics.PARAMETERS; not of a "
                 "parameter in [grid])")
  p.add_argument("--profile", default=None,
                 help=f"physical profile of the values not named ({', '.join(physics.PROFILES)}),"
                 f" replacing the file's (default: the file's, else {physics.DEFAULT_PROFILE})")
  p.add_argument("--quiet", action="store_true", help="no progress bar or messages")
  p.add_argument("--force", action="store_true",
                 help=f"start a sweep of more than {MAX_STEPS:.0e} simulated steps")
  p.add_argument("--shard", default=None, metavar="I/N",
                 help="run only batches k with k %% N == I (0 <= I < N) into the shared DIR, "
                 "e.g. $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT")
  p.add_argument("--ray", default=None, metavar="ADDRESS",
                 help="run the shards as tasks on this Ray cluster ('auto', 'HOST:PORT', or "
                 "'local' for one on this host); needs the 'ray' extra")
  p.add_argument("--shards", type=int, default=None,
                 help="with --ray: number of shards [1, %d] (default: the cluster's GPUs, "
                 "else its CPUs)" % MAX_SHARDS)


def run_cli(args) -> int:
  from mjx_sidewind.resources import resolve_sweep  # noqa: PLC0415

  try:
    args.file = str(resolve_sweep(args.file))
    physical = physics.parse_assignments(args.set_values)
    if args.ray is not None:
      if args.shard is not None:
        raise ValueError("--shard and --ray exclude each other: with --ray, Ray runs every shard")
      from mjx_sidewind import cluster
      cluster.run_ray(args.file, args.out, args.ray, args.backend, args.batch_size, args.n_ic,
                      args.shards, args.quiet, physical, args.profile, args.force)
    elif args.shards is not None:
      raise ValueError("--shards needs --ray (one shard alone is --shard I/N)")
    else:
      shard = None if args.shard is None else parse_shard(args.shard)
      run_sweep(args.file, args.out, args.backend, args.batch_size, args.n_ic, args.quiet, shard,
                physical, args.profile, args.force)
  except KeyboardInterrupt:
    print("interrupted: rerun the same command to resume", file=sys.stderr)
    return 130
  return 0
