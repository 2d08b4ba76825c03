"""Decided episodes stop stepping (experiments, "Decided episodes"): the same metrics as
episodes that ran on, a causal decision, stretches of samples that continue a state exactly.

Post-row episodes start 0.3-0.4 m from the row (G = 0, the calibrated profile) so that
most cross within the 6 cycles; the MJX and Warp checks use a 2 Hz gait on flat ground
(a 240-step cycle), whose cost is the compile.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_sidewind as ms
from mjx_sidewind import backends
from mjx_sidewind import experiments as ex
from mjx_sidewind import physics
from mjx_sidewind.backends.device import compaction_sizes, compacting_rollout
from mjx_sidewind.rollout import Simulator, flat_initial_conditions, host_float, row_of_posts
from mjx_sidewind.types import (ExperimentConfig, InitialCondition, InitialConditionRanges,
                                Trajectory)

SPC = ex.SAMPLES_PER_CYCLE
NEAR = InitialConditionRanges(distance=(0.3, 0.4))


@pytest.fixture(scope="module")
def near_row():
  """6 post-row episodes near the row on CPU MuJoCo: (experiment, gaits, ics, horizon). On
  the `calibrated_v1` profile, whose episodes here mostly decide a cycle or more before the
  end (on the default 2 of 6 did, measured: it traverses less, docs/calibration.md)."""
  sim = Simulator(terrain="posts", physical=physics.profile("calibrated_v1"))
  exp = ex.Experiment(sim, ExperimentConfig(terrain="posts", n_cycles=6))
  gait = ms.reference_gait(sim.physical, G=0.0)
  ic, phase0, _ = ex.sample_initial_conditions(5, 6, 0.7, sim.n_posts,
                                               exp.travel_offset(gait), ranges=NEAR)
  return exp, ex.gait_batch(gait, phase0), ic, exp.horizon(gait)


@pytest.fixture(scope="module")
def near_row_runs(near_row):
  """Its trajectories stepped to the end and with decided episodes stopped, and the
  metrics of both."""
  exp, gaits, ic, horizon = near_row
  full = backends.run(exp.sim, "mujoco", gaits, ic, *horizon)
  stopped = backends.run(exp.sim, "mujoco", gaits, ic, *horizon, decided_at=exp.decided_at,
                         check_every=SPC)
  physical = exp.sim.episode_physical(None, len(ic.heading))
  return full, stopped, tuple(exp.trajectory_metrics(t, gaits, ic, physical)
                              for t in (full, stopped))


def test_stopped_episodes_have_the_metrics_of_full_ones(near_row, near_row_runs):
  exp, gaits, ic, _ = near_row
  full, stopped, (ran_on, stopped_metrics) = near_row_runs
  decided = np.array([int(_decide(exp)(t, c)) for t, c in _episodes(full, ic)])
  n_samples = full.time.shape[1]
  assert np.sum(decided < n_samples - SPC) >= 3  # most episodes stopped a cycle or more early
  assert np.sum(stopped_metrics.success) >= 3
  for d, row in zip(decided, stopped.markers):
    stop = (d // SPC + 1) * SPC  # the end of the stretch in which it was decided
    assert np.all(row[stop:] == 0) and np.all(row[:min(stop, n_samples)] != 0)
  for name, a, b in zip(ran_on._fields, ran_on, stopped_metrics):
    np.testing.assert_array_equal(a, b, err_msg=name)  # bit for bit, NaN where NaN


def test_decision_is_causal(near_row, near_row_runs):
  """Asked of the trajectory recorded up to sample s (zeros after), the decided sample is the
  full trajectory's wherever that is below s."""
  exp, _, ic, _ = near_row
  full = near_row_runs[0]
  decide = _decide(exp)
  for traj, c in _episodes(full, ic):
    whole = int(decide(traj, c))
    for s in range(SPC, traj.time.shape[0], SPC):
      cut = traj._replace(**{f: jnp.where(_after(traj, s, getattr(traj, f)), 0,
                                          getattr(traj, f))
                             for f in ("markers", "max_speed", "unstable")})
      early = int(decide(cut, c))
      assert (early == whole) if whole < s else (early >= s), (s, whole, early)


def test_success_survives_instability_after_the_decision():
  """An episode that crossed and blew up two cycles after its decided sample traversed."""
  sim = Simulator(terrain="posts")
  cfg = ExperimentConfig(terrain="posts", n_cycles=6)
  n = 6 * SPC
  y = np.linspace(-0.5, 1.0, n)  # straight ahead across the row at x = 0.35 (between posts)
  markers = np.stack([np.full((n, 13), 0.35), y[:, None] + (np.arange(13) - 6) * 0.02,
                      np.full((n, 13), 0.0375)], axis=-1)
  unstable = np.arange(n) >= 4 * SPC
  traj = Trajectory(time=jnp.asarray((np.arange(n) + 1) * 0.75, jnp.float32),
                    markers=jnp.asarray(markers, jnp.float32),
                    joint_angles=jnp.zeros((n, 11)), tensions=jnp.zeros((n, 11, 2)),
                    cable_work_abs=jnp.zeros(n), cable_work_signed=jnp.zeros(n),
                    max_speed=jnp.where(unstable, 9.0, 0.01), unstable=jnp.asarray(unstable))
  ic = InitialCondition(centre_xy=jnp.zeros(2), heading=jnp.zeros(()),
                        post_xy=jnp.asarray(row_of_posts(0.7, sim.n_posts), jnp.float32))
  gait = ms.reference_gait(sim.physical)._replace(omega=1 / 15.0)
  first_cross = int(np.argmax(np.all(markers[..., 1] > 0, axis=1)))
  assert int(ex.decided_sample(traj, ic, sim, cfg)) == first_cross + SPC - 1 < 4 * SPC
  m = ex.episode_metrics(traj, ic, gait, sim, cfg, physical=sim.physical)
  assert bool(m.success) and not bool(m.unstable) and bool(m.crossed)
  cycles = np.asarray(m.per_cycle_displacement_m)
  ends = np.arange(2 * SPC - 1, n, SPC)
  assert np.all(np.isnan(cycles[ends > first_cross + SPC - 1]))
  assert np.all(np.isfinite(cycles[ends <= first_cross + SPC - 1]))


class _DecidesHalf:
  """A stand-in decision (hashable, pure): episodes with phase0 below `cut` are decided at
  the end of their first cycle, the others never."""

  def __init__(self, cut: float, n_samples: int):
    self.cut, self.n_samples = cut, n_samples

  def __call__(self, traj, gait, ic, physical):
    return jnp.where(gait.phase0 < self.cut, SPC - 1, self.n_samples).astype(jnp.int32)


@pytest.fixture(scope="module")
def fast_flat():
  """4 flat-ground episodes of a 2 Hz gait, 3 cycles: (simulator, gaits, ics, horizon)."""
  sim = Simulator()
  gait = ms.reference_gait(sim.physical)._replace(omega=2.0)
  gaits = ex.gait_batch(gait, np.array([0.0, 1.5, 3.0, 4.5]))
  ic = flat_initial_conditions(np.array([0.0, 0.5, 1.0, 1.5]))
  return sim, gaits, ic, (3 * SPC, sim.steps_per_cycle(gait) // SPC)


@pytest.mark.slow  # two MJX compiles, 90 s on a 2-core CPU
def test_mjx_stretches_continue_the_state_exactly(fast_flat):
  """Stepped a cycle at a time (no episode decided), MJX episodes are bit for bit those
  stepped in one go."""
  sim, gaits, ic, (n_samples, every) = fast_flat
  physical = physics.batch(sim.physical, 4)
  whole = backends.run(sim, "mjx", gaits, ic, n_samples, every, physical=physical)
  never = _DecidesHalf(-1.0, n_samples)
  stretched = compacting_rollout(sim, backends.get("mjx"), n_samples, every, gaits, ic, physical,
                                 decided_at=never, check_every=SPC)
  for name, a, b in zip(whole._fields, whole, stretched):
    if a is not None:
      np.testing.assert_array_equal(a, np.asarray(b), err_msg=name)


@pytest.mark.skipif(not backends.get("warp").available(), reason="needs warp-lang")
@pytest.mark.slow  # 95 s on 2 cores (Warp's CPU kernels); CPU MuJoCo's decided episodes stay in the CPU lane, Warp's sweep runs in the GPU lane
def test_warp_compaction_is_exact(fast_flat):
  """Half the episodes stop after a cycle and the rest move into a batch of 2: the stopped
  ones keep their first cycle and zeros after it, the moved ones are bit for bit those of
  the whole batch stepped in one go (MuJoCo Warp launches its kernels per world; MJX
  compiles another float32 program for another batch size, benchmarks/README.md)."""
  sim, gaits, ic, (n_samples, every) = fast_flat
  physical = physics.batch(sim.physical, 4)
  whole = backends.run(sim, "warp", gaits, ic, n_samples, every, physical=physical)
  assert compaction_sizes(4) == (4, 2, 1)
  moved = compacting_rollout(sim, backends.get("warp"), n_samples, every, gaits, ic, physical,
                             # phases 0.0 and 1.5 stop
                             decided_at=_DecidesHalf(2.0, n_samples), check_every=SPC)
  markers = np.asarray(moved.markers)
  np.testing.assert_array_equal(markers[:2, :SPC], whole.markers[:2, :SPC])
  assert np.all(markers[:2, SPC:] == 0)
  np.testing.assert_array_equal(markers[2:], whole.markers[2:])


@pytest.mark.slow  # MJX compiles
def test_mjx_stopped_metrics_without_compaction_equal_full_ones(fast_flat):
  """Decided episodes that stop but stay in their batch (one size) leave the others' floats
  alone: the experiment's metrics equal those of episodes that ran on, bit for bit."""
  sim, gaits, ic, (n_samples, every) = fast_flat
  exp = ex.Experiment(sim, ExperimentConfig(n_cycles=3))
  physical = physics.batch(sim.physical, 4)
  half = _DecidesHalf(2.0, n_samples)
  traj = compacting_rollout(sim, backends.get("mjx"), n_samples, every, gaits, ic, physical,
                            decided_at=half, check_every=SPC, sizes=(4,))
  whole = backends.run(sim, "mjx", gaits, ic, n_samples, every, physical=physical)
  late = np.asarray(gaits.phase0) >= 2.0
  np.testing.assert_array_equal(np.asarray(traj.markers)[late], whole.markers[late])
  assert exp.stops_decided is False  # flat ground: stepping in stretches would cost more


def test_bad_check_interval_is_refused(fast_flat):
  sim, gaits, ic, (n_samples, every) = fast_flat
  with pytest.raises(ValueError, match="check_every"):
    backends.run(sim, "mujoco", gaits, ic, n_samples, every, check_every=0)


def _decide(exp):
  """`decided_sample` of one episode, jitted."""
  return jax.jit(lambda traj, ic: ex.decided_sample(traj, ic, exp.sim, exp.cfg))


def _episodes(traj, ic):
  """(trajectory, initial condition) of each episode of a host batch, in JAX's float."""
  traj = host_float(traj._replace(qpos=None))
  for b in range(traj.time.shape[0]):
    yield (Trajectory(*(None if x is None else jnp.asarray(x[b]) for x in traj)),
           type(ic)(*(None if x is None else x[b] for x in ic)))


def _after(traj, s, x):
  """Mask of x's samples at or after s (the sample axis first)."""
  return (jnp.arange(traj.time.shape[0]) >= s).reshape((-1,) + (1,) * (x.ndim - 1))
