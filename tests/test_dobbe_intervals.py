"""The interval math behind every table: Wilson intervals against known values, the episode count per cell,
and the rule that calls two variants different."""

from __future__ import annotations

import pytest
from scipy.stats import binomtest

from dobbe.intervals import Rate, compare, difference, episodes_for_half_width, wilson
from dobbe.trials import EPISODES

# (successes, n) -> Wilson 95 % bounds, from the closed form z^2/(n+z^2) at the ends and Wilson (1927) inside
KNOWN = {
    (0, 45): (0.0, 0.078652),
    (23, 45): (0.370045, 0.650430),
    (45, 45): (0.921348, 1.0),
    (7, 10): (0.396778, 0.892209),
    (10, 10): (0.722467, 1.0),
}


@pytest.mark.parametrize(("k", "n"), sorted(KNOWN))
def test_wilson_matches_known_values_and_scipy(k, n):
    lo, hi = wilson(k, n)
    assert (lo, hi) == pytest.approx(KNOWN[(k, n)], abs=2e-6)
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert (lo, hi) == pytest.approx((ci.low, ci.high), abs=1e-9)


def test_wilson_refuses_impossible_counts_and_is_uninformative_without_episodes():
    with pytest.raises(ValueError):
        wilson(5, 4)
    with pytest.raises(ValueError):
        wilson(-1, 4)
    assert wilson(0, 0) == (0.0, 1.0)


def test_ten_episodes_cannot_tell_a_perfect_score_from_seventy_percent():
    assert compare(Rate(10, 10), Rate(7, 10)) == "~"  # the old ablations' 10/10 vs 7/10


def test_the_default_cell_size_gives_at_most_15_points_half_width():
    assert episodes_for_half_width(0.15) <= 45 <= EPISODES
    for k in range(EPISODES + 1):
        lo, hi = wilson(k, EPISODES)
        assert (hi - lo) / 2 <= 0.15, k


def test_variants_are_different_only_when_their_intervals_separate():
    assert compare(Rate(40, 50), Rate(15, 50)) == ">"  # [67, 89] vs [19, 44]
    assert compare(Rate(15, 50), Rate(40, 50)) == "<"
    assert compare(Rate(30, 50), Rate(22, 50)) == "~"  # 60 % vs 44 %: overlapping intervals
    assert Rate(23, 45).text() == "23/45 = 51 % [37, 65]"
    assert Rate(23, 45).as_dict() == {"episodes": 45, "successes": 23, "success_rate": 0.5111,
                                      "wilson95": [0.37, 0.6504]}  # fmt: skip


def test_resampling_homes_widens_the_interval_only_when_homes_differ():
    from dobbe.intervals import cluster_bootstrap

    alike = [(5, 10)] * 6  # every home at 50 %: no spread between homes, the interval collapses
    assert cluster_bootstrap(alike) == (0.5, 0.5)
    apart = [(10, 10), (0, 10)] * 3  # the same 30/60 pooled, but homes all-or-nothing
    lo, hi = cluster_bootstrap(apart)
    wlo, whi = wilson(30, 60)
    assert lo < wlo and hi > whi  # wider than Wilson, which counts 60 independent episodes
    assert 0.15 < lo < 0.3 and 0.7 < hi < 0.85  # a resample of 6 homes: k of 6 all-successes, k ~ Binomial(6, 1/2)
    assert cluster_bootstrap(apart, seed=0) == cluster_bootstrap(apart, seed=0)
    assert cluster_bootstrap([]) == (0.0, 1.0)
    with pytest.raises(ValueError):
        cluster_bootstrap([(3, 2)])


def test_a_paired_difference_over_homes_cancels_what_homes_share_and_shows_one_home_carrying_it():
    from dobbe.intervals import cluster_bootstrap, paired_cluster_difference

    hard_and_easy = [(10, 10), (0, 10), (10, 10), (0, 10), (10, 10)]
    one_better = [(10, 10), (1, 10), (10, 10), (1, 10), (10, 10)]  # one more success in each hard home
    lo, hi = paired_cluster_difference(one_better, hard_and_easy)
    alone_lo, alone_hi = cluster_bootstrap(hard_and_easy)
    assert alone_hi - alone_lo > 0.6  # each variant alone: the homes' own spread (0 % or 100 %)
    assert 0 <= lo <= hi <= 0.1  # paired it cancels: at most 5 hard homes drawn, +1 success each (5/50)
    assert paired_cluster_difference(hard_and_easy, hard_and_easy) == (0.0, 0.0)
    carried = [(10, 10), (0, 10), (0, 10), (0, 10), (0, 10)]  # +20 points pooled, all of it from one home
    lo, hi = paired_cluster_difference(carried, [(0, 10)] * 5)
    assert lo == 0.0 and hi >= 0.4  # P(that home never drawn in 5) = 0.8^5 = 33 %: zero sits inside
    with pytest.raises(ValueError, match="same clusters"):
        paired_cluster_difference(carried, carried[:4])


@pytest.mark.parametrize(("a", "b", "expected"), [
    ((56, 70), (48, 80), (0.0524, 0.3339)),
    ((9, 10), (3, 10), (0.1705, 0.8090)),
    ((6, 7), (2, 7), (0.0582, 0.8062)),
    ((5, 56), (0, 29), (-0.0381, 0.1926)),
])  # fmt: skip
def test_the_interval_of_a_difference_matches_newcombes_worked_examples(a, b, expected):
    """Newcombe (1998), Statistics in Medicine 17:873-890, Table II, method 10 (score interval, hybrid)."""
    lo, hi = difference(Rate(*a), Rate(*b))
    assert (round(lo, 4), round(hi, 4)) == expected
    assert difference(Rate(34, 50), Rate(34, 50))[0] < 0 < difference(Rate(34, 50), Rate(34, 50))[1]
