"""`mjx-sidewind crosscheck DIR`: a seeded sample of a sweep's episodes re-run on the other backend.

A sweep run in MJX (float32, XLA) is checked against C MuJoCo (float64), or
one run on CPU MuJoCo against MJX; the report says which. Both sides get the
same episode inputs (`SweepRun` rebuilds them from the file and the manifest: they depend
only on seed, cell and IC), model, controller and metrics. Over a 10-cycle
episode with post contacts the two paths diverge chaotically from last-bit
differences at the first step, so single episodes need not agree exactly and
the comparison is of outcomes and statistics:

  * equivalence of the pooled traverse probability: the paired difference's interval
    within +-`Thresholds.success_margin`; of each cell's, within the larger of that margin
    and what the cell's sample resolves;
  * no paired success difference (McNemar's exact test);
  * equivalence of the paired differences of speed (relative to the pair's mean), and,
    where both sides succeeded, of cycles to traverse and reorientation: the median's
    distribution-free interval within its margin. On a terrain band the same three are
    progress per cycle, cycles to cross and heading deviation (`Experiment.paired`);
  * reported, not thresholded: per-episode agreement of success, jammed and unstable
    (chaos flips episodes near an outcome boundary even when both sides are right), the
    spread of the paired differences, sign and Fisher tests.

Each equivalence check is two one-sided tests: pass where its interval lies inside the
margin, fail where it lies wholly outside, unresolved where it straddles one (a sample too
small to tell). The cross-check passes when every check passes. Margins are `Thresholds`
(each field says why its value). The report
(markdown) and the full result (JSON, with every sampled episode) are written
beside the dataset as DIR/crosscheck.md and DIR/crosscheck.json
(`crosscheck_<overrides>.*` when `--override` changes the re-run's robot).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_sidewind import backends
from mjx_sidewind import experiments as ex
from mjx_sidewind.files import write_text
from mjx_sidewind.provenance import software
from mjx_sidewind.stats import (equivalence, fisher_exact, mcnemar_exact, median_interval,
                                 paired_difference_interval)
from mjx_sidewind.store import MANIFEST, RESULTS, check_writable
from mjx_sidewind.sweep import (SweepRun, cell_label, find_cell, open_sweep, saved_metrics,
                                swept_values)
from mjx_sidewind.validate import check_int_range
from mjx_sidewind.types import EpisodeMetrics, TerrainMetrics

__all__ = ["OUTCOMES", "DEFAULT_SAMPLES", "VERDICTS", "Thresholds", "N_EQUIVALENCE", "PAIRED",
           "compare", "rerun", "crosscheck", "summary", "report"]

OUTCOMES = ("success", "jammed", "unstable")
DEFAULT_SAMPLES = 64
VERDICTS = ("pass", "unresolved", "fail")  # best to worst: a check's, and the cross-check's


@dataclasses.dataclass(frozen=True)
class Thresholds:
  """What "the backends agree" means: equivalence within physical margins, shown by two
  one-sided tests (each check's (1 - 2 alpha) interval inside +-margin), and no paired
  difference in success (McNemar). Contact makes paired trajectories diverge chaotically,
  so the episodes of a pair need not agree: their statistics must."""

  # Pooled traverse (success) probability, re-run minus reference. 0.05: the sweeps report
  # probabilities per cell with 95 % Wilson intervals of +-0.03 at 1,024 starts, and the
  # source's claims are gaps of 0.2 and more between G (traverse below 20 % at G = 0, G = 1
  # "by far" the best): a backend 0.05 off leaves every such claim where it is.
  success_margin: float = 0.05
  # Per cell the margin is the larger of success_margin and what the cell's sample resolves:
  # the difference its test detects with this power at the pooled discordance, so that a
  # cell of a few episodes is judged on what it can show, and says so.
  cell_power: float = 0.8
  # The paired quantities (`Experiment.paired`), medians of the paired differences:
  # speed (progress per cycle on a band) relative to the pair's mean, 2 %: about
  # docs/numerics.md's accuracy of the flat-ground speed at dt 2 ms against 0.25 ms (2.2 %,
  # the largest of four episodes), so a backend is held to what the step itself costs;
  speed_margin: float = 0.02
  # cycles to traverse (to cross), 0.25 cycles: five samples (20 a cycle), a tenth of the
  # source's spread across its trials (+-1.7 to 2.6 cycles);
  cycles_margin: float = 0.25
  # reorientation (heading deviation on a band), 10 deg: below the smallest spread the
  # source reports across its successful trials (+-14.6 deg at G = 0).
  angle_margin_deg: float = 10.0
  # Family-wise rate of a false "equivalent" over the equivalence tests together (pooled,
  # per cell, the three paired quantities: each at alpha / N_EQUIVALENCE, per cell also over
  # the cells): 5 %, the convention of two one-sided tests.
  alpha: float = 0.05
  # McNemar's exact test of a paired success difference fails below this p.
  mcnemar_alpha: float = 0.01

  @property
  def margins(self) -> tuple[float, float, float]:
    """The margins of the three paired quantities, in `Experiment.paired`'s order."""
    return self.speed_margin, self.cycles_margin, self.angle_margin_deg


# Equivalence tests sharing `alpha`: pooled success, per-cell success, three paired quantities.
N_EQUIVALENCE = 5
# Paired continuous quantities (`Experiment.paired`: at the post row and on flat ground
# speed, cycles to traverse and reorientation; on a terrain band progress per cycle, cycles
# to cross, heading deviation). The first is relative to the pair's mean over stable pairs,
# the others where both sides succeeded.
PAIRED = ex.Experiment.paired


def _distribution(x: np.ndarray, margin: float, alpha: float) -> dict:
  """Paired differences x (nan: no pair): quantiles, |x| quantiles, the sign test and the
  median's (1 - 2 alpha) interval against +-margin (`stats.equivalence`)."""
  x = x[np.isfinite(x)]
  if not x.size:
    return {"n": 0, "sign_test_p": 1.0, "margin": margin, "median_interval": None,
            "verdict": "unresolved"}
  q = lambda v, p: float(np.quantile(v, p))  # noqa: E731
  interval = median_interval(x, 1 - 2 * alpha)
  return {"n": int(x.size), "mean": float(x.mean()), "median": q(x, 0.5), "p10": q(x, 0.1),
          "p90": q(x, 0.9), "median_abs": q(np.abs(x), 0.5), "p90_abs": q(np.abs(x), 0.9),
          "max_abs": float(np.abs(x).max()), "n_higher": int(np.sum(x > 0)),
          "n_lower": int(np.sum(x < 0)),
          "sign_test_p": mcnemar_exact(int(np.sum(x > 0)), int(np.sum(x < 0))),
          "margin": margin, "median_interval": [_finite(v) for v in interval],
          "verdict": equivalence(interval, margin)}


def _cell_margin(thresholds: Thresholds, n: int, discordance: float, alpha: float) -> float:
  """A cell's success margin: success_margin, or the paired difference its n episodes
  detect with `cell_power` at the pooled discordance (z_{1-alpha} + z_{(1+power)/2})
  sqrt(discordance / n), whichever is larger."""
  from scipy import stats as st  # noqa: PLC0415

  z = float(st.norm.ppf(1 - alpha) + st.norm.ppf((1 + thresholds.cell_power) / 2))
  return max(thresholds.success_margin, z * math.sqrt(max(discordance, 1.0 / n) / n))


def compare(ref: EpisodeMetrics | TerrainMetrics, check: EpisodeMetrics | TerrainMetrics,
            cells: np.ndarray, cell_labels: list[str], thresholds: Thresholds = Thresholds(),
            paired: tuple[str, str, str] = PAIRED) -> dict:
  """Agreement of paired per-episode metrics (numpy, leading sample axis) and the verdict.

  `cells` is each sample's cell index into `cell_labels`; `paired` the speed and the two
  quantities of successful pairs compared (`Experiment.paired`). Each check's verdict is
  "pass", "unresolved" (the sample cannot tell: its interval straddles the margin) or
  "fail"; the cross-check's is the worst of them, and it passes only when every check does.
  """
  t = thresholds
  n = int(ref.success.size)
  agree = {k: getattr(ref, k) == getattr(check, k) for k in OUTCOMES}
  all_agree = np.logical_and.reduce(list(agree.values()))
  ref_only = int(np.sum(ref.success & ~check.success))
  check_only = int(np.sum(~ref.success & check.success))
  a = t.alpha / N_EQUIVALENCE
  pooled = paired_difference_interval(check_only, ref_only, n, 1 - 2 * a)
  outcomes = {"agreement": float(all_agree.mean()),
              **{f"{k}_agreement": float(v.mean()) for k, v in agree.items()},
              **{f"{k}_ref": int(getattr(ref, k).sum()) for k in OUTCOMES},
              **{f"{k}_check": int(getattr(check, k).sum()) for k in OUTCOMES},
              "success_ref_only": ref_only, "success_check_only": check_only,
              "success_rate_ref": float(ref.success.mean()),
              "success_rate_check": float(check.success.mean()),
              "success_difference": (check_only - ref_only) / n,
              "success_difference_interval": list(pooled),
              "mcnemar_p": mcnemar_exact(ref_only, check_only)}

  # Speed: relative to the pair's mean, over stable pairs; the others where both succeeded.
  stable = ~ref.unstable & ~check.unstable
  speed = paired[0]
  v_ref, v_check = getattr(ref, speed), getattr(check, speed)
  scale = (np.abs(v_ref) + np.abs(v_check)) / 2
  with np.errstate(divide="ignore", invalid="ignore"):
    diffs = {speed: np.where(stable & (scale > 0), (v_check - v_ref) / scale, np.nan)}
    both = ref.success & check.success
    for k in paired[1:]:  # nan where a side did not cross
      diffs[k] = np.where(both, getattr(check, k) - getattr(ref, k), np.nan)
  differences = {k: _distribution(v, margin, a)
                 for (k, v), margin in zip(diffs.items(), t.margins)}

  discordance = (ref_only + check_only) / n
  unique_cells = np.unique(cells)
  a_cell = a / len(unique_cells)
  per_cell = []
  for c in unique_cells:
    m = cells == c
    size = int(m.sum())
    k_ref, k_check = int(ref.success[m].sum()), int(check.success[m].sum())
    c_ref_only = int(np.sum(ref.success[m] & ~check.success[m]))
    c_check_only = int(np.sum(~ref.success[m] & check.success[m]))
    interval = paired_difference_interval(c_check_only, c_ref_only, size, 1 - 2 * a_cell)
    margin = _cell_margin(t, size, discordance, a_cell)
    per_cell.append({"cell": int(c), "label": cell_labels[c], "n": size,
                     "traverse_ref": k_ref / size, "traverse_check": k_check / size,
                     "success_ref": k_ref, "success_check": k_check,
                     "difference_interval": list(interval), "margin": margin,
                     "verdict": equivalence(interval, margin),
                     "fisher_p": fisher_exact(k_ref, size - k_ref, k_check, size - k_check)})

  cell_verdict = max((r["verdict"] for r in per_cell), key=VERDICTS.index)
  rows = [{"name": "pooled success difference", "kind": "equivalence",
           "value": outcomes["success_difference"], "interval": list(pooled),
           "margin": t.success_margin, "verdict": equivalence(pooled, t.success_margin)},
          {"name": "per-cell success differences", "kind": "equivalence", "value": None,
           "interval": None, "margin": None, "verdict": cell_verdict},
          {"name": "McNemar p, success (paired)", "kind": "difference",
           "value": outcomes["mcnemar_p"], "interval": None, "margin": t.mcnemar_alpha,
           "verdict": "pass" if outcomes["mcnemar_p"] >= t.mcnemar_alpha else "fail"}]
  rows += [{"name": f"median difference, {k.replace('_', ' ')}", "kind": "equivalence",
            "value": d.get("median"), "interval": d["median_interval"], "margin": d["margin"],
            "verdict": d["verdict"]} for k, d in differences.items()]
  for r in rows:
    r["passed"] = r["verdict"] == "pass"
  verdict = max((r["verdict"] for r in rows), key=VERDICTS.index)
  return {"n_samples": n, "outcomes": outcomes, "differences": differences, "cells": per_cell,
          "checks": rows, "verdict": verdict, "passed": verdict == "pass",
          "thresholds": dict(dataclasses.asdict(t), per_test_alpha=a, per_cell_alpha=a_cell)}


def _finite(x: float) -> float | None:
  """A JSON-safe bound: None for an infinite one."""
  return float(x) if math.isfinite(x) else None


# --- the re-run -----------------------------------------------------------------
def rerun(run: SweepRun, episodes: np.ndarray, *, backend: str, overrides: dict,
          batch_size: int, quiet: bool = False) -> EpisodeMetrics | TerrainMetrics:
  """The given episodes of `run` on `backend`, with the physical values `overrides`
  replaced (name -> value), in batches (the last one padded)."""
  exp = run.exp
  parts = []
  for first in range(0, len(episodes), batch_size):
    chunk = episodes[first:first + batch_size]
    gait, ic, physical = run.inputs.take(np.pad(chunk, (0, batch_size - len(chunk)),
                                                mode="edge"))
    physical = physical._replace(**{k: np.full_like(getattr(physical, k), v)
                                    for k, v in overrides.items()})
    # Physical values stay float64 numpy: CPU MuJoCo's per-episode models take them exactly.
    m = exp.run(jax.tree.map(jnp.asarray, gait), jax.tree.map(jnp.asarray, ic), backend,
                run.horizon, physical)
    parts.append([x[:len(chunk)] for x in m])
    if not quiet:
      print(f"  {first + len(chunk)}/{len(episodes)} episodes on {backend}", file=sys.stderr)
  return exp.metrics_type(*(np.concatenate(x) for x in zip(*parts)))


def crosscheck(out_dir, *, samples: int | None = None, seed: int = 0, overrides: dict | None = None,
               batch_size: int | None = None, thresholds: Thresholds = Thresholds(),
               quiet: bool = False, cell: str | None = None) -> dict:
  """Re-runs a seeded sample of a finished sweep on the other backend; writes, returns the result.

  Args:
    out_dir: the sweep's results directory.
    samples: episodes to re-run (default min(64, all)), drawn without replacement.
    seed: seed of the sample.
    overrides: physical values changed on the re-run side only (a negative control:
      the check should then fail); recorded in the report.
    batch_size: episodes per re-run batch (default: the backend's `default_batch_size`).
    cell: sample one grid cell only, named as `NAME=VALUE,...` (e.g. "G=0,spacing=0.6"):
      with the cell's episodes alone the per-cell Fisher test can resolve it.
  """
  run, ds = open_sweep(out_dir)
  cell_values = swept_values(run)
  labels = [cell_label(v) for v in cell_values]
  pool = np.arange(run.n_episodes)
  chosen = None  # the --cell label
  if cell is not None:
    c = find_cell(cell, cell_values)
    chosen, pool = labels[c], pool[c * run.sweep.n_ic:(c + 1) * run.sweep.n_ic]
  n_total = len(pool)
  samples = min(DEFAULT_SAMPLES, n_total) if samples is None else samples
  check_int_range("--samples", samples, 1, n_total)
  check_int_range("--seed", seed, 0, 2**32 - 1)
  overrides = dict(overrides or {})
  reference = backends.get(run.backend)
  rerun_on = backends.get(reference.peer)
  backend = rerun_on.name
  batch_size = rerun_on.default_batch_size(samples) if batch_size is None else batch_size
  check_int_range("--batch-size", batch_size, 1, 10**5)
  episodes = np.sort(np.random.default_rng(seed).choice(pool, samples, replace=False))
  cells = episodes // run.sweep.n_ic
  check_writable(run.dir, "crosscheck: the report's folder")  # before the re-run, not after
  if not quiet:
    print(f"re-running {samples} of {n_total} episodes of {run.dir} ({run.backend}) on "
          f"{backend}", file=sys.stderr)
  start = time.perf_counter()
  check = rerun(run, episodes, backend=backend, overrides=overrides, batch_size=batch_size,
                quiet=quiet)
  wall = time.perf_counter() - start
  ref = saved_metrics(run, ds, episodes)
  steps = samples * run.horizon[0] * run.horizon[1]
  rows = {row.name: row for row in run.exp.metric_rows}
  result = {
      "dataset": str(run.dir / RESULTS), "sweep_source": run.sweep.source,
      "reference_backend": run.backend, "reference_device": ds.attrs["device"],
      "check_backend": backend, "check_device": rerun_on.device_description(),
      "direction": (f"The sweep ran on {reference.label}; its episodes are re-run on "
                    f"{rerun_on.label}" + (" (the reverse of the usual direction)"
                                           if rerun_on.on_device else "")),
      "overrides": overrides, "seed": seed, "n_episodes_in_sweep": run.n_episodes,
      "cell": chosen, "n_episodes_sampled_from": n_total,
      "dt_s": run.sim.sim.dt, "n_cycles": run.sweep.n_cycles, "batch_size": batch_size,
      "profile": run.sweep.profile, "physical_values": _physical_values(run.sweep),
      "wall_s": wall, "check_env_steps_per_s": steps / wall,
      "reference_software": json.loads((run.dir / MANIFEST).read_text())["software"],
      "check_software": software(),
      "paired": {k: _quantity(rows[k]) for k in run.exp.paired},
      **compare(ref, check, cells, labels, thresholds, run.exp.paired)}
  result["episodes"] = [
      {"episode": int(e), "cell": int(e // run.sweep.n_ic), "ic": int(e % run.sweep.n_ic),
       **{f"{k}_{side}": _scalar(getattr(m, k)[i])
          for side, m in (("ref", ref), ("check", check))
          for k in (*OUTCOMES, *run.exp.paired)}}
      for i, e in enumerate(episodes)]
  stem = "crosscheck" + "".join(f"_{k}={v:g}" for k, v in sorted(overrides.items()))
  if chosen is not None:
    stem += "_cell_" + chosen.replace(", ", "_")
  result["report"] = str(run.dir / f"{stem}.md")
  write_text(run.dir / f"{stem}.json", json.dumps(result, indent=1, allow_nan=False, default=str))
  write_text(run.dir / f"{stem}.md", report(result))
  return result


def _physical_values(sweep) -> dict:
  """Each physical value the sweep ran with: a number, or the sorted list of its grid's."""
  physical = sweep.physical()
  out = {}
  for name in physical._fields:
    values = np.unique(np.asarray(getattr(physical, name), float))
    out[name] = float(values[0]) if values.size == 1 else values.tolist()
  return out


def _quantity(row) -> str:
  """A paired quantity's name in the report: its long name, with its units where they say
  more than "1" or "cycles"."""
  return row.long_name + ("" if row.units in ("1", "cycles") else f", {row.units}")


def _scalar(x):
  """A JSON-safe Python scalar: bools and finite floats as they are, inf and nan as None."""
  x = x.item()
  return x if isinstance(x, bool) or math.isfinite(x) else None


def summary(result: dict) -> dict:
  """The result without its per-episode rows (what `--json` prints)."""
  return {k: v for k, v in result.items() if k != "episodes"}


def _fmt(x, digits: int = 3) -> str:
  return "-" if x is None else f"{x:.{digits}g}" if isinstance(x, float) else str(x)


def report(result: dict) -> str:
  """The markdown report of a cross-check result."""
  r, o = result, result["outcomes"]
  verdict = {"pass": "PASS: the backends agree within the margins",
             "unresolved": "INCONCLUSIVE: the sample cannot show agreement within the margins",
             "fail": "FAIL: the backends disagree"}[r["verdict"]]
  lines = [f"# Cross-check of {r['dataset']}: {verdict}", "",
           f"{r['direction']}: {r['n_samples']} of {r['n_episodes_sampled_from']} "
           + (f"episodes of cell {r['cell']} " if r["cell"] else "episodes ")
           + f"(sample seed {r['seed']}), {r['n_cycles']} cycles, "
           f"dt {r['dt_s'] * 1e3:g} ms, profile {r['profile']!r}.",
           f"Reference: {r['reference_backend']} ({r['reference_device']}); re-run: "
           f"{r['check_backend']} ({r['check_device']}), batch {r['batch_size']}, "
           f"{r['wall_s']:.1f} s ({r['check_env_steps_per_s']:.3g} env-steps/s).", ""]
  if r["overrides"]:
    lines += ["**The re-run side's robot was changed** (`--override`): "
              + ", ".join(f"{k} = {v:g}" for k, v in r["overrides"].items())
              + ". Disagreement is the expected result.", ""]
  lines += ["| check | estimate | interval | margin | verdict |", "| --- " * 5 + "|"]
  for c in r["checks"]:
    if c["interval"] is None:  # McNemar, the per-cell rows, or a quantity without pairs
      interval = "no pairs" if c["name"].startswith("median") else "-"
    else:
      interval = "[" + ", ".join(_fmt(v) if v is not None else "inf" for v in c["interval"]) + "]"
    margin = ("per cell" if c["margin"] is None else f"p >= {_fmt(c['margin'])}"
              if c["kind"] == "difference" else f"+-{_fmt(c['margin'])}")
    word = c["verdict"] if c["verdict"] == "pass" else f"**{c['verdict']}**"
    lines.append(f"| {c['name']} | {_fmt(c['value'])} | {interval} | {margin} | {word} |")
  lines += ["", "## Outcomes", "", "| outcome | reference | re-run | agreement |",
            "| --- | --- | --- | --- |"]
  for k in OUTCOMES:
    lines.append(f"| {k} | {o[k + '_ref']} | {o[k + '_check']} | {o[k + '_agreement']:.3f} |")
  lines += ["", f"Paired agreement of all three outcomes: {o['agreement']:.3f}. Success on the "
            f"reference only: {o['success_ref_only']}; on the re-run only: "
            f"{o['success_check_only']} (McNemar exact p = {o['mcnemar_p']:.3g}).", "",
            "## Paired differences (re-run minus reference)", "",
            "| quantity | pairs | higher / lower | median | 10 % | 90 % | median abs | 90 % abs "
            "| max abs | sign test p |", "| --- " * 10 + "|"]
  first, *others = r["paired"]
  names = {first: f"{r['paired'][first]}, relative to the pair's mean",
           **{k: f"{r['paired'][k]} (both succeeded)" for k in others}}
  for key, d in r["differences"].items():
    lines.append(f"| {names[key]} | {d['n']} | {d.get('n_higher', 0)} / {d.get('n_lower', 0)} | "
                 + " | ".join(_fmt(d.get(k)) for k in ("median", "p10", "p90", "median_abs",
                                                       "p90_abs", "max_abs", "sign_test_p"))
                 + " |")
  lines += ["", "## Traverse probability per cell", "",
            "| cell | sampled | reference | re-run | difference interval | margin | verdict |",
            "| --- " * 7 + "|"]
  for c in r["cells"]:
    lo, hi = c["difference_interval"]
    lines.append(f"| {c['label']} | {c['n']} | {c['traverse_ref']:.2f} | "
                 f"{c['traverse_check']:.2f} | [{lo:.3f}, {hi:.3f}] | +-{c['margin']:.3f} | "
                 f"{c['verdict']} |")
  t = r["thresholds"]
  lines += ["", "Margins and their reasons: `mjx_sidewind.crosscheck.Thresholds`. Each check is "
            f"a pair of one-sided tests: its {1 - 2 * t['per_test_alpha']:.3g} interval inside "
            f"the margin passes (a family-wise {t['alpha']:g} over the equivalence tests; per "
            f"cell {1 - 2 * t['per_cell_alpha']:.4g}), entirely outside fails, across it is "
            "unresolved (more samples resolve it). A cell's margin is the larger of the pooled "
            "one and the difference its few episodes can show. Every sampled episode: the "
            "JSON beside this file.", ""]
  return "\n".join(lines)
