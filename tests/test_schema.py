"""The metric schema against the records it describes: one row per field and one field per
row, and each row's dimensions the shape its computing function gives the field."""

import jax
import jax.numpy as jnp
import pytest

import mjx_sidewind as ms
from mjx_sidewind import experiments as ex
from mjx_sidewind import schema
from mjx_sidewind import terrain_experiment as te
from mjx_sidewind.types import (EpisodeMetrics, ExperimentConfig, InitialCondition,
                                TerrainMetrics, Trajectory)

N_CYCLES = 3
RECORDS = [(EpisodeMetrics, schema.EPISODE_METRICS), (TerrainMetrics, schema.TERRAIN_METRICS)]


@pytest.mark.parametrize("record, rows", RECORDS, ids=["episode", "terrain"])
def test_one_row_per_field(record, rows):
  names = [row.name for row in rows]
  assert len(names) == len(set(names))
  assert sorted(names) == sorted(record._fields)


@pytest.mark.parametrize("record, rows", RECORDS, ids=["episode", "terrain"])
def test_rows_are_complete(record, rows):
  scenes = {schema.FLAT, schema.POSTS, schema.POST_TERRAINS, schema.GROUND_TERRAINS}
  dims = {schema.CYCLE_DIM, schema.MODULE_DIM, schema.JOINT_DIM, schema.SAMPLE_DIM,
          schema.XY_DIM}
  for row in rows:
    assert row.long_name and row.units, row.name
    assert row.scenes and set(row.scenes) <= scenes, row.name
    assert set(row.dims) <= dims, row.name


def _trajectory(sim) -> Trajectory:
  """The shapes of one episode's trajectory of N_CYCLES cycles on `sim`."""
  n = N_CYCLES * ex.SAMPLES_PER_CYCLE
  robot, f = sim.robot, jnp.float32
  shape = lambda *s, dtype=f: jax.ShapeDtypeStruct(s, dtype)  # noqa: E731
  return Trajectory(time=shape(n), markers=shape(n, robot.n_modules + 1, 3),
                    joint_angles=shape(n, robot.n_joints),
                    tensions=shape(n, robot.n_joints, 2), cable_work_abs=shape(n),
                    cable_work_signed=shape(n), max_speed=shape(n), unstable=shape(n, dtype=bool))


def _lengths(sim) -> dict[str, int]:
  return {schema.CYCLE_DIM: N_CYCLES - 1, schema.MODULE_DIM: sim.robot.n_modules,
          schema.JOINT_DIM: sim.robot.n_joints, schema.SAMPLE_DIM: N_CYCLES * ex.SAMPLES_PER_CYCLE,
          schema.XY_DIM: 2}


def _check_dims(out, rows, lengths):
  for row in rows:
    assert getattr(out, row.name).shape == tuple(lengths[d] for d in row.dims), row.name


def test_episode_metrics_have_the_rows_dimensions(posts_sim):
  ic = InitialCondition(centre_xy=jnp.zeros(2), heading=jnp.zeros(()),
                        post_xy=jnp.zeros((posts_sim.n_posts, 2)))
  cfg = ExperimentConfig(terrain="posts", n_cycles=N_CYCLES)
  out = jax.eval_shape(lambda t: ex.episode_metrics(t, ic, ms.reference_gait(), posts_sim, cfg,
                                                    physical=posts_sim.physical), _trajectory(posts_sim))
  _check_dims(out, schema.EPISODE_METRICS, _lengths(posts_sim))


@pytest.mark.parametrize("family", ["field", "rough"])  # posts in slots; a height field
def test_terrain_metrics_have_the_rows_dimensions(family):
  sim = ms.Simulator(terrain=family)
  ic = InitialCondition(centre_xy=jnp.zeros(2), heading=jnp.zeros(()),
                        post_xy=jnp.zeros((2 * sim.n_posts, 2)))  # more posts than slots
  cfg = te.TerrainExperimentConfig(family=family, n_cycles=N_CYCLES)
  out = jax.eval_shape(lambda t: te.terrain_episode_metrics(t, ic, ms.reference_gait(), sim, cfg,
                                                            physical=sim.physical), _trajectory(sim))
  _check_dims(out, schema.TERRAIN_METRICS, _lengths(sim))
