"""Every file the package writes goes through `atomic_write`, and the JSON records those files
carry (manifests, checkpoints, cell identities) are compared, checksummed and written as
strict JSON (`to_json`) here.

A write goes to a temporary file in the destination's folder, is fsynced and renamed onto
the destination: readers see no file or a whole one. Any failure (a full disk, a read-only
folder, an interrupt) removes the temporary file and, for an I/O failure, raises an OSError
naming the destination (the command line exits 3 with it). A netCDF dataset is serialized
in memory first (`write_netcdf`): HDF5 then never writes to a file of its own, so a full disk
is an ordinary OSError of this module, never a partial file or a crash inside h5py.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import pathlib
import socket
import textwrap

__all__ = ["atomic_write", "write_text", "write_netcdf", "read_text", "save_figure",
           "exclusive_lock", "json_checksum", "differences", "no_data"]


def atomic_write(path, write, first_wins: bool = False) -> bool:
  """write(file) into a temporary file, then moves it to path; True if it did.

  The temporary file is named after this host and process, so concurrent writers (shards
  on several hosts, a retried task beside a stale one) never share it. first_wins: link
  instead of replace, so that an existing path is kept (and False returned). An OSError
  names `path` (a full disk: "No space left on device: PATH").
  """
  path = pathlib.Path(path)
  tmp = path.with_name(f"{path.name}.{socket.gethostname()}-{os.getpid()}.tmp")
  try:
    with open(tmp, "wb") as f:
      write(f)
      f.flush()
      os.fsync(f.fileno())
    if not first_wins:
      os.replace(tmp, path)
      return True
    try:
      os.link(tmp, path)
      return True
    except FileExistsError:
      return False
  except OSError as err:
    if err.errno is None:
      raise
    raise OSError(err.errno, err.strerror, str(path)) from err
  finally:
    with contextlib.suppress(OSError):  # gone once renamed; never made in a read-only folder
      tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def exclusive_lock(path, wait: bool = False):
  """Holds an exclusive lock (flock) on the empty file `path` (made if missing) while the
  block runs; yields whether it got it (`wait`: block until it does, then True). The
  system drops the lock of a process that dies. Where the platform has no flock (Windows)
  every lock succeeds."""
  try:
    import fcntl  # noqa: PLC0415
  except ImportError:  # pragma: no cover (no flock on this platform)
    yield True
    return
  with open(path, "a") as lock:  # appends nothing: the file is only the lock's name
    try:
      fcntl.flock(lock, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
    except BlockingIOError:
      yield False
      return
    try:
      yield True
    finally:
      fcntl.flock(lock, fcntl.LOCK_UN)


def write_text(path, text: str) -> None:
  """`text` (UTF-8) into `path`, atomically."""
  atomic_write(path, lambda f: f.write(text.encode()))


def write_netcdf(path, dataset) -> None:
  """An xarray dataset as netCDF-4 (h5netcdf) into `path`, atomically; serialized in memory
  first (the module docstring says why)."""
  data = dataset.to_netcdf(engine="h5netcdf")
  atomic_write(path, lambda f: f.write(data))


def read_text(path, what: str) -> str:
  """The UTF-8 text of file `path`; a ValueError naming `what` (e.g. "sweep file"), the path
  and the cause (the OS's reason, or the first byte that is not UTF-8) where it cannot."""
  path = pathlib.Path(path)
  try:
    return path.read_text()
  except OSError as err:
    raise ValueError(f"cannot read {what} {path}: {err.strerror}") from None
  except UnicodeDecodeError as err:
    raise ValueError(f"{what} {path}: not UTF-8 text (byte {err.start}: "
                     f"{err.object[err.start:err.start + 1]!r})") from None


def save_figure(figure, path, **savefig) -> None:
  """A matplotlib figure into `path`, atomically, in the format of its suffix (PNG without
  one)."""
  path = pathlib.Path(path)
  atomic_write(path, lambda f: figure.savefig(f, format=path.suffix.lstrip(".").lower() or "png",
                                              **savefig))


def json_checksum(record) -> str:
  """sha256 (hex) of a JSON-ready record, its keys sorted."""
  return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def to_json(record, indent: int = 1) -> str:
  """A JSON-ready record as strict JSON text: NaN and infinities become null."""
  def clean(x):
    if isinstance(x, float) and not math.isfinite(x):
      return None
    if isinstance(x, dict):
      return {k: clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
      return [clean(v) for v in x]
    return x
  return json.dumps(clean(record), indent=indent, allow_nan=False)


def differences(old: dict, new: dict) -> list[str]:
  """Keys whose values differ, `key.sub` where both values are tables."""
  out = []
  for k in sorted({*old, *new}):
    a, b = old.get(k), new.get(k)
    if isinstance(a, dict) and isinstance(b, dict):
      out += [f"{k}.{sub}" for sub in sorted({*a, *b}) if a.get(sub) != b.get(sub)]
    elif a != b:
      out.append(k)
  return out


def no_data(ax, why: str) -> None:
  """Says inside the panel that it has nothing to draw, and why; the panel keeps its axis
  labels and loses its ticks and legend (nothing else is drawn in it)."""
  ax.set_xticks([])
  ax.set_yticks([])
  if ax.get_legend() is not None:
    ax.get_legend().remove()
  ax.text(0.5, 0.5, "no data:\n" + textwrap.fill(why, 30), transform=ax.transAxes,
          ha="center", va="center", color="0.3", fontsize="small")
