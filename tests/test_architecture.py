"""The package's import graph is one pipeline (docs/architecture.md): each module imports
only modules of its own or an earlier stage, at the top of the file or inside a function,
and no two modules import each other, directly or around a loop."""

import ast
import pathlib
import subprocess
import sys

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "mjx_sidewind"
# The pipeline's stages, in order; a module may import from its own stage and earlier ones.
STAGES = (
    ("_startup", "validate", "resources", "provenance", "files", "types", "schema", "stats"),
    ("params", "terrain_params"),
    ("physics",),
    ("geometry", "terrain", "gait", "model", "statics"),
    ("rollout",),
    ("metrics",),
    ("experiments",),
    ("sweep_file", "tune", "calibrate", "terrain_experiment"),
    ("sweep_inputs", "store", "dataset"),
    ("sweep",),
    ("cluster", "crosscheck", "vertical", "terrain_sweep"),
    ("show", "plots"),
    ("cli",),
)
STAGE = {module: i for i, stage in enumerate(STAGES) for module in stage}


def _imports(path: pathlib.Path) -> set[str]:
  """The package modules `path` imports anywhere in it (`from mjx_sidewind import x`,
  `from mjx_sidewind.x import y`, `import mjx_sidewind.x`)."""
  found = set()
  for node in ast.walk(ast.parse(path.read_text())):
    if isinstance(node, ast.ImportFrom) and node.module:
      if node.module == "mjx_sidewind":
        found |= {alias.name for alias in node.names}
      elif node.module.startswith("mjx_sidewind."):
        found.add(node.module.split(".")[1])
    elif isinstance(node, ast.Import):
      found |= {a.name.split(".")[1] for a in node.names if a.name.startswith("mjx_sidewind.")}
  return found - {path.stem}


GRAPH = {p.stem: _imports(p) for p in PACKAGE.glob("*.py") if p.stem != "__init__"}


def test_every_module_has_a_stage():
  assert sorted(set(GRAPH) - set(STAGE)) == []
  assert sorted(set(STAGE) - set(GRAPH)) == []


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_imports_only_from_its_stage_or_earlier(module):
  upward = sorted(m for m in GRAPH[module] if STAGE[m] > STAGE[module])
  assert upward == [], f"{module} (stage {STAGE[module]}) imports a later stage: {upward}"


def test_no_import_loops():
  def visit(module, path):
    for m in sorted(GRAPH[module]):
      assert m not in path, f"import loop: {' -> '.join([*path, module, m])}"
      visit(m, (*path, module))
  for module in GRAPH:
    visit(module, ())


def test_argparse_only_in_the_command_line():
  users = sorted(p.stem for p in PACKAGE.glob("*.py") if "argparse" in p.read_text())
  assert users == ["cli"]


def _loaded_after(imports: str, modules: tuple[str, ...]) -> list[str]:
  """Which of `modules` a fresh interpreter holds after `import` of the comma-separated
  `imports`."""
  code = f"import sys, {imports}; print(' '.join(m for m in {modules!r} if m in sys.modules))"
  return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                        check=True).stdout.split()


def test_records_schema_and_statistics_import_no_simulator():
  """The record types, the metric schema and the statistics load without jax or MuJoCo."""
  assert _loaded_after("mjx_sidewind.types, mjx_sidewind.schema, mjx_sidewind.stats",
                       ("jax", "mujoco", "mjx_sidewind.physics")) == []


def test_readers_of_sweep_files_and_results_directories_load_no_mjx():
  """Reading a sweep file or a results directory's manifest and batch files loads no MJX
  (physics' parameter table still brings jax and MuJoCo's C bindings)."""
  assert _loaded_after("mjx_sidewind.store, mjx_sidewind.sweep_file",
                       ("mujoco.mjx", "mjx_sidewind.rollout", "mjx_sidewind.experiments")) == []


def test_replays_open_sweeps_without_the_crosscheck():
  assert "crosscheck" not in GRAPH["show"]
