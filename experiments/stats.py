"""Statistics of the experiment reports: paired bootstrap intervals, Wilson intervals, and the
shares of GET's decision cycles by where their goal came from.

- :func:`paired_difference`: the mean difference ``a - b`` over paired samples (the same seed is
  the same world, start and target for both) with a percentile-BCa bootstrap interval
  (``scipy.stats.bootstrap``, ``paired=True``, fixed seed, 10 000 resamples by default).
- :func:`wilson_interval`: the Wilson score interval of a success rate ``k / n``.
- :func:`goal_shares`: per episode's decision records, the share of decision cycles before the
  target was identified whose goal came from each source (``goal_source`` of GET's records;
  ``recovery`` and the agent's own modes are counted under their mode).
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats


@dataclasses.dataclass(frozen=True)
class Difference:
    """A paired mean difference and its bootstrap interval."""

    mean: float  # mean of a - b
    low: float  # interval bounds (confidence level ``confidence``)
    high: float
    n: int  # pairs
    confidence: float
    a_shorter: int  # pairs with a < b

    @property
    def excludes_zero(self) -> bool:
        return self.low > 0.0 or self.high < 0.0

    def text(self, unit: str = "m", digits: int = 1) -> str:
        f = f"{{:+.{digits}f}}"
        return (f"{f.format(self.mean)} {unit} [{f.format(self.low)}, {f.format(self.high)}]"
                f" ({self.n} pairs)")  # fmt: skip


def paired_difference(
    a: Sequence[float],
    b: Sequence[float],
    confidence: float = 0.95,
    n_resamples: int = 10_000,
    seed: int = 0,
    method: str = "BCa",
) -> Difference:
    """Mean of ``a - b`` over pairs with its bootstrap interval (module docstring).

    ``a`` and ``b`` are aligned by pair (seed); non-finite pairs are an error, not dropped."""
    x, y = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"paired samples must be 1-D of one length, got {x.shape}, {y.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("paired samples must be finite")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    n = int(x.size)
    d = x - y
    if n < 2 or np.all(d == d[0]):
        m = float(d.mean()) if n else math.nan
        return Difference(m, m, m, n, confidence, int(np.sum(d < 0)))
    res = stats.bootstrap(
        (x, y), lambda u, v, axis=-1: np.mean(u - v, axis=axis), paired=True, vectorized=True,
        confidence_level=confidence, n_resamples=n_resamples, method=method,
        rng=np.random.default_rng(seed),
    )  # fmt: skip
    ci = res.confidence_interval
    return Difference(float(d.mean()), float(ci.low), float(ci.high), n, confidence,
                      int(np.sum(d < 0)))  # fmt: skip


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of the success rate ``k / n`` (``(nan, nan)`` for ``n = 0``)."""
    if n < 0 or not 0 <= k <= max(n, 0):
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return math.nan, math.nan
    z = float(stats.norm.ppf(0.5 + confidence / 2))
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def goal_source(record: Mapping[str, Any]) -> str:
    """Where one decision record's goal came from: its ``goal_source`` (GET), else its mode."""
    return str(record.get("goal_source") or record.get("mode") or "")


def goal_shares(records: Iterable[Mapping[str, Any]]) -> tuple[Counter, int]:
    """(counts per goal source, cycles) over the decision cycles before the target was
    identified: the first ``approach`` to the identified target and every later cycle are
    left out (they are the agent's, shared by every method)."""
    counts: Counter = Counter()
    for r in records:
        if r.get("approach") in ("identified", "via"):
            break
        counts[goal_source(r)] += 1
    return counts, sum(counts.values())
