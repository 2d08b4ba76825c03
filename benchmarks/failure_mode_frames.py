"""One frame of a typical episode of each failure mode of a finished post-row sweep.

For each outcome of `experiments.FAILURES` the sweep holds, its first episode (grid order)
is replayed on CPU MuJoCo (`mjx-sidewind show --sweep DIR --cell ... --ic ...`, one GIF per
mode beside the figure) and the frame at the sample where its outcome was decided (the
dataset's `decided_cycles`) goes into one figure, labelled with its cell.

    python benchmarks/failure_mode_frames.py SWEEP_DIR --out FIGURE.png
"""

from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys

import numpy as np
import xarray as xr
from PIL import Image

from mjx_sidewind import experiments as ex

FRAMES_PER_CYCLE = 2  # `show --every 10` of 20 samples per cycle


def main() -> None:
  parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  parser.add_argument("sweep", help="a finished post-row sweep directory")
  parser.add_argument("--out", required=True, help="the figure (PNG); the GIFs go beside it")
  args = parser.parse_args()
  ds = xr.open_dataset(pathlib.Path(args.sweep) / "results.nc")
  out = pathlib.Path(args.out)
  grid = [d for d in ds.failure.dims if d != "ic"]
  panels = []
  for code, mode in ex.FAILURES.items():
    found = np.argwhere(ds.failure.transpose(*grid, "ic").values == code)
    if not len(found):
      continue
    *cell, ic = (int(i) for i in found[0])
    label = ",".join(f"{d}={float(ds[d].values[i]):g}" for d, i in zip(grid, cell))
    gif = out.with_name(f"{out.stem}_{mode}.gif")
    subprocess.run([sys.executable, "-m", "mjx_sidewind.cli", "show", "--sweep", args.sweep,
                    "--cell", label, "--ic", str(ic), "--every", "10", "--out", str(gif)],
                   check=True, capture_output=True)
    decided = float(ds.decided_cycles.transpose(*grid, "ic").values[(*cell, ic)])
    panels.append((mode, label, ic, gif, decided))
  figure(panels, out)
  for mode, label, ic, gif, decided in panels:
    print(f"{mode}: {label}, ic {ic}, decided at cycle {decided:.2f}: {gif}")


def figure(panels, path) -> None:
  """The decided frame of each panel's GIF, in a row of up to three per line."""
  import matplotlib  # noqa: PLC0415
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt  # noqa: PLC0415

  cols = min(3, len(panels))
  rows = -(-len(panels) // cols)
  fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.6 * rows), squeeze=False)
  for ax in axes.ravel():
    ax.axis("off")
  for ax, (mode, label, ic, gif, decided) in zip(axes.ravel(), panels):
    with Image.open(gif) as im:
      frame = min(im.n_frames - 1, max(0, int(decided * FRAMES_PER_CYCLE) - 1))
      im.seek(frame)
      ax.imshow(im.convert("RGB"))
    ax.set_title(f"{mode.replace('_', ' ')}\n{label.replace(',', ', ')}, ic {ic}, "
                 f"cycle {(frame + 1) / FRAMES_PER_CYCLE:g}", fontsize=9)
  fig.text(0.5, 0.005, "red: the row line through the post centres (y = 0), crossed upward; "
           "orange: the centre of geometry's path so far; frame at the decided sample",
           ha="center", va="bottom", fontsize=9)
  fig.tight_layout(rect=(0, 0.03, 1, 1))
  fig.savefig(path, dpi=110)
  plt.close(fig)


if __name__ == "__main__":
  main()
