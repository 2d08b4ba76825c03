"""The statistics of episode outcomes: binomial intervals, circular means of angles, exact
tests of paired and per-cell outcomes, equivalence intervals (paired proportions, medians),
and how a mean and its spread read in a table.

Plain numpy (scipy imported on first use, which keeps the command line's start fast); no
simulator imports.
"""

from __future__ import annotations

import math

import numpy as np

from mjx_sidewind.validate import check_range

__all__ = ["MIN_SPREAD_N", "circular_mean_sd", "equivalence", "fisher_exact", "mcnemar_exact",
           "median_interval", "paired_difference_interval", "spread_text", "wilson_interval"]

MIN_SPREAD_N = 3  # a spread (standard deviation) is reported from this many episodes on


def wilson_interval(successes, trials, confidence: float = 0.95):
  """Wilson score interval of a binomial proportion at `confidence` (z the exact normal
  quantile, scipy.stats.norm.ppf), (low, high); (0, 1) for no trials. It always holds the
  observed proportion (at 0 of 3 the formula's low end rounds to 5.6e-17, not 0)."""
  from scipy import stats  # noqa: PLC0415

  check_range("confidence", confidence, 0.0, 1.0, low_inclusive=False, high_inclusive=False)
  z = float(stats.norm.ppf(0.5 + confidence / 2))
  successes, trials = np.asarray(successes, float), np.asarray(trials, float)
  safe = np.maximum(trials, 1.0)
  p = successes / safe
  denom = 1 + z**2 / safe
  centre = (p + z**2 / (2 * safe)) / denom
  half = z * np.sqrt(p * (1 - p) / safe + z**2 / (4 * safe**2)) / denom
  low = np.where(trials > 0, np.minimum(centre - half, p), 0.0)
  high = np.where(trials > 0, np.maximum(centre + half, p), 1.0)
  return np.clip(low, 0, 1), np.clip(high, 0, 1)


def circular_mean_sd(angles_deg) -> tuple[float, float]:
  """Circular mean, wrapped to [-180, 180), and circular standard deviation of the finite
  angles, deg (`scipy.stats.circmean`, `circstd`): 170 and -170 deg average to -180, not 0.
  NaN mean for none; NaN spread below MIN_SPREAD_N angles."""
  from scipy import stats  # noqa: PLC0415

  a = np.asarray(angles_deg, float)
  a = a[np.isfinite(a)]
  if not a.size:
    return float("nan"), float("nan")
  mean = float(stats.circmean(a, high=180.0, low=-180.0))
  sd = float(stats.circstd(a, high=180.0, low=-180.0)) if a.size >= MIN_SPREAD_N else (
      float("nan"))
  return (mean + 180.0) % 360.0 - 180.0, sd


def fisher_exact(a: int, b: int, c: int, d: int) -> float:
  """Two-sided Fisher exact p of the 2x2 table [[a, b], [c, d]] (scipy.stats.fisher_exact)."""
  from scipy import stats  # noqa: PLC0415

  return float(stats.fisher_exact([[a, b], [c, d]])[1])


def mcnemar_exact(b: int, c: int) -> float:
  """Two-sided exact McNemar p for b and c discordant pairs: the binomial test of b of b + c
  at 1/2 (scipy.stats.binomtest), also the sign test; 1 without pairs."""
  from scipy import stats  # noqa: PLC0415

  return 1.0 if b + c == 0 else float(stats.binomtest(b, b + c, 0.5).pvalue)


def paired_difference_interval(check_only: int, ref_only: int, n: int, confidence: float
                               ) -> tuple[float, float]:
  """Confidence interval of the difference of two paired proportions, check minus
  reference, (low, high): of the b = check_only and c = ref_only discordant pairs among n,
  the difference (b - c) / n = (b + c) / n (2 pi - 1) with pi = b / (b + c), pi's Wilson
  interval carried through (conditional on the discordant count, as McNemar's test is);
  (0, 0) without discordant pairs."""
  discordant = check_only + ref_only
  if discordant == 0:
    return 0.0, 0.0
  low, high = wilson_interval(check_only, discordant, confidence)
  scale = discordant / n
  return float(scale * (2 * low - 1)), float(scale * (2 * high - 1))


def median_interval(x, confidence: float) -> tuple[float, float]:
  """Distribution-free confidence interval of the median of x (finite values), (low, high):
  the order statistics k and n + 1 - k with k the largest whose binomial tail
  P(Binom(n, 1/2) < k) stays within (1 - confidence) / 2 (the sign test's interval);
  (-inf, inf) where no k >= 1 does (too few values for that confidence)."""
  from scipy import stats  # noqa: PLC0415

  check_range("confidence", confidence, 0.0, 1.0, low_inclusive=False, high_inclusive=False)
  x = np.sort(np.asarray(x, float)[np.isfinite(x)])
  n = x.size
  if n == 0:
    return -math.inf, math.inf
  tail = (1 - confidence) / 2
  k = int(stats.binom.ppf(tail, n, 0.5)) + 1  # the smallest k with P(B <= k) >= tail, plus 1
  while k >= 1 and stats.binom.cdf(k - 1, n, 0.5) > tail * (1 + 1e-12):
    k -= 1
  if k < 1:
    return -math.inf, math.inf
  return float(x[k - 1]), float(x[n - k])


def equivalence(interval: tuple[float, float], margin: float) -> str:
  """The two one-sided tests' verdict on a (1 - 2 alpha) interval against +-margin: "pass"
  (inside: equivalent within the margin), "fail" (entirely outside: a difference beyond the
  margin) or "unresolved" (it straddles a margin: the sample cannot tell)."""
  low, high = interval
  if -margin <= low and high <= margin:
    return "pass"
  if low > margin or high < -margin:
    return "fail"
  return "unresolved"


def spread_text(mean: float, sd: float, digits: int, unit: str = "") -> str:
  """A summary's mean and spread for a table: "m +- s unit", "m unit (n < 3)" where the
  spread is NaN (fewer than MIN_SPREAD_N episodes), "none" where the mean is (none)."""
  unit = f" {unit}" if unit else ""
  if not math.isfinite(mean):
    return "none"
  if not math.isfinite(sd):
    return f"{mean:.{digits}f}{unit} (n < {MIN_SPREAD_N})"
  return f"{mean:.{digits}f} +- {sd:.{digits}f}{unit}"
