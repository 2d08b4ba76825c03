"""What produced a result: this package's version and source revision, the software and the
process (time, command line, XLA flags), as manifests and datasets record them."""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import pathlib
import platform
import shlex
import subprocess
import sys

import mjx_sidewind

__all__ = ["git_revision", "RECORDED_PACKAGES", "PROCESS_ATTRS", "software", "invocation"]


def git_revision() -> str:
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


def software() -> dict:
  """Versions (the installed distributions' metadata), Python and device libraries of this
  process, and the source revision, as the dataset's attributes name them."""
  def version(package: str) -> str:
    try:
      return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:  # e.g. run from a checkout on PYTHONPATH
      return mjx_sidewind.__version__ if package == "mjx_sidewind" else "not installed"
  out = {f"{p.replace('-', '_')}_version": version(p) for p in RECORDED_PACKAGES}
  return dict(out, python_version=platform.python_version(), git_revision=git_revision())


def invocation() -> dict:
  """When (UTC, ISO 8601) and how this process was started: command line and XLA_FLAGS."""
  return {"utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
          "command_line": shlex.join(sys.argv), "xla_flags": os.environ.get("XLA_FLAGS", "")}
