"""Shared fixtures. MJX compiles are expensive on CPU, so compiled functions are session-scoped."""

import contextlib
import io
import json
import os
import pathlib
import shutil
import tempfile

import jax
import numpy as np
import pytest

import mjx_sidewind as ms
from mjx_sidewind import backends
from mjx_sidewind import cli
from mjx_sidewind.rollout import flat_initial_conditions, row_of_posts

# `mjx-sidewind run` of one flat-ground episode, 2 cycles, CPU MuJoCo (tests/test_cli.py and
# tests/test_physical.py compare with it).
PLAIN_RUN = ("run", "--backend", "mujoco", "--cycles", "2", "--n-ic", "1", "--json")
# A finished post-row sweep on CPU MuJoCo, 2 cells (G = 0, 1) x 2 ICs, 2 cycles, close to the
# row (tests/test_show.py replays it; tests/test_plots_notebooks.py draws it).
TINY_POSTS = """
description = "show test"
terrain = "posts"
n_cycles = 2
[initial_conditions]
n = 2
seed = 3
distance = [0.3, 0.35]
[fixed]
spacing = 0.6
[grid]
G = [0.0, 1.0]
"""


def pytest_configure(config):
  """One persistent XLA compilation cache for the session and its subprocesses (the command
  line, notebooks, shards): many tests build their own simulator, whose programs equal
  another test's and then load instead of compiling again. Removed at the end."""
  config.xla_cache = pathlib.Path(tempfile.mkdtemp(prefix="mjx_sidewind_xla_"))
  settings = {"jax_compilation_cache_dir": str(config.xla_cache),
              "jax_persistent_cache_min_compile_time_secs": 1.0,
              "jax_persistent_cache_min_entry_size_bytes": 0}
  for name, value in settings.items():
    jax.config.update(name, value)
    os.environ[name.upper()] = str(value)


def pytest_unconfigure(config):
  shutil.rmtree(getattr(config, "xla_cache", ""), ignore_errors=True)


def pytest_addoption(parser):
  parser.addoption("--runslow", action="store_true", help="run tests marked slow")


def pytest_collection_modifyitems(config, items):
  skip_slow = pytest.mark.skip(reason="slow: pass --runslow")
  skip_gpu = pytest.mark.skip(reason="needs a GPU")
  has_gpu = jax.default_backend() in ("gpu", "cuda", "rocm")
  for item in items:
    if "slow" in item.keywords and not config.getoption("--runslow"):
      item.add_marker(skip_slow)
    if "gpu" in item.keywords and not has_gpu:
      item.add_marker(skip_gpu)


@pytest.fixture(scope="session")
def tiny_posts_sweep(tmp_path_factory):
  """(results directory, dataset) of TINY_POSTS."""
  from mjx_sidewind import sweep

  root = tmp_path_factory.mktemp("tiny_posts")
  (root / "tiny.toml").write_text(TINY_POSTS)
  ds = sweep.run_sweep(root / "tiny.toml", root / "out",
                       sweep.SweepOptions(backend="mujoco", quiet=True))
  return root / "out", ds


@pytest.fixture(scope="session")
def flat_sim():
  return ms.Simulator(terrain="flat")


@pytest.fixture(scope="session")
def posts_sim():
  return ms.Simulator(terrain="posts")


@pytest.fixture(scope="session")
def reference():
  return ms.reference_gait()


@pytest.fixture(scope="session")
def cli_json():
  """cli.main(args) -> its JSON output; each argument list runs once per session (a run
  builds its own simulator, so every run compiles its controller and metrics anew)."""
  cache = {}

  def run(args):
    key = tuple(args)
    if key not in cache:
      out = io.StringIO()
      with contextlib.redirect_stdout(out):
        code = cli.main(list(key))
      assert code == 0, f"mjx-sidewind {' '.join(key)} exited {code}"
      cache[key] = json.loads(out.getvalue())
    return json.loads(json.dumps(cache[key]))  # a copy the caller may change
  return run


# An executable XLA built, or one the persistent compilation cache gave back instead.
EXECUTABLE_EVENTS = ("/jax/core/compile/backend_compile_duration",
                     "/jax/compilation_cache/cache_retrieval_time_sec")


def count_compiles(fn):
  """Runs fn() and returns how many executables it needed built (XLA compilations, or their
  retrievals from the persistent compilation cache, `pytest_configure`)."""
  events = []

  def listener(event, *args, **kwargs):
    if event in EXECUTABLE_EVENTS:
      events.append(event)

  jax.monitoring.register_event_duration_secs_listener(listener)
  try:
    jax.block_until_ready(fn())
  finally:
    jax.monitoring.unregister_event_duration_listener(listener)
  return len(events)


def posts_initial_conditions(headings, spacings, n_posts, row_y=0.6):
  """Robot at the origin, a row of posts `row_y` m away along +y, one spacing per episode."""
  ic = flat_initial_conditions(np.asarray(headings))
  posts = np.stack([row_of_posts(s, n_posts, row_y=row_y) for s in spacings]).astype(np.float32)
  return ic._replace(post_xy=jax.numpy.asarray(posts))


def post_through_the_body(sim, gaits):
  """Two episodes' (posts far, post 0 through the body's middle marker) initial conditions:
  the row 5 m away, then the same with post 0 moved onto marker 6 at t = 0."""
  far = posts_initial_conditions([0.0, 1.0], [0.6, 0.6], sim.n_posts, row_y=5.0)
  start = backends.run(sim, "mujoco", gaits, far, 1, 1).markers[:, 0]
  post_xy = np.array(far.post_xy)
  post_xy[:, 0] = start[:, 6, :2]
  return far, far._replace(post_xy=jax.numpy.asarray(post_xy))


# Step sizes of the central differences a forward-mode derivative is checked against.
DIFFERENCE_STEPS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7)


def agrees_with_differences(derivative: float, differences: dict, rtol: float) -> bool:
  """Whether a derivative matches central differences of a contact-rich rollout: within
  `rtol` of two consecutive step sizes' estimates (a plateau). A contact or a line engaging a
  step earlier or later makes the rollout jump (MuJoCo's constraint force starts with the
  damping of the approach speed), and a difference whose interval holds such a jump is off
  by jump / (2 step) however smooth the rest: those step sizes miss, a plateau agrees."""
  steps = sorted(differences, key=float, reverse=True)
  close = [abs(differences[h] - derivative) <= rtol * abs(derivative) for h in steps]
  return any(a and b for a, b in zip(close, close[1:]))
