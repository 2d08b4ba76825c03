"""Start-up: XLA flags set before jax initializes a backend (cheap: no jax import here).

On CPU, jax 0.10's fusion emitters make `jit(mjx.step)` for this model compile
in about a minute instead of seconds (docs/numerics.md); jax
0.11 and later reject the flag, so it is only added for jax 0.10.x. Set
MJX_SIDEWIND_KEEP_XLA_FLAGS=1 to leave XLA_FLAGS untouched.
"""

import importlib.metadata
import os

__all__: list[str] = []

_FLAG = "--xla_cpu_use_fusion_emitters=false"


def _jax_minor() -> tuple[int, int]:
  try:
    major, minor = importlib.metadata.version("jax").split(".")[:2]
    return int(major), int(minor)
  except (importlib.metadata.PackageNotFoundError, ValueError):
    return (0, 0)


if not os.environ.get("MJX_SIDEWIND_KEEP_XLA_FLAGS") and _jax_minor() == (0, 10):
  flags = os.environ.get("XLA_FLAGS", "")
  if "xla_cpu_use_fusion_emitters" not in flags:
    os.environ["XLA_FLAGS"] = f"{flags} {_FLAG}".strip()
