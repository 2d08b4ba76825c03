"""`mjx-sidewind show`: one episode (of `run`'s flags or of a finished sweep) as a video, its
trajectory and model (`mjx_sidewind.show`)."""

from __future__ import annotations

import sys

from mjx_sidewind.cli.common import COMMANDS, EXIT_CHECK_FAILED
from mjx_sidewind.cli.run import add_run_arguments, episode_batch

__all__ = ["add_parser", "execute"]


def add_parser(sub) -> None:
  from mjx_sidewind import show
  p = sub.add_parser("show", help=COMMANDS["show"],
                     description=show.__doc__.split("\n\n", 1)[1].split("\n\nOutputs")[0]
                     .replace("%", "%%"))
  before = {a.dest for a in p._actions}
  add_run_arguments(p)
  p.add_argument("--episode", type=int, default=0,
                 help="which of run's --n-ic episodes [0, n_ic - 1] (default 0)")
  # The flags of an episode of `run`'s kind, which a replay of a sweep's episode must not
  # be given (it replays the episode as the sweep ran it): dest -> (flag, default).
  p.set_defaults(episode_flags={a.dest: (a.option_strings[0], a.default) for a in p._actions
                                if a.dest not in before and a.dest != "backend"})
  p.add_argument("--sweep", default=None, metavar="DIR",
                 help="replay an episode of this finished sweep instead (its flags only)")
  p.add_argument("--cell", default=None, help="with --sweep: the cell, an index or "
                 "NAME=VALUE,... of every swept parameter, e.g. 'G=1,spacing=0.6'")
  p.add_argument("--ic", type=int, default=0, help="with --sweep: the cell's IC index")
  p.add_argument("--out", default=None, metavar="FILE.gif",
                 help="write the video (GIF) here")
  p.add_argument("--save", default=None, metavar="FILE.nc",
                 help="write the full trajectory (netCDF) here")
  p.add_argument("--mjcf", default=None, metavar="FILE.xml",
                 help="write the episode's model (MJCF) here")
  p.add_argument("--every", type=int, default=1,
                 help="one frame per this many samples [1, 1000] (20 samples per cycle)")
  p.add_argument("--fps", type=float, default=20.0, help="frames per second (1, 100]")
  p.add_argument("--size", default="320x240", metavar="WxH", help="frame size, pixels")
  p.add_argument("--camera", default="auto", choices=show.CAMERAS,
                 help="follow: the camera follows the body; row: fixed over the post row, "
                 "looking down, framing the whole path; auto (default): row at a post row, "
                 "else follow")
  p.add_argument("--json", action="store_true", help="print the result as JSON")


def _parse_size(text: str) -> tuple[int, int]:
  """`--size WxH` as (height, width), each in [16, show.MAX_PIXELS]."""
  from mjx_sidewind.show import MAX_PIXELS
  from mjx_sidewind.validate import check_int_range
  try:
    w, h = (int(x) for x in text.lower().split("x"))
  except ValueError:
    raise ValueError(f"--size must be WxH in pixels, e.g. 320x240, got {text!r}") from None
  check_int_range("--size width", w, 16, MAX_PIXELS)
  check_int_range("--size height", h, 16, MAX_PIXELS)
  return h, w


def execute(args) -> int:
  import json

  import numpy as np

  from mjx_sidewind import backends, physics
  from mjx_sidewind import show
  from mjx_sidewind.files import write_netcdf, write_text
  from mjx_sidewind.params import gait_values
  from mjx_sidewind.validate import check_int_range, check_output_file, check_range

  for flag, path, suffix in (("--out", args.out, ".gif"), ("--save", args.save, ".nc"),
                             ("--mjcf", args.mjcf, ".xml")):
    check_output_file(flag, path, (suffix,))
  if not (args.out or args.save or args.mjcf or args.json):
    raise ValueError("show writes --out FILE.gif, --save FILE.nc or --mjcf FILE.xml (or "
                     "prints --json): name at least one")
  if args.backend not in ("auto", backends.HOST):
    raise ValueError(f"--backend {args.backend}: show runs episodes on CPU MuJoCo "
                     "(mujoco), which records qpos")
  check_int_range("--every", args.every, 1, 1000)
  check_range("--fps", args.fps, 1.0, 100.0, low_inclusive=False)
  size = _parse_size(args.size)
  if args.sweep is None and args.cell is not None:
    raise ValueError("--cell and --ic need --sweep DIR")
  given = [flag for dest, (flag, default) in args.episode_flags.items()
           if getattr(args, dest) != default]
  if args.sweep is not None and given:
    raise ValueError(f"{', '.join(given)} with --sweep DIR: a sweep's episode is replayed as "
                     "the sweep ran it (its gait, scene and values); leave "
                     f"{'it' if len(given) == 1 else 'them'} out, or show a new episode "
                     "without --sweep")
  try:
    platform = show.gl_platform() if args.out else None  # fail before simulating
  except RuntimeError as err:
    print(f"mjx-sidewind: error: {err}", file=sys.stderr)
    return EXIT_CHECK_FAILED
  if args.sweep is None:
    batch, _ = episode_batch(args)
    source = {"kind": "run", "terrain": args.terrain, "seed": args.seed, "n_ic": args.n_ic,
              "cycles": batch.experiment.cfg.n_cycles,
              "gait": gait_values(batch.gait),
              "spacing_m": args.spacing if args.terrain == "posts" else None,
              "profile": args.profile or physics.DEFAULT_PROFILE,
              "set": physics.parse_assignments(args.set_values)}
    ep = show.from_batch(batch, args.episode, source)
  else:
    ep = show.from_sweep(args.sweep, args.cell if args.cell is not None else "0", args.ic)
  from mjx_sidewind.rollout import step_progress
  with step_progress("episode (CPU MuJoCo)", ep.horizon[0] * ep.horizon[1]):
    traj, metrics = show.simulate(ep)
  result = {"source": ep.source, "n_samples": int(len(traj.time)),
            "metrics": {k: show.json_float(v) for k, v in metrics._asdict().items()
                        if np.ndim(v) == 0}}
  if ep.stored is not None:
    same = show.metrics_equal(ep.stored, metrics)
    result["matches_sweep"] = bool(same)
    if not same and ep.sweep_backend == backends.HOST:
      print("mjx-sidewind: warning: the replay's metrics differ from the sweep's stored ones "
            "(was the sweep run by another version?)", file=sys.stderr)
  if args.save:
    write_netcdf(args.save, show.trajectory_dataset(ep, traj, metrics))
    result["save"] = args.save
  if args.mjcf:
    write_text(args.mjcf, show.model_xml(ep))
    result["mjcf"] = args.mjcf
  if args.out:
    posts = show.frame_posts(ep, traj)
    camera = args.camera if args.camera != "auto" else ("row" if posts.shape[1] else "follow")
    frames = show.render_frames(show.episode_model(ep), traj.qpos, posts, traj.markers,
                                traj.time, platform=platform, size=size, every=args.every,
                                camera=camera)
    show.write_gif(frames, args.out, args.fps)
    result.update(out=args.out, frames=int(len(frames)), gl_platform=platform, camera=camera)
  if args.json:
    print(json.dumps(result, indent=2))
  else:
    for key in ("out", "save", "mjcf"):
      if key in result:
        print(result[key])
    if "out" in result:
      print(f"{result['frames']} frames, {size[1]}x{size[0]}, OpenGL platform {platform}")
    if "matches_sweep" in result:
      print("metrics equal the sweep's stored ones" if result["matches_sweep"] else
            f"metrics differ from the sweep's ({ep.sweep_backend} there, CPU MuJoCo here)")
  return 0
