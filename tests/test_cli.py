"""`mjx-sidewind run`: JSON output and clear errors with non-zero exit."""

import pytest

from conftest import PLAIN_RUN
from mjx_sidewind import cli


def test_run_json_cpu_mujoco(cli_json):
  out = cli_json(PLAIN_RUN)
  for key in ("speed_m_per_cycle", "speed_bl_per_cycle", "n_episodes", "backend", "dt"):
    assert key in out
  assert out["backend"] == "mujoco" and out["n_episodes"] == 1 and out["dt"] == 0.002
  assert out["speed_bl_per_cycle"] > 0.1 and out["n_unstable"] == 0


def test_run_table(capsys):
  assert cli.main(["run", "--backend", "mujoco", "--cycles", "2", "--n-episodes", "1",
                   "--vertical-strategy", "one_sided", "--G-v", "1"]) == 0
  out = capsys.readouterr().out
  assert "body lengths/cycle" in out and "contact-pattern error" in out


@pytest.mark.parametrize("args, field", [
    (["--G", "-0.5"], "--G = -0.5"),
    (["--amp-h", "91"], "--amp-h (deg) = 91.0"),
    (["--xi-h", "0"], "--xi-h = 0.0"),
    (["--omega", "-1"], "--omega (Hz) = -1.0"),
    (["--dt", "0"], "dt"),
    (["--cycles", "1"], "--cycles"),
])
def test_bad_input_exits_nonzero_naming_field(args, field, capsys):
  assert cli.main(["run", "--backend", "mujoco", *args]) == 2
  err = capsys.readouterr().err
  assert field in err and "allowed range" in err


def test_unknown_option_exits_nonzero(capsys):
  """argparse's exit, in process (tests/test_sweep.py and test_shards.py run
  `python -m mjx_sidewind.cli` itself)."""
  with pytest.raises(SystemExit) as info:
    cli.main(["run", "--no-such-flag"])
  assert info.value.code == 2
  assert "unrecognized arguments: --no-such-flag" in capsys.readouterr().err
