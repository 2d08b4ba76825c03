"""Set-up and entry points needing only Python 3.11+: `python3 tasks.py demo|test`.

Each command creates `.venv` on first use, installs the package into it and
runs: `demo` a small batch of episodes on the default backend, `test` the CPU
test suite (extra arguments go to pytest).
"""

import pathlib
import subprocess
import sys
import venv

ROOT = pathlib.Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if sys.platform == "win32" else "bin")


def _ensure_env(extras: str) -> None:
  stamp = VENV / f".installed-{extras or 'base'}"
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
    return subprocess.run([BIN / "mjx-sidewind", "run", *argv[1:]], cwd=ROOT).returncode
  _ensure_env("test")
  return subprocess.run([BIN / "python", "-m", "pytest", "-q", *argv[1:]], cwd=ROOT).returncode


if __name__ == "__main__":
  sys.exit(main(sys.argv[1:]))
