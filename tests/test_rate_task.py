"""The rate-task curves and their goals, from hand-made budget rows."""

from __future__ import annotations

import pytest

from pathsc_apps.experiments.evaluation.rate_task import (
    FLOOR_GOAL,
    on_curve,
    rate_task,
    rate_task_goals,
    winners,
)


def _row(codec, budget, truth, *, snr=12.0, regime="one_shot", map_index=0, pair=0, **fields):
    return {
        "map": f"rural-{map_index}",
        "pair": pair,
        "codec": codec,
        "channel": "awgn",
        "snr_db": snr,
        "budget": budget,
        "regime": regime,
        "truth_weight_error": truth,
        "truth_crossings": int(truth > 1000),
        "weight_error": truth / 2,
        "channel_uses": fields.pop("uses", budget * 0.9),
        "channel_uses_per_epoch": fields.pop("per_epoch", budget * 0.3),
        "floor_truth_weight_error": fields.pop("floor", 10.0),
        "tiles_unsent": fields.pop("unsent", 0),
        **fields,
    }


def test_a_curve_point_is_the_truths_statistics_over_the_maps_with_the_regimes_cost():
    rows = [
        _row("path_sc", 30_000, 20.0, map_index=0),
        _row("path_sc", 30_000, 2000.0, map_index=1),
        _row("path_sc", 30_000, 40.0, regime="steady_state", map_index=0),
        _row("avif", 30_000, 50.0, map_index=0),
        _row("avif", 30_000, 70.0, map_index=1),
    ]
    curves = rate_task(rows)
    point = curves["awgn/12"]["one_shot"]["30000"]["path_sc"]
    assert (point["mean"], point["median"]) == (1010.0, 1010.0)
    assert (point["runs"], point["maps"]) == (2, 2)
    assert point["crossing_share"] == 0.5  # the run above 1000 entered an obstacle
    assert point["paper"]["mean"] == 505.0  # the paper's metric beside the truth
    assert point["channel_uses"] == pytest.approx(27_000)  # one-shot: every epoch charged
    steady = curves["awgn/12"]["steady_state"]["30000"]["path_sc"]
    assert steady["channel_uses"] == pytest.approx(9_000)  # steady state: one epoch's
    assert winners(curves)["awgn/12"]["one_shot"]["30000"] == "avif"  # 60 < 1010


def test_a_scheme_that_did_not_send_every_tile_is_off_the_curve():
    assert on_curve(_row("jpeg", 20_000, 5.0))
    assert not on_curve(_row("jpeg", 10_000, 5.0, unsent=16, uses=0))
    assert not on_curve(_row("jpeg", 10_000, 5.0, unsent=3))
    assert on_curve(_row("path_sc", 30_000, 5.0, unsent=None))  # no such field: semantic
    curves = rate_task([_row("jpeg", 10_000, 5.0, unsent=16, uses=0)])
    assert curves == {}
    # Rows without the truth (an unlabelled map) are left out of the truth's curves
    assert rate_task([_row("avif", 30_000, 5.0) | {"truth_weight_error": None}]) == {}


def test_the_goals_count_conditions_won_and_compare_the_best_within_30k_to_the_floor():
    rows = []
    for snr, (mine, avif) in {
        0.0: ((10.0, 10.0), (20.0, 20.0)),  # lower at both budgets: won
        6.0: ((10.0, 30.0), (20.0, 20.0)),  # lower at one of two: not won
        12.0: ((10.5, 30.0), (20.0, 5.0)),  # lower at one of two: not won
    }.items():
        for budget, a, b in zip((30_000, 60_000), mine, avif, strict=True):
            rows += [_row("path_sc", budget, a, snr=snr), _row("avif", budget, b, snr=snr)]
    goals = rate_task_goals(rate_task(rows), rows)
    semantic = goals["semantic_beats_avif"]
    assert semantic["conditions_won"] == 1 and semantic["met"] is False
    assert semantic["conditions"]["awgn/6"] == {"budgets_shared": 2, "budgets_lower": 1}
    floor = goals["floor_within_30k"]
    # At 12 dB within 30 k: Path-SC 10.5 and AVIF 20; the floor 10 on every row
    assert floor["best_scheme"] == "path_sc" and floor["ratio_to_floor"] == pytest.approx(1.05)
    assert FLOOR_GOAL == 1.10 and floor["met"] is True
    # The control: the same floor goal missed when the best is 1.2x the floor
    worse = [r | {"truth_weight_error": 12.0} if r["budget"] == 30_000 else r for r in rows]
    assert rate_task_goals(rate_task(worse), worse)["floor_within_30k"]["met"] is False
    # Nothing ran: no goal is claimed either way
    assert rate_task_goals({}, []) == {"floor_within_30k": None, "semantic_beats_avif": None}


def test_both_regimes_run_and_only_path_scs_loop_differs_between_them():
    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.runs import MapEvaluation
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig

    spec = MapSpec("rural", 1000)
    config = SweepConfig(
        maps=(spec,),
        conditions=(("awgn", 12.0),),
        codecs=(),
        ablation_conditions=(),
        jpeg_conditions=(),
        ablations=False,
        pairs=1,
        epochs=2,
        budgets=(60_000,),
        budget_conditions=(("awgn", 12.0),),
        steady_budget_conditions=(("awgn", 12.0),),
        budget_codecs=("path_sc", "mae_sc"),
        workers=1,
    )
    rows = MapEvaluation(spec, config).rows()
    by = {(r["regime"], r["codec"]): r for r in rows}
    assert set(by) == {(g, c) for g in ("one_shot", "steady_state") for c in ("path_sc", "mae_sc")}
    # Sent once, a codec spends a budget alike in both regimes: the same run
    once, steady = by[("one_shot", "mae_sc")], by[("steady_state", "mae_sc")]
    assert {k: v for k, v in once.items() if k != "regime"} == {
        k: v for k, v in steady.items() if k != "regime"
    }
    # Path-SC's loop: a route's budget over its 2 epochs, or an epoch's budget each epoch
    one_shot, steady = by[("one_shot", "path_sc")], by[("steady_state", "path_sc")]
    assert one_shot["epochs_charged"] == steady["epochs_charged"] == 2
    assert 30_000 < one_shot["channel_uses"] <= 60_000
    assert one_shot["channel_uses_per_epoch"] <= 30_000
    assert 30_000 < steady["channel_uses_per_epoch"] <= 60_000
    assert steady["channel_uses"] > 60_000  # the steady state's route used two epochs of it
