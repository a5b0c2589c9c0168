"""The evaluation's statistics against hand-computed cases, a difference they must detect
and nulls they must not."""

from __future__ import annotations

import numpy as np
import pytest

from pathsc_apps.experiments.statistics import (
    cluster_bootstrap_ci,
    describe,
    holm,
    paired_test,
)


def test_the_bootstrap_resamples_maps_not_runs():
    # Two maps of four identical runs each. Drawing two maps with replacement gives a mean
    # of 0 (AA, 1/4), 5 (AB or BA, 1/2) or 10 (BB, 1/4): the 95 % interval is [0, 10]. A
    # bootstrap over the eight runs as if independent would give about [1.25, 8.75].
    values = [0.0] * 4 + [10.0] * 4
    maps = ["a"] * 4 + ["b"] * 4
    assert cluster_bootstrap_ci(values, maps, seed=1) == (0.0, 10.0)


def test_the_bootstrap_weights_a_resampled_map_by_its_runs():
    # Map a has three runs at 0, map b one at 12: the resampled means are 0 (aa), 3 (ab: 12
    # over four runs) and 12 (bb); the 95 % interval spans them, the median is 3.
    values, maps = [0.0, 0.0, 0.0, 12.0], ["a", "a", "a", "b"]
    assert cluster_bootstrap_ci(values, maps, seed=2) == (0.0, 12.0)
    assert cluster_bootstrap_ci(values, maps, seed=2, level=0.4) == (3.0, 3.0)


def test_describe_reports_mean_median_tail_and_what_it_rests_on():
    values = [1.0, 2.0, 3.0, 4.0, 100.0, None, float("nan")]
    maps = ["a", "a", "b", "b", "c", "c", "c"]
    stats = describe(values, maps, "case")
    assert stats["mean"] == pytest.approx(22.0)
    assert stats["median"] == 3.0
    assert stats["p90"] == pytest.approx(4.0 + 0.6 * 96.0)
    assert (stats["runs"], stats["maps"]) == (5, 3)
    assert stats["ci_low"] <= stats["mean"] <= stats["ci_high"]
    assert describe([None], ["a"])["runs"] == 0


def _units(maps: int, pairs: int) -> list[tuple[str, int]]:
    return [(f"m{m}", p) for m in range(maps) for p in range(pairs)]


def test_the_paired_test_detects_a_constructed_improvement():
    rng = np.random.default_rng(3)
    units = _units(30, 4)
    b = {u: float(rng.lognormal(5.0, 1.0)) for u in units}
    a = {u: b[u] * 0.8 + float(rng.normal(0, 5)) for u in units}  # 20 % better, noisy
    test = paired_test(a, b, name="improvement")
    assert test is not None
    assert test.p_value < 1e-4 and test.maps == 30 and test.units == 120
    assert test.wins > 100
    assert test.ratio_of_means == pytest.approx(0.8, abs=0.02)
    assert test.difference_ci_high < 0 and test.rank_biserial < -0.9


def test_the_paired_test_rejects_a_null_at_about_its_level():
    rejections = 0
    for seed in range(200):
        rng = np.random.default_rng(1000 + seed)
        units = _units(20, 4)
        a = {u: float(rng.lognormal(5.0, 1.0)) for u in units}
        b = {u: float(rng.lognormal(5.0, 1.0)) for u in units}
        test = paired_test(a, b, name=f"null{seed}")
        assert test is not None
        rejections += test.p_value < 0.05
    assert 0.01 <= rejections / 200 <= 0.10


def test_the_paired_test_counts_maps_not_pairs():
    # Three maps, a hundred pairs each, every pair better: still only three independent
    # units, and a one-sided signed-rank test on three cannot go below p = 1/8.
    units = [(f"m{m}", p) for m in range(3) for p in range(100)]
    b = {u: 10.0 for u in units}
    a = {u: 9.0 for u in units}
    test = paired_test(a, b)
    assert test is not None and test.maps == 3 and test.wins == 300
    assert test.p_value == pytest.approx(0.125)


def test_a_non_inferiority_margin_changes_the_question():
    rng = np.random.default_rng(4)
    units = _units(30, 4)
    b = {u: float(rng.lognormal(5.0, 0.5)) for u in units}
    a = {u: b[u] * 1.05 for u in units}  # 5 % worse everywhere
    assert paired_test(a, b, margin=1.10).p_value < 1e-4  # within 10 %: supported
    assert paired_test(a, b, margin=1.0).p_value > 0.5  # better: not at all
    assert paired_test(a, {("other", 0): 1.0}) is None  # nothing in common


def test_holm_adjusts_a_hand_computed_family():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])
