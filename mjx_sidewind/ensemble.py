"""An ensemble of plausible physical values: a design over the unknowns, run as sweeps.

The source (docs/model.md §7) leaves some physical values unknown. They are identified from
two kinds of data: flat ground (speed at G = 0 / 1 / 1.5, the cost of transport's trend, the
wavelength per commanded wave) and the spacing study (model §5.2). The obstacle runs are
not on the flat runs' floor: they ran on a pegboard with the robot in a mesh skin, so the
friction of the skinned robot on the pegboard and on the posts are unknowns of the obstacle
runs alone (`OBSTACLE_UNKNOWNS`), beside the robot's own (`calibrate.UNKNOWNS`).

`design` draws a scrambled Sobol design over all of them; `design_sweeps` writes it as two
sweep files whose `design` dimension zips every unknown's values, so that the whole design
runs as two ordinary sweeps (one compile each, resumable, cross-checkable): the flat-ground
conditions of the calibration and the post row at the spacings and G asked.
"""

from __future__ import annotations

import pathlib

import numpy as np
from scipy.stats import qmc

from mjx_sidewind.calibrate import TIED, UNKNOWNS, Unknown
from mjx_sidewind.files import write_text
from mjx_sidewind.validate import check_int_range

__all__ = ["OBSTACLE_UNKNOWNS", "ENSEMBLE_UNKNOWNS", "FLAT_CONDITIONS", "design",
           "design_sweeps"]

# The obstacle runs' own contact. Bounds: the skin is braided polyester (PET) sleeving, which
# the source put on "to create a smoother contact surface"; its friction is then at most the
# flat floor's 0.7 (model §1). Lower bounds from material data for dry polymer and fabric
# pairs: PET on PVC about 0.15-0.3, woven polyester on smooth hardboard about 0.25-0.4.
OBSTACLE_UNKNOWNS = (
    Unknown("ground_friction", 0.25, 0.7,
            "the skinned robot on the pegboard (obstacle runs only; flat ground keeps the "
            "source's 0.7): lower, woven polyester on smooth hardboard; upper, the flat "
            "floor's 0.7, since the skin is the smoother surface"),
    Unknown("post_friction", 0.15, 0.7,
            "the skin on the PVC posts: lower, dry PET on PVC; upper, the flat floor's 0.7"),
)
ENSEMBLE_UNKNOWNS = UNKNOWNS + OBSTACLE_UNKNOWNS

# The flat-ground conditions of the design: (G, A_H deg, xi_H). The reference gait at the
# source's three measured G (speeds and the cost of transport's trend), and model §5.3's
# two other waves at G = 0 (the wavelength per commanded wave at its three gaits).
FLAT_CONDITIONS = ((0.0, 75.0, 1.0), (1.0, 75.0, 1.0), (1.5, 75.0, 1.0), (0.0, 82.5, 1.1),
                   (0.0, 67.5, 0.9))


def design(n: int, seed: int = 0) -> dict[str, np.ndarray]:
  """`n` parameter sets (a power of 2 keeps the Sobol sequence balanced), each unknown of
  ENSEMBLE_UNKNOWNS scaled into its range and the tied ones (`calibrate.TIED`) filled in:
  {name: (n,) values in the parameter's units}."""
  check_int_range("n", n, 1, 2**20)
  unit = qmc.Sobol(len(ENSEMBLE_UNKNOWNS), scramble=True, seed=seed).random(n)
  values = {u.name: u.low + unit[:, i] * (u.high - u.low)
            for i, u in enumerate(ENSEMBLE_UNKNOWNS)}
  values.update({tied: values[source] for tied, source in TIED.items()})
  return values


def _toml_list(values) -> str:
  return "[" + ", ".join(repr(float(x)) for x in values) + "]"


def design_sweeps(out_dir, n: int, seed: int = 0, *, spacings=(0.65, 0.70, 0.75),
                  G=(0.0, 1.0), n_ic_posts: int = 2, n_ic_flat: int = 1, members=None,
                  name: str = "design") -> tuple[pathlib.Path, pathlib.Path]:
  """Writes the design (`design`) as two sweep files in `out_dir`, `design_flat.toml` and
  `design_posts.toml`; returns their paths. Flat ground runs FLAT_CONDITIONS with
  `n_ic_flat` starts and the floor's friction of the profile (the obstacle unknowns left
  out); the post row runs `spacings` (m) x `G` with `n_ic_posts` starts per cell, 10 cycles
  as model §5.2. `members`: indices of the sets to keep (a later wave of history
  matching), default all; `name`: the files' stem, `{name}_flat.toml` and
  `{name}_posts.toml`."""
  values = design(n, seed)
  n_sets = n if members is None else len(members)
  if members is not None:
    values = {k: v[np.asarray(members)] for k, v in values.items()}
  obstacle = {u.name for u in OBSTACLE_UNKNOWNS}
  out_dir = pathlib.Path(out_dir)
  out_dir.mkdir(parents=True, exist_ok=True)
  kept = "" if members is None else (f", the {len(members)} of indices "
                                     f"{[int(i) for i in members]}")
  header = (f"# A Sobol design of {n} parameter sets (seed {seed}){kept} over the unknowns "
            "of mjx_sidewind.ensemble, written by ensemble.design_sweeps.\n")

  def table(names) -> str:
    return "design = { " + ", ".join(f"{k} = {_toml_list(values[k])}" for k in names) + " }\n"

  flat = out_dir / f"{name}_flat.toml"
  G_c, amp, xi = zip(*FLAT_CONDITIONS)
  write_text(flat, (
      header + f'description = "Ensemble design, flat ground: {n_sets} parameter sets x '
      f'{len(FLAT_CONDITIONS)} gaits"\nterrain = "flat"\nn_cycles = 3\n\n'
      f"[initial_conditions]\nn = {n_ic_flat}\nseed = {seed}\n\n[grid]\n"
      + table([k for k in values if k not in obstacle])
      + f"condition = {{ G = {_toml_list(G_c)}, amp_h_deg = {_toml_list(amp)}, "
      f"xi_h = {_toml_list(xi)} }}\n"))
  posts = out_dir / f"{name}_posts.toml"
  write_text(posts, (
      header + f'description = "Ensemble design, post row: {n_sets} parameter sets x G x '
      f'spacing"\nterrain = "posts"\nn_cycles = 10\n\n'
      f"[initial_conditions]\nn = {n_ic_posts}\nseed = {seed}\n\n[grid]\n" + table(values)
      + f"G = {_toml_list(G)}\nspacing = {_toml_list(spacings)}\n"))
  return flat, posts
