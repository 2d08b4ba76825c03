"""`mjx-sidewind show`: a replayed sweep episode reproduces the sweep's stored metrics (CPU
MuJoCo), the saved trajectory and model files open and agree with the episode, episodes of
`run`'s flags match `run`, and the video has one frame per `--every` samples."""

import contextlib
import io
import json

import mujoco
import numpy as np
import pytest
import xarray as xr

from conftest import PLAIN_RUN
from mjx_sidewind import cli, show
from mjx_sidewind import model as model_lib
from mjx_sidewind.types import EpisodeMetrics

N_SAMPLES = 2 * 20  # 2 cycles x 20 samples per cycle


def _main(args):
  out = io.StringIO()
  with contextlib.redirect_stdout(out):
    code = cli.main([str(a) for a in args])
  return code, out.getvalue()


@pytest.fixture(scope="module")
def replay(tiny_posts_sweep, tmp_path_factory):
  """`show --sweep DIR --cell G=1 --ic 1 --save --mjcf --json`, in process."""
  out_dir, _ = tiny_posts_sweep
  files = tmp_path_factory.mktemp("replay")
  code, text = _main(["show", "--sweep", out_dir, "--cell", "G=1", "--ic", "1", "--save",
                      files / "ep.nc", "--mjcf", files / "ep.xml", "--json"])
  assert code == 0
  return json.loads(text), files


def test_replay_reproduces_stored_metrics(tiny_posts_sweep, replay):
  _, ds = tiny_posts_sweep
  result, files = replay
  assert result["matches_sweep"] is True
  assert result["source"]["cell"] == 1 and result["source"]["ic"] == 1
  stored = ds.sel(G=1.0).isel(ic=1)
  saved = xr.load_dataset(files / "ep.nc")
  metrics = json.loads(saved.attrs["metrics"])
  for name in ("speed_m_per_cycle", "cost_of_transport", "wavelength_m",
               "cycles_to_traverse", "reorientation_deg"):
    np.testing.assert_array_equal(metrics[name], float(stored[name]))  # NaN equals NaN
    assert result["metrics"][name] == (metrics[name] if np.isfinite(metrics[name]) else None)
  for name in ("success", "crossed", "jammed", "unstable"):
    assert metrics[name] == bool(stored[name])
  np.testing.assert_array_equal(saved["per_cycle_displacement_m"],
                                stored["per_cycle_displacement_m"])


def test_metrics_equal_is_bit_for_bit(tiny_posts_sweep):
  """NaN equals NaN, one ulp of one metric does not (the replay check can fail)."""
  _, ds = tiny_posts_sweep
  stored = EpisodeMetrics(*(ds[k].sel(G=1.0).values[:1] for k in EpisodeMetrics._fields))
  replay = EpisodeMetrics(*(np.asarray(x)[0] for x in stored))
  assert show.metrics_equal(stored, replay)
  wavelength = np.nextafter(replay.wavelength_m, np.inf, dtype=replay.wavelength_m.dtype)
  assert not show.metrics_equal(stored, replay._replace(wavelength_m=wavelength))
  assert not show.metrics_equal(stored, replay._replace(success=~replay.success))


def test_saved_trajectory_and_model(tiny_posts_sweep, replay):
  _, files = replay
  ds = xr.load_dataset(files / "ep.nc")
  m = mujoco.MjModel.from_xml_path(str(files / "ep.xml"))
  assert ds.sizes["sample"] == N_SAMPLES and ds["qpos"].shape == (N_SAMPLES, m.nq)
  assert ds.sizes["cable"] == m.ntendon == m.nu and ds["tension"].shape == (N_SAMPLES, m.nu)
  assert np.all(ds["tension"] >= -1e-6) and float(ds["tension"].max()) > 0  # pulls only
  np.testing.assert_allclose(np.diff(ds["time"]), ds.attrs["sample_every"] * ds.attrs["dt_s"])
  # The model file places the posts and starts at the episode's initial state.
  # MJCF writes 6 significant digits.
  np.testing.assert_allclose(m.body_pos[m.body_mocapid >= 0], ds["post_xyz"], atol=1e-5)
  d = mujoco.MjData(m)
  mujoco.mj_resetDataKeyframe(m, d, m.key("initial").id)
  mujoco.mj_kinematics(m, d)
  sites = [m.site(f"marker_{k}").id for k in range(ds.sizes["marker"])]
  first = d.site_xpos[sites]
  # qpos is taken one step after the markers' sensors: the body moves < 1 mm in 2 ms.
  for s in (0, N_SAMPLES // 2, N_SAMPLES - 1):
    d.qpos[:] = ds["qpos"][s]
    mujoco.mj_fwdPosition(m, d)
    np.testing.assert_allclose(d.site_xpos[sites], ds["markers"][s], atol=1e-3)
    spools = d.qpos[m.jnt_qposadr[m.actuator_trnid[:, 0]]]  # the span: the tendon less its spool
    np.testing.assert_allclose(d.ten_length - (model_lib.SPOOL_LINE_M - spools),
                               ds["cable_length"][s], atol=1e-6)  # 6 digits
  # Keyframe "initial": the centre of geometry where the sweep's IC put it, (0, -distance).
  distance = float(tiny_posts_sweep[1]["ic_distance"].sel(G=1.0).isel(ic=1))
  np.testing.assert_allclose(first[:, :2].mean(0), [0.0, -distance], atol=1e-5)


def test_run_flags_episode_matches_run(cli_json):
  """`show` with `run`'s flags runs `run`'s episode (conftest.PLAIN_RUN: flat, 2 cycles)."""
  ran = cli_json(PLAIN_RUN)
  code, text = _main(["show", *PLAIN_RUN[1:]])
  assert code == 0
  shown = json.loads(text)["metrics"]
  assert shown["speed_m_per_cycle"] == ran["speed_m_per_cycle"]
  assert shown["cost_of_transport"] == ran["cost_of_transport"]


@pytest.mark.parametrize("args, message", [
    (["--out", "x.mp4"], "--out x.mp4: the name must end in .gif"),
    (["--save", "x.nc", "--backend", "mjx"], "--backend mjx: show runs episodes on CPU MuJoCo"),
    (["--save", "x.nc", "--every", "0"], "--every"),
    (["--save", "x.nc", "--size", "10x10"], "--size width"),
    (["--save", "x.nc", "--cell", "0"], "--cell and --ic need --sweep"),
    ([], "name at least one"),
])
def test_bad_input_names_the_flag(args, message, capsys, tmp_path, monkeypatch):
  monkeypatch.chdir(tmp_path)
  assert cli.main(["show", *args]) == 2
  assert message in capsys.readouterr().err


def test_sweep_cell_and_ic_ranges(tiny_posts_sweep, capsys):
  out_dir, _ = tiny_posts_sweep
  assert cli.main(["show", "--sweep", str(out_dir), "--cell", "2", "--json"]) == 2
  assert "--cell" in capsys.readouterr().err
  assert cli.main(["show", "--sweep", str(out_dir), "--ic", "2", "--json"]) == 2
  assert "--ic" in capsys.readouterr().err


def _gl_platform():
  try:
    return show.gl_platform()
  except RuntimeError as err:
    return str(err)


GL = _gl_platform()


@pytest.mark.skipif(GL not in ("egl", "osmesa", "glfw"), reason=f"no OpenGL: {GL}")
def test_video_frame_count(tiny_posts_sweep, tmp_path):
  from PIL import Image

  out_dir, _ = tiny_posts_sweep
  code, text = _main(["show", "--sweep", out_dir, "--cell", "1", "--out", tmp_path / "ep.gif",
                      "--every", "4", "--size", "160x120", "--json"])
  assert code == 0
  result = json.loads(text)
  assert result["frames"] == N_SAMPLES // 4 and result["gl_platform"] == GL
  with Image.open(tmp_path / "ep.gif") as gif:
    assert gif.n_frames == N_SAMPLES // 4 and gif.size == (160, 120)
    first = np.asarray(gif.convert("RGB"))
    gif.seek(gif.n_frames - 1)
    last = np.asarray(gif.convert("RGB"))
  assert not np.array_equal(first, last)  # the body moved, the path grew
  assert result["camera"] == "row"  # auto at a post row: fixed over the row

  def pixels_of(frame, rgba):
    return int((np.abs(frame.astype(int) - 255 * np.array(rgba[:3])).max(axis=-1) < 40).sum())
  # The overlay is in the frames: the row line from the first frame on, the path by the last.
  assert pixels_of(first, show.ROW_RGBA) > 20 and pixels_of(last, show.ROW_RGBA) > 20
  assert pixels_of(first, show.PATH_RGBA) == 0 and pixels_of(last, show.PATH_RGBA) > 10


def test_row_view_frames_the_path_and_the_row():
  """The fixed camera over the row looks at the middle of the path and the row line, from
  far enough that both fit the frame (vertical field of view 45 deg, 4:3)."""
  path = np.array([[0.0, -0.9], [0.2, -0.5], [0.4, 0.3]])
  lookat, distance = show.row_view(path, 4 / 3, 45.0)
  np.testing.assert_allclose(lookat, [0.2, -0.3, 0.0])
  half_height = distance * np.tan(np.radians(22.5))
  assert half_height >= (0.3 + 0.6 - (-0.3)) - 1e-9  # path's top plus the margin
  assert half_height * 4 / 3 >= 0.2 + 0.6 - 1e-9


def test_no_gl_is_one_clear_line(monkeypatch, capsys, tmp_path):
  """Where no platform works, show says what to install before simulating anything."""
  monkeypatch.delenv("MUJOCO_GL", raising=False)
  monkeypatch.setattr(show, "GL_PLATFORMS", ("no_such_platform",))
  assert cli.main(["show", "--out", str(tmp_path / "x.gif")]) == 1
  err = capsys.readouterr().err.strip()
  assert len(err.splitlines()) == 1 and "libegl1" in err and "libosmesa6" in err
