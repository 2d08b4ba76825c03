"""A sweep's results directory: its manifest, its batch files and what is checked on them.

DIR/manifest.json is written once (the first writer wins); DIR/batches/batch_K.npz holds
batch K's per-episode metrics with an identity record (the sweep's identity, backend,
batch size, episode range, checksum); DIR/results.nc is written from the batches
(`dataset`). Every write is atomic (`files.atomic_write`): readers see no file or a whole
one. The manifest carries a checksum of each of its keys, and a batch file one of its
metrics: what a resume trusts is verified.
Module docstring of `sweep` for how these fit together.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import pathlib
import tempfile
import zipfile
import zlib

import numpy as np

from mjx_sidewind import physics, terrain_params
from mjx_sidewind.files import atomic_write, differences, exclusive_lock, json_checksum
from mjx_sidewind.params import RobotParams
from mjx_sidewind.sweep_file import SCENES, Sweep, parse_recorded
from mjx_sidewind.types import EpisodeMetrics, TerrainMetrics

__all__ = ["RESULTS", "MANIFEST", "BATCHES", "MANIFEST_FORMAT", "MANIFEST_KEYS", "CHECKSUMS",
           "IDENTITY", "physics_record", "metrics_type", "check_writable", "flags_of",
           "read_manifest", "seal_manifest", "results_dir", "sweep_identity", "checksum",
           "BatchFileError", "read_batch", "batch_path", "claim_batch", "write_batch",
           "episodes_on_disk", "check_manifest", "orphan_batches"]

RESULTS, MANIFEST, BATCHES = "results.nc", "manifest.json", "batches"
# 2: records the device count; 3: the model and solver settings; 4: the sweep identity
# (batch files carry it, their episode range and a checksum); 5: ground-contact metrics;
# 6: metrics read up to the decided sample (experiments, "Decided episodes"), stop_decided;
# 7: a checksum of every key (`seal_manifest`); 8: the wavelength per commanded wave, the
# physical value cable_slack; 9: the failure modes' metrics (heading change, posts touched,
# slide along the row, joint deflection)
MANIFEST_FORMAT = 9
MANIFEST_KEYS = ("format", "source", "text", "overrides", "config", "sweep_id", "backend",
                 "batch_size", "n_devices", "device", "software", "physics", "travel_offset_rad",
                 "checksums")
CHECKSUMS = "checksums"  # the manifest key of its per-key checksums
IDENTITY = "identity"  # the batch file entry of its JSON identity record


def physics_record(sweep: Sweep) -> dict:
  """The model and solver settings a sweep runs with (this version's defaults at the
  sweep's time step; a terrain band's layout too) and its physical profile's values (the
  compiled model's), JSON-ready."""
  layout = ({} if sweep.terrain in SCENES else
            {"layout": dataclasses.asdict(terrain_params.TerrainLayout())})
  return json.loads(json.dumps({"robot": dataclasses.asdict(RobotParams()),
                                "sim": dataclasses.asdict(sweep.sim_config()), **layout,
                                "physical": physics.as_dict(physics.profile(sweep.profile)),
                                "profile": {"name": sweep.profile}}))


def metrics_type(sweep: Sweep) -> type:
  """The record a sweep's batch files hold: `types.EpisodeMetrics` on flat ground and at the
  post row, `types.TerrainMetrics` on a terrain band."""
  return EpisodeMetrics if sweep.terrain in SCENES else TerrainMetrics


def check_writable(directory: pathlib.Path, flag: str) -> None:
  """Creates `directory` (and its parents) and a file in it, removed again: a destination
  that cannot be written fails here, before a long run, as an OSError naming it."""
  try:
    directory.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryFile(dir=directory):
      pass
  except OSError as err:
    raise OSError(err.errno, f"{flag} {directory}: cannot write there ({err.strerror})") from None


def flags_of(overrides: dict) -> str:
  """Command-line overrides (`Sweep.overrides`) as the flags that give them."""
  flags = {"initial_conditions.n": "--n-ic {}", "profile": "--profile {}", "dt": "--dt {}"}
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
  sums = manifest[CHECKSUMS]
  if not isinstance(sums, dict):
    raise ValueError(f"{path}: not a sweep manifest ({CHECKSUMS} is not an object)")
  changed = [k for k in {**manifest, **sums}
             if k != CHECKSUMS and (k not in manifest or sums.get(k) != json_checksum(manifest[k]))]
  if changed:
    raise ValueError(f"{path}: {', '.join(changed)} {'does' if len(changed) == 1 else 'do'} not "
                     f"match the manifest's {CHECKSUMS} (edited or damaged): restore the "
                     "manifest, or run the sweep into another --out directory")
  return manifest


def seal_manifest(manifest: dict) -> dict:
  """`manifest` (JSON-ready) with the checksum of each of its keys, which `read_manifest`
  verifies."""
  body = json.loads(json.dumps({k: v for k, v in manifest.items() if k != CHECKSUMS}))
  return dict(body, **{CHECKSUMS: {k: json_checksum(v) for k, v in body.items()}})


def results_dir(out_dir) -> pathlib.Path:
  """--out as an absolute path; object-store URLs are refused (the layout needs rename and link)."""
  if not str(out_dir).strip():
    raise ValueError("--out must name a results directory, got an empty path")
  if "://" in str(out_dir):
    raise ValueError(f"--out = {str(out_dir)!r} must be a filesystem path, local or shared by "
                     "the hosts (object-store URLs are not supported: docs/sweeps.md, "
                     "\"Sweeps on a cluster\")")
  return pathlib.Path(out_dir).absolute()


def sweep_identity(sweep: Sweep) -> str:
  """sha256 (hex) of what determines a sweep's episodes: its parsed file (`Sweep.config`:
  every setting; the description and comments excluded), its command-line overrides and
  the model, solver and profile values (`_physics`)."""
  return json_checksum({"config": sweep.config(), "overrides": sweep.overrides,
                        "physics": physics_record(sweep)})


def checksum(arrays: dict[str, np.ndarray], fields=EpisodeMetrics._fields) -> str:
  """sha256 (hex) of the metrics of a batch (`fields`: its record's, `metrics_type`): each
  field's name, dtype, shape and bytes."""
  digest = hashlib.sha256()
  for name in fields:
    x = np.ascontiguousarray(arrays[name])
    digest.update(f"{name} {x.dtype.str} {x.shape}".encode())
    digest.update(x.tobytes())
  return digest.hexdigest()


class BatchFileError(ValueError):
  """A batch file that does not verify; the message names
  it and what failed: unreadable (truncated, empty, not an .npz), no identity record
  (another program or version), another sweep, backend or batch size, another episode range
  (another cell), a missing metric, or metrics that do not match their checksum."""


def read_batch(path: pathlib.Path, record: type = EpisodeMetrics):
  """A batch file's identity record and metrics (a `record`: `metrics_type` of its sweep),
  checked against each other (episode count, checksum); raises BatchFileError naming the
  file."""
  try:
    with np.load(path, allow_pickle=False) as z:
      arrays = {name: z[name] for name in z.files}
  except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as err:
    raise BatchFileError(f"{path}: not a readable batch file ({type(err).__name__}: "
                         f"{str(err)[:120]})") from None
  try:
    identity = json.loads(str(arrays.pop(IDENTITY)))
    count = identity["n_episodes"]
    missing = [f for f in record._fields if f not in arrays]
  except (KeyError, ValueError, TypeError):
    raise BatchFileError(f"{path}: no identity record (written by another program or "
                         "version)") from None
  if missing:
    raise BatchFileError(f"{path}: no {', '.join(missing)}")
  if any(x.shape[:1] != (count,) for x in arrays.values()) or (
      checksum(arrays, record._fields) != identity.get("checksum")):
    raise BatchFileError(f"{path}: its metrics do not match the checksum of its identity "
                         "record (changed or damaged)")
  return identity, record(*(arrays[f] for f in record._fields))


def batch_path(out_dir: pathlib.Path, k: int) -> pathlib.Path:
  """DIR/batches/batch_K.npz."""
  return out_dir / BATCHES / f"batch_{k:06d}.npz"


def claim_batch(out_dir: pathlib.Path, k: int, wait: bool = False):
  """Claims batch k of DIR for this writer while the `with` block runs; yields whether it
  did.

  The claim is an exclusive lock on DIR/batches/batch_K.lock (`files.exclusive_lock`):
  another writer of the same sweep (a second `sweep` command on the same --out) finds it
  held and moves on to another batch, instead of computing the same one. `wait`: block
  until the holder is done (then True). The system drops a dead writer's lock, so no claim
  outlives its process. Where the platform has no flock (Windows), every claim succeeds:
  writers repeat work, as they did before claims, but never corrupt it (batch files are
  written atomically).
  """
  return exclusive_lock(out_dir / BATCHES / f"batch_{k:06d}.lock", wait)


def write_batch(path: pathlib.Path, metrics: dict[str, np.ndarray], identity: dict) -> None:
  """Writes a batch file atomically: the metrics (every field of their type, in order) and
  their identity record, its checksum added."""
  identity = dict(identity, checksum=checksum(metrics, tuple(metrics)))
  atomic_write(path, lambda f: np.savez(f, **metrics,
                                        **{IDENTITY: np.array(json.dumps(identity))}))


def episodes_on_disk(out_dir, n_episodes: int) -> int:
  """Episodes of a sweep of n_episodes whose batch files are in out_dir (from any process)."""
  out_dir = pathlib.Path(out_dir)
  try:
    size = json.loads((out_dir / MANIFEST).read_text())["batch_size"]
  except FileNotFoundError:
    return 0
  ks = (int(p.stem.removeprefix("batch_")) for p in (out_dir / BATCHES).glob("batch_*.npz"))
  return sum(min(size, n_episodes - k * size) for k in ks)


def _config_with(sweep: Sweep, overrides: dict) -> dict | None:
  """The sweep file's settings under other command-line overrides (None: they do not
  apply to it)."""
  try:
    return parse_recorded(sweep.text, sweep.source, overrides).config()
  except ValueError:
    return None


def check_manifest(out_dir: pathlib.Path, sweep: Sweep, backend: str,
                   batch_size: int | None) -> dict | None:
  """DIR's manifest if it is this sweep's (None where there is none); refuses another
  sweep, other command-line overrides, or a backend or batch size other than recorded."""
  manifest = read_manifest(out_dir)
  if manifest is None:
    return None
  if manifest["config"] != sweep.config():
    keys = differences(manifest["config"], sweep.config())
    started = manifest["overrides"]
    if started != sweep.overrides and _config_with(sweep, started) == manifest["config"]:
      raise ValueError(f"{out_dir} was started with {flags_of(started) or 'no overrides'}, "
                       f"this command gives {flags_of(sweep.overrides) or 'none'} (settings "
                       f"differ in {', '.join(keys)}): resume with the flags it was started "
                       "with, or use another --out directory")
    raise ValueError(f"{out_dir} holds a different sweep ({manifest['source']}; settings "
                     f"differ in {', '.join(keys)}): use another --out directory or remove "
                     "this one")
  for name, asked, recorded in (("--backend", backend, manifest["backend"]),
                                ("--batch-size", batch_size, manifest["batch_size"])):
    if asked not in (None, "auto", recorded):
      raise ValueError(f"{out_dir} was started with {name} {recorded}; resume with that "
                       f"(or leave {name} out), not {asked}")
  return manifest


def orphan_batches(out_dir: pathlib.Path, sweep: Sweep, backend: str, batch_size: int | None
                   ) -> tuple[str, int | None, int]:
  """A DIR without manifest whose batches/ holds batch files: refused unless every one
  verifies as this sweep's; then (their backend, their batch size, how many), else (the
  ones asked, 0)."""
  paths = sorted((out_dir / BATCHES).glob("batch_*.npz"))
  if not paths:
    return backend, batch_size, 0
  sweep_id, recorded = sweep_identity(sweep), set()
  for path in paths:
    try:
      identity, _ = read_batch(path, metrics_type(sweep))
      if identity["sweep_id"] != sweep_id:
        raise BatchFileError(f"{path}: of another sweep")
      first = int(path.stem.removeprefix("batch_")) * identity["batch_size"]
      if identity["first_episode"] != first:
        raise BatchFileError(f"{path}: holds episodes from {identity['first_episode']}, its "
                             f"name says {first}")
    except (ValueError, KeyError, TypeError) as err:  # BatchFileError is a ValueError
      raise ValueError(f"{out_dir} has no {MANIFEST}, and its {BATCHES}/ holds "
                       f"{len(paths)} batch files that are not all of this sweep ({err}): use "
                       f"another --out directory, or remove {out_dir / BATCHES}") from None
    recorded.add((identity["backend"], identity["batch_size"]))
  if len(recorded) > 1:
    raise ValueError(f"{out_dir} has no {MANIFEST}, and its batch files were run with "
                     f"several backends or batch sizes {sorted(recorded)}: use another --out "
                     "directory")
  (chosen, size), = recorded
  for name, asked, was in (("--backend", backend, chosen), ("--batch-size", batch_size, size)):
    if asked not in (None, "auto", was):
      raise ValueError(f"{out_dir}: its batch files were run with {name} {was}; resume "
                       f"with that (or leave {name} out), not {asked}")
  return chosen, size, len(paths)
