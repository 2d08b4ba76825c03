"""`mjx-sidewind crosscheck DIR`: a seeded sample of a sweep's episodes re-run on the other backend.

A sweep run in MJX (float32, XLA) is checked against C MuJoCo (float64), or
one run on CPU MuJoCo against MJX; the report says which. Both sides get the
same episode inputs (`SweepRun` rebuilds them from the file and the manifest: they depend
only on seed, cell and IC), model, controller and metrics. Over a 10-cycle
episode with post contacts the two paths diverge chaotically from last-bit
differences at the first step, so single episodes need not agree exactly and
the comparison is of outcomes and statistics:

  * per episode: success, jammed and unstable on both sides; an episode agrees
    when all three do;
  * paired success discordance (McNemar's exact test): is one backend more
    successful than the other on the same episodes?
  * per cell: traverse probability of each side, two-sided Fisher exact test
    (exact for the few episodes a cell gets in a sample);
  * paired differences of speed (relative to the pair's mean), and, where both
    sides succeeded, of cycles to traverse and reorientation: their spread is
    reported, a sign test asks whether one side is systematically higher. On a
    terrain band the same three are progress per cycle, cycles to cross and
    heading deviation (`Experiment.paired`).

Thresholds are `Thresholds` (each field says why its value). The report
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
from mjx_sidewind.stats import fisher_exact, mcnemar_exact
from mjx_sidewind.store import MANIFEST, RESULTS, check_writable
from mjx_sidewind.sweep import (SweepRun, cell_label, find_cell, open_sweep, saved_metrics,
                                swept_values)
from mjx_sidewind.validate import check_int_range
from mjx_sidewind.types import EpisodeMetrics, TerrainMetrics

__all__ = ["OUTCOMES", "DEFAULT_SAMPLES", "Thresholds", "N_TESTS", "PAIRED", "compare", "rerun",
           "crosscheck", "summary", "report"]

OUTCOMES = ("success", "jammed", "unstable")
DEFAULT_SAMPLES = 64


@dataclasses.dataclass(frozen=True)
class Thresholds:
  """What "the backends agree" means; a cross-check passes when every check holds."""

  # Fraction of sampled episodes whose success, jammed and unstable all agree.
  # Chaotic divergence flips episodes that start close to an outcome boundary
  # (grazing a post, crossing in the last cycle); a biased backend flips many.
  # 0.8 leaves one flip in five to chaos, and is still far above the 0.5 that two
  # unrelated coin flips at a traverse probability of 0.5 would agree on.
  min_outcome_agreement: float = 0.8
  # Family-wise false-alarm rate of the statistical tests together: McNemar on the
  # success pairs, a sign test on each of speed, cycles to traverse and
  # reorientation (N_TESTS), each at alpha / N_TESTS; Fisher per cell also
  # divides by the number of cells. 1 %: a check that fails a correct simulator
  # one run in twenty would teach users to ignore it; power comes from the sample.
  alpha: float = 0.01


# Tests sharing `alpha`: McNemar, per-cell Fisher, sign tests of speed, cycles, reorientation.
N_TESTS = 5
# Paired continuous quantities (`Experiment.paired`: at the post row and on flat ground
# these; on a terrain band progress per cycle, cycles to cross, heading deviation): the sign
# test asks whether the re-run is systematically above or below the reference. Their
# magnitudes are reported, not thresholded: the post-row speed is measured from the end of
# cycle 1 to the first post contact, a window that chaotic divergence moves by whole
# samples, so |differences| of tens of per cent are the metric's own spread, not a
# disagreement of the backends.
PAIRED = ex.Experiment.paired


def _distribution(x: np.ndarray) -> dict:
  """Paired differences x (nan: no pair): quantiles, |x| quantiles and a sign test."""
  x = x[np.isfinite(x)]
  if not x.size:
    return {"n": 0, "sign_test_p": 1.0}
  q = lambda v, p: float(np.quantile(v, p))  # noqa: E731
  return {"n": int(x.size), "mean": float(x.mean()), "median": q(x, 0.5), "p10": q(x, 0.1),
          "p90": q(x, 0.9), "median_abs": q(np.abs(x), 0.5), "p90_abs": q(np.abs(x), 0.9),
          "max_abs": float(np.abs(x).max()), "n_higher": int(np.sum(x > 0)),
          "n_lower": int(np.sum(x < 0)),
          "sign_test_p": mcnemar_exact(int(np.sum(x > 0)), int(np.sum(x < 0)))}


def compare(ref: EpisodeMetrics | TerrainMetrics, check: EpisodeMetrics | TerrainMetrics,
            cells: np.ndarray, cell_labels: list[str], thresholds: Thresholds = Thresholds(),
            paired: tuple[str, str, str] = PAIRED) -> dict:
  """Agreement of paired per-episode metrics (numpy, leading sample axis) and the verdict.

  `cells` is each sample's cell index into `cell_labels`; `paired` the speed and the two
  quantities of successful pairs compared (`Experiment.paired`).
  """
  n = int(ref.success.size)
  agree = {k: getattr(ref, k) == getattr(check, k) for k in OUTCOMES}
  all_agree = np.logical_and.reduce(list(agree.values()))
  ref_only = int(np.sum(ref.success & ~check.success))
  check_only = int(np.sum(~ref.success & check.success))
  outcomes = {"agreement": float(all_agree.mean()),
              **{f"{k}_agreement": float(v.mean()) for k, v in agree.items()},
              **{f"{k}_ref": int(getattr(ref, k).sum()) for k in OUTCOMES},
              **{f"{k}_check": int(getattr(check, k).sum()) for k in OUTCOMES},
              "success_ref_only": ref_only, "success_check_only": check_only,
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
  differences = {k: _distribution(v) for k, v in diffs.items()}

  per_cell = []
  for c in np.unique(cells):
    m = cells == c
    k_ref, k_check, size = int(ref.success[m].sum()), int(check.success[m].sum()), int(m.sum())
    per_cell.append({"cell": int(c), "label": cell_labels[c], "n": size,
                     "traverse_ref": k_ref / size, "traverse_check": k_check / size,
                     "success_ref": k_ref, "success_check": k_check,
                     "fisher_p": fisher_exact(k_ref, size - k_ref, k_check, size - k_check)})
  t = thresholds
  a = t.alpha / N_TESTS
  checks = [("outcome agreement", outcomes["agreement"], t.min_outcome_agreement),
            ("McNemar p, success (paired)", outcomes["mcnemar_p"], a),
            ("smallest per-cell Fisher p", min(r["fisher_p"] for r in per_cell),
             a / len(per_cell))]
  checks += [(f"sign test p, {k.replace('_', ' ')}", d["sign_test_p"], a)
             for k, d in differences.items()]
  rows = [{"name": name, "value": value, "op": ">=", "threshold": bound,
           "passed": bool(value >= bound)} for name, value, bound in checks]
  return {"n_samples": n, "outcomes": outcomes, "differences": differences, "cells": per_cell,
          "checks": rows, "passed": all(r["passed"] for r in rows),
          "thresholds": dict(dataclasses.asdict(t), per_test_alpha=a,
                             per_cell_alpha=a / len(per_cell))}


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
  verdict = "PASS" if r["passed"] else "FAIL: the backends disagree"
  lines = [f"# Cross-check of {r['dataset']}: {verdict}", "",
           f"{r['direction']}: {r['n_samples']} of {r['n_episodes_sampled_from']} "
           + (f"episodes of cell {r['cell']} " if r["cell"] else "episodes ")
           + f"(sample seed {r['seed']}), {r['n_cycles']} cycles, "
           f"dt {r['dt_s'] * 1e3:g} ms.",
           f"Reference: {r['reference_backend']} ({r['reference_device']}); re-run: "
           f"{r['check_backend']} ({r['check_device']}), batch {r['batch_size']}, "
           f"{r['wall_s']:.1f} s ({r['check_env_steps_per_s']:.3g} env-steps/s).", ""]
  if r["overrides"]:
    lines += ["**The re-run side's robot was changed** (`--override`): "
              + ", ".join(f"{k} = {v:g}" for k, v in r["overrides"].items())
              + ". Disagreement is the expected result.", ""]
  lines += ["| check | value | threshold | result |", "| --- | --- | --- | --- |"]
  for c in r["checks"]:
    result_word = "pass" if c["passed"] else "**fail**"
    lines.append(f"| {c['name']} | {_fmt(c['value'])} | {c['op']} {_fmt(c['threshold'])} "
                 f"| {result_word} |")
  lines += ["", "## Outcomes", "", "| outcome | reference | re-run | agreement |",
            "| --- | --- | --- | --- |"]
  for k in OUTCOMES:
    lines.append(f"| {k} | {o[k + '_ref']} | {o[k + '_check']} | {o[k + '_agreement']:.3f} |")
  lines += ["", f"Success on the reference only: {o['success_ref_only']}; on the re-run only: "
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
            "| cell | sampled | reference | re-run | Fisher exact p |", "| --- " * 5 + "|"]
  for c in r["cells"]:
    lines.append(f"| {c['label']} | {c['n']} | {c['traverse_ref']:.2f} | "
                 f"{c['traverse_check']:.2f} | {c['fisher_p']:.3g} |")
  lines += ["", "Thresholds and their reasons: `mjx_sidewind.crosscheck.Thresholds`; the per-cell "
            f"tests share a family-wise alpha of {r['thresholds']['alpha']:g} "
            f"({r['thresholds']['per_test_alpha']:.3g} each; per cell "
            f"{r['thresholds']['per_cell_alpha']:.3g}). An exact test on k pairs cannot go below "
            "p = 2^(1-k): small samples can only fail on outcome agreement. Every sampled "
            "episode: the JSON beside this file.", ""]
  return "\n".join(lines)
