"""The package's import graph is one pipeline (docs/architecture.md): each module imports
only modules of its own or an earlier stage, at the top of the file or inside a function,
and no two modules import each other, directly or around a loop."""

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "mjx_sidewind"
# The pipeline's stages, in order; a module may import from its own stage and earlier ones.
STAGES = (
    ("_startup", "validate", "resources", "provenance", "files", "types"),
    ("params", "terrain_params", "backends"),
    ("physics",),
    ("geometry", "terrain", "gait", "model", "statics"),
    ("rollout",),
    ("backends.device", "backends.cpu"),
    ("backends.mjx", "backends.warp"),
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


def _module(path: pathlib.Path) -> str:
  """A module's name in the graph: "rollout", "backends" (a package), "backends.cpu"."""
  parts = path.relative_to(PACKAGE).with_suffix("").parts
  return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: pathlib.Path) -> set[str]:
  """The package modules `path` imports anywhere in it (`from mjx_sidewind import x`,
  `from mjx_sidewind.x import y`, `import mjx_sidewind.x`; x may be `backends.cpu`)."""
  found = set()
  for node in ast.walk(ast.parse(path.read_text())):
    if isinstance(node, ast.ImportFrom) and node.module:
      if node.module in ("mjx_sidewind", "mjx_sidewind.backends"):
        prefix = node.module.removeprefix("mjx_sidewind").lstrip(".")
        found |= {".".join(filter(None, (prefix, a.name))) for a in node.names}
      elif node.module.startswith("mjx_sidewind."):
        found.add(node.module.removeprefix("mjx_sidewind."))
    elif isinstance(node, ast.Import):
      found |= {a.name.removeprefix("mjx_sidewind.") for a in node.names
                if a.name.startswith("mjx_sidewind.")}
  return {m if m in STAGE else m.rsplit(".", 1)[0] for m in found} - {_module(path)}


MODULES = [*PACKAGE.glob("*.py"), *PACKAGE.glob("backends/*.py")]
GRAPH = {_module(p): _imports(p) for p in MODULES if _module(p)}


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
