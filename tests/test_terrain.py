"""Heterogeneous terrain: generators, slots against brute force, height-field contact in MJX
against C MuJoCo, the same terrain on every backend, the `run` command, bad values."""

import contextlib
import copy
import io
import json
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_sidewind import backends
from mjx_sidewind import cli
from mjx_sidewind import experiments as ex
from mjx_sidewind import gait as gait_lib
from mjx_sidewind import physics
from mjx_sidewind import terrain as T
from mjx_sidewind import terrain_experiment as te
from mjx_sidewind.gait import reference_gait
from mjx_sidewind.rollout import Simulator, mjx
from mjx_sidewind.types import ExperimentConfig

LAYOUT = T.TerrainLayout()


def pairwise_gaps(posts):
  """Surface gaps between every two posts of (n, 2) centres, m."""
  d = np.linalg.norm(posts[:, None] - posts[None], axis=-1)
  return d[np.triu_indices(len(posts), 1)] - LAYOUT.post_diameter


def used(posts):
  return posts[posts[:, 0] < T.FAR_POST / 2]


@pytest.mark.parametrize("density,gap", [(1.0, 0.3), (4.0, 0.1), (10.0, 0.05)])
def test_field_density_gap_and_band(density, gap):
  land = T.generate_batch("field", T.episode_seeds(7, 4), T.TerrainParams(density=density,
                                                                          min_gap=gap))
  for posts in land.post_xy:
    p = used(posts)
    assert len(p) == round(density * LAYOUT.band_area)  # the density, exactly
    assert pairwise_gaps(p).min() >= gap - 1e-6
    assert np.all(np.abs(p[:, 0]) <= LAYOUT.band_half_width)
    assert np.all((p[:, 1] >= 0) & (p[:, 1] <= LAYOUT.band_depth))


def test_field_is_uniform_over_the_band():
  # 64 fields at 4 posts/m^2: the posts' x and y fill the band evenly (chi-square, 4 bins).
  land = T.generate_batch("field", T.episode_seeds(1, 64), T.TerrainParams(density=4.0))
  p = np.concatenate([used(x) for x in land.post_xy])
  for coord, lo, hi in ((p[:, 0], -LAYOUT.band_half_width, LAYOUT.band_half_width),
                        (p[:, 1], 0.0, LAYOUT.band_depth)):
    counts, _ = np.histogram(coord, bins=4, range=(lo, hi))
    expected = len(coord) / 4
    assert np.sum((counts - expected) ** 2 / expected) < 16.3  # chi2(3) at p = 0.001


def test_terrain_reproducible_from_its_seed():
  seeds = T.episode_seeds(3, 3)
  for family in T.FAMILIES:
    a = T.generate_batch(family, seeds, T.TerrainParams())
    b = T.generate_batch(family, seeds, T.TerrainParams())
    c = T.generate_batch(family, T.episode_seeds(4, 3), T.TerrainParams())
    for x, y, z in zip(a, b, c):
      np.testing.assert_array_equal(x, y)
      if family in ("field", "square", "hex", "rough") and x.size:
        assert not np.array_equal(x, z)  # another seed, another terrain
  # an episode's terrain does not depend on the batch it is generated in
  one = T.generate_batch("field", seeds[1:2], T.TerrainParams())
  whole = T.generate_batch("field", seeds, T.TerrainParams())
  np.testing.assert_array_equal(one.post_xy[0], whole.post_xy[1])


@pytest.mark.parametrize("family,neighbours", [("square", 4), ("hex", 6)])
def test_lattice_spacing_and_orientation(family, neighbours):
  s, angle = 0.5, 20.0
  land = T.generate_batch(family, T.episode_seeds(0, 2),
                          T.TerrainParams(lattice_spacing=s, orientation_deg=angle))
  for posts in land.post_xy:
    p = used(posts)
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    np.testing.assert_allclose(d.min(), s, rtol=1e-5)
    # interior posts have `neighbours` neighbours at the spacing
    interior = ((np.abs(p[:, 0]) < LAYOUT.band_half_width - s)
                & (p[:, 1] > s) & (p[:, 1] < LAYOUT.band_depth - s))
    if interior.any():
      assert np.all(np.sum(np.abs(d[interior] - s) < 1e-4, axis=1) == neighbours)
    # the lattice direction: some neighbour pair lies at the orientation (mod the symmetry)
    i, j = np.argwhere(np.abs(d - s) < 1e-4)[0]
    step = np.degrees(np.arctan2(*(p[j] - p[i])[::-1]))
    period = 90.0 if family == "square" else 60.0
    assert min((step - angle) % period, (angle - step) % period) < 1e-3
    cell = s * s * (1.0 if family == "square" else math.sqrt(3) / 2)
    assert abs(len(p) - LAYOUT.band_area / cell) < 2 * (2 * LAYOUT.band_half_width
                                                        + LAYOUT.band_depth) / s


def test_rough_ground_amplitude_correlation_and_window():
  r, ell = 0.02, 0.3
  land = T.generate_batch("rough", T.episode_seeds(5, 8),
                          T.TerrainParams(roughness=r, correlation_length=ell))
  x, y = T.grid_coordinates(LAYOUT)
  inside = T.band_mask(LAYOUT)
  outside = ((y < -0.2) | (y > LAYOUT.band_depth + 0.2))[:, None] | (np.abs(x) > 2.2)
  for h in land.heights:
    np.testing.assert_allclose(np.sqrt(np.mean((h[inside] - h[inside].mean()) ** 2)), r,
                               rtol=1e-3)
    assert np.all(h[outside] == 0.0)
  # Correlation along x at a lag of ell: exp(-1) for exp(-r^2 / ell^2). Normalizing over a
  # band only 1.7 ell deep removes each field's band mean, which lowers it (0.27 here); on
  # a wide band (22 m^2, the mean's share of the variance about pi ell^2 / area = 1 %)
  # the filter's own correlation shows.
  wide = T.TerrainLayout(band_depth=4.0, band_half_width=2.8)
  land = T.generate_batch("rough", T.episode_seeds(5, 8),
                          T.TerrainParams(roughness=r, correlation_length=ell, slope_deg=0.0),
                          wide)
  lag = round(ell / wide.cell_size)
  rows = (y >= 0) & (y <= wide.band_depth)
  cols = np.abs(x) <= wide.band_half_width - ell
  a = np.concatenate([h[rows][:, cols].ravel() for h in land.heights])
  b = np.concatenate([h[rows][:, np.roll(cols, lag)].ravel() for h in land.heights])
  assert abs(np.corrcoef(a, b)[0, 1] - math.exp(-1)) < 0.05


def test_step_and_slope_heights():
  _, y = T.grid_coordinates(LAYOUT)
  step = T.generate_batch("step", T.episode_seeds(0, 1), T.TerrainParams(step_height=0.04))
  np.testing.assert_allclose(step.heights[0][:, 0], np.where(y >= 0, 0.04, 0.0), atol=1e-7)
  slope = T.generate_batch("slope", T.episode_seeds(0, 1), T.TerrainParams(slope_deg=10.0))
  expected = math.tan(math.radians(10)) * np.clip(y, 0, LAYOUT.band_depth)
  np.testing.assert_allclose(slope.heights[0][:, 7], expected, atol=1e-6)


@pytest.mark.parametrize("values,message", [
    ({"density": 60.0}, r"density \(posts/m\^2\) = 60.0 is outside the allowed range \[0, 50\]"),
    ({"density": 20.0, "min_gap": 0.2}, r"density = 20 posts/m\^2 with min_gap 0.2 m is outside"),
    ({"min_gap": -0.1}, r"min_gap \(m\) = -0.1 is outside"),
    ({"lattice_spacing": 0.1}, r"lattice_spacing \(m\) = 0.1 is outside the allowed range"),
    ({"roughness": 0.1}, r"roughness \(m\) = 0.1 is outside the allowed range \[0, 0.05\]"),
    ({"correlation_length": 0.1}, r"correlation_length = 0.1 m is outside the allowed range "
     r"\[0.15, 2\] m"),
    ({"slope_deg": 20.0}, r"slope_deg \(deg\) = 20.0 is outside the allowed range \[-15, 15\]"),
    ({"density": float("nan")}, r"density \(posts/m\^2\) = nan is outside"),
])
def test_bad_terrain_values_are_refused(values, message):
  with pytest.raises(ValueError, match=message):
    T.generate_batch("field", T.episode_seeds(0, 1), T.TerrainParams(**values))


def test_bad_layout_and_flags_are_refused():
  with pytest.raises(ValueError, match=r"n_slots = 16 must be less than max_posts = 8"):
    T.TerrainLayout(max_posts=8)
  with pytest.raises(ValueError, match=r"hfield_cells = 4 is outside the allowed range"):
    T.TerrainLayout(hfield_cells=4)
  with pytest.raises(ValueError, match=r"slope_deg = 14 is outside the allowed range "
                     r"\[-8.53, 8.53\] deg for a 1 m band"):
    T.validate(T.TerrainParams(slope_deg=14.0), T.TerrainLayout(band_depth=1.0))
  with pytest.raises(ValueError, match="terrain = 'moon' is not one of"):
    T.generate("moon", jax.random.key(0), T.TerrainParams(), LAYOUT)
  err = io.StringIO()
  with contextlib.redirect_stderr(err):
    status = cli.main(["run", "--terrain", "rough", "--roughness", "0.2", "--backend", "mujoco"])
  assert status == cli.EXIT_BAD_INPUT
  assert "--roughness (m) = 0.2 is outside the allowed range [0, 0.05]" in err.getvalue()


# --- measured justifications of TerrainLayout and TerrainExperimentConfig defaults -------

@pytest.fixture(scope="module")
def flat():
  """The flat-ground experiment whose travel-direction calibration the terrain runs use."""
  return ex.Experiment(Simulator(terrain="flat"), ExperimentConfig(terrain="flat",
                                                                      n_cycles=2))


@pytest.fixture(scope="module")
def flat_runs(flat):
  """4 flat-ground CPU MuJoCo episodes of 2 cycles at G = 0 and at G = 1, from the terrain
  experiment's start ranges, and their states at t = 0 (one step's sensors: MuJoCo takes
  them before it integrates)."""
  sim, out = flat.sim, {}
  for G in (0.0, 1.0):
    gait = reference_gait(G=G)
    ic, phase, _ = ex.sample_initial_conditions(0, 4, 1.0, 0, flat.travel_offset(gait),
                                                ranges=te.START_RANGES)
    gaits = ex.gait_batch(gait, phase)
    start = backends.run(sim, "mujoco", gaits, ic, 1, 1)
    out[G] = (sim, gaits, start, backends.run(sim, "mujoco", gaits, ic, *flat.horizon(gait)))
  return out


@pytest.mark.slow  # 16 flat-ground episodes: the measurements behind a default
def test_reach_margin_covers_interval_motion(flat_runs):
  for _, _, _, traj in flat_runs.values():
    step = np.linalg.norm(np.diff(traj.markers[..., :2], axis=1), axis=-1).max()
    assert 0.1 < step < LAYOUT.reach_margin


@pytest.mark.slow  # 16 flat-ground episodes: the measurements behind a default
def test_compliance_threshold_above_flat_tracking(flat_runs):
  sim, gaits, _, traj = flat_runs[0.0]
  commanded = jax.vmap(jax.vmap(
      lambda t, g: gait_lib.commanded_angles(t, g, sim.robot, sim.sim.phase_reference),
      in_axes=(0, None)))(jnp.asarray(traj.time), gaits)
  err = np.degrees(np.abs(traj.joint_angles - np.asarray(commanded)))[:, ex.SAMPLES_PER_CYCLE:]
  p95 = np.percentile(err, 95)
  assert 5.0 < p95 < te.TerrainExperimentConfig().compliance_threshold_deg


@pytest.mark.slow  # 16 flat-ground episodes: the measurements behind a default
def test_start_is_clear_of_the_band(flat_runs):
  for sim, _, start, _ in flat_runs.values():
    front = float(np.max(start.markers[:, 0, :, 1]))
    assert front + sim.robot.module_radius < 0.0  # the band starts at y = 0


# --- slots against brute force -----------------------------------------------------------

def capsule_post_distance(m, d, module_geoms, posts):
  """Horizontal distance from each post axis to each module capsule's axis segment, brute
  force from MuJoCo's geom frames, (n_posts,) (min over modules), m."""
  centre = d.geom_xpos[module_geoms, :2]
  axis = d.geom_xmat[module_geoms].reshape(-1, 3, 3)[:, :2, 2]  # capsule axis: local z
  half = m.geom_size[module_geoms, 1][:, None]
  a, b = centre - half * axis, centre + half * axis
  ab = b - a
  t = np.clip(np.einsum("mpk,mk->mp", posts[None] - a[:, None], ab)
              / np.maximum(np.sum(ab * ab, -1), 1e-12)[:, None], 0, 1)
  closest = a[:, None] + t[..., None] * ab[:, None]
  return np.linalg.norm(posts[None] - closest, axis=-1).min(axis=0)


def brute_force_slots(flat, seed=3, density=15.0, cycles=2):
  """One G = 1 field episode stepped in C MuJoCo one physics step at a time, its 16 slots
  refreshed by the simulator's own rule (`Simulator.mocap_pos`, nearest first) every
  sample. Returns, for k = 16 and k = 2 slots (the 2 nearest of each refresh), the posts
  touched at some step while not among the first k slots; all posts touched; the sampled
  and first markers; the post centres; the simulator. Up to a first miss, a k-slot
  episode is this one: the posts it would hold are all here. The physical values are
  `flat`'s."""
  sim = Simulator(terrain="field", physical=flat.sim.physical)
  gait = reference_gait(G=1.0)
  ic, phase = te.sample_initial_conditions(seed, 1, "field",
                                           T.TerrainParams(density=density, min_gap=0.05),
                                           flat.travel_offset(gait))
  one = jax.tree.map(lambda x: x[0], ic)
  g1 = jax.tree.map(lambda x: x[0], ex.gait_batch(gait, phase))
  n_samples, every = cycles * ex.SAMPLES_PER_CYCLE, flat.horizon(gait)[1]
  controls = np.asarray(jax.jit(sim.spool_sequence, static_argnums=1)(g1, n_samples * every),
                        np.float64)
  m, d = sim.mj_model, mujoco.MjData(sim.mj_model)
  d.qpos[:] = np.asarray(jax.jit(sim.initial_qpos)(g1, one), np.float64)
  mujoco.mj_forward(m, d)
  geoms = np.array([m.geom(f"module_{i}").id for i in range(sim.robot.n_modules)])
  posts = np.asarray(one.post_xy, np.float64)
  reach = T.contact_distance(sim.robot, sim.terrain_layout) + 0.005
  first = np.asarray(jax.jit(sim.markers_at)(jnp.asarray(d.qpos, jnp.float32)))
  choose = jax.jit(sim.mocap_pos)
  lay = sim.layout
  missed, touched, markers = {16: set(), 2: set()}, set(), []
  for k in range(n_samples * every):
    if k % every == 0:
      now = first if k == 0 else d.sensordata[lay.markers].reshape(-1, 3)
      mocap = np.asarray(choose(one, jnp.asarray(now, jnp.float32)), np.float64)
      d.mocap_pos[:] = mocap
      order = [int(np.argmin(np.linalg.norm(posts - q[:2], axis=1))) for q in mocap]
    d.ctrl[:] = controls[k]
    mujoco.mj_step(m, d)
    near = set(np.flatnonzero(capsule_post_distance(m, d, geoms, posts) < reach).tolist())
    touched |= near
    for n_slots in missed:
      missed[n_slots] |= near - set(order[:n_slots])
    if k % every == every - 1:
      markers.append(d.sensordata[lay.markers].reshape(-1, 3).copy())
  return missed, touched, np.array(markers), first, posts, sim


def test_slots_never_miss_a_post_within_reach():
  """On the `calibrated_v1` profile, whose body crosses the field fast enough that two
  slots would miss posts (on the default, slower, it touched one post in 2 cycles at seeds
  3 and 4, measured, and two slots missed none: nothing to check)."""
  flat_v1 = ex.Experiment(Simulator(terrain="flat", physical=physics.profile("calibrated_v1")),
                          ExperimentConfig(terrain="flat", n_cycles=2))
  missed, touched, markers, first, posts, sim = brute_force_slots(flat_v1)
  assert len(touched) >= 2  # the body did reach the field
  assert not missed[16]  # checked at every physics step, against every post of the field
  reach = T.contact_distance(sim.robot, sim.terrain_layout) + 0.005
  args = (jnp.asarray(markers, jnp.float32), jnp.asarray(first), jnp.asarray(posts, jnp.float32))
  flag, _ = T.slot_miss(*args, 16, reach)
  assert not bool(flag)
  # Two slots would have missed posts on this trajectory, and the sampled check says so.
  assert missed[2]
  flag, left_out = T.slot_miss(*args, 2, reach)
  assert bool(flag) or float(left_out) - reach < sim.terrain_layout.reach_margin


# --- the same terrain on every backend; height-field contact MJX vs C MuJoCo ---------------

def test_same_terrain_seed_same_terrain_on_every_backend():
  sim = Simulator(terrain="rough")
  ic, phase = te.sample_initial_conditions(9, 2, "rough", T.TerrainParams(roughness=0.03))
  one = jax.tree.map(lambda x: x[1], ic)
  mjx_heights = np.asarray(sim.terrain_model(sim.mjx_model, one).hfield_data)
  # the CPU path's models (backends.cpu.rollout) carry the same data
  cpu = np.asarray(T.hfield_data(jnp.asarray(ic.heights), sim.terrain_layout), np.float64)[1]
  np.testing.assert_array_equal(mjx_heights.astype(np.float64), cpu.astype(np.float32))
  again, _ = te.sample_initial_conditions(9, 2, "rough", T.TerrainParams(roughness=0.03))
  np.testing.assert_array_equal(again.heights, ic.heights)
  field = Simulator(terrain="field")
  ic, _ = te.sample_initial_conditions(9, 1, "field", T.TerrainParams(density=3.0))
  one = jax.tree.map(lambda x: x[0], ic)
  markers = jnp.zeros((13, 3)).at[:, 0].set(jnp.linspace(-0.6, 0.6, 13)).at[:, 1].set(0.2)
  slots = np.asarray(field.mocap_pos(one, markers))
  # every slot holds a post of this seed's field, the nearest ones first
  posts = np.asarray(one.post_xy)
  dist = np.linalg.norm(posts[None] - slots[:, None, :2], axis=-1).min(axis=1)
  assert np.all(dist == 0.0)


# Height-field contact: each module capsule's deepest penetration into the rough ground,
# MJX against C MuJoCo at the same states. Both collide the capsule with the prisms of the
# same grid, by different algorithms (C MuJoCo's prism-capsule test, MJX's convex test on
# each prism of a subgrid) and in different precision (float64, float32). Over 6 placements
# most depths agree to 1e-6 m; between 1 and 8 mm the largest difference was 0.12 mm
# (C 1.38, MJX 1.25 mm); deeper, up to 0.16 mm at 15-19 mm and 1.8-2.5 mm in a few
# placements at 17-38 mm (C 16.9 vs MJX 15.0, C 37.9 vs 40.4): so depths beyond SHALLOW
# (this contact softness rests a module 1-3 mm deep) are not compared.
HFIELD_DEPTH_TOL = 2e-4  # m; with the heights ignored (flat data) depths err by mm to cm
SHALLOW = 0.008  # m


def test_hfield_contact_mjx_matches_mujoco():
  sim = Simulator(terrain="rough")
  ic, _ = te.sample_initial_conditions(4, 1, "rough", T.TerrainParams(roughness=0.01,
                                                                       correlation_length=0.2))
  one = jax.tree.map(lambda x: x[0], ic)
  m = sim.mj_model
  m_c = copy.copy(m)
  m_c.hfield_data[:] = np.asarray(T.hfield_data(one.heights, sim.terrain_layout))
  d = mujoco.MjData(m_c)
  geoms = [m.geom(f"module_{i}").id for i in range(sim.robot.n_modules)]
  ground = m.geom("ground").id
  rng = np.random.default_rng(0)
  mx = sim.terrain_model(sim.mjx_model, one)
  collide = jax.jit(lambda m, d: mjx.collision(m, mjx.kinematics(m, d)))
  checked = 0
  for trial in range(6):
    # the straight body lowered onto the rough band along it (every module on the band)
    mujoco.mj_resetData(m_c, d)
    yaw = rng.uniform(-0.3, 0.3) + np.pi * rng.integers(2)
    d.qpos[:3] = [rng.uniform(-1, 1), rng.uniform(0.15, 0.35), 0.036]
    d.qpos[3:7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
    mujoco.mj_forward(m_c, d)
    c_depth = np.full(len(geoms), np.inf)
    for c in d.contact[:d.ncon]:
      if ground in c.geom:
        i = geoms.index(int(c.geom[0] if c.geom[1] == ground else c.geom[1]))
        c_depth[i] = min(c_depth[i], c.dist)
    dx = collide(mx, mjx.make_data(mx).replace(qpos=jnp.asarray(d.qpos, jnp.float32)))
    dist, g = np.asarray(dx._impl.contact.dist), np.asarray(dx._impl.contact.geom)
    j_depth = np.full(len(geoms), np.inf)
    for dd, (g1, g2) in zip(dist, g):
      if ground in (g1, g2) and dd < 0:
        i = geoms.index(int(g1 if g2 == ground else g2))
        j_depth[i] = min(j_depth[i], dd)
    touching = np.isfinite(c_depth) & (c_depth < -1e-3) & (c_depth > -SHALLOW)
    checked += int(touching.sum())
    np.testing.assert_allclose(j_depth[touching], c_depth[touching], atol=HFIELD_DEPTH_TOL)
  assert checked >= 4


@pytest.mark.slow
def test_run_command_prints_terrain_metrics():
  out = io.StringIO()
  with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
    status = cli.main(["run", "--terrain", "field", "--density", "2", "--G", "1", "--n-ic",
                       "1", "--cycles", "2", "--backend", "mujoco", "--json"])
  assert status == 0
  result = json.loads(out.getvalue())
  assert result["terrain"] == "field" and result["terrain_params"]["density"] == 2.0
  for key in ("success_probability", "success_probability_ci", "mean_progress_m_per_cycle",
              "n_jammed", "heading_deviation_deg", "cable_work_j", "compliance_share_per_joint",
              "n_slot_miss"):
    assert key in result
  assert len(result["compliance_share_per_joint"]) == 11
  assert result["cable_work_j"] > 0


# --- terrain sweep files ----------------------------------------------------------------

@pytest.mark.parametrize("name", ["field", "field_ci", "rough", "rough_ci"])
def test_sweep_files_load(name):
  from mjx_sidewind.sweep_file import load_sweep

  sweep = load_sweep(f"sweeps/terrain/{name}.toml")
  assert sweep.dim_names[0] == "G" and len(sweep.cells()) == np.prod(sweep.shape)
  assert sweep.ranges.distance == T.START_DISTANCE
  if not name.endswith("_ci"):
    assert sweep.n_ic >= 32 and sweep.n_cycles == 10


HEAD = 'n_cycles = 3\n[initial_conditions]\nn = 2\n'


def test_store_reads_the_record_each_scene_measures():
  """`store.metrics_type` (which must load no simulator) names the record the sweep's
  experiment writes, on every scene and terrain family."""
  from mjx_sidewind import store
  from mjx_sidewind.sweep_file import TERRAINS, parse_sweep
  from mjx_sidewind.sweep_inputs import plan_sweep

  for terrain in TERRAINS:
    sweep = parse_sweep(f'terrain = "{terrain}"\n' + HEAD, f"{terrain}.toml")
    assert store.metrics_type(sweep) is plan_sweep(sweep).experiment.metrics_type, terrain


@pytest.mark.parametrize("text,message", [
    ('terrain = "field"\n' + HEAD + '[grid]\nG = [0.0]\nspacing = [0.5]',
     r"grid.spacing: 'spacing' applies to terrain 'posts' only"),
    ('terrain = "field"\n' + HEAD + '[grid]\nG = [0.0, 4.0]',
     r"bad.toml: grid.G\[1\] = 4 is outside"),
    ('terrain = "field"\n' + HEAD + '[fixed]\nmin_gap = 0.2\n[grid]\ndensity = [1.0, 20.0]',
     r"bad.toml: density = 20 posts/m\^2 with min_gap 0.2 m is outside"),
    ('terrain = "lava"\n' + HEAD, r"terrain = 'lava' is not one of"),
    ('terrain = "rough"\n' + HEAD + '[fixed]\nroughness = 0.01\n[grid]\nroughness = [0.02]',
     r"fixed.roughness: 'roughness' is also in \[grid\]"),
])
def test_bad_sweep_files_are_refused(tmp_path, text, message):
  from mjx_sidewind.sweep_file import load_sweep

  path = tmp_path / "bad.toml"
  path.write_text(text)
  with pytest.raises(ValueError, match=message):
    load_sweep(path)


@pytest.mark.slow
def test_ci_sweep_runs_resumes_plots_and_replays(tmp_path):
  """A terrain band through the sweep pipeline on CPU MuJoCo: the dataset carries what
  every sweep's does; a rerun reads it back from the batch files; a stored episode replays
  bit for bit (`show`)."""
  from mjx_sidewind import plots, show, sweep

  options = sweep.SweepOptions(backend="mujoco", quiet=True)
  ds = sweep.run_sweep("sweeps/terrain/rough_ci.toml", tmp_path, options)
  assert ds["success"].dims == ("G", "roughness", "ic")
  assert ds.attrs["mujoco_version"] != "not installed" and "git_revision" in ds.attrs
  assert ds["progress_m_per_cycle"].attrs["units"] == "m"
  assert ds["cell_mean_progress_m_per_cycle"].attrs["units"] == "m/cycle"
  assert (ds["roughness"].attrs["units"], ds["G"].attrs["long_name"]) == ("m", "compliance G")
  assert ds["cell_compliance_share_per_joint"].dims == ("G", "roughness", "joint")
  names = {p.name for p in plots.plot_sweep(ds, tmp_path / "figures")}
  assert {"success_heatmap.png", "terrains.png"} <= names
  again = sweep.run_sweep("sweeps/terrain/rough_ci.toml", tmp_path, options)  # from batches
  np.testing.assert_array_equal(again["path_xy"].values, ds["path_xy"].values)
  episode = show.from_sweep(tmp_path, "G=1,roughness=0.03", 1)
  _, replayed = show.simulate(episode)
  assert show.metrics_equal(episode.stored, replayed)
  # The episode's MJCF holds its ground where the episode had it (MuJoCo rescales a height
  # field's data to [0, 1] when it compiles: `show._set_heights`).
  m = mujoco.MjModel.from_xml_string(show.model_xml(episode))
  ground = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ground")
  surface = m.geom_pos[ground, 2] + m.hfield_data * m.hfield_size[0, 2]
  np.testing.assert_allclose(surface, np.asarray(episode.ic.heights[0]).reshape(-1),
                             atol=1e-6)
