"""Maps seen by a one-band camera in the evaluation, and the per-group goals of the summary."""

from __future__ import annotations

import numpy as np
import pytest

from pathsc.maps import generate_map, panchromatic
from pathsc_apps.experiments.evaluation import MapSpec
from pathsc_apps.experiments.evaluation_summary import group_goals, summarise


def test_a_grey_map_spec_is_its_colour_map_through_a_one_band_camera():
    colour = MapSpec("rural", 7)
    grey = colour.in_grey()
    assert (colour.label, colour.group) == ("rural-7", "synthetic")
    assert (grey.label, grey.group) == ("rural-7-grey", "synthetic_grey")
    assert MapSpec("real", name="soap-031").in_grey().group == "real_grey"
    assert MapSpec("file", path="/maps/x.png").group == "real"
    expected = panchromatic(generate_map(1500, seed=7, preset="rural").image)
    assert np.array_equal(grey.load(), expected)


def _rows(group: str, errors: dict[str, list[float]], uses: dict[str, float], crossings=()):
    rows = []
    for codec, values in errors.items():
        for index, value in enumerate(values):
            rows.append(
                {
                    "map": f"{group}-{index // 2}",
                    "pair": index % 2,
                    "group": group,
                    "kind": "rural",
                    "codec": codec,
                    "channel": "awgn",
                    "snr_db": 12.0,
                    "budget": None,
                    "weight_error": value,
                    "channel_uses": uses[codec],
                    "non_traversable_traversals": int(codec == "path_sc" and index in crossings),
                }
            )
    return rows


ERRORS = {
    "path_sc": [10.0, 0.0, 30.0, 20.0],
    "deit_sc": [10.0, 5.0, 20.0, 5.0],
    "mae_sc": [40.0, 40.0, 40.0, 40.0],
}
USES = {"path_sc": 40.0, "deit_sc": 100.0, "mae_sc": 50.0}


def test_group_goals_compare_path_sc_with_deit_sc_on_the_same_runs():
    goals = group_goals(_rows("synthetic", ERRORS, USES))["synthetic"]
    assert goals["maps"] == 2 and goals["pair_units"] == 4
    assert goals["mean_ratio_to_deit_sc"] == pytest.approx(15.0 / 10.0)
    assert goals["median_ratio_to_deit_sc"] == pytest.approx(15.0 / 7.5)
    assert goals["channel_use_ratio_to_deit_sc"] == pytest.approx(0.4)
    assert goals["below_mae_sc"] and goals["path_sc_crossing_share"] == 0.0
    assert not goals["goal_met"]  # 1.5x > 1.10x


def test_group_goals_are_met_only_when_every_part_is():
    close = {**ERRORS, "path_sc": [10.0, 5.0, 21.0, 5.0]}  # mean 1.025x, median 1.0x
    assert group_goals(_rows("real", close, USES))["real"]["goal_met"]
    crossing = group_goals(_rows("real", close, USES, crossings=(2,)))["real"]
    assert crossing["path_sc_crossing_share"] == 0.25 and not crossing["goal_met"]
    costly = group_goals(_rows("real", close, {**USES, "path_sc": 60.0}))["real"]
    assert not costly["goal_met"]


def test_grey_maps_stay_out_of_the_colour_tables():
    rows = _rows("synthetic", ERRORS, USES) + _rows("synthetic_grey", ERRORS, USES)
    summary = summarise(rows)
    assert set(summary["by_map_group_awgn_12db"]) == {"synthetic", "synthetic_grey"}
    assert summary["maps"] == 2  # the colour maps only
    assert summary["by_condition"]["path_sc/awgn/12"]["weight_error"]["maps"] == 2


def test_the_risk_aware_variant_is_compared_on_the_same_units():
    risky = _rows(
        "synthetic",
        {**ERRORS, "path_sc_risk": [10.0, 5.0, 20.0, 5.0]},
        {**USES, "path_sc_risk": 40.0},
    )
    goals = group_goals(risky)["synthetic"]
    assert goals["mean_ratio_to_deit_sc"] == pytest.approx(1.5)  # the paper's cost, as before
    assert goals["path_sc_risk"]["mean_ratio_to_deit_sc"] == pytest.approx(1.0)
    assert goals["path_sc_risk"]["goal_met"]
    assert "path_sc_risk" not in group_goals(_rows("synthetic", ERRORS, USES))["synthetic"]


def test_the_mean_ratio_interval_resamples_whole_maps():
    goals = group_goals(_rows("synthetic", ERRORS, USES))["synthetic"]
    # Map 0: Path-SC 10 against DeiT-SC 15; map 1: 50 against 25. Two maps drawn with
    # replacement give 20/30, 60/40 or 100/50; the outer draws have probability 1/4 each.
    low, high = goals["mean_ratio_ci"]
    assert low == pytest.approx(2 / 3) and high == pytest.approx(2.0)
    assert low <= goals["mean_ratio_to_deit_sc"] <= high
    assert goals["deit_sc_crossing_share"] == 0.0 and goals["mae_sc_crossing_share"] == 0.0
    # One map only: nothing to resample, the interval is the point.
    one = _rows("synthetic", {c: v[:2] for c, v in ERRORS.items()}, USES)
    assert group_goals(one)["synthetic"]["mean_ratio_ci"] == pytest.approx([10 / 15, 10 / 15])


def test_the_fused_control_is_reported_beside_deit_sc_sent_once():
    errors = {
        **ERRORS,
        "path_sc_fused": [5.0, 5.0, 10.0, 20.0],
        "deit_sc_fused": [10.0, 5.0, 10.0, 5.0],
    }
    uses = {**USES, "path_sc_fused": 40.0, "deit_sc_fused": 100.0}
    goals = group_goals(_rows("synthetic", errors, uses))["synthetic"]
    assert goals["deit_sc_fused_mean_ratio_to_deit_sc"] == pytest.approx(7.5 / 10.0)
    assert goals["deit_sc_fused_median_ratio_to_deit_sc"] == pytest.approx(7.5 / 7.5)
    ratios = goals["path_sc_fused_ratios_to_deit_sc_fused"]
    assert ratios == {"mean": pytest.approx(10.0 / 7.5), "median": pytest.approx(7.5 / 7.5)}
    assert goals["path_sc_ratios_to_deit_sc_fused"]["mean"] == pytest.approx(15.0 / 7.5)
    assert goals["path_sc_fused"]["mean_ratio_to_deit_sc"] == pytest.approx(10.0 / 10.0)
    # Without the control's runs nothing about it is reported (the control of this test).
    assert (
        "deit_sc_fused_crossing_share"
        not in group_goals(_rows("synthetic", ERRORS, USES))["synthetic"]
    )
