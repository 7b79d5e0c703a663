"""Significance tests for comparing two arms: exact permutation tests and Holm's correction.

- Paired (both arms ran the same seeds): the per-seed differences `d` are tested with a
  sign-flip test. Under the null each difference is as likely positive as negative, so every
  one of the 2^n sign patterns is equally likely; the two-sided p-value is the fraction of
  patterns whose |mean| is at least the observed |mean d|. Exact for n <= EXACT_PAIRED_MAX.
- Unpaired (different seed sets): a two-sample permutation test of |mean a - mean b| over
  every split of the pooled values into groups of the original sizes, exact while there are
  at most EXACT_SPLITS_MAX splits.
- Beyond those sizes both use MONTE_CARLO_DRAWS random patterns or splits from a generator
  seeded with MONTE_CARLO_SEED, and report `(1 + hits) / (1 + draws)`, which never reaches 0.
- Holm's step-down correction keeps the family-wise error rate over every comparison of a
  report at the nominal level without assuming the tests are independent.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

EXACT_PAIRED_MAX = 20  # 2^20 sign patterns, counted in chunks
EXACT_SPLITS_MAX = 200_000
MONTE_CARLO_DRAWS = 100_000
MONTE_CARLO_SEED = 0
_CHUNK = 1 << 16
# A permuted statistic equal to the observed one up to rounding counts as "at least as extreme";
# without the slack, sums of the same numbers in another order would miss ties.
_RELATIVE_TIE = 1e-9


def sample_sd(values: Sequence[float] | np.ndarray) -> float:
    """Sample standard deviation (ddof=1: divides by n - 1); nan for fewer than two values."""
    values = np.asarray(values, float)
    return float(np.std(values, ddof=1)) if len(values) > 1 else math.nan


def _at_least(statistics: np.ndarray, observed: float) -> int:
    return int(np.count_nonzero(statistics >= observed - _RELATIVE_TIE * max(1.0, observed)))


def sign_flip_test(differences: Sequence[float] | np.ndarray) -> dict[str, Any]:
    """Two-sided paired permutation test of mean(differences) = 0: `{"p", "method"}`."""
    d = np.asarray(differences, float)
    n = len(d)
    if n == 0:
        return {"p": math.nan, "method": "none (no pairs)"}
    observed = abs(float(d.mean()))
    if n <= EXACT_PAIRED_MAX:
        hits, total = 0, 1 << n
        bits = np.arange(n)
        for start in range(0, total, _CHUNK):
            patterns = np.arange(start, min(start + _CHUNK, total))[:, None]
            signs = 1.0 - 2.0 * ((patterns >> bits) & 1)  # bit k set: flip difference k
            hits += _at_least(np.abs(signs @ d) / n, observed)
        return {"p": hits / total, "method": f"exact sign-flip over all 2^{n} sign patterns"}
    rng = np.random.default_rng(MONTE_CARLO_SEED)
    signs = rng.choice([-1.0, 1.0], size=(MONTE_CARLO_DRAWS, n))
    hits = _at_least(np.abs(signs @ d) / n, observed)
    return {
        "p": (1 + hits) / (1 + MONTE_CARLO_DRAWS),
        "method": f"Monte Carlo sign-flip, {MONTE_CARLO_DRAWS} patterns, seed {MONTE_CARLO_SEED}",
    }


def two_sample_test(
    a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray
) -> dict[str, Any]:
    """Two-sided permutation test of mean(a) = mean(b) for unpaired samples: `{"p", "method"}`."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) == 0 or len(b) == 0:
        return {"p": math.nan, "method": "none (an empty arm)"}
    pooled, n, total = np.concatenate([a, b]), len(a), len(a) + len(b)
    observed = abs(float(a.mean() - b.mean()))
    splits = math.comb(total, n)
    whole = float(pooled.sum())

    def statistic(sums_a: np.ndarray) -> np.ndarray:
        return np.abs(sums_a / n - (whole - sums_a) / (total - n))

    if splits <= EXACT_SPLITS_MAX:
        groups = np.array(list(itertools.combinations(range(total), n)))
        hits = _at_least(statistic(pooled[groups].sum(axis=1)), observed)
        return {"p": hits / splits, "method": f"exact two-sample over all {splits} splits"}
    rng = np.random.default_rng(MONTE_CARLO_SEED)
    order = rng.permuted(np.tile(np.arange(total), (MONTE_CARLO_DRAWS, 1)), axis=1)
    hits = _at_least(statistic(pooled[order[:, :n]].sum(axis=1)), observed)
    return {
        "p": (1 + hits) / (1 + MONTE_CARLO_DRAWS),
        "method": f"Monte Carlo two-sample, {MONTE_CARLO_DRAWS} splits, seed {MONTE_CARLO_SEED}",
    }


def holm(p_values: Sequence[float]) -> list[float]:
    """Holm-adjusted p-values, in the order given.

    Sorted ascending, the k-th smallest (k from 0) of m becomes `(m - k) * p`, then a running
    maximum keeps the adjusted values in the same order as the raw ones, capped at 1. A nan
    (a comparison that could not be tested) stays nan and does not count towards m.
    """
    p = np.asarray(p_values, float)
    adjusted = np.full(len(p), math.nan)
    tested = np.flatnonzero(~np.isnan(p))
    order = tested[np.argsort(p[tested], kind="stable")]
    running = 0.0
    for k, index in enumerate(order):
        running = max(running, min(1.0, (len(order) - k) * float(p[index])))
        adjusted[index] = running
    return adjusted.tolist()
