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
    ("params", "terrain_params", "backends"),
    ("physics",),
    ("geometry", "terrain", "gait", "model", "statics"),
    ("rollout",),
    ("backends.device", "backends.cpu"),
    ("backends.mjx", "backends.warp"),
    ("metrics",),
    ("experiments",),
    ("sweep_file", "tune", "calibrate", "terrain_experiment", "ensemble"),
    ("sweep_inputs", "store", "dataset"),
    ("sweep",),
    ("cluster", "crosscheck", "vertical"),
    ("show", "plots"),
    ("cli",),
)
STAGE = {module: i for i, stage in enumerate(STAGES) for module in stage}


def _module_name(path: pathlib.Path) -> str:
  """The dotted name under the package: `sweep`, `cli` (cli/__init__.py), `cli.run`."""
  parts = path.relative_to(PACKAGE).with_suffix("").parts
  return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))
           if p != PACKAGE / "__init__.py"}


def _stage(module: str) -> int:
  """A module's own stage, else its subpackage's (`cli.run`: the stage of `cli`)."""
  return STAGE[module] if module in STAGE else STAGE[module.split(".")[0]]


def _resolve(dotted: str) -> str:
  """The package module `mjx_sidewind.<dotted>` names (or the module holding the name)."""
  while dotted not in MODULES and "." in dotted:
    dotted = dotted.rsplit(".", 1)[0]
  return dotted


def _imports(path: pathlib.Path) -> set[str]:
  """The package modules `path` imports anywhere in it (`from mjx_sidewind import x`,
  `from mjx_sidewind.x import y`, `import mjx_sidewind.x`, `from mjx_sidewind.cli import
  run`: `cli.run`)."""
  found = set()
  for node in ast.walk(ast.parse(path.read_text())):
    assert not (isinstance(node, ast.ImportFrom) and node.level), f"{path}: a relative import"
    if isinstance(node, ast.ImportFrom) and node.module and (
        node.module == "mjx_sidewind" or node.module.startswith("mjx_sidewind.")):
      base = node.module.removeprefix("mjx_sidewind").removeprefix(".")
      found |= {_resolve(f"{base}.{alias.name}".lstrip(".")) for alias in node.names}
    elif isinstance(node, ast.Import):
      found |= {_resolve(a.name.removeprefix("mjx_sidewind.")) for a in node.names
                if a.name.startswith("mjx_sidewind.")}
  return found - {_module_name(path), ""}


GRAPH = {module: _imports(path) for module, path in MODULES.items()}


def test_every_module_has_a_stage():
  assert sorted(m for m in GRAPH if m.split(".")[0] not in STAGE) == []
  assert sorted(set(STAGE) - set(GRAPH)) == []


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_imports_only_from_its_stage_or_earlier(module):
  upward = sorted(m for m in GRAPH[module] if _stage(m) > _stage(module))
  assert upward == [], f"{module} (stage {_stage(module)}) imports a later stage: {upward}"


def test_no_import_loops():
  def visit(module, path):
    for m in sorted(GRAPH[module]):
      assert m not in path, f"import loop: {' -> '.join([*path, module, m])}"
      visit(m, (*path, module))
  for module in GRAPH:
    visit(module, ())


def test_argparse_only_in_the_command_line():
  users = sorted(m for m, p in MODULES.items() if "argparse" in p.read_text())
  assert users and all(m == "cli" or m.startswith("cli.") for m in users), users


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
