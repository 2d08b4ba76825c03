"""The backends' registry (`mjx_sidewind.backends`): every backend offers the protocol, and
no module outside `backends/` names a backend by a string literal."""

import ast
import pathlib

import pytest

from mjx_sidewind import backends

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "mjx_sidewind"
# String constants equal to a backend name that are not one: provenance's package list.
NOT_BACKEND_NAMES = {("provenance.py", "RECORDED_PACKAGES")}


@pytest.mark.parametrize("name", backends.NAMES)
def test_registered_backend_satisfies_the_protocol(name):
  b = backends.get(name)
  assert isinstance(b, backends.Backend) and b.name == name
  assert isinstance(b.label, str) and b.label
  assert isinstance(b.on_device, bool) and isinstance(b.differentiable, bool)
  assert isinstance(b.compaction_levels, int) and b.compaction_levels >= 0
  assert b.peer in backends.NAMES and b.peer != name
  assert isinstance(b.estimate(), backends.Estimate) and isinstance(b.available(), bool)
  assert 1 <= b.default_batch_size(3) and isinstance(b.device_description(), str)


def test_named_roles_are_registered():
  assert backends.get(backends.GRADIENT).differentiable
  assert not backends.get(backends.HOST).on_device
  assert backends.auto() in backends.NAMES


def _literals(path: pathlib.Path):
  """(line, value) of string constants in `path` that equal a registered backend name."""
  tree = ast.parse(path.read_text())
  skip = set()
  for node in ast.walk(tree):
    if isinstance(node, ast.Assign) and any(
        (path.name, getattr(t, "id", None)) in NOT_BACKEND_NAMES for t in node.targets):
      skip |= {id(n) for n in ast.walk(node.value)}
  return [(node.lineno, node.value) for node in ast.walk(tree)
          if isinstance(node, ast.Constant) and node.value in backends.NAMES
          and id(node) not in skip]


def test_no_backend_name_literal_outside_backends():
  found = {str(p.relative_to(PACKAGE)): _literals(p) for p in PACKAGE.glob("*.py")}
  assert {k: v for k, v in found.items() if v} == {}


def test_the_scan_sees_a_comparison(tmp_path):
  probe = tmp_path / "sweep.py"
  probe.write_text('if backend == "mjx":\n  pass\n')
  assert _literals(probe) == [(1, "mjx")]
