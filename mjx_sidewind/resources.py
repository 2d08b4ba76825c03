"""Files shipped with the package: the sweep files of `sweeps/` and of its terrain families'
`sweeps/terrain/` (package `mjx_sidewind.sweeps` in a wheel), found by name so that
`mjx-sidewind sweep posts_demo_ci` and `mjx-sidewind sweep field_ci` work anywhere."""

from __future__ import annotations

import importlib.resources
import pathlib

__all__ = ["SWEEP_SUFFIX", "TERRAIN", "sweeps_dir", "packaged_sweeps", "resolve_sweep"]

SWEEP_SUFFIX = ".toml"
TERRAIN = "terrain"  # the folder of the terrain families' sweep files, inside sweeps/


def sweeps_dir() -> pathlib.Path:
  """The folder of the packaged sweep files: an installed wheel's `mjx_sidewind/sweeps`,
  else a source checkout's `sweeps/` (the package imported from the checkout)."""
  installed = pathlib.Path(str(importlib.resources.files("mjx_sidewind"))) / "sweeps"
  return installed if installed.is_dir() else pathlib.Path(__file__).resolve().parents[1] / (
      "sweeps")


def packaged_sweeps() -> dict[str, pathlib.Path]:
  """Name (file stem) -> path of every packaged sweep file, sweeps/ and sweeps/terrain/."""
  folder = sweeps_dir()
  files = [*folder.glob(f"*{SWEEP_SUFFIX}"), *(folder / TERRAIN).glob(f"*{SWEEP_SUFFIX}")]
  return {p.stem: p for p in sorted(files)}


def resolve_sweep(text: str) -> pathlib.Path:
  """A sweep file path as given where it exists, else the packaged sweep of that name (with
  or without .toml, or under sweeps/ or sweeps/terrain/); ValueError naming the packaged
  ones otherwise."""
  path = pathlib.Path(text)
  if path.exists():
    return path
  name = path.name.removesuffix(SWEEP_SUFFIX)
  known = packaged_sweeps()
  if str(path.parent) in ("", ".", "sweeps", f"sweeps/{TERRAIN}") and name in known:
    return known[name]
  raise ValueError(f"sweep file {text!r} not found, and no packaged sweep has that name "
                   f"(packaged: {', '.join(known) or 'none'})")
