"""`mjx-sidewind show`: one episode as a video from MuJoCo's renderer, its trajectory and model.

The episode is either one of `run`'s (the same flags; `--episode E` of its `--n-ic`
initial conditions) or episode (cell, IC) of a finished sweep (`--sweep DIR --cell C
--ic K`), whose inputs `SweepRun` rebuilds from the manifest (they depend only on seed,
cell and IC). It runs on CPU MuJoCo, whose episodes do not depend on the batch they run
in, so a replay of a CPU MuJoCo sweep's episode reproduces its stored metrics exactly
(a sweep run on MJX or Warp is re-run on CPU MuJoCo: float64 against float32, the
metrics need not agree; `mjx-sidewind crosscheck` compares them statistically).

Outputs (any of them):
  --out FILE.gif   frames of MuJoCo's renderer (headless OpenGL: `gl_platform`), the
                   camera fixed over the row looking down (`--camera row`, the default at
                   a post row) or following the body (`follow`), posts, the row line
                   (y = 0, red), the centre of geometry's path so far (orange) and a
                   ground grid (0.25 m) drawn; one frame per `--every` samples (20
                   samples per gait cycle)
  --save FILE.nc   the full trajectory at the sample rate (qpos, markers, joint angles,
                   cable lengths and tensions, cable work) and the metrics, netCDF
                   (`xarray.open_dataset`)
  --mjcf FILE.xml  the episode's model (its physical values, posts in place, the initial
                   state as keyframe "initial") for `python -m mujoco.viewer --mjcf FILE`
"""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import xarray as xr

from mjx_sidewind import backends
from mjx_sidewind import experiments as ex
from mjx_sidewind import model as model_lib
from mjx_sidewind.files import atomic_write
from mjx_sidewind import physics
from mjx_sidewind import terrain as terrain_lib
from mjx_sidewind.physics import PhysicalParams
from mjx_sidewind.backends import cpu
from mjx_sidewind.rollout import Simulator, real_dtype
from mjx_sidewind.schema import CYCLE_DIM
from mjx_sidewind.validate import check_choice, check_int_range
from mjx_sidewind.types import EpisodeMetrics, InitialCondition, TerrainMetrics, Trajectory

__all__ = ["GL_PLATFORMS", "GL_INSTALL", "PATH_RGBA", "ROW_RGBA", "GRID_RGBA", "GRID_STEP",
           "GRID_HALF_SIZE", "CAMERAS", "MAX_PIXELS", "Episode", "from_batch", "from_sweep",
           "simulate", "episode_model", "post_positions", "frame_posts", "cable_lengths",
           "trajectory_dataset", "model_xml", "gl_platform", "grid_lines", "row_view",
           "render_frames", "write_gif", "metrics_equal", "json_float"]

GL_PLATFORMS = ("egl", "osmesa")  # headless, tried in this order where MUJOCO_GL is unset
GL_INSTALL = ("no OpenGL platform for MuJoCo's renderer: install EGL (Debian/Ubuntu: "
              "apt-get install libegl1 libgl1-mesa-dri) or OSMesa (apt-get install "
              "libosmesa6), or set MUJOCO_GL to one that works here")
_PROBE = ("import mujoco, mujoco.{0} as p; c = p.GLContext(8, 8); c.make_current(); "
          "mujoco.MjrContext(mujoco.MjModel.from_xml_string('<mujoco/>'), 100); c.free()")
# Overlay colours (also the GIF's palette entries, `write_gif`): the row line y = 0, the centre
# of geometry's path so far, the ground grid.
PATH_RGBA = (1.0, 0.55, 0.0, 1.0)
ROW_RGBA = (0.85, 0.1, 0.1, 1.0)
GRID_RGBA = (0.35, 0.35, 0.32, 1.0)
GRID_STEP = 0.25  # m between ground grid lines
GRID_HALF_SIZE = 3.0  # m: the grid spans the path's box grown by this much
CAMERAS = ("auto", "follow", "row")  # auto: row where the scene has a post row, else follow
MAX_PIXELS = 4096


class Episode:
  """One episode's inputs (batch of one) and where they came from.

  Attributes: sim, exp; gait, ic (JAX arrays, leading axis of 1); physical (float64 host
  arrays, leading axis of 1); horizon (n_samples, sample_every); source (JSON-ready
  description); stored (the sweep's metrics of this episode, or None); sweep_backend.
  """

  def __init__(self, sim: Simulator, exp: ex.Experiment, gait, ic: InitialCondition,
               physical: PhysicalParams, *, horizon: tuple[int, int], source: dict,
               stored: EpisodeMetrics | None = None, sweep_backend: str | None = None):
    self.sim, self.exp, self.gait, self.ic, self.physical = sim, exp, gait, ic, physical
    self.horizon, self.source, self.stored, self.sweep_backend = (horizon, source, stored,
                                                                  sweep_backend)


def from_batch(batch: ex.EpisodeBatch, episode: int, source: dict) -> Episode:
  """Episode `episode` of a batch (`experiments.episode_batch`, as `mjx-sidewind run` runs
  it); `source`: how the batch was asked for (the flags), recorded with the episode."""
  check_int_range("--episode", episode, 0, int(np.shape(batch.ic.heading)[0]) - 1)
  pick = lambda a: jnp.asarray(a)[episode:episode + 1]  # noqa: E731
  sim = batch.simulator
  return Episode(sim, batch.experiment, jax.tree.map(pick, batch.gaits()),
                 jax.tree.map(pick, batch.ic), sim.episode_physical(None, 1),
                 horizon=batch.horizon, source=dict(source, episode=episode))


def from_sweep(out_dir, cell: str, ic: int) -> Episode:
  """Episode (cell, ic) of the finished sweep in `out_dir`; `cell` is a cell index or
  `NAME=VALUE,...` naming every swept parameter (as `crosscheck --cell`)."""
  from mjx_sidewind import sweep  # noqa: PLC0415

  run, ds = sweep.open_sweep(out_dir)
  values = sweep.swept_values(run)
  if cell.strip().isdigit():
    c = int(cell)
    check_int_range("--cell", c, 0, len(values) - 1)
  else:
    c = sweep.find_cell(cell, values)
  check_int_range("--ic", ic, 0, run.sweep.n_ic - 1)
  e = np.array([c * run.sweep.n_ic + ic])
  gait, ic_e, physical = run.inputs.take(e)  # as SweepRun.metrics does
  source = {"kind": "sweep", "dir": str(run.dir), "sweep_source": run.sweep.source,
            "cell": c, "cell_values": values[c], "ic": ic, "episode": int(e[0]),
            "sweep_backend": run.backend}
  return Episode(run.sim, run.exp, jax.tree.map(jnp.asarray, gait),
                 jax.tree.map(jnp.asarray, ic_e), physical, horizon=run.horizon, source=source,
                 stored=sweep.saved_metrics(run, ds, e), sweep_backend=run.backend)


def simulate(ep: Episode) -> tuple[Trajectory, EpisodeMetrics | TerrainMetrics]:
  """The episode on CPU MuJoCo: its trajectory (numpy, no batch axis, qpos recorded) and
  metrics (numpy scalars, its experiment's record), computed as a sweep's CPU MuJoCo batch
  computes them."""
  traj = backends.run(ep.sim, backends.HOST, ep.gait, ep.ic, *ep.horizon, physical=ep.physical)
  m = ep.exp.trajectory_metrics(traj, ep.gait, ep.ic, ep.physical)
  return (Trajectory(*(np.asarray(x)[0] for x in traj)),
          ep.exp.metrics_type(*(np.asarray(x)[0] for x in m)))


def episode_model(ep: Episode) -> mujoco.MjModel:
  """The MjModel this episode ran with (its physical values; its heights on uneven
  ground)."""
  return cpu.episode_models(ep.sim, ep.ic, ep.physical)[0]


def post_positions(ep: Episode, markers: np.ndarray | None = None) -> np.ndarray:
  """The episode's post centres, m (mocap_pos): (n_posts, 3); on a post terrain its slots'
  (`terrain`, "Slots"): for the body at each of `markers` (S, n_markers, 3), (S, n_slots, 3),
  or at its start where `markers` is None."""
  sim, one = ep.sim, jax.tree.map(lambda a: a[0], ep.ic)
  if not sim.uses_slots:
    return np.asarray(sim.mocap_pos(one), dtype=np.float64)
  if markers is None:
    qpos = sim.initial_qpos(jax.tree.map(lambda a: a[0], ep.gait), one,
                            PhysicalParams(*(float(x[0]) for x in ep.physical)))
    return np.asarray(sim.start_mocap_pos(one, qpos), dtype=np.float64)
  slots = jax.vmap(lambda m: sim.mocap_pos(one, m))(jnp.asarray(markers, real_dtype()))
  return np.asarray(slots, dtype=np.float64)


def frame_posts(ep: Episode, traj: Trajectory) -> np.ndarray:
  """Post centres at each sample (S, n_posts, 3), m: a post terrain's slots as the episode
  had them during that sample's interval (placed from the previous sample's markers, the
  first from the start), else the fixed posts at every sample."""
  start = post_positions(ep)
  if not ep.sim.uses_slots:
    return np.broadcast_to(start, (len(traj.time), *start.shape))
  return np.concatenate([start[None], post_positions(ep, traj.markers[:-1])])


def cable_lengths(m: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
  """Cable span lengths (S, n_cables) of each qpos (S, nq), m, in actuator order: each
  tendon's length less its spool branch (`model.SPOOL_LINE_M` less the line let out)."""
  d = mujoco.MjData(m)
  spools = m.jnt_qposadr[m.actuator_trnid[:, 0]]
  out = np.zeros((len(qpos), m.ntendon))
  for s, q in enumerate(qpos):
    d.qpos[:] = q
    mujoco.mj_fwdPosition(m, d)
    out[s] = d.ten_length - (model_lib.SPOOL_LINE_M - q[spools])
  return out


def trajectory_dataset(ep: Episode, traj: Trajectory, metrics: EpisodeMetrics
                       ) -> xr.Dataset:
  """The episode's full trajectory at the sample rate, labeled (netCDF-ready)."""
  m = episode_model(ep)
  cables = [model_lib.cable_name(k, side) for k in range(1, ep.sim.robot.n_modules)
            for side in model_lib.SIDES]
  nj = ep.sim.robot.n_joints
  scalars = {k: float(v) for k, v in metrics._asdict().items() if np.ndim(v) == 0}
  data = {
      "qpos": (("sample", "qpos_index"), traj.qpos,
               {"long_name": "MuJoCo qpos after the sample's last step (time + dt)",
                "units": "m, quaternion, rad"}),
      "markers": (("sample", "marker", "xyz"), traj.markers, {"units": "m"}),
      "joint_angles": (("sample", "joint"), traj.joint_angles, {"units": "rad"}),
      "cable_length": (("sample", "cable"), cable_lengths(m, traj.qpos),
                       {"long_name": "cable span length at qpos", "units": "m"}),
      "tension": (("sample", "cable"), traj.tensions.reshape(-1, 2 * nj),
                  {"long_name": "cable (line) tension", "units": "N"}),
      "cable_work_abs": (("sample",), traj.cable_work_abs, {"units": "J"}),
      "cable_work_signed": (("sample",), traj.cable_work_signed, {"units": "J"}),
      "post_xyz": ((("sample",) if ep.sim.uses_slots else ()) + ("post", "xyz"),
                   frame_posts(ep, traj) if ep.sim.uses_slots else post_positions(ep),
                   {"long_name": "post centres (a post terrain's slots at each sample)",
                    "units": "m"}),
  }
  per_cycle = [row for row in ep.exp.metric_rows if row.dims == (CYCLE_DIM,)]
  for row in per_cycle:
    data[row.name] = ((CYCLE_DIM,), getattr(metrics, row.name),
                      {"long_name": row.long_name, "units": row.units})
  coords = {"time": (("sample",), traj.time, {"units": "s"}), "cable": cables,
            CYCLE_DIM: np.arange(2, ep.exp.cfg.n_cycles + 1)}
  attrs = {"source": json.dumps(ep.source), "metrics": json.dumps(scalars),
           "physical_params": json.dumps(physics.as_dict(PhysicalParams(
               *(float(x[0]) for x in ep.physical)))),
           "dt_s": ep.sim.sim.dt, "sample_every": ep.horizon[1], "backend": backends.HOST,
           "unstable": int(traj.unstable[-1])}
  return xr.Dataset(data, coords=coords, attrs=attrs)


def _set_heights(spec: mujoco.MjSpec, data: np.ndarray) -> None:
  """The spec's height field "ground" with normalized heights `data` (`terrain.hfield_data`:
  0 and 1 the lowest and highest allowed). MuJoCo rescales a height field's data to [0, 1]
  when it compiles one, so the field's elevation and its geom's height take the data's
  range instead: the compiled surface stands where the episode's did."""
  low, high = float(np.min(data)), float(np.max(data))
  field, geom = spec.hfields[0], spec.geom("ground")
  elevation = float(field.size[2])
  field.userdata = np.asarray(data, np.float64).tolist()
  geom.pos = [geom.pos[0], geom.pos[1], geom.pos[2] + elevation * low]
  if high > low:  # all of one height: MuJoCo compiles it to 0, the elevation is moot
    field.size = [field.size[0], field.size[1], elevation * (high - low), field.size[3]]


def model_xml(ep: Episode) -> str:
  """MJCF of the episode's model: its physical values, posts in place, keyframe "initial"."""
  sim = ep.sim
  host = PhysicalParams(*(float(x[0]) for x in ep.physical))
  spec = model_lib.build_spec(sim.robot, sim.sim, sim.n_posts, host,
                             sim.terrain_layout if sim.uses_hfield else None)
  posts = post_positions(ep)
  for p in range(sim.n_posts):
    spec.body(model_lib.post_name(p)).pos = posts[p].tolist()
  if sim.uses_hfield:  # the episode's heights, as its model had them
    _set_heights(spec, episode_model(ep).hfield_data)
  one = lambda a: a[0]  # noqa: E731
  gait, ic = jax.tree.map(one, ep.gait), jax.tree.map(one, ep.ic)
  qpos = np.asarray(jax.jit(sim.initial_qpos)(gait, ic, host), dtype=np.float64)
  ctrl = np.asarray(sim.cable_targets(0.0, gait, host, sim.template(gait)), dtype=np.float64)
  spec.add_key(name="initial", qpos=qpos.tolist(), ctrl=ctrl.tolist(),
               mpos=posts.reshape(-1).tolist())
  spec.compile()
  return spec.to_xml()


# --- rendering ------------------------------------------------------------------
def gl_platform() -> str:
  """The OpenGL platform for MuJoCo's renderer: MUJOCO_GL where set, else the first of
  GL_PLATFORMS that opens a context. Each is tried in a child process: PyOpenGL binds one
  platform per process, and a failed context leaves MuJoCo unable to make another one in
  that process. Raises RuntimeError(GL_INSTALL) where none works."""
  chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
  for platform in (chosen,) if chosen else GL_PLATFORMS:
    env = dict(os.environ, MUJOCO_GL=platform)
    if platform != "glfw":
      env["PYOPENGL_PLATFORM"] = platform
    try:
      probe = subprocess.run([sys.executable, "-c", _PROBE.format(platform)], env=env,
                             capture_output=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
      continue
    if probe.returncode == 0:
      return platform
  raise RuntimeError(GL_INSTALL + (f" (MUJOCO_GL={chosen} does not open a context)"
                                   if chosen else ""))


def _gl_context(platform: str, width: int, height: int):
  """An OpenGL context of `platform` made current in this process."""
  if platform not in ("egl", "osmesa", "glfw"):
    raise RuntimeError(f"MUJOCO_GL={platform!r}: expected egl, osmesa or glfw")
  if platform != "glfw":
    os.environ.setdefault("PYOPENGL_PLATFORM", platform)
  try:
    module = __import__(f"mujoco.{platform}", fromlist=["GLContext"])
    context = module.GLContext(width, height)
    context.make_current()
  except Exception as err:  # missing library, no display, another platform bound already
    raise RuntimeError(f"{GL_INSTALL} (MUJOCO_GL={platform}: {err})") from err
  return context


def _add_connector(scene: mujoco.MjvScene, a, b, width: float, rgba) -> None:
  """A capsule of radius `width` (m) from a to b, lit as its colour (emission), so that it
  keeps its colour in every frame."""
  if scene.ngeom >= scene.maxgeom:
    return
  g = scene.geoms[scene.ngeom]
  mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                      np.zeros(9), np.asarray(rgba, np.float32))
  mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, width, np.asarray(a, float),
                       np.asarray(b, float))
  g.emission, g.specular = 0.7, 0.0
  scene.ngeom += 1


def grid_lines(path_xy: np.ndarray) -> list[tuple[tuple[float, float], tuple[float, float]]]:
  """Ground grid segments ((x0, y0), (x1, y1)), m: lines every GRID_STEP over the path's
  box grown by GRID_HALF_SIZE, on multiples of GRID_STEP (fixed in the world, so the
  body's motion over them shows)."""
  lo = np.floor((path_xy.min(axis=0) - GRID_HALF_SIZE) / GRID_STEP) * GRID_STEP
  hi = np.ceil((path_xy.max(axis=0) + GRID_HALF_SIZE) / GRID_STEP) * GRID_STEP
  xs = np.arange(lo[0], hi[0] + GRID_STEP / 2, GRID_STEP)
  ys = np.arange(lo[1], hi[1] + GRID_STEP / 2, GRID_STEP)
  return ([((x, lo[1]), (x, hi[1])) for x in xs] + [((lo[0], y), (hi[0], y)) for y in ys])


def row_view(path_xy: np.ndarray, aspect: float, fovy_deg: float) -> tuple[np.ndarray, float]:
  """A fixed camera over the row, looking straight down: (lookat (3,), distance m) that
  frame the whole path, the row line beside it and the body around it (0.6 m margin) at
  width/height `aspect` and vertical field of view `fovy_deg`."""
  points = np.vstack([path_xy, [[path_xy[:, 0].mean(), 0.0]]])
  lo, hi = points.min(axis=0) - 0.6, points.max(axis=0) + 0.6
  half = max((hi[0] - lo[0]) / aspect, hi[1] - lo[1]) / 2
  return np.array([*(lo + hi) / 2, 0.0]), half / math.tan(math.radians(fovy_deg) / 2)


def render_frames(m: mujoco.MjModel, qpos: np.ndarray, post_xyz: np.ndarray,
                  markers: np.ndarray, time: np.ndarray, *, platform: str,
                  size: tuple[int, int] = (240, 320), every: int = 1,
                  distance: float = 2.5, elevation_deg: float = -55.0,
                  camera: str = "follow") -> np.ndarray:
  """Frames (F, H, W, 3) uint8 of qpos[::every] through MuJoCo's renderer (mjr_render on
  an offscreen buffer); posts at post_xyz (n_posts, 3), or at each sample's (S, n_posts, 3)
  (a post terrain's slots, `frame_posts`), the row line y = 0 (red, where there are
  posts), the centre of geometry's path so far (orange) and a ground grid (GRID_STEP)
  drawn. `camera`: "follow" keeps the centre of geometry in view at `distance`
  m and `elevation_deg`; "row" is fixed over the row, looking down (`row_view`)."""
  check_choice("--camera", camera, CAMERAS[1:])
  height, width = size
  m = copy.copy(m)
  m.vis.global_.offwidth, m.vis.global_.offheight = max(width, 8), max(height, 8)
  d = mujoco.MjData(m)
  post_xyz = np.asarray(post_xyz, np.float64)
  per_sample = post_xyz.ndim == 3
  if m.nmocap and not per_sample:
    d.mocap_pos[:] = post_xyz
  path = np.asarray(markers)[:, :, :2].mean(axis=1)
  lift = 0.005  # m above the ground: drawn lines stay visible
  picks = np.arange(0, len(qpos), every)
  grid = grid_lines(path)
  context = _gl_context(platform, width, height)
  try:
    # Room for the model's own geoms (bodies, sites, each cable's segments) and the overlays.
    own = 4 * (m.ngeom + m.nsite + m.ntendon) + 100
    scene = mujoco.MjvScene(m, maxgeom=own + len(qpos) + len(grid))
    mr = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
    mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, mr)
    cam, option = mujoco.MjvCamera(), mujoco.MjvOption()
    cam.distance, cam.elevation, cam.azimuth = distance, elevation_deg, 90.0
    if camera == "row":
      lookat, cam.distance = row_view(path, width / height, float(m.vis.global_.fovy))
      cam.lookat[:], cam.elevation = lookat, -90.0
    rect = mujoco.MjrRect(0, 0, width, height)
    frames = np.zeros((len(picks), height, width, 3), np.uint8)
    near = np.abs(post_xyz[..., 0])
    near = near[near < terrain_lib.FAR_POST / 2]  # a slot left empty stands far away
    span = 3.0 + float(near.max()) if near.size else 0.0
    # Widths grow with the view, so that every overlay is some pixels wide.
    thick = 0.004 * max(1.0, cam.distance / 2.5) * max(1.0, 320 / width)
    for f, s in enumerate(picks):
      d.qpos[:] = qpos[s]
      if m.nmocap and per_sample:
        d.mocap_pos[:] = post_xyz[s]
      mujoco.mj_forward(m, d)
      if camera == "follow":
        cam.lookat[:] = [*path[s], 0.0]
      mujoco.mjv_updateScene(m, d, option, None, cam, mujoco.mjtCatBit.mjCAT_ALL, scene)
      for a, b in grid:
        _add_connector(scene, (*a, 0.5 * lift), (*b, 0.5 * lift), 0.5 * thick, GRID_RGBA)
      if span:
        _add_connector(scene, (-span, 0, lift), (span, 0, lift), 2.5 * thick, ROW_RGBA)
      for a, b in zip(path[:s], path[1:s + 1]):
        _add_connector(scene, (*a, 1.5 * lift), (*b, 1.5 * lift), 2.0 * thick, PATH_RGBA)
      mujoco.mjr_render(rect, scene, mr)
      mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT, rect,
                         f"t = {time[s]:.2f} s", None, mr)
      mujoco.mjr_readPixels(frames[f], None, rect, mr)
    mr.free()
  finally:
    context.free()
  return frames[:, ::-1]  # OpenGL's rows run bottom to top


def write_gif(frames: np.ndarray, path, fps: float) -> None:
  """Frames (F, H, W, 3) uint8 as an animated GIF (Pillow), every frame kept, on one
  256-colour palette: the overlay colours (ROW_RGBA, PATH_RGBA, GRID_RGBA) and the median
  cut of the first, middle and last frames, so that thin overlay lines keep their colour."""
  from PIL import Image  # noqa: PLC0415 (matplotlib's dependency)

  overlay = [round(255 * c) for rgba in (ROW_RGBA, PATH_RGBA, GRID_RGBA) for c in rgba[:3]]
  own = 256 - len(overlay) // 3
  sample = np.concatenate([frames[0], frames[len(frames) // 2], frames[-1]])
  median = Image.fromarray(sample).quantize(colors=own, method=Image.Quantize.MEDIANCUT)
  palette = Image.new("P", (1, 1))
  palette.putpalette(median.getpalette()[:3 * own] + overlay)
  images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE)
            for f in frames]
  atomic_write(path, lambda f: images[0].save(f, format="GIF", save_all=True,
                                              append_images=images[1:], duration=1000 / fps,
                                              loop=0, optimize=False, disposal=1))


def metrics_equal(stored: EpisodeMetrics, replayed: EpisodeMetrics) -> bool:
  """Whether a sweep's stored metrics of one episode (leading axis of 1) equal a replay's,
  bit for bit (NaN equal to NaN)."""
  def same(a, b):
    a, b = np.asarray(a)[0], np.asarray(b)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a.astype(float))
                                                          & np.isnan(b.astype(float)))))
  return all(same(a, b) for a, b in zip(stored, replayed))


def json_float(x) -> float | bool | None:
  """A metric as JSON: the float or bool, None where not finite."""
  x = np.asarray(x).item()
  return x if isinstance(x, bool) or math.isfinite(x) else None
