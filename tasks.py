"""Set-up and entry points needing only Python 3.11+: `python3 tasks.py demo|test`.

Each command creates `.venv` on first use, installs the package into it and
runs: `demo` a small post-row sweep on the default backend (results and
figures in runs/demo, its traverse table per cell printed last; rerunning resumes it),
`test` the CPU test suite with skip reasons and the 15 slowest tests (extra arguments
go to pytest).
"""

import hashlib
import pathlib
import subprocess
import sys
import venv

ROOT = pathlib.Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if sys.platform == "win32" else "bin")


def _ensure_env(extras: str) -> None:
  # Keyed on pyproject.toml: a changed dependency list reinstalls into the existing .venv.
  digest = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()[:12]
  stamp = VENV / f".installed-{extras or 'base'}-{digest}"
  if stamp.exists():
    return
  if not (BIN / "python").exists():
    print(f"creating {VENV}", flush=True)
    venv.create(VENV, with_pip=True)
  target = f".[{extras}]" if extras else "."
  subprocess.run([BIN / "python", "-m", "pip", "install", "-q", "--upgrade", "pip"], check=True)
  subprocess.run([BIN / "python", "-m", "pip", "install", "-q", "-e", target], cwd=ROOT,
                 check=True)
  stamp.touch()


def main(argv: list[str]) -> int:
  if not argv or argv[0] not in ("demo", "test"):
    print(__doc__)
    return 2
  if argv[0] == "demo":
    _ensure_env("")
    out = ROOT / "runs" / "demo"
    sweep = [BIN / "mjx-sidewind", "sweep", "sweeps/posts_demo_ci.toml", "--out", out]
    code = subprocess.run(sweep, cwd=ROOT).returncode
    if code == 0:  # the figures' paths not listed: the sweep's traverse table stays last
      code = subprocess.run([BIN / "mjx-sidewind", "plot", out], cwd=ROOT,
                            stdout=subprocess.DEVNULL).returncode
    if code == 0:
      print(f"results: {out / 'results.nc'}; figures: {out / 'figures'}")
    return code
  _ensure_env("test")
  # -ra: why each test was skipped; --durations=15: the slowest phases, by name.
  return subprocess.run([BIN / "python", "-m", "pytest", "-q", "-ra", "--durations=15",
                         *argv[1:]], cwd=ROOT).returncode


if __name__ == "__main__":
  sys.exit(main(sys.argv[1:]))
