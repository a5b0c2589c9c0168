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
    from pathsc_apps.experiments.evaluation import MapSpec, SweepConfig, evaluate_map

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
    evaluate_map(other, sweep)  # the same process draws for another map first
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
