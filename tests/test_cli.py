"""`mjx-sidewind run`: JSON output and clear errors with non-zero exit."""

import pytest

from conftest import PLAIN_RUN
from mjx_sidewind import cli
from mjx_sidewind.cli import run as run_command


def test_run_json_cpu_mujoco(cli_json):
  out = cli_json(PLAIN_RUN)
  for key in ("speed_m_per_cycle", "speed_bl_per_cycle", "n_episodes", "backend", "dt_s"):
    assert key in out
  assert out["backend"] == "mujoco" and out["n_episodes"] == 1 and out["dt_s"] == 0.002
  assert out["speed_bl_per_cycle"] > 0.1 and out["n_unstable"] == 0


def test_run_json_speaks_the_flags_units(cli_json):
  """The gait in the flags' units with the unit in the key (amplitudes in deg as --amp-h,
  omega in Hz), and a spread of one episode as "n < 3" where its mean exists."""
  out = cli_json(PLAIN_RUN)
  gait = out["gait"]
  assert gait["amp_h_deg"] == pytest.approx(75.0) and gait["amp_v_deg"] == pytest.approx(25.0)
  assert "amp_h" not in gait and 0 < gait["omega_hz"] < 2 and gait["G"] == 0.0
  assert out["gait_period_s"] == pytest.approx(1 / gait["omega_hz"])
  assert out["speed_m_per_cycle_std"] == "n < 3" and isinstance(out["speed_m_per_cycle"], float)


def test_run_table(capsys):
  assert cli.main(["run", "--backend", "mujoco", "--cycles", "2", "--n-episodes", "1",
                   "--vertical-strategy", "one_sided", "--G-v", "1"]) == 0
  out = capsys.readouterr().out
  assert "body lengths/cycle" in out and "contact-pattern error" in out
  # One episode: its spread says "n < 3" (not "+- nan"); the scene is named as one says it.
  assert out.startswith("flat ground, backend mujoco") and "(n < 3)" in out
  assert "nan" not in out
  assert [run_command._scene(t) for t in ("posts", "field")] == ["post row", "field terrain"]


@pytest.mark.parametrize("args, field", [
    (["--G", "-0.5"], "--G = -0.5"),
    (["--amp-h", "91"], "--amp-h (deg) = 91.0"),
    (["--xi-h", "0"], "--xi-h = 0.0"),
    (["--omega", "-1"], "--omega (Hz) = -1.0"),
    (["--dt", "0"], "--dt = 0.0 is outside the allowed range (0, 0.003]"),
    (["--cycles", "1"], "--cycles"),
])
def test_bad_input_exits_nonzero_naming_field(args, field, capsys):
  assert cli.main(["run", "--backend", "mujoco", *args]) == 2
  err = capsys.readouterr().err
  assert field in err and "allowed range" in err


@pytest.mark.parametrize("args, message", [
    (["--terrain", "flat", "--spacing", "0.7"],
     "--spacing applies to --terrain posts only, not --terrain flat"),
    (["--vertical-strategy", "source", "--droop-ratio", "2"],
     "--droop-ratio applies to --vertical-strategy asymmetric only, not --vertical-strategy "
     "source"),
])
def test_flag_the_scene_does_not_use_is_refused_naming_both(args, message, capsys):
  """Refused before any work (at de6f166 both ran, exit 0, the flag dropped); `show` takes
  the same flags through the same check."""
  for command in (["run", "--backend", "mujoco"], ["show", "--json"]):
    assert cli.main([*command, *args]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["run", "--G"], "mjx-sidewind run: error: argument --G: expected one argument"),
    (["run", "--backend", "gpu"], "mjx-sidewind run: error: argument --backend: invalid choice"),
    (["sweep"], "mjx-sidewind sweep: error: the following arguments are required"),
    ([], "mjx-sidewind: error: the following arguments are required: COMMAND"),
])
def test_flag_errors_are_one_line(argv, message, capsys):
  with pytest.raises(SystemExit) as info:
    cli.main(argv)
  assert info.value.code == 2
  err = capsys.readouterr().err
  assert err.startswith(message) and err.count("\n") == 1, err


def test_unknown_option_exits_nonzero(capsys):
  """argparse's exit, in process (tests/test_sweep.py and test_shards.py run
  `python -m mjx_sidewind.cli` itself)."""
  with pytest.raises(SystemExit) as info:
    cli.main(["run", "--no-such-flag"])
  assert info.value.code == 2
  err = capsys.readouterr().err
  # One line, the usage left to --help (at de6f166 argparse printed 7-19 lines of it).
  assert err == ("mjx-sidewind: error: unrecognized arguments: --no-such-flag (--help lists "
                 "the flags)\n")


def test_bad_run_flag_refused_before_jax_or_mujoco_is_loaded():
  """`run --G 5` (and a terrain value out of range) is refused, exit 2, by a process that
  imported neither jax nor MuJoCo: the flags are checked first (0.3 s on a 2-core CPU,
  against 5-18 s when the simulator's modules came first)."""
  import subprocess
  import sys
  code = ("import sys\nfrom mjx_sidewind import cli\n"
          "codes = [cli.main(['run', '--G', '5']),\n"
          "         cli.main(['run', '--terrain', 'rough', '--roughness', '1'])]\n"
          "print(codes, sorted(m for m in ('jax', 'mujoco') if m in sys.modules))")
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
  assert out.stdout.strip() == "[2, 2] []", out.stderr
  lines = out.stderr.strip().splitlines()
  assert "--G = 5.0 is outside the allowed range [0, 3]" in lines[0]
  assert "--roughness (m) = 1.0 is outside the allowed range" in lines[1]


@pytest.mark.parametrize("command", ["run", "show", "tune", "sweep"])
def test_profile_help_names_every_profile(command, capsys):
  """`run --profile`'s help named 2 of the 3 profiles (issue 43, small)."""
  from mjx_sidewind import physics
  with pytest.raises(SystemExit):
    cli.main([command, "--help"])
  text = " ".join(capsys.readouterr().out.split())
  assert all(name in text for name in physics.PROFILES), text
