"""A run's result depends on its identity only: alone, inside a larger sweep, after other
maps in the same process, it gives the same row."""

from __future__ import annotations

import pytest

from pathsc.codecs.base import CHECKPOINT_DIR

pytestmark = pytest.mark.skipif(
    not (CHECKPOINT_DIR / "path_sc.pt").exists(), reason="no shipped checkpoints"
)

TIMINGS = {"ugv_ms", "encode_ms", "decode_ms", "end_to_end_ms", "total_ms"}


def _without_timings(row: dict) -> dict:
    return {key: value for key, value in row.items() if key not in TIMINGS}


def test_a_run_alone_and_inside_a_sweep_gives_the_same_row():
    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.runs import evaluate_map
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig

    target, other = MapSpec("urban", 2001), MapSpec("rural", 1001)
    alone = SweepConfig(
        maps=(target,),
        conditions=(("rayleigh_block", 6.0),),
        codecs=("mae_sc", "path_sc"),
        ablation_conditions=(),
        jpeg_conditions=(),
        budget_conditions=(),
        pairs=1,
        epochs=2,
    )
    sweep = SweepConfig(
        maps=(other, target),
        conditions=(("awgn", 0.0), ("rayleigh_block", 6.0)),
        codecs=("deit_sc", "path_sc", "mae_sc", "jpeg_capacity_bound"),
        ablation_conditions=(("rayleigh_block", 6.0),),
        jpeg_conditions=(),
        budget_conditions=(),
        pairs=2,
        epochs=2,
    )
    single = evaluate_map(target, alone)
    # The same process draws for another map first (its own, smaller sweep: what matters is
    # that its draws come before, not how many there are).
    evaluate_map(other, alone)
    inside = evaluate_map(target, sweep)

    def pick(rows: list[dict], codec: str) -> dict:
        (row,) = [
            r
            for r in rows
            if r["codec"] == codec and r["pair"] == 0 and r["channel"] == "rayleigh_block"
        ]
        return _without_timings(row)

    for codec in ("mae_sc", "path_sc"):
        assert pick(single, codec) == pick(inside, codec), codec
    # The control: another pair of the same map is another run, with another result.
    assert pick(inside, "path_sc") != _without_timings(
        next(
            r
            for r in inside
            if r["codec"] == "path_sc" and r["pair"] == 1 and r["channel"] == "rayleigh_block"
        )
    )


def _one_loop(sampler_stream: int):
    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig

    return SweepConfig(
        maps=(MapSpec("urban", 2001),),
        conditions=(("awgn", 12.0),),
        codecs=("deit_sc", "path_sc"),
        ablation_conditions=(),
        jpeg_conditions=(),
        budget_conditions=(),
        ablations=False,
        pairs=1,
        epochs=2,
        sampler_stream=sampler_stream,
        # On this map the learned estimator's epoch-0 reception leaves MC-LBC no route
        # importance (δ uniform at epoch 1 whatever the walks): the hand-made estimator's
        # loop is where a stream's walks show (the research log, 2026-12-24)
        estimator="handmade",
    )


def test_another_sampler_stream_redraws_path_scs_walks_and_nothing_else():
    from pathsc.channels import ChannelConfig
    from pathsc.seeds import derive_seed
    from pathsc_apps.experiments.evaluation.runs import MapEvaluation, evaluate_map

    default, other = _one_loop(0), _one_loop(3)
    # Stream 0 is the identity every committed result was drawn with.
    planner = MapEvaluation(default.maps[0], default).planner(
        0, adaptive=True, link=ChannelConfig("awgn", 12.0)
    )
    assert planner.config.seed == derive_seed(0, "urban-2001", "sampler", 0, "awgn", 12.0, "free")
    rows = {
        name: {r["codec"]: _without_timings(r) for r in evaluate_map(c.maps[0], c)}
        for name, c in (("default", default), ("other", other))
    }
    # The same map, pair and channel draws: DeiT-SC, which samples nothing, is unchanged ...
    assert rows["default"]["deit_sc"] == rows["other"]["deit_sc"]
    # ... while Path-SC's epoch-1 δ_k come from other walks: other tokens cross the link.
    a, b = rows["default"]["path_sc"], rows["other"]["path_sc"]
    assert a["channel_uses"] != b["channel_uses"] and a["weight_error"] != b["weight_error"]
