"""Success rates with their uncertainty: the 95 % Wilson score interval, and the rule by which ``dobbe`` calls
two variants different (their intervals do not overlap). Wilson rather than the normal approximation because
the normal interval collapses to zero width at 0/n and n/n, exactly where saturated evaluations sit."""

from __future__ import annotations

import math
from dataclasses import dataclass

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval (Wilson 1927) for ``successes`` out of ``n``; ``(0, 1)`` when ``n`` is 0."""
    if n < 0 or not 0 <= successes <= max(n, 0):
        raise ValueError(f"need 0 <= successes <= n, got {successes}/{n}")
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def episodes_for_half_width(half_width: float, rate: float = 0.5, z: float = Z95) -> int:
    """The fewest episodes whose Wilson interval at ``rate`` is no wider than +-``half_width``."""
    n = 1
    while True:
        lo, hi = wilson(round(rate * n), n, z)
        if (hi - lo) / 2 <= half_width:
            return n
        n += 1


@dataclass(frozen=True)
class Rate:
    successes: int
    episodes: int

    @property
    def rate(self) -> float:
        return self.successes / self.episodes if self.episodes else 0.0

    @property
    def interval(self) -> tuple[float, float]:
        return wilson(self.successes, self.episodes)

    def text(self) -> str:
        lo, hi = self.interval
        return f"{self.successes}/{self.episodes} = {100 * self.rate:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"

    def as_dict(self) -> dict:
        lo, hi = self.interval
        return {"episodes": self.episodes, "successes": self.successes, "success_rate": round(self.rate, 4),
                "wilson95": [round(lo, 4), round(hi, 4)]}  # fmt: skip


def compare(a: Rate, b: Rate) -> str:
    """``">"`` or ``"<"`` when the 95 % Wilson intervals of ``a`` and ``b`` do not overlap, else ``"~"`` (not
    told apart: a conservative rule, roughly a test at the 0.5 % level for equal sample sizes)."""
    (alo, ahi), (blo, bhi) = a.interval, b.interval
    if alo > bhi:
        return ">"
    if ahi < blo:
        return "<"
    return "~"


def difference(a: Rate, b: Rate) -> tuple[float, float]:
    """95 % interval for ``a.rate - b.rate`` from the two Wilson intervals (Newcombe 1998, method 10, the
    hybrid score interval): how far apart two variants may be, where ``compare`` only says whether they are."""
    (alo, ahi), (blo, bhi) = a.interval, b.interval
    d = a.rate - b.rate
    return d - math.hypot(a.rate - alo, bhi - b.rate), d + math.hypot(ahi - a.rate, b.rate - blo)


def _cluster_counts(clusters: list[tuple[int, int]]):
    """(successes, episodes) arrays of ``clusters``; ValueError unless 0 <= successes <= episodes > 0 in each."""
    import numpy as np

    k = np.array([c[0] for c in clusters], dtype=np.float64)
    n = np.array([c[1] for c in clusters], dtype=np.float64)
    if (n <= 0).any() or (k < 0).any() or (k > n).any():
        raise ValueError(f"need 0 <= successes <= episodes > 0 in every cluster, got {clusters}")
    return k, n


def _resampled(count: int, draws: int, seed: int):
    """``draws`` rows of ``count`` cluster indices drawn with replacement."""
    import numpy as np

    return np.random.default_rng(seed).integers(count, size=(draws, count))


def _pooled(k, n, pick):
    """Each draw's pooled rate: successes over episodes of the clusters ``pick`` chose."""
    return k[pick].sum(axis=1) / n[pick].sum(axis=1)


def _percentiles(values, level: float) -> tuple[float, float]:
    import numpy as np

    tail = (1 - level) / 2
    lo, hi = np.quantile(values, [tail, 1 - tail])
    return float(lo), float(hi)


def cluster_bootstrap(clusters: list[tuple[int, int]], draws: int = 10000, seed: int = 0,
                      level: float = 0.95) -> tuple[float, float]:  # fmt: skip
    """Percentile interval of a pooled rate over ``clusters`` of (successes, episodes), resampling whole clusters
    with replacement: episodes in one home share its fixture and light, so a pooled Wilson interval (which treats
    every episode as independent) is too narrow when homes differ. ``(0, 1)`` without clusters."""
    if not clusters:
        return 0.0, 1.0
    k, n = _cluster_counts(clusters)
    pick = _resampled(len(clusters), draws, seed)
    return _percentiles(_pooled(k, n, pick), level)


def paired_cluster_difference(a: list[tuple[int, int]], b: list[tuple[int, int]], draws: int = 10000,
                              seed: int = 0, level: float = 0.95) -> tuple[float, float]:  # fmt: skip
    """Percentile interval of pooled rate ``a`` minus pooled rate ``b``, two variants scored in the same clusters
    (``a[i]`` and ``b[i]`` in home ``i``): each draw resamples the homes once for both, so what makes a home easy
    or hard for both cancels, and a difference carried by one home shows as the wide interval it is."""
    if len(a) != len(b) or not a:
        raise ValueError(f"need the same clusters for both variants, got {len(a)} and {len(b)}")
    (ka, na), (kb, nb) = _cluster_counts(a), _cluster_counts(b)
    pick = _resampled(len(a), draws, seed)
    return _percentiles(_pooled(ka, na, pick) - _pooled(kb, nb, pick), level)
