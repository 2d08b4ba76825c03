"""History matching of the ensemble design (mjx_sidewind.ensemble) against the source's data.

Wave 1 (flat ground, every set of the design): each set's implausibility per flat target,
|model - source| / sigma with sigma = sqrt(assumed error^2 + model discrepancy^2), and the
cost of transport's ordering (lower at G = 1 than at G = 0). Wave 2 (the post row, the
least implausible sets of wave 1): per set, the spacing study's claims (model §5.2): P(G = 0)
at most 1 of 5 (the source's "below 20 %") at >= 4 of 5 spacings; more successes at G = 1
than at G = 0 at >= 4 of 5 spacings; and, over the sets, what each unknown does to the
traverse probability at each G (the linear effect per standard deviation of the design).

    python benchmarks/ensemble_report.py FLAT.nc POSTS.nc --out results/ensemble_report

writes OUT.json, OUT.md and OUT.png.
"""

from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np
import xarray as xr

from mjx_sidewind import calibrate
from mjx_sidewind.ensemble import ENSEMBLE_UNKNOWNS, FLAT_CONDITIONS

# Flat targets: (name, condition index in FLAT_CONDITIONS, metric, source value, assumed error).
FLAT_TARGETS = tuple(
    (t.name, FLAT_CONDITIONS.index(cond), metric, t.source, t.sigma)
    for t, cond, metric in (
        (calibrate.TARGETS[0], (0.0, 75.0, 1.0), "speed_m_per_cycle"),
        (calibrate.TARGETS[1], (1.0, 75.0, 1.0), "speed_m_per_cycle"),
        (calibrate.TARGETS[2], (1.5, 75.0, 1.0), "speed_m_per_cycle"),
        (calibrate.TARGETS[-3], (0.0, 82.5, 1.1), calibrate.WAVELENGTH_METRIC),
        (calibrate.TARGETS[-2], (0.0, 75.0, 1.0), calibrate.WAVELENGTH_METRIC),
        (calibrate.TARGETS[-1], (0.0, 67.5, 0.9), calibrate.WAVELENGTH_METRIC)))
# The model's own error beside the source's, in each target's units: the structure the model
# lacks (history matching's model discrepancy); the threshold is the usual 3 (Pukelsheim's
# three-sigma rule for any unimodal distribution).
DISCREPANCY = 0.05
THRESHOLD = 3.0


def flat_wave(ds: xr.Dataset) -> dict:
  """Wave 1: per-set implausibilities (design, target) and the c_mt ordering."""
  metric = {name: ds[name].values.mean(axis=-1) for name in
            ("speed_m_per_cycle", calibrate.WAVELENGTH_METRIC, "cost_of_transport")}
  implausibility = np.stack([
      np.abs(metric[m][:, c] - source) / np.hypot(sigma, DISCREPANCY)
      for _, c, m, source, sigma in FLAT_TARGETS], axis=1)
  worst = np.nanmax(implausibility, axis=1)
  cot = metric["cost_of_transport"]
  ordered = cot[:, FLAT_CONDITIONS.index((1.0, 75.0, 1.0))] < cot[:, 0]
  return {"implausibility": implausibility, "worst": worst, "cot_ordered": ordered,
          "metric": metric}


def posts_wave(ds: xr.Dataset) -> dict:
  """Wave 2: per-set success counts (design, G, spacing) and the claims each set meets."""
  success = ds.success.transpose("design", "G", "spacing", "ic").values
  k = success.sum(axis=-1)
  n = success.shape[-1]
  g0, g1 = list(ds.G.values).index(0.0), list(ds.G.values).index(1.0)
  low_rigid = (k[:, g0] <= n // 5).sum(axis=1) >= 4
  compliant_better = (k[:, g1] > k[:, g0]).sum(axis=1) >= 4
  return {"k": k, "n": n, "g0": g0, "g1": g1, "low_rigid": low_rigid,
          "compliant_better": compliant_better}


def effects(ds: xr.Dataset, k: np.ndarray, n: int, g: int) -> dict[str, float]:
  """Linear effect of each unknown on a set's traverse probability at G index `g` (pooled
  over spacings), per standard deviation of the design: least squares on standardized
  values."""
  names = [u.name for u in ENSEMBLE_UNKNOWNS]
  x = np.stack([ds[name].values for name in names], axis=1)
  x = (x - x.mean(0)) / x.std(0)
  y = k[:, g].sum(axis=1) / (n * k.shape[-1])
  coef = np.linalg.lstsq(np.c_[np.ones(len(y)), x], y, rcond=None)[0][1:]
  return dict(zip(names, (float(c) for c in coef)))


def main() -> None:
  parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  parser.add_argument("flat", help="wave 1: the flat design's results.nc")
  parser.add_argument("posts", help="wave 2: the post row's results.nc")
  parser.add_argument("--out", required=True, help="stem of the JSON, markdown and figure")
  args = parser.parse_args()
  flat_ds, posts_ds = xr.open_dataset(args.flat), xr.open_dataset(args.posts)
  w1, w2 = flat_wave(flat_ds), posts_wave(posts_ds)
  # Wave 2's sets by their index in the design (the coordinate "design" of each file is its
  # position; the values identify them).
  key = lambda ds, i: round(float(ds.module_mass.values[i]), 12)  # noqa: E731
  index = {key(flat_ds, i): i for i in range(flat_ds.sizes["design"])}
  members = np.array([index[key(posts_ds, j)] for j in range(posts_ds.sizes["design"])])
  k, n, g0, g1 = w2["k"], w2["n"], w2["g0"], w2["g1"]
  spacings = [float(s) for s in posts_ds.spacing.values]
  claims = w2["low_rigid"] & w2["compliant_better"]
  plausible = w1["worst"][members] < THRESHOLD
  report = {
      "devices": {"flat": flat_ds.attrs["device"], "posts": posts_ds.attrs["device"]},
      "backend": posts_ds.attrs["backend"], "dt_s": float(posts_ds.attrs["dt_s"]),
      "omega_hz": {"flat": float(flat_ds.attrs["omega_hz"]),
                   "posts": float(posts_ds.attrs["omega_hz"])},
      "discrepancy": DISCREPANCY, "threshold": THRESHOLD,
      "wave1": {
          "n_sets": int(flat_ds.sizes["design"]), "n_ic": int(flat_ds.sizes["ic"]),
          "targets": [t[0] for t in FLAT_TARGETS],
          "n_plausible": int((w1["worst"] < THRESHOLD).sum()),
          "n_plausible_cot_ordered": int(((w1["worst"] < THRESHOLD) & w1["cot_ordered"]).sum()),
          "n_cot_ordered": int(w1["cot_ordered"].sum()),
          "worst_implausibility_percentiles": dict(zip(
              ("min", "p1", "p5", "p50"),
              (float(x) for x in np.nanpercentile(w1["worst"], [0, 1, 5, 50])))),
          "per_target_min": dict(zip((t[0] for t in FLAT_TARGETS),
                                     (float(x) for x in np.nanmin(w1["implausibility"], 0)))),
          "speed_percentiles": {
              f"G = {FLAT_CONDITIONS[c][0]:g}": [float(x) for x in np.nanpercentile(
                  w1["metric"]["speed_m_per_cycle"][:, c], [5, 50, 95])] for c in range(3)},
      },
      "wave2": {
          "n_sets": int(posts_ds.sizes["design"]), "n_ic": n, "spacings_m": spacings,
          "members": members.tolist(),
          "worst_implausibility_of_members": [float(w1["worst"][members].min()),
                                              float(w1["worst"][members].max())],
          "P_mean_G0": (k[:, g0].mean(0) / n).tolist(), "P_mean_G1": (k[:, g1].mean(0) / n).tolist(),
          "n_low_rigid": int(w2["low_rigid"].sum()),
          "n_compliant_better": int(w2["compliant_better"].sum()),
          "n_both_claims": int(claims.sum()),
          "n_more_successes_at_G1": int((k[:, g1].sum(1) > k[:, g0].sum(1)).sum()),
          "n_flat_plausible": int(plausible.sum()),
          "P_flat_plausible_G0": float(k[plausible, g0].sum() / (n * k[plausible, g0].size)),
          "P_flat_plausible_G1": float(k[plausible, g1].sum() / (n * k[plausible, g1].size)),
          "effects_G0": effects(posts_ds, k, n, g0), "effects_G1": effects(posts_ds, k, n, g1),
          "failure_counts": {f"G = {posts_ds.G.values[g]:g}": np.bincount(
              posts_ds.failure.values[:, g].ravel(), minlength=4).tolist() for g in (g0, g1)},
          "failure_meanings": posts_ds.failure.attrs.get("flag_meanings", ""),
      },
  }
  out = pathlib.Path(args.out)
  out.parent.mkdir(parents=True, exist_ok=True)
  out.with_suffix(".json").write_text(json.dumps(report, indent=1))
  out.with_suffix(".md").write_text(markdown(report))
  figure(w1, w2, members, spacings, out.with_suffix(".png"))
  print(markdown(report))


def markdown(r: dict) -> str:
  """The report's tables."""
  w1, w2 = r["wave1"], r["wave2"]
  lines = [f"Wave 1, flat ground: {w1['n_sets']} parameter sets x {len(FLAT_CONDITIONS)} gaits x "
           f"{w1['n_ic']} start ({r['devices']['flat']}, {r['backend']}, dt {r['dt_s']:g} s); "
           f"implausibility with a model discrepancy of {r['discrepancy']:g} per target, "
           f"threshold {r['threshold']:g}: {w1['n_plausible']} sets plausible, "
           f"{w1['n_plausible_cot_ordered']} of them with c_mt lower at G = 1 than at G = 0 "
           f"({w1['n_cot_ordered']} of all sets).", "",
           "| flat target | smallest implausibility over the design |", "| --- | --- |"]
  lines += [f"| {name} | {value:.2f} |" for name, value in w1["per_target_min"].items()]
  lines += ["", f"Wave 2, post row: the {w2['n_sets']} least implausible sets of wave 1 "
            f"(worst implausibility {w2['worst_implausibility_of_members'][0]:.2f}-"
            f"{w2['worst_implausibility_of_members'][1]:.2f}) x G in {{0, 1}} x "
            f"{len(w2['spacings_m'])} spacings x {w2['n_ic']} starts "
            f"({r['devices']['posts']}).", "",
            "| spacing, m | " + " | ".join(f"{s:.2f}" for s in w2["spacings_m"]) + " |",
            "| --- |" + " --- |" * len(w2["spacings_m"]),
            "| mean P(G = 0) over the sets | " + " | ".join(f"{p:.2f}" for p in w2["P_mean_G0"]) + " |",
            "| mean P(G = 1) over the sets | " + " | ".join(f"{p:.2f}" for p in w2["P_mean_G1"]) + " |",
            "", f"Sets with P(G = 0) <= 1/5 at >= 4 spacings: {w2['n_low_rigid']}; with more "
            f"successes at G = 1 than G = 0 at >= 4 spacings: {w2['n_compliant_better']}; both: "
            f"{w2['n_both_claims']}; more successes at G = 1 in all: "
            f"{w2['n_more_successes_at_G1']} of {w2['n_sets']}. The {w2['n_flat_plausible']} "
            f"sets plausible on flat ground: P(G = 0) {w2['P_flat_plausible_G0']:.2f}, "
            f"P(G = 1) {w2['P_flat_plausible_G1']:.2f}, pooled.", "",
            "| unknown | effect on P(G = 0) per sd | effect on P(G = 1) per sd |",
            "| --- | --- | --- |"]
  lines += [f"| {name} | {w2['effects_G0'][name]:+.3f} | {w2['effects_G1'][name]:+.3f} |"
            for name in w2["effects_G0"]]
  lines += ["", f"Outcomes ({w2['failure_meanings']}): " + "; ".join(
      f"{g}: {counts}" for g, counts in w2["failure_counts"].items())]
  return "\n".join(lines) + "\n"


def figure(w1: dict, w2: dict, members: np.ndarray, spacings, path) -> None:
  """Left: flat speed at G = 0 against each set's worst implausibility (wave 2's sets
  marked); right: each wave-2 set's traverse probability at G = 1 against G = 0."""
  import matplotlib  # noqa: PLC0415
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt  # noqa: PLC0415

  fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.2))
  speed = w1["metric"]["speed_m_per_cycle"]
  a.scatter(w1["worst"], speed[:, 0], s=6, c="0.6", label="wave 1 sets")
  a.scatter(w1["worst"][members], speed[members, 0], s=10, c="C0", label="wave 2 sets")
  a.axhline(0.476, color="k", lw=0.8, ls="--", label="source, G = 0")
  a.axvline(THRESHOLD, color="C3", lw=0.8, ls=":", label="threshold")
  a.set(xlabel="worst flat implausibility", ylabel="flat speed at G = 0, m/cycle",
        title="Wave 1: flat ground")
  a.legend(fontsize=8)
  k, n = w2["k"], w2["n"] * len(spacings)
  p0, p1 = k[:, w2["g0"]].sum(1) / n, k[:, w2["g1"]].sum(1) / n
  b.scatter(p0, p1, s=12, c="C0")
  b.plot([0, 1], [0, 1], color="0.5", lw=0.8)
  b.axvspan(0, 0.2, color="C2", alpha=0.12, label="the source: P(G = 0) < 0.2, G = 1 higher")
  b.set(xlim=(-0.02, 1.02), ylim=(-0.02, 1.02), xlabel="P(G = 0), pooled over spacings",
        ylabel="P(G = 1), pooled over spacings", title="Wave 2: post row")
  b.legend(fontsize=8, loc="lower right")
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


if __name__ == "__main__":
  main()
