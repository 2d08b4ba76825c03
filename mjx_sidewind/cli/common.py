"""What the commands share: their one-line summaries, the exit codes, the physical-parameter
flags and strict JSON output. Imports nothing heavy: `--help` starts fast."""

from __future__ import annotations

import math

__all__ = ["COMMANDS", "ALIASES", "EXIT_OK", "EXIT_CHECK_FAILED", "EXIT_BAD_INPUT",
           "EXIT_ENVIRONMENT", "EXIT_BUG", "EXIT_INTERRUPTED", "add_physical_arguments",
           "physical_values", "json_text"]

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT, EXIT_ENVIRONMENT, EXIT_BUG = 0, 1, 2, 3, 4
EXIT_INTERRUPTED = 130

# One line per command for the top-level --help, which imports none of their modules; each
# is the module `mjx_sidewind.cli.<name with _ for ->` (`add_parser(sub)`, `execute(args)`).
COMMANDS = {
    "run": "run a batch of episodes and print the per-cell summary",
    "sweep": "run (or resume) a sweep file into a results directory",
    "plot": "draw a finished sweep's figures",
    "crosscheck": "re-run a sample of a sweep on the other backend and compare outcomes",
    "tune": "tune gait parameters by gradient ascent through the simulation",
    "calibrate": "identify the unknown physical parameters from the source's flat-ground data",
    "show": "one episode as a video, its trajectory and model",
    "terrain-sweep": "the same as sweep (a terrain family's sweep file is a sweep file)",
}
# Commands that are another's other name: the command line runs the other one, flags and all.
ALIASES = {"terrain-sweep": "sweep"}


def add_physical_arguments(p) -> None:
  """--profile and --set (repeatable NAME=VALUE) on parser `p` (`physical_values`)."""
  from mjx_sidewind.params import DEFAULT_PROFILE, PROFILE_NAMES
  p.add_argument("--profile", default=None,
                 help=f"physical parameter profile: {', '.join(PROFILE_NAMES)} (default "
                 f"{DEFAULT_PROFILE})")
  p.add_argument("--set", dest="set_values", action="append", default=[], metavar="NAME=VALUE",
                 help="set a physical parameter, e.g. --set yaw_limit_deg=60 (repeatable; "
                 "names and ranges: docs/physical_parameters.md)")


def physical_values(args):
  """The profile with the --set values, validated."""
  from mjx_sidewind import physics
  return physics.with_values(physics.profile(args.profile),
                             physics.parse_assignments(args.set_values))


def json_text(result: dict) -> str:
  """`result` as strict JSON (`files.to_json`: NaN and infinities become null); a spread
  (`*_std`) of fewer than stats.MIN_SPREAD_N episodes whose mean exists says "n < 3"."""
  from mjx_sidewind.files import to_json  # noqa: PLC0415
  from mjx_sidewind.stats import MIN_SPREAD_N  # noqa: PLC0415

  def mean_of(key):
    base = key.removesuffix("_std")
    return result.get(base, result.get(base + "_mean"))
  small = {k: f"n < {MIN_SPREAD_N}" for k, v in result.items()
           if k.endswith("_std") and isinstance(v, float) and math.isnan(v)
           and isinstance(mean_of(k), float) and math.isfinite(mean_of(k))}
  return to_json({**result, **small}, indent=2)
