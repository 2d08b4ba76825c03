"""Input checks at the library boundary: each error names the field and its allowed range."""

from __future__ import annotations

import errno
import math
import pathlib
import tempfile
from collections.abc import Sequence

__all__ = ["check_range", "check_int_range", "check_output_file", "check_bool", "check_choice",
           "check_instance", "check_array"]


def check_range(name: str, value: float, low: float, high: float, *,
                low_inclusive: bool = True, high_inclusive: bool = True) -> float:
  """Returns `value` as float if low <(=) value <(=) high, else raises ValueError.

  Booleans and strings are refused, not read as numbers (`true` is not 1, "1.5" not 1.5).
  """
  try:
    if isinstance(value, (bool, str, bytes)) or type(value).__name__ == "bool_":
      raise TypeError
    x = float(value)
  except (TypeError, ValueError):
    raise ValueError(f"{name} must be a number, got {value!r}") from None
  ok_low = x >= low if low_inclusive else x > low
  ok_high = x <= high if high_inclusive else x < high
  if not (math.isfinite(x) or (math.isinf(high) and x == high)) or not (ok_low and ok_high):
    lb = "[" if low_inclusive else "("
    rb = "]" if high_inclusive else ")"
    raise ValueError(f"{name} = {value!r} is outside the allowed range {lb}{low:g}, {high:g}{rb}")
  return x


def check_int_range(name: str, value: int, low: int, high: int) -> int:
  """Returns `value` if it is an integer in [low, high], else raises ValueError."""
  if isinstance(value, bool) or not isinstance(value, int):
    raise ValueError(f"{name} must be an integer, got {value!r}")
  if not low <= value <= high:
    raise ValueError(f"{name} = {value} is outside the allowed range [{low}, {high}]")
  return value


def check_output_file(flag: str, path, suffixes: Sequence[str] = ()) -> None:
  """Refuses, before a long run, a destination file that cannot be written: its folder
  missing or not writable (a file is made there and removed), the path a directory, or its
  suffix not one of `suffixes`."""
  if path is None:
    return
  path = pathlib.Path(path)
  parent = path.absolute().parent
  if not parent.is_dir():
    blocker = next((p for p in (parent, *parent.parents) if p.exists()), None)
    if blocker is not None and not blocker.is_dir():  # as `sweep --out` reports it: exit 3
      raise NotADirectoryError(errno.ENOTDIR, f"{flag} {path}: a file is in the way of folder "
                               f"{parent}", str(blocker))
    raise ValueError(f"{flag} {path}: folder {parent} does not exist")
  if path.is_dir():
    raise ValueError(f"{flag} {path}: is a directory, not a file name")
  if suffixes and path.suffix.lower() not in suffixes:
    raise ValueError(f"{flag} {path}: the name must end in {', '.join(suffixes)}")
  try:  # a file made and removed again: a read-only filesystem fails here too, as root
    with tempfile.TemporaryFile(dir=parent):
      pass
  except OSError as err:
    raise OSError(err.errno, f"{flag} {path}: folder {parent} is not writable "
                  f"({err.strerror})") from None


def check_bool(name: str, value: bool) -> bool:
  """Returns `value` if it is True or False, else raises ValueError."""
  if not isinstance(value, bool):
    raise ValueError(f"{name} must be True or False, got {value!r}")
  return value


def check_choice(name: str, value: str, choices: Sequence[str]) -> str:
  """Returns `value` if it is one of `choices`, else raises ValueError."""
  if value not in choices:
    raise ValueError(f"{name} = {value!r} is not one of {', '.join(map(repr, choices))}")
  return value


def check_instance(name: str, value, kind: type, hint: str = ""):
  """Returns `value` if it is a `kind`, else raises TypeError naming the argument, what it
  accepts and, where given, how to make one (`hint`)."""
  if not isinstance(value, kind):
    how = f" ({hint})" if hint else ""
    article = "an" if kind.__name__[0] in "AEIOU" else "a"
    raise TypeError(f"{name} must be {article} {kind.__name__}{how}, got {type(value).__name__} "
                    f"{value!r:.60}")
  return value


def check_array(name: str, value, shape: tuple, what: str):
  """`value` as a float64 numpy array if it has `shape` (None: any length there, an int:
  that length) and only finite numbers, else raises ValueError naming the argument and
  `what` it must be (e.g. "one heading per episode, rad") and the shape."""
  import numpy as np  # noqa: PLC0415 (this module loads without numpy: the command line)

  try:
    x = np.asarray(value, dtype=float)
  except (TypeError, ValueError):
    raise ValueError(f"{name} must be {what}: numbers, got {value!r:.60}") from None
  if x.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, x.shape)):
    lengths = ", ".join("any" if n is None else str(n) for n in shape)
    want = f"({lengths},)" if len(shape) == 1 else f"({lengths})"
    raise ValueError(f"{name} must be {what}, of shape {want}; got shape {x.shape}")
  if not np.all(np.isfinite(x)):
    raise ValueError(f"{name} must be {what} with finite values; got {x[~np.isfinite(x)][0]}")
  return x
