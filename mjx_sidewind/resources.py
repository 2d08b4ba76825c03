"""Files shipped with the package: the sweep files of `sweeps/` (package `mjx_sidewind.sweeps`
in a wheel) and the terrain sweep files of `sweeps/terrain/`, found by name so that
`mjx-sidewind sweep posts_demo_ci` and `mjx-sidewind terrain-sweep field_ci` work anywhere."""

from __future__ import annotations

import importlib.resources
import pathlib

__all__ = ["SWEEP_SUFFIX", "TERRAIN", "sweeps_dir", "packaged_sweeps", "resolve_sweep"]

SWEEP_SUFFIX = ".toml"
TERRAIN = "terrain"  # the folder of the terrain sweep files, inside sweeps/


def sweeps_dir() -> pathlib.Path:
  """The folder of the packaged sweep files: an installed wheel's `mjx_sidewind/sweeps`,
  else a source checkout's `sweeps/` (the package imported from the checkout)."""
  installed = pathlib.Path(str(importlib.resources.files("mjx_sidewind"))) / "sweeps"
  return installed if installed.is_dir() else pathlib.Path(__file__).resolve().parents[1] / (
      "sweeps")


def packaged_sweeps(terrain: bool = False) -> dict[str, pathlib.Path]:
  """Name (file stem) -> path of every packaged sweep file (`terrain`: terrain sweep file)."""
  folder = sweeps_dir() / TERRAIN if terrain else sweeps_dir()
  return {p.stem: p for p in sorted(folder.glob(f"*{SWEEP_SUFFIX}"))}


def resolve_sweep(text: str, terrain: bool = False) -> pathlib.Path:
  """A sweep file path as given where it exists, else the packaged sweep of that name (with
  or without .toml; `terrain`: a terrain sweep's); ValueError naming the packaged ones
  otherwise."""
  path = pathlib.Path(text)
  if path.exists():
    return path
  name = path.name.removesuffix(SWEEP_SUFFIX)
  known = packaged_sweeps(terrain)
  if str(path.parent) in ("", ".", f"sweeps/{TERRAIN}" if terrain else "sweeps") and (
      name in known):
    return known[name]
  kind = "terrain sweep" if terrain else "sweep"
  raise ValueError(f"{kind} file {text!r} not found, and no packaged {kind} has that name "
                   f"(packaged: {', '.join(known) or 'none'})")
