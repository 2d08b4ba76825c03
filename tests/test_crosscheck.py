"""`mjx-sidewind crosscheck`: statistics against known values, pass on a tiny MJX sweep, fail when
the C MuJoCo side is perturbed, refusals of bad input.

The sweep is as small as a post-row outcome allows: 4 cells x 1 IC starting 0.30-0.35 m from
the row, 4 cycles (30,240 steps an episode), one MJX batch of 4; its cost is the compile and the
MJX run. No episode crosses the row in either backend; before CPU MuJoCo's posts were placed
per episode (they sat at the model's defaults) two G = 0 episodes crossed on CPU only, and
this cross-check failed on it.
"""

import json
import time

import numpy as np
import pytest
from scipy import stats

from mjx_sidewind import cli, crosscheck, physics, store, sweep
from mjx_sidewind.stats import (equivalence, fisher_exact, mcnemar_exact, median_interval,
                                 paired_difference_interval, wilson_interval)
from mjx_sidewind.sweep_file import parse_sweep
from mjx_sidewind.types import EpisodeMetrics

TINY = """
description = "post row, 4 cells x 1 IC, 3 cycles: a cross-check test"
terrain = "posts"
n_cycles = 4
[initial_conditions]
n = 1
seed = 0
distance = [0.3, 0.35]
[grid]
G = [0.0, 1.0]
spacing = [0.60, 0.80]
"""
# A negative control: ground friction 0.1 on the C MuJoCo side. On the default none of TINY's
# four episodes crosses in its 4 cycles; at 0.1 the fourth (G = 1, 0.80 m) traverses (at 2.3
# cycles on CPU MuJoCo, measured; at 0.3 none still crosses, so outcomes would not show it).
PERTURBATION = "ground_friction=0.1"
# The MJX sweep runs the default profile: MJX on CPU against CPU MuJoCo on the model it
# ships, as far as four episodes tell (the GPU lane cross-checks 128: tests/test_gpu.py).
MACHINERY_PROFILE = "calibrated"


@pytest.fixture(scope="module")
def mjx_sweep(tmp_path_factory):
  """TINY on MJX (about 190 s of MJX compiling and stepping the post row on 2 CPU cores)."""
  out = tmp_path_factory.mktemp("cc") / "tiny"
  sweep.open_run(parse_sweep(TINY, "tiny.toml", profile=MACHINERY_PROFILE), out,
                 sweep.SweepOptions(backend="mjx", batch_size=4, quiet=True)).run()
  return out


@pytest.fixture(scope="module")
def cpu_sweep(tmp_path_factory):
  """TINY on CPU MuJoCo: a finished sweep for the command line's checks of its input."""
  out = tmp_path_factory.mktemp("cc_cpu") / "tiny"
  sweep.open_run(parse_sweep(TINY, "tiny.toml"), out,
                 sweep.SweepOptions(backend="mujoco", quiet=True)).run()
  return out


def _metrics(success, speed, unstable=None, cycles=None):
  n = len(success)
  success = np.asarray(success, bool)
  cycles = np.where(success, 3.0, np.inf) if cycles is None else np.asarray(cycles, float)
  return EpisodeMetrics(
      speed_m_per_cycle=np.asarray(speed, float), speed_bl_per_cycle=np.asarray(speed) / 1.31,
      cost_of_transport=np.ones(n), wavelength_m=np.ones(n), crossed=success,
      jammed=np.zeros(n, bool), success=success, cycles_to_traverse=cycles,
      reorientation_deg=np.where(success, 40.0, np.nan),
      unstable=np.zeros(n, bool) if unstable is None else np.asarray(unstable, bool),
      per_cycle_displacement_m=np.zeros((n, 2)), ground_contact_fraction=np.zeros((n, 12)),
      template_contact_fraction=np.zeros((n, 12)), contact_pattern_error=np.zeros(n),
      contact_patches=np.ones(n), slip_speed_m_per_s=np.zeros(n),
      decided_cycles=np.full(n, 3.0), wavelength_per_wave_m=np.ones(n),
      heading_change_deg=np.where(success, 40.0, 0.0), posts_touched=np.zeros(n, np.int32),
      slide_along_row_spacings=np.zeros(n), joint_deflection_deg=np.full(n, np.nan))


@pytest.mark.parametrize("table, p", [
    ((3, 1, 1, 3), 0.4857142857142857),  # Fisher's tea tasting: 34/70
    ((1, 9, 11, 3), 0.0027594561852200836),  # R's fisher.test agrees
    ((6, 2, 1, 4), 0.10256410256410256),
    ((0, 5, 5, 0), 2 / 252),
    ((2, 0, 0, 2), 1 / 3),
    ((0, 0, 0, 0), 1.0),
])
def test_fisher_exact_known_values(table, p):
  assert fisher_exact(*table) == pytest.approx(p, rel=1e-12)
  assert fisher_exact(*table) == stats.fisher_exact(np.reshape(table, (2, 2)))[1]


@pytest.mark.parametrize("b, c, p", [(1, 8, 20 / 512), (0, 10, 2 / 1024), (5, 5, 1.0),
                                     (2, 7, 92 / 512), (0, 0, 1.0)])
def test_mcnemar_exact_known_values(b, c, p):
  """Exact binomial probabilities, and scipy.stats.binomtest's p where there are pairs."""
  assert mcnemar_exact(b, c) == pytest.approx(p, rel=1e-12)
  if b + c:
    assert mcnemar_exact(b, c) == stats.binomtest(b, b + c).pvalue


def test_sign_test_is_fast_at_large_n():
  """n = 6,100 pairs: the binomial test in scipy takes milliseconds (a sum of binomial
  coefficients in exact integers took 1.6 s)."""
  start = time.perf_counter()
  p = mcnemar_exact(3000, 3100)
  assert time.perf_counter() - start < 0.5
  assert p == pytest.approx(stats.binomtest(3000, 6100).pvalue, rel=1e-12)
  assert p == pytest.approx(0.20495, abs=1e-5)


def _verdicts(result):
  return {c["name"]: c["verdict"] for c in result["checks"]}


def test_equivalence_intervals_known_values():
  """The median's sign-test interval: order statistics 2 and 9 of 10 at 97.9 % (P(B <= 1) =
  11/1024 each side), none at 99.9 %; the paired difference's interval is Wilson's carried
  through, and (0, 0) without discordant pairs."""
  x = np.arange(10.0)
  assert median_interval(x, 1 - 2 * 11 / 1024) == (1.0, 8.0)
  assert median_interval(x, 0.999) == (-np.inf, np.inf)
  assert paired_difference_interval(0, 0, 100, 0.9) == (0.0, 0.0)
  low, high = wilson_interval(30, 50, 0.9)
  assert paired_difference_interval(30, 20, 400, 0.9) == pytest.approx(
      (50 / 400 * (2 * low - 1), 50 / 400 * (2 * high - 1)))
  assert equivalence((-0.01, 0.02), 0.05) == "pass"
  assert equivalence((-0.01, 0.06), 0.05) == "unresolved"
  assert equivalence((0.06, 0.09), 0.05) == "fail"


def test_compare_on_hand_made_metrics():
  rng = np.random.default_rng(0)
  n = 400
  success = rng.random(n) < 0.5
  speed = rng.uniform(0.1, 0.3, n)
  cells = np.repeat(np.arange(4), n // 4)
  labels = [f"cell {c}" for c in range(4)]
  same = crosscheck.compare(_metrics(success, speed), _metrics(success, speed), cells, labels)
  assert same["passed"] and same["verdict"] == "pass" and same["outcomes"]["agreement"] == 1.0
  # Noise of 1 % on speed both ways passes; 20 % faster everywhere fails its margin.
  noisy = _metrics(success, speed * rng.uniform(0.99, 1.01, n))
  assert crosscheck.compare(_metrics(success, speed), noisy, cells, labels)["passed"]
  faster = crosscheck.compare(_metrics(success, speed), _metrics(success, speed * 1.2), cells,
                              labels)
  assert faster["verdict"] == "fail"
  assert [k for k, v in _verdicts(faster).items() if v != "pass"] == [
      "median difference, speed m per cycle"]
  # Noise of 30 % both ways on 40 pairs: the median's interval is wider than 2 %, so the
  # sample cannot tell (unresolved), where 20 % faster on the same 40 still fails.
  few = slice(0, 40)
  wide = crosscheck.compare(_metrics(success[few], speed[few]),
                            _metrics(success[few], speed[few] * rng.uniform(0.7, 1.3, 40)),
                            cells[few] * 0, labels[:1])
  assert wide["verdict"] == "unresolved"
  assert _verdicts(wide)["median difference, speed m per cycle"] == "unresolved"
  # One flip in ten, as many each way: the pooled difference's interval stays within 0.05,
  # and McNemar sees no side more successful.
  flipped = success.copy()
  flipped[::10] = ~flipped[::10]
  one_in_ten = crosscheck.compare(_metrics(success, speed), _metrics(flipped, speed), cells,
                                  labels)
  assert _verdicts(one_in_ten)["pooled success difference"] == "pass"
  assert _verdicts(one_in_ten)["McNemar p, success (paired)"] == "pass"
  assert one_in_ten["outcomes"]["agreement"] == pytest.approx(0.9)
  # Every success lost fails the pooled margin, every cell's and McNemar.
  lost = crosscheck.compare(_metrics(success, speed), _metrics(np.zeros(n, bool), speed),
                            cells, labels)
  assert lost["verdict"] == "fail"
  assert {k for k, v in _verdicts(lost).items() if v == "fail"} >= {
      "pooled success difference", "per-cell success differences",
      "McNemar p, success (paired)"}
  # A cell of 10 episodes cannot show 0.05: its margin is what 10 resolve, and it says so.
  small = crosscheck.compare(_metrics(success[:40], speed[:40]),
                             _metrics(flipped[:40], speed[:40]), np.repeat(np.arange(4), 10),
                             labels)
  assert all(c["margin"] > 0.05 for c in small["cells"])
  blown_up = _metrics(success, speed, unstable=np.arange(n) < n // 4)
  unstable = crosscheck.compare(_metrics(success, speed), blown_up, cells, labels)
  assert unstable["outcomes"]["unstable_agreement"] == 0.75


@pytest.mark.slow  # mjx_sweep; CI: test_cpu_sweep_is_checked_against_mjx
def test_crosscheck_of_tiny_mjx_sweep_cannot_fail_nor_pass(mjx_sweep, capsys):
  """Four episodes show no disagreement and cannot show agreement within the margins either
  (four pairs give no 98 % interval of a median): exit 1, INCONCLUSIVE, no check failed."""
  assert cli.main(["crosscheck", str(mjx_sweep), "--samples", "4", "--json", "--quiet"]) == 1
  out = json.loads(capsys.readouterr().out)
  assert out["reference_backend"] == "mjx" and out["check_backend"] == "mujoco"
  assert out["verdict"] == "unresolved" and not out["passed"]
  assert not [c for c in out["checks"] if c["verdict"] == "fail"]
  assert out["n_samples"] == 4 and out["overrides"] == {} and out["profile"] == MACHINERY_PROFILE
  assert out["physical_values"]["cable_stiffness"] == physics.profile(
      MACHINERY_PROFILE).cable_stiffness
  assert len(out["cells"]) == 4 and "episodes" not in out
  saved = json.loads((mjx_sweep / "crosscheck.json").read_text())
  assert len(saved["episodes"]) == 4 and saved["checks"] == out["checks"]
  report = (mjx_sweep / "crosscheck.md").read_text()
  assert report.startswith("# Cross-check of") and "INCONCLUSIVE" in report


@pytest.mark.slow  # mjx_sweep; CI: test_cpu_sweep_is_checked_against_mjx
def test_crosscheck_carries_an_override_to_the_rerun(mjx_sweep, capsys):
  """The negative control reaches the re-run: with the C MuJoCo side's ground friction at 0.1
  an episode that does not cross on MJX traverses (PERTURBATION), the report flags the
  change and the verdict is not a pass."""
  assert cli.main(["crosscheck", str(mjx_sweep), "--samples", "4", "--override", PERTURBATION,
                   "--quiet"]) == 1
  report = capsys.readouterr().out
  assert "ground_friction = 0.1" in report and "PASS" not in report
  saved = json.loads((mjx_sweep / f"crosscheck_{PERTURBATION}.json").read_text())
  assert saved["overrides"] == {"ground_friction": 0.1} and not saved["passed"]
  assert saved["outcomes"]["agreement"] < 1.0


@pytest.mark.slow  # mjx_sweep; CI: test_cpu_sweep_is_checked_against_mjx
def test_crosscheck_of_one_cell(mjx_sweep, capsys):
  """--cell samples that cell's episodes only and writes its own report."""
  assert cli.main(["crosscheck", str(mjx_sweep), "--cell", "spacing=0.8, G=1", "--json",
                   "--quiet"]) in (0, 1)
  out = json.loads(capsys.readouterr().out)
  assert out["cell"] == "G=1, spacing=0.8" and out["n_samples"] == 1
  assert out["n_episodes_sampled_from"] == 1 and out["n_episodes_in_sweep"] == 4
  saved = json.loads((mjx_sweep / "crosscheck_cell_G=1_spacing=0.8.json").read_text())
  assert [e["cell"] for e in saved["episodes"]] == [3]


@pytest.mark.parametrize("args, message", [
    (["--cell", "G=0.3,spacing=0.6"], "is not a cell of this sweep; its cells: G=0, spacing=0.6"),
    (["--cell", "G=0"], "is not a cell of this sweep"),
    (["--cell", "G"], "expected NAME=VALUE"),
    (["--samples", "0"], "--samples = 0 is outside the allowed range [1, 4]"),
    (["--samples", "5"], "--samples = 5 is outside the allowed range [1, 4]"),
    (["--override", "friction=0.3"], "--override friction: unknown physical parameter (known: "),
    (["--override", "ground_friction"], "expected NAME=VALUE"),
    (["--override", "ground_friction=slippery"],
     "--override ground_friction='slippery': the value must be a number"),
    (["--override", "ground_friction=20"],
     "--override ground_friction = 20.0 is outside the allowed range [0, 10]"),
    (["--seed", "-1"], "--seed = -1 is outside"),
])
def test_bad_input_exits_2_naming_the_field(cpu_sweep, args, message, capsys):
  assert cli.main(["crosscheck", str(cpu_sweep), "--quiet", *args]) == 2
  assert message in capsys.readouterr().err


def test_not_a_finished_sweep_exits_2(cpu_sweep, tmp_path, capsys):
  assert cli.main(["crosscheck", str(tmp_path)]) == 2
  assert "not a sweep directory" in capsys.readouterr().err
  (tmp_path / store.MANIFEST).write_text((cpu_sweep / store.MANIFEST).read_text())
  assert cli.main(["crosscheck", str(tmp_path)]) == 2
  assert "has not finished" in capsys.readouterr().err


def test_cpu_sweep_is_checked_against_mjx(tmp_path):
  """MJX on CPU against CPU MuJoCo in the CPU lane (an MJX compile, 40-50 s on a 2-core
  CPU), on the default profile, the reverse direction: a CPU MuJoCo sweep (flat, a 2 Hz
  gait, 2 cycles of 250 steps) re-run on MJX. The post row's cross-checks run with
  --runslow (mjx_sweep) and in the GPU lane (128 episodes a backend: tests/test_gpu.py)."""
  flat = parse_sweep('terrain = "flat"\nn_cycles = 2\n[initial_conditions]\nn = 2\n'
                     '[fixed]\nomega = 2.0\n[grid]\nG = [0.0, 1.0]\n', "flat.toml")
  sweep.open_run(flat, tmp_path, sweep.SweepOptions(backend="mujoco", quiet=True)).run()
  result = crosscheck.crosscheck(tmp_path, quiet=True)
  assert result["reference_backend"] == "mujoco" and result["check_backend"] == "mjx"
  assert "reverse" in result["direction"] and result["n_samples"] == 4
  # Four flat episodes resolve no median (nothing fails); success is never on flat ground.
  assert result["verdict"] == "unresolved", result["checks"]
  assert not [c for c in result["checks"] if c["verdict"] == "fail"]
