"""The statistics the leaderboard cites: means over seeds with their intervals, and the samples
a training curve needs to reach a target.

- Every mean over seeds carries a 95% Student-t confidence interval (:func:`mean_ci`): at the
  3 to 5 seeds we run it keeps its level (``tests/unit/test_statistics.py`` simulates it on
  normal and heavy-tailed values), where a percentile bootstrap (:func:`bootstrap_ci`, kept
  to show it) covers about 74% at 3 seeds; with one seed there is no interval.
- A ratio of two positive quantities paired by seed (a claim's) has a paired t-interval on
  the per-seed log ratios (:func:`paired_ratio_ci`).
- Across tasks, scores are aggregated with a geometric mean and a stratified bootstrap
  (seeds resampled within each task), as rliable does (:func:`geometric_mean_ci`).
"""
from __future__ import annotations

import inspect
import math
from dataclasses import dataclass
from typing import Callable, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np
from scipy.stats import bootstrap
from scipy.stats import t as t_dist

CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 9999
#: seed of every bootstrap: the same results file always gives the same intervals
BOOTSTRAP_SEED = 0
_RNG_ARG = "rng" if "rng" in inspect.signature(bootstrap).parameters else "random_state"

class Estimate(NamedTuple):
    """A mean over seeds and its 95% confidence interval (NaN bounds with one seed)."""

    mean: float
    lo: float = math.nan
    hi: float = math.nan
    n: int = 0

    @property
    def has_interval(self) -> bool:
        return math.isfinite(self.lo) and math.isfinite(self.hi)


NO_ESTIMATE = Estimate(math.nan)


def _bootstrap(samples: Sequence[np.ndarray], statistic: Callable[..., np.ndarray]) -> Tuple[float, float]:
    rng = {_RNG_ARG: np.random.default_rng(BOOTSTRAP_SEED)}
    res = bootstrap(tuple(samples), statistic, n_resamples=BOOTSTRAP_RESAMPLES, vectorized=True, axis=-1,
                    confidence_level=CONFIDENCE, method="percentile", **rng)
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _finite(values: Sequence[Optional[float]]) -> np.ndarray:
    return np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)


def _without_spread(x: np.ndarray) -> Optional[Estimate]:
    """The estimate of values that need no interval: none, one (no interval) or all equal (the
    value itself); None where they spread."""
    if x.size == 0:
        return NO_ESTIMATE
    mean = float(x.mean())
    if x.size < 2:
        return Estimate(mean, n=1)
    if np.all(x == x[0]):
        return Estimate(mean, mean, mean, x.size)
    return None


def t_half_width(x: np.ndarray) -> float:
    """Half the width of the 95% Student-t interval of the mean of ``x`` (at least 2 values)."""
    return float(t_dist.ppf(0.5 + CONFIDENCE / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))


def mean_ci(values: Sequence[Optional[float]], floor: Optional[float] = None) -> Estimate:
    """Mean of ``values`` (one per seed; None and non-finite ones left out) with its 95%
    Student-t interval, mean +- t(0.975, n - 1) s / sqrt(n); no interval for fewer than two
    values, the value itself where they do not vary. ``floor``: the least value the quantity
    can take (0 for a cost ratio or a sample count); the interval is cut there, which keeps
    its coverage."""
    x = _finite(values)
    few = _without_spread(x)
    if few is not None:
        return few
    mean, half = float(x.mean()), t_half_width(x)
    lo = mean - half if floor is None else max(mean - half, float(floor))
    return Estimate(mean, lo, mean + half, int(x.size))


def bootstrap_ci(values: Sequence[float]) -> Estimate:
    """Mean of ``values`` (one per seed) with its 95% percentile-bootstrap interval; no
    interval for fewer than two finite values. Deterministic (seed :data:`BOOTSTRAP_SEED`).
    At 3 to 5 seeds it covers far less than 95%: the reports use :func:`mean_ci`."""
    x = _finite(values)
    few = _without_spread(x)
    if few is not None:
        return few
    lo, hi = _bootstrap([x], lambda s, axis=-1: np.mean(s, axis=axis))
    return Estimate(float(x.mean()), lo, hi, x.size)


def paired_ratio_ci(agent: Mapping[int, float], baseline: Mapping[int, float]) -> Estimate:
    """The ratio of two positive quantities (costs, errors) paired by seed: the geometric mean
    over the seeds both sides have of agent / baseline, with a 95% paired t-interval on the
    per-seed log ratios, exponentiated; no interval for fewer than two common seeds.

    Why this interval: every agent of an entry shares the seed's evaluation episodes, so a
    seed's episodes weigh on both sides and pairing takes them out; the log makes a seed
    that costs several times the others one large difference instead of a ratio pulled by
    it; and at the 3 to 5 seeds we run a percentile bootstrap cannot reach its level (at 3
    seeds its interval is the seeds' range, which covers about 74% of the time), while the t
    interval keeps its level on normal or heavy-tailed symmetric log ratios
    (``tests/unit/test_statistics.py`` measures the coverage). It cannot see a failure mode rarer
    than one seed in n: a method that fails on a seed in five looks fine at three seeds in half
    the draws; the tables show each side's worst seed beside it."""
    seeds = sorted(set(agent) & set(baseline))
    a = np.asarray([agent[s] for s in seeds], dtype=float)
    b = np.asarray([baseline[s] for s in seeds], dtype=float)
    if a.size == 0 or np.any(a <= 0) or np.any(b <= 0) or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return NO_ESTIMATE
    d = np.log(a) - np.log(b)
    mean = float(np.exp(d.mean()))
    if d.size < 2:
        return Estimate(mean, n=1)
    half = t_half_width(d)
    return Estimate(mean, float(np.exp(d.mean() - half)), float(np.exp(d.mean() + half)), int(d.size))


def pointwise_ci(runs: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Per column of ``runs`` (seeds, points), the 95% bootstrap interval of the mean over seeds."""
    runs = np.asarray(runs, dtype=float)
    res = bootstrap((runs,), lambda s, axis=-1: np.mean(s, axis=axis), n_resamples=BOOTSTRAP_RESAMPLES,
                    vectorized=True, axis=0, confidence_level=CONFIDENCE, method="percentile",
                    **{_RNG_ARG: np.random.default_rng(BOOTSTRAP_SEED)})
    lo, hi = np.asarray(res.confidence_interval.low), np.asarray(res.confidence_interval.high)
    constant = np.all(runs == runs[:1], axis=0)  # no spread: the interval is the value itself
    mean = runs.mean(0)
    return np.where(constant, mean, lo), np.where(constant, mean, hi)


def geometric_mean_ci(per_task: Sequence[Sequence[float]]) -> Estimate:
    """Geometric mean over tasks of each task's mean over seeds, with a stratified bootstrap
    interval: seeds are resampled within each task (scipy resamples each sample on its own),
    tasks with one seed enter as constants. ``n`` is the number of tasks."""
    samples = [np.asarray([v for v in s if math.isfinite(v)], dtype=float) for s in per_task]
    samples = [s for s in samples if s.size]
    if not samples or any(np.any(s < 0) for s in samples):
        return NO_ESTIMATE
    with np.errstate(divide="ignore"):
        log_means = [float(np.log(s.mean())) for s in samples]
    mean = float(np.exp(np.mean(log_means)))
    varying = [i for i, s in enumerate(samples) if s.size >= 2 and not np.all(s == s[0])]
    if not varying:
        spread = any(s.size >= 2 for s in samples)
        return Estimate(mean, mean if spread else math.nan, mean if spread else math.nan, len(samples))
    fixed = sum(v for i, v in enumerate(log_means) if i not in varying)

    def statistic(*resampled: np.ndarray, axis: int = -1) -> np.ndarray:
        with np.errstate(divide="ignore"):
            logs = sum(np.log(np.mean(r, axis=axis)) for r in resampled)
        return np.exp((logs + fixed) / len(samples))

    lo, hi = _bootstrap([samples[i] for i in varying], statistic)
    return Estimate(mean, lo, hi, len(samples))


# -- training curves ----------------------------------------------------------------
Curve = Tuple[Tuple[float, float], ...]


def samples_to_reach(curve: Sequence[Tuple[float, float]], target: float) -> Optional[float]:
    """Samples of the first point of ``curve`` from which its return stays >= ``target`` (every
    later point is at or above it too); None when its last point is below. A curve that crosses
    the target and falls back has not reached it there: a seed that crosses by 0.01 and then
    falls far below would otherwise count as done."""
    first: Optional[float] = None
    for n, ret in curve:
        if ret < target:
            first = None
        elif first is None:
            first = n
    return first


def samples_to_match(curves: Sequence[Sequence[Tuple[float, float]]], reference: float) -> Optional[float]:
    """Mean over seeds of the sample count from which the training curve stays at or above
    ``reference`` (a return, :func:`samples_to_reach`); None when a seed's does not (or there
    are no curves)."""
    firsts = [samples_to_reach(c, reference) for c in curves]
    if not firsts or any(f is None for f in firsts):
        return None
    return float(np.mean(firsts))


@dataclass(frozen=True)
class SamplesToMatch:
    """Samples a training curve needs to reach a target return, per seed and over seeds.

    Attributes:
        per_seed: the sample count from which the curve stays at or above the target
            (:func:`samples_to_reach`), None for a seed whose curve ends below it.
        budget: the most samples any seed's curve covers (its last point).
        estimate: mean over the seeds that reached it, with its bootstrap interval.
    """

    per_seed: Tuple[Optional[float], ...]
    budget: float
    estimate: Estimate

    @property
    def reached(self) -> int:
        return sum(s is not None for s in self.per_seed)

    @property
    def lower_bound(self) -> float:
        """Mean over seeds counting a seed that never reached the target at its budget."""
        return float(np.mean([self.budget if s is None else s for s in self.per_seed]))


def curve_samples_to_match(curves: Sequence[Sequence[Tuple[float, float]]],
                           target: Union[float, Sequence[float]]) -> Optional[SamplesToMatch]:
    """:class:`SamplesToMatch` of the curves (one per seed) at ``target``: one return for every
    curve, or one per curve (each read against its own); None without curves or with a target
    that is not finite."""
    targets = [float(target)] * len(curves) if np.ndim(target) == 0 else [float(t) for t in target]
    if len(targets) != len(curves):
        raise ValueError(f"{len(targets)} targets for {len(curves)} curves")
    pairs = [(c, t) for c, t in zip(curves, targets) if c]
    if not pairs or not all(math.isfinite(t) for _, t in pairs):
        return None
    curves = [c for c, _ in pairs]
    per_seed = tuple(samples_to_reach(c, t) for c, t in pairs)
    budget = max(c[-1][0] for c in curves)
    return SamplesToMatch(per_seed, budget, mean_ci([s for s in per_seed if s is not None], floor=0.0))


__all__ = ["BOOTSTRAP_RESAMPLES", "BOOTSTRAP_SEED", "CONFIDENCE", "NO_ESTIMATE", "Curve", "Estimate", "SamplesToMatch",
           "bootstrap_ci", "curve_samples_to_match", "geometric_mean_ci", "mean_ci", "paired_ratio_ci",
           "pointwise_ci", "samples_to_match", "samples_to_reach", "t_half_width"]
