"""What a release carries: packaged sweep files found by name, the typed marker, failures as
NaN with a reason code in the dataset, provenance from the installed package, a fast
`--help` and `--version`, no matplotlib backend switching, tune's estimator by device."""

import datetime
import importlib
import os
import pathlib
import platform
import re
import subprocess
import sys
import time

import jax
import matplotlib
import numpy as np
import pytest

from mjx_sidewind import backends
from mjx_sidewind import cli, provenance, resources, sweep, tune
from mjx_sidewind import experiments as ex
from mjx_sidewind.types import EpisodeMetrics

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_packaged_sweeps_are_the_checkout_sweeps():
  names = resources.packaged_sweeps()
  assert set(names) == {p.stem for p in [*(ROOT / "sweeps").glob("*.toml"),
                                         *(ROOT / "sweeps" / "terrain").glob("*.toml")]}
  assert "posts_demo_ci" in names and "field_ci" in names


def test_resolve_sweep_by_path_or_name(tmp_path, monkeypatch):
  monkeypatch.chdir(tmp_path)
  demo = resources.packaged_sweeps()["posts_demo_ci"]
  assert resources.resolve_sweep("posts_demo_ci") == demo
  assert resources.resolve_sweep("posts_demo_ci.toml") == demo
  assert resources.resolve_sweep("sweeps/posts_demo_ci.toml") == demo
  own = tmp_path / "posts_demo_ci.toml"
  own.write_text("x")
  assert resources.resolve_sweep("posts_demo_ci.toml") == pathlib.Path("posts_demo_ci.toml")
  with pytest.raises(ValueError, match="no packaged sweep has that name .*flat_G_ci"):
    resources.resolve_sweep("no_such_sweep")
  with pytest.raises(ValueError, match="not found"):
    resources.resolve_sweep("elsewhere/flat_G_ci.toml")  # a folder given: no fallback


def test_typed_marker_and_license_ship():
  assert (ROOT / "mjx_sidewind" / "py.typed").is_file()
  assert "Apache License" in (ROOT / "LICENSE").read_text()


def test_failure_codes_order():
  t, f = True, False
  m = EpisodeMetrics(*([np.zeros(5)] * 4), crossed=np.array([t, f, t, t, f]),
                        jammed=np.array([f, f, t, t, t]), success=np.array([t, f, f, f, f]),
                        cycles_to_traverse=np.zeros(5), reorientation_deg=np.zeros(5),
                        unstable=np.array([f, f, f, t, f]),
                        per_cycle_displacement_m=np.zeros((5, 1)),
                        **{f: np.zeros(5) for f in EpisodeMetrics._fields[11:]})
  codes = ex.failure_codes(m)
  assert codes.tolist() == [0, 6, 4, 1, 4]
  assert [ex.FAILURES[c] for c in codes] == ["traversed", "not_crossed", "stalled",
                                             "unstable", "stalled"]


def test_dataset_failures_are_nan_with_reason(tiny_posts_sweep):
  _, ds = tiny_posts_sweep
  failed = ds["success"].values == 0
  assert not np.isinf(ds["cycles_to_traverse"]).any()
  assert np.isnan(ds["cycles_to_traverse"].values[~ds["crossed"].values]).all()
  code = ds["failure"]
  assert code.dims == ds["success"].dims and code.dtype == np.int8
  assert np.array_equal(code.values == 0, ~failed)
  assert code.attrs["flag_meanings"].split() == list(ex.FAILURES.values())
  assert list(code.attrs["flag_values"]) == list(ex.FAILURES)


def test_dataset_provenance(tiny_posts_sweep):
  _, ds = tiny_posts_sweep
  a = ds.attrs
  assert a["python_version"] == platform.python_version()
  assert a["numpy_version"] == np.__version__ and a["jax_version"] == jax.__version__
  assert a["mjx_sidewind_version"] == cli.version()
  assert "warp_lang_version" in a and "mujoco_mjx_version" in a
  assert a["started_xla_flags"] == os.environ.get("XLA_FLAGS", "")
  assert isinstance(a["started_command_line"], str) and a["started_command_line"]
  for key in ("started_utc", "written_utc"):
    when = datetime.datetime.fromisoformat(a[key])
    assert when.utcoffset() == datetime.timedelta(0)
    assert abs(datetime.datetime.now(datetime.timezone.utc) - when).total_seconds() < 3600
  assert a["started_utc"] <= a["written_utc"]
  assert set(provenance.PROCESS_ATTRS) <= set(a)


def test_git_revision_only_of_this_package_checkout(tmp_path, monkeypatch):
  """A wheel installed inside the user's own git repository records no revision of it."""
  user = tmp_path / "user_repo"
  package = user / ".venv" / "site-packages" / "mjx_sidewind"
  package.mkdir(parents=True)
  (user / "pyproject.toml").write_text('[project]\nname = "user_project"\n')
  subprocess.run(["git", "init", "-q", str(user)], check=True)
  monkeypatch.setattr(provenance, "__file__", str(package / "provenance.py"))
  assert provenance.git_revision() == "not a source checkout"
  # A copy of this package's source inside the user's repository: not its checkout either.
  nested = user / "vendor" / "mjx_sidewind"
  nested.mkdir(parents=True)
  (nested.parent / "pyproject.toml").write_text('[project]\nname = "mjx_sidewind"\n')
  monkeypatch.setattr(provenance, "__file__", str(nested / "provenance.py"))
  assert provenance.git_revision() == "not a source checkout"
  monkeypatch.undo()
  assert provenance.git_revision() != "not a source checkout"  # this checkout: its HEAD


def test_help_imports_no_simulator_module():
  """Top-level --help and --version in a fresh interpreter import neither jax, MuJoCo,
  xarray nor matplotlib."""
  code = ("import sys, contextlib, io\nfrom mjx_sidewind import cli\n"
          "for a in (['--help'], ['--version']):\n"
          "  with contextlib.redirect_stdout(io.StringIO()):\n"
          "    try: cli.main(a)\n    except SystemExit: pass\n"
          "print(sorted(m for m in ('jax', 'mujoco', 'xarray', 'matplotlib') if m in sys.modules))")
  start = time.perf_counter()
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
  assert out.stdout.strip() == "[]", out.stderr
  assert time.perf_counter() - start < 5  # about 0.1 s on a 2-core CPU; the import was 4 s


def test_version(capsys):
  with pytest.raises(SystemExit) as info:
    cli.main(["--version"])
  assert info.value.code == 0 and capsys.readouterr().out.strip() == f"mjx-sidewind {cli.version()}"


def test_tune_defaults_to_smoothing_on_cpu_and_keeps_the_backend(tmp_path):
  assert jax.default_backend() == "cpu" and tune.default_estimator() == "smoothing"
  before = matplotlib.get_backend()
  result = {"objective": "flat_speed", "objective_units": "body lengths/cycle",
            "history": [{"iteration": i, "objective": 0.1 * i, "grad_norm": 1.0,
                         "params": {"G": 0.5, "amp_h": 1.2}} for i in range(3)]}
  tune.plot_history(result, tmp_path / "history.png")
  assert (tmp_path / "history.png").stat().st_size > 1000
  assert matplotlib.get_backend() == before


def test_job_estimate_covers_start_up_travel_compile_and_stepping():
  """The estimate printed before a job is the whole job: start-up, the travel-direction
  calibration, each compile and the stepping, from the measured figures (the CI post-row
  sweep: 8 episodes x 22,680 steps, 2 gaits to calibrate, CPU MuJoCo)."""
  line = sweep.job_size(8, 22680, "mujoco", False, travel_steps=2 * 4 * 3 * 20 * 379,
                        compiles=1)
  cpu = backends.get("mujoco").estimate()
  parts = (cpu.startup_s, 2 * 4 * 3 * 20 * 379 / cpu.steps_per_s + cpu.compile_s,
           cpu.compile_s, 8 * 22680 / cpu.steps_per_s)
  assert f"about {sum(parts):.2g} s in all: start-up 9 s, travel direction" in line
  assert "compile 12 s (1 x 12 s)" in line and "stepping 4.5 s at 4e+04 steps/s" in line
  assert [sweep.compiles_of(b, True) for b in ("mujoco", "mjx", "warp")] == [1, 2, 3]
  assert sweep.compiles_of("warp", False) == 1


def test_reach_warning_names_the_cycles_needed():
  """2 cycles cannot reach a row 0.6 m away (the reference gait's 0.35 m/cycle after a
  settling cycle needs 3); model §5.2's 10 cycles and the demo's 8 cycles at 0.9 m can."""
  warning = ex.reach_warning(2, 0.6, "--cycles")
  assert "2 cycles cannot reach a row 0.6 m away" in warning and "set --cycles 3 or more" in warning
  assert ex.reach_warning(10, 0.6, "--cycles") is None and ex.reach_warning(8, 0.9, "x") is None


def test_cell_table_of_a_sweep(tiny_posts_sweep):
  """The per-cell traverse table the sweep command and the demo print: one row per cell with
  its swept value, successes/trials and Wilson interval, as the dataset holds them."""
  from mjx_sidewind.dataset import cell_table
  _, ds = tiny_posts_sweep
  lines = cell_table(ds).splitlines()
  assert lines[0] == "traverse probability per cell, 2 episodes each (mujoco):"
  assert lines[1].split() == ["G", "traversed", "probability", "95%", "Wilson"]
  for line, g in zip(lines[2:], (0.0, 1.0)):
    cell = ds.sel(G=g)
    k, n = int(cell["cell_n_success"]), int(cell["cell_n_episodes"])
    assert line.split()[:3] == [f"{g:g}", f"{k}/{n}", f"{k / n:.3f}"]
  assert len(lines) == 4


def test_step_progress_counts_cpu_mujoco_steps(flat_sim, reference):
  """The progress bar of `run`, `show`, sweeps' batches and the travel-direction calibration
  counts every CPU MuJoCo step: 1 episode x 12 samples x 100 steps (the shape of
  tests/test_plots_notebooks.py's episode, whose compiled host functions it shares)."""
  from mjx_sidewind.rollout import flat_initial_conditions, step_progress
  with step_progress("test", 1200) as bar:
    backends.run(flat_sim, "mujoco", ex.gait_batch(reference, np.zeros(1)),
                 flat_initial_conditions(np.zeros(1)), n_samples=12, sample_every=100)
  assert bar.n == 1200


def test_top_level_names_resolve_to_their_modules():
  """Every name of `mjx_sidewind.__all__` (docs/library.md) is its module's own, public
  there (in that module's `__all__`) and loaded on first use."""
  import mjx_sidewind as ms
  assert ms.__all__ == sorted(ms._EXPORTS)
  for name, module in ms._EXPORTS.items():
    home = importlib.import_module(f"mjx_sidewind.{module}")
    assert getattr(ms, name) is getattr(home, name) and name in home.__all__, name


@pytest.mark.parametrize("module", sorted(
    ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
    for p in (ROOT / "mjx_sidewind").rglob("*.py") if p.name != "__main__.py"))
def test_every_module_names_its_public_api(module):
  """Each module's `__all__` lists names it has, none of them private."""
  names = importlib.import_module(module).__all__
  assert [n for n in names if n.startswith("_") or not hasattr(sys.modules[module], n)] == []
  assert len(set(names)) == len(names)


def test_library_examples_import_only_the_top_level():
  """README's and docs/library.md's Python examples use `import mjx_sidewind as ms` alone."""
  for doc in (ROOT / "README.md", ROOT / "docs" / "library.md"):
    blocks = re.findall(r"```python\n(.*?)```", doc.read_text(), re.S)
    assert blocks, doc
    internal = [line for b in blocks for line in b.splitlines()
                if re.match(r"\s*(from|import) mjx_sidewind\.", line)]
    assert internal == [], f"{doc.name}: {internal}"
