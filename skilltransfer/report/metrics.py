"""Transfer metrics on evaluation curves, with stratified-bootstrap confidence intervals.

Read top to bottom: per-run metrics on one curve, then aggregates across seeds, then the
bootstrap, then `compare`, which computes every metric per arm.

Conventions:

- A curve is `steps` (env steps, increasing) and `returns` (mean evaluation return at each step).
- Aggregates reduce over axis 0, the seed axis, so the same function serves a plain vector of
  per-seed scores and a bootstrap batch of shape `(seeds, reps, ...)`.
- Bootstrap: "stratified" means each arm's seeds are resampled separately (with replacement,
  keeping the arm's seed count); two-arm metrics resample both arms independently. Intervals are
  95% percentile intervals. With rliable installed, the IQM and the probability of improvement
  use rliable's `get_interval_estimates` (the field's reference implementation); everything else,
  and everything when rliable is missing, uses the numpy bootstrap below. The engine is recorded
  in the result.
- Determinism: every (arm, metric) gets its own random stream derived from `seed` and its names,
  so identical inputs and seed give identical numbers, and adding an arm leaves the others alone.
"""

from __future__ import annotations

import contextlib
import math
import zlib
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from skilltransfer.errors import UserError
from skilltransfer.report.runs import SCRATCH, Run, align_curves
from skilltransfer.report.stats import holm, sample_sd, sign_flip_test, two_sample_test

CONFIDENCE = 0.95
# Default threshold: this fraction of the way from the scratch arm's first-evaluation IQM to its
# final IQM. For returns that start near 0 it is 90% of the final IQM; measured from the start,
# it also means something for negative returns (90% of -400 would lie above -400).
THRESHOLD_FRACTION = 0.9

# ---------------------------------------------------------------------------------------------
# Per-run metrics: one curve in, one number out.


def jumpstart(returns: np.ndarray) -> float:
    """Return at the first evaluation: `returns[0]` (before or right after the first updates)."""
    return float(returns[0])


def final(returns: np.ndarray) -> float:
    """Return at the last evaluation: `returns[-1]`."""
    return float(returns[-1])


def auc(steps: np.ndarray, returns: np.ndarray) -> float:
    """Area under the curve over env steps, divided by the step span, so it reads as a return.

    `auc = sum_i (s[i+1] - s[i]) * (r[i] + r[i+1]) / 2 / (s[-1] - s[0])`, the trapezoid rule:
    the curve's mean return over training. A constant curve c has auc c; a line from 0 to 1 has
    0.5. The transfer ratio is unaffected by the normalisation (both arms share the span). A
    single evaluation spans no steps; its auc is that return.
    """
    steps, returns = np.asarray(steps, float), np.asarray(returns, float)
    span = steps[-1] - steps[0]
    if span == 0:
        return float(returns[0])
    area = np.sum(np.diff(steps) * (returns[1:] + returns[:-1]) / 2)
    return float(area / span)


def learning_auc(steps: np.ndarray, returns: np.ndarray) -> float:
    """`auc` without the evaluation at env step 0, the AUC every report uses.

    At step 0 no arm has learnt anything yet: that point measures the initialisation, which the
    jumpstart reports on its own. Left in, it would credit a transferred arm twice for where it
    started. Over the remaining evaluations the trapezoid rule and normalisation are `auc`'s.
    """
    steps, returns = np.asarray(steps, float), np.asarray(returns, float)
    later = steps > 0
    return auc(steps[later], returns[later]) if later.any() else auc(steps, returns)


def time_to_threshold(steps: np.ndarray, returns: np.ndarray, threshold: float) -> float:
    """Env steps at which the curve first reaches `threshold`; `math.inf` if it never does.

    Between evaluations the curve is taken as linear, so with `i` the first evaluation where
    `r[i] >= threshold`: `s[i-1] + (threshold - r[i-1]) / (r[i] - r[i-1]) * (s[i] - s[i-1])`.
    If the first evaluation already reaches it, the answer is `s[0]`.
    """
    reached = np.flatnonzero(np.asarray(returns) >= threshold)
    if len(reached) == 0:
        return math.inf
    i = int(reached[0])
    if i == 0:
        return float(steps[0])
    s0, s1, r0, r1 = float(steps[i - 1]), float(steps[i]), float(returns[i - 1]), float(returns[i])
    return s0 + (threshold - r0) / (r1 - r0) * (s1 - s0)  # r1 >= threshold > r0, so r1 > r0


# ---------------------------------------------------------------------------------------------
# Aggregates across seeds (axis 0).


def mean(values: np.ndarray) -> np.ndarray | float:
    """Mean across seeds: `sum(x) / n`."""
    return np.mean(values, axis=0)


def iqm(values: np.ndarray) -> np.ndarray | float:
    """Interquartile mean across seeds: the mean of what is left after sorting and dropping
    `floor(n / 4)` values from each end (a 25% trimmed mean, as rliable and scipy define it).

    For 4 seeds that keeps the middle 2, for 5 the middle 3, for 3 or fewer all of them.
    """
    values = np.sort(np.asarray(values, float), axis=0)
    cut = int(0.25 * values.shape[0])
    return np.mean(values[cut : values.shape[0] - cut], axis=0)


def median_time(times: np.ndarray) -> np.ndarray | float:
    """Median across seeds of the per-seed time to threshold, where never is `inf`.

    `inf` sorts above every step count, so the median is `inf` exactly when at least half of the
    seeds never reach the threshold (for an even count, one of the two middle values is `inf`).
    A mean would be `inf` if any one seed failed; the median says when a typical seed gets there.
    """
    return np.median(times, axis=0)


def transfer_ratio(auc_arm: np.ndarray | float, auc_scratch: np.ndarray | float) -> Any:
    """Relative AUC gain over scratch: `(auc_arm - auc_scratch) / |auc_scratch|`.

    0 means no gain, 0.25 means 25% more area, -1 means zero area against a positive baseline.
    Undefined (`nan`) when the scratch AUC is 0.
    """
    auc_arm, auc_scratch = np.asarray(auc_arm, float), np.asarray(auc_scratch, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = (auc_arm - auc_scratch) / np.abs(auc_scratch)
    ratio = np.where(auc_scratch == 0, np.nan, ratio)
    return float(ratio) if ratio.ndim == 0 else ratio


def probability_of_improvement(x_scores: np.ndarray, y_scores: np.ndarray) -> Any:
    """`P(X > Y) + 0.5 * P(X = Y)` for a random seed of X against a random seed of Y.

    Counted over all `n * m` pairs (the Mann-Whitney U statistic divided by `n * m`), as rliable
    defines it: 1 when every X beats every Y, 0.5 for identical samples, 0 when every Y wins.
    """
    x = np.asarray(x_scores, float)[:, None]  # (n, 1, ...) against (1, m, ...)
    y = np.asarray(y_scores, float)[None, :]
    wins = np.mean(x > y, axis=(0, 1)) + 0.5 * np.mean(x == y, axis=(0, 1))
    return float(wins) if np.ndim(wins) == 0 else wins


# ---------------------------------------------------------------------------------------------
# Stratified bootstrap.


def stratified_bootstrap(
    statistic: Callable[..., Any],
    samples: Sequence[np.ndarray],
    reps: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Bootstrap replicates of `statistic(*samples)`, shape `(reps, ...)`.

    Each sample (one arm's per-seed values, seeds on axis 0) is resampled on its own: `n` draws
    with replacement from its `n` seeds, `reps` times, giving an array `(n, reps, ...)` on which
    `statistic` reduces axis 0, all replicates at once.
    """
    resampled = [
        sample[rng.integers(0, len(sample), size=(len(sample), reps))] for sample in samples
    ]
    return np.asarray(statistic(*resampled))


def percentile_interval(
    replicates: np.ndarray, confidence: float = CONFIDENCE
) -> tuple[np.ndarray, np.ndarray]:
    """The `(1 - confidence) / 2` and `(1 + confidence) / 2` percentiles over axis 0.

    Linear interpolation between order statistics, as numpy and rliable (through arch) do.
    Between two `inf` replicates (time to threshold) that interpolation gives `nan` (inf - inf);
    the bound there is `inf`.
    """
    tail = 100 * (1 - confidence) / 2
    with np.errstate(invalid="ignore"):
        low, high = np.percentile(replicates, [tail, 100 - tail], axis=0)
    if not np.isnan(replicates).any():
        low, high = np.where(np.isnan(low), np.inf, low), np.where(np.isnan(high), np.inf, high)
    return low, high


def iqm_band(
    curves: np.ndarray, reps: int = 2000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IQM across seeds at each evaluation of `curves[seed, step]`, and its 95% interval."""
    rng = np.random.default_rng([seed, zlib.crc32(b"iqm_band")])
    low, high = percentile_interval(stratified_bootstrap(iqm, [curves], reps, rng))
    return np.asarray(iqm(curves)), low, high


def _rng(seed: int, arm: str, metric: str) -> np.random.Generator:
    """The random stream for one (arm, metric): crc32 is stable across processes, unlike hash."""
    return np.random.default_rng([seed, zlib.crc32(f"{arm}\0{metric}".encode())])


@contextlib.contextmanager
def _global_numpy_seed(seed: int, arm: str, metric: str) -> Iterator[None]:
    """Seed numpy's global generator for one block, then restore it.

    rliable 1.2 draws its resampling indices from `np.random` (its `random_state` argument is
    not used for them), so the global state is the only way to make its intervals reproducible.
    """
    state = np.random.get_state()
    np.random.seed([seed, zlib.crc32(f"{arm}\0{metric}".encode())])
    try:
        yield
    finally:
        np.random.set_state(state)


def rliable_version() -> str | None:
    """The installed rliable's version if it imports, else None."""
    try:
        # arch (rliable's bootstrap backend) fails at import on pandas >= 3 with assorted
        # exception types, so any failure here means "not usable".
        from importlib.metadata import version

        import rliable.library  # noqa: F401

        return version("rliable")
    except Exception:
        return None


def _interval(
    statistic: Callable[..., Any],
    samples: Sequence[np.ndarray],
    reps: int,
    seed: int,
    arm: str,
    metric: str,
    rliable_statistic: Callable[..., Any] | None = None,
) -> dict[str, Any]:
    """`{"value": statistic(*samples), "ci": [lo, hi]}`; via rliable when a statistic is given."""
    value = float(statistic(*samples))
    if rliable_statistic is not None:
        from rliable import library as rly

        # rliable wants (runs, tasks) matrices; one task here. A list asks it to resample each
        # array independently (its StratifiedIndependentBootstrap).
        scores = [np.asarray(sample, float)[:, None] for sample in samples]
        with _global_numpy_seed(seed, arm, metric):
            _, intervals = rly.get_interval_estimates(
                {arm: scores if len(scores) > 1 else scores[0]},
                lambda *m: np.array([rliable_statistic(*m)]),
                reps=reps,
                confidence_interval_size=CONFIDENCE,
            )
        low, high = float(intervals[arm][0, 0]), float(intervals[arm][1, 0])
    else:
        replicates = stratified_bootstrap(statistic, samples, reps, _rng(seed, arm, metric))
        low, high = (float(bound) for bound in percentile_interval(replicates))
    return {"value": value, "ci": [low, high]}


# ---------------------------------------------------------------------------------------------
# Every metric for every arm.


def compare(
    runs_by_arm: dict[str, list[Run]],
    threshold: float | None = None,
    reps: int = 2000,
    seed: int = 0,
    engine: str = "auto",
) -> dict[str, Any]:
    """Compute every metric per arm with 95% stratified-bootstrap intervals, and the paired
    comparisons between arms with permutation-test p-values, Holm-corrected.

    Curves are first aligned onto the scratch arm's evaluation grid (`align_curves`). Per arm:

    - `role`: scratch, transferred, frozen or control (see `runs.ROLES`);
    - `jumpstart`, `auc`: mean across seeds of the per-seed value; the AUC leaves out the
      step-0 evaluation (`learning_auc`);
    - `final`: the final returns: `value`/`mean` with the bootstrap `ci` of the mean, `sd` (sample
      sd, ddof=1), `median`, `iqm` with `iqm_ci`, and `basis` (see `final_returns`);
    - `iqm`: interquartile mean of the final returns;
    - `time_to_threshold`: median across seeds (see `median_time`); the threshold defaults to
      90% of the way from scratch's first- to its final-evaluation IQM (90% of the final IQM
      when returns start at 0) and is held fixed inside the bootstrap;
    - every arm but scratch also gets `transfer_ratio` (of the seed-mean AUCs) and
      `probability_of_improvement` of their final returns over scratch's; both resample both
      arms; a transferred arm with a frozen arm of the same source gets `fine_tune_gain`.

    `comparisons` lists each transferred arm against scratch, its frozen arm and every control,
    on `final` and `auc` (see `comparisons`).

    `engine` is "auto" (rliable if it imports), "rliable" or "numpy". Values may be `inf`
    (never reached) or `nan` (undefined); `document.to_json` writes those as "inf" and null.
    """
    if engine not in ("auto", "rliable", "numpy"):
        raise UserError(f"unknown bootstrap engine '{engine}'; valid: auto, numpy, rliable")
    version = rliable_version() if engine in ("auto", "rliable") else None
    if engine == "rliable" and version is None:
        raise UserError("bootstrap engine 'rliable' requested but rliable does not import")
    use_rliable = version is not None

    grid, curves = align_curves(runs_by_arm)
    finals, basis = final_returns(runs_by_arm, curves)
    if threshold is None:
        start, end = float(iqm(curves[SCRATCH][:, 0])), float(iqm(curves[SCRATCH][:, -1]))
        threshold = start + THRESHOLD_FRACTION * (end - start)
        rule = (
            f"{THRESHOLD_FRACTION:.0%} of the way from the scratch arm's first to its final "
            "evaluation IQM"
        )
    else:
        rule = "given"
    aucs = {
        arm: np.array([learning_auc(grid, row) for row in curve]) for arm, curve in curves.items()
    }

    arms: dict[str, Any] = {}
    for arm, curve in curves.items():
        runs = runs_by_arm[arm]
        scores = {
            "jumpstart": curve[:, 0],
            "final": finals[arm],
            "auc": aucs[arm],
            "time_to_threshold": np.array([time_to_threshold(grid, r, threshold) for r in curve]),
        }
        entry: dict[str, Any] = {
            "role": runs[0].role,
            "runs": [str(run.path) for run in runs],
            "seeds": [run.seed for run in runs],
            "source": runs[0].source,
        }
        for metric in ("jumpstart", "final", "auc"):
            entry[metric] = _interval(mean, [scores[metric]], reps, seed, arm, metric)
        entry["iqm"] = _interval(
            iqm, [finals[arm]], reps, seed, arm, "iqm", _rliable_iqm() if use_rliable else None
        )
        entry["final"].update(_summary(finals[arm]), iqm_ci=entry["iqm"]["ci"], basis=basis)
        entry["time_to_threshold"] = _interval(
            median_time, [scores["time_to_threshold"]], reps, seed, arm, "time_to_threshold"
        )
        if arm != SCRATCH:
            entry["transfer_ratio"] = _interval(
                lambda a, s: transfer_ratio(mean(a), mean(s)),
                [aucs[arm], aucs[SCRATCH]],
                reps,
                seed,
                arm,
                "transfer_ratio",
            )
            entry["probability_of_improvement"] = _interval(
                probability_of_improvement,
                [finals[arm], finals[SCRATCH]],
                reps,
                seed,
                arm,
                "probability_of_improvement",
                _rliable_poi() if use_rliable else None,
            )
        entry["per_seed"] = {name: values.tolist() for name, values in scores.items()}
        arms[arm] = entry

    pairs = comparison_pairs(arms)
    scored = {"final": finals, "auc": aucs}
    seeds = {arm: entry["seeds"] for arm, entry in arms.items()}
    found = [
        compare_two(a, b, metric, scored[metric], seeds, reps, seed)
        for a, b in pairs
        for metric in ("final", "auc")
    ]
    for comparison, adjusted in zip(found, holm([c["p"] for c in found]), strict=True):
        comparison["p_holm"] = adjusted
        if arms[comparison["b"]]["role"] == "frozen" and comparison["metric"] == "auc":
            arms[comparison["a"]]["fine_tune_gain"] = {
                "value": comparison["difference"],
                "ci": comparison["ci"],
                "p_holm": adjusted,
                "frozen": comparison["b"],
            }

    return {
        "task": runs_by_arm[SCRATCH][0].task,
        "threshold": {"value": float(threshold), "rule": rule},
        "bootstrap": {
            "method": "stratified percentile bootstrap over seeds (each arm resampled separately)",
            "confidence": CONFIDENCE,
            "reps": reps,
            "seed": seed,
            "engine": (
                f"rliable {version} for iqm and probability_of_improvement, numpy for the rest"
                if use_rliable
                else "numpy"
            ),
        },
        "final_basis": basis,
        "auc_rule": "trapezoid over the evaluations after env step 0, divided by their step span",
        "eval_env_steps": grid.tolist(),
        "arms": arms,
        "comparisons": found,
        "comparison_rule": (
            "difference of means (a - b); paired by seed when both arms ran the same seeds "
            "(sign-flip permutation test), else unpaired (two-sample permutation test); two-sided; "
            "p_holm: Holm-corrected over every comparison in this report"
        ),
    }


def final_returns(
    runs_by_arm: dict[str, list[Run]], curves: dict[str, np.ndarray]
) -> tuple[dict[str, np.ndarray], str]:
    """Each arm's per-seed final returns, and which evaluation they come from.

    The final evaluation (final_eval.json, many episodes of the final policy) when every run of
    the report has one; otherwise the last point of each curve for all of them, so that no
    comparison sets one kind of number against the other.
    """
    runs = [run for group in runs_by_arm.values() for run in group]
    if all(run.final_eval is not None for run in runs):
        episodes = sorted({int(run.final_eval["episodes"]) for run in runs if run.final_eval})
        counts = "/".join(map(str, episodes))
        finals = {
            arm: np.array([float(run.final_eval["return_mean"]) for run in group if run.final_eval])
            for arm, group in runs_by_arm.items()
        }
        return finals, f"final evaluation ({counts} episodes per run)"
    return (
        {arm: curve[:, -1] for arm, curve in curves.items()},
        "last evaluation of the curve (some runs have no final evaluation)",
    )


def _summary(values: np.ndarray) -> dict[str, Any]:
    """Point summaries of one arm's per-seed values; sd is the sample sd (ddof=1)."""
    return {
        "mean": float(np.mean(values)),
        "sd": sample_sd(values),
        "median": float(np.median(values)),
        "iqm": float(iqm(values)),
        "n": int(len(values)),
    }


def comparison_pairs(arms: dict[str, Any]) -> list[tuple[str, str]]:
    """(transferred arm, baseline) pairs: scratch, the frozen arm of the same source, each
    control. Controls and frozen arms are baselines, never compared as treatments."""
    pairs = []
    for arm, entry in arms.items():
        if entry["role"] != "transferred":
            continue
        pairs.append((arm, SCRATCH))
        for other, baseline in arms.items():
            same_source = baseline["source"] == entry["source"]
            if (baseline["role"] == "frozen" and same_source) or baseline["role"] == "control":
                pairs.append((arm, other))
    return pairs


def compare_two(
    a: str,
    b: str,
    metric: str,
    scores: dict[str, np.ndarray],
    seeds: dict[str, list[int]],
    reps: int,
    seed: int,
) -> dict[str, Any]:
    """Arm `a` against arm `b` on one per-seed metric: the difference of means, its 95%
    bootstrap interval and a two-sided permutation test; paired when the seeds match."""
    x, y = scores[a], scores[b]
    rng = _rng(seed, f"{a}\0{b}", metric)
    paired = sorted(seeds[a]) == sorted(seeds[b])
    if paired:
        by_seed = dict(zip(seeds[b], y, strict=True))
        differences = x - np.array([by_seed[s] for s in seeds[a]])
        replicates = stratified_bootstrap(mean, [differences], reps, rng)
        test = sign_flip_test(differences)
    else:
        replicates = stratified_bootstrap(lambda u, v: mean(u) - mean(v), [x, y], reps, rng)
        test = two_sample_test(x, y)
    low, high = percentile_interval(replicates)
    return {
        "a": a,
        "b": b,
        "metric": metric,
        "difference": float(np.mean(x) - np.mean(y)),
        "ci": [float(low), float(high)],
        "p": test["p"],
        "p_holm": math.nan,  # set once every comparison is known
        "n_a": int(len(x)),
        "n_b": int(len(y)),
        "paired": paired,
        "test": test["method"],
    }


def _rliable_iqm() -> Callable[[np.ndarray], float]:
    """rliable's IQM on a (runs, tasks) matrix."""
    from rliable import metrics as rly_metrics

    return rly_metrics.aggregate_iqm


def _rliable_poi() -> Callable[[np.ndarray, np.ndarray], float]:
    """rliable's probability of improvement on two (runs, tasks) matrices."""
    from rliable import metrics as rly_metrics

    return rly_metrics.probability_of_improvement
