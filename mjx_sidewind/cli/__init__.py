"""Command line: `mjx-sidewind run` (a batch of episodes on flat ground, at a post row or on
a terrain family), `sweep` (a sweep file into a results directory), `plot` (figures from
one), `crosscheck` (a sample of one re-run on the other backend), `tune` (gradient-based
tuning of the gait), `calibrate` (the unknown physical parameters from the source's
flat-ground data) and `show` (one episode as a video, its trajectory and model);
`terrain-sweep` is another name of `sweep` (terrain families run through it).

Exit status (docs/cli.md "Exit codes"): 0 done; 1 a check ran and failed (crosscheck
disagreement, calibration misfit); 2 bad input (a flag, a sweep file, a directory or file
that holds something else); 3 an environment or I/O failure (a destination not
writable, a full disk, an unreachable cluster); 4 an unexpected error (a bug); 130
interrupted. Failures print one line naming what and where; --debug adds the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback

from mjx_sidewind.cli.common import (ALIASES, COMMANDS, EXIT_BAD_INPUT, EXIT_BUG,
                                     EXIT_ENVIRONMENT, EXIT_INTERRUPTED)

__all__ = ["main", "version"]


# Each command is a module of this package (`common.COMMANDS` names them): `add_parser(sub)`
# adds its flags, `execute(args)` calls the library and prints; only the named one is imported.
def _command(name: str):
  """The module of command `name` (`add_parser(sub)`, `execute(args)`), imported now."""
  return importlib.import_module(f"mjx_sidewind.cli.{name.replace('-', '_')}")


def version() -> str:
  """This package's version from the installed distribution's metadata (the checkout's
  `mjx_sidewind.__version__` where it is not installed)."""
  import importlib.metadata  # noqa: PLC0415

  try:
    return importlib.metadata.version("mjx_sidewind")
  except importlib.metadata.PackageNotFoundError:
    import mjx_sidewind  # noqa: PLC0415

    return mjx_sidewind.__version__


class _OneLineErrors(argparse.ArgumentParser):
  """argparse with a flag error as one line (exit 2), the usage left to --help."""

  def error(self, message: str):
    self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (--help lists the flags)\n")


def _parser(command: str | None) -> argparse.ArgumentParser:
  """The command line with `command`'s full parser, the others as one-line entries."""
  parser = _OneLineErrors(prog="mjx-sidewind", description=__doc__)
  parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
  sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                              parser_class=_OneLineErrors)
  for name, text in COMMANDS.items():
    if name == command:
      _command(name).add_parser(sub)
      sub.choices[name].add_argument("--debug", action="store_true",
                                     help="on a failure, print its traceback too")
    else:
      sub.add_parser(name, help=text, add_help=False)
  return parser


def _failure(err: BaseException) -> tuple[int, str]:
  """The exit status of an exception escaping a command and its one-line message."""
  if isinstance(err, KeyboardInterrupt):
    return EXIT_INTERRUPTED, "interrupted"
  if isinstance(err, ValueError):
    return EXIT_BAD_INPUT, f"error: {err}"
  if isinstance(err, OSError):
    where = f": {err.filename}" if err.filename else ""
    return EXIT_ENVIRONMENT, f"error: {err.strerror or err}{where}"
  return EXIT_BUG, (f"unexpected error (a bug, please report it): {type(err).__name__}: "
                    f"{str(err).splitlines()[0] if str(err) else ''} (--debug shows the "
                    "traceback)")


def main(argv: list[str] | None = None) -> int:
  argv = sys.argv[1:] if argv is None else list(argv)
  # The command is the first word that is not an option; --help and --version before it
  # (or no command) need none of the simulator's modules.
  command = next((a for a in argv if not a.startswith("-")), None)
  if command in ALIASES:
    argv[argv.index(command)] = command = ALIASES[command]
  args = _parser(command if command in COMMANDS else None).parse_args(argv)
  handler = _command(args.command).execute
  try:
    return handler(args)
  except (Exception, KeyboardInterrupt) as err:  # noqa: BLE001 (each failure its exit status)
    status, message = _failure(err)
    if args.debug:
      traceback.print_exc()
    print(f"mjx-sidewind: {message}", file=sys.stderr)
    return status
