"""The evaluation: --quick end to end, its schema and invariants, and one run recomputed."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pathsc.codecs.base import CHECKPOINT_DIR

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(
    not (CHECKPOINT_DIR / "path_sc.pt").exists(), reason="no shipped checkpoints"
)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval")
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "evaluate.py"), "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    with (out / "runs.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    return out, rows, json.loads((out / "summary.json").read_text())


def test_quick_sweep_writes_every_output_with_the_expected_schema(quick):
    out, rows, summary = quick
    for name in (
        "fig4_weight_error.png",
        "fig5_non_traversable.png",
        "fig6_urban.png",
        "ablation_allocators.png",
        "budget_weight_error.png",
        "budget_non_traversable.png",
        "budget_wins.md",
        "table_i.md",
        "summary.json",
        "runs.csv",
    ):
        assert (out / name).stat().st_size > 0, name
    main = {r["codec"] for r in rows if not r["budget"]}
    assert main == {
        "path_sc",
        "deit_sc",
        "mae_sc",
        "jpeg_capacity_bound",
        "path_sc_uniform",
        "path_sc_path_only",
        "path_sc_oracle",
    }
    # At 30 k uses per map DeiT-SC (57.6 k) does not fit: it is absent, not shrunk.
    assert {r["codec"] for r in rows if r["budget"]} == {"path_sc", "mae_sc", "jpeg", "avif"}
    for row in rows:
        if row["budget"]:
            assert int(row["channel_uses"]) <= int(row["budget"]), row
    assert {r["channel"] for r in rows} == {"awgn", "rayleigh_block"}
    assert {float(r["snr_db"]) for r in rows} == {0.0, 12.0}
    key = "path_sc/awgn/12"
    assert set(summary["by_condition"][key]) >= {
        "weight_error",
        "data_kb",
        "ugv_ms",
        "total_ms",
        "non_traversable_traversals",
    }
    assert {"mean", "ci95", "n"} == set(summary["by_condition"][key]["weight_error"])
    table = summary["table_i_awgn_12db"]
    assert set(table) == main
    assert "| DeiT-SC |" in (out / "table_i.md").read_text()
    assert set(summary["budget_sweep"]) == {
        f"{codec}/{channel}/{snr}/30000"
        for codec in ("path_sc", "mae_sc", "jpeg", "avif")
        for channel in ("awgn", "rayleigh_block")
        for snr in ("0", "12")
    }


def test_quick_sweep_invariants(quick):
    _, rows, summary = quick
    for row in rows:
        assert float(row["weight_error"]) >= 0.0
        assert float(row["total_ms"]) >= float(row["ugv_ms"])
        # Only a budgeted image codec for which no tile fitted sends nothing at all.
        nothing_fitted = row["budget"] and row.get("tiles_unsent") == "16"
        assert (float(row["data_kb"]) > 0) != bool(nothing_fitted), row
    table = summary["table_i_awgn_12db"]
    assert table["mae_sc"]["data_kb"] < table["path_sc"]["data_kb"] < table["deit_sc"]["data_kb"]
    # Errors fall as SNR rises, on average over codecs and channels.
    by_snr = {
        snr: np.mean([float(r["weight_error"]) for r in rows if float(r["snr_db"]) == snr])
        for snr in (0.0, 12.0)
    }
    assert by_snr[12.0] <= by_snr[0.0]


def test_an_ideal_channel_gives_near_zero_error_when_the_codec_keeps_the_image():
    # The machinery: a near-lossless JPEG over an ideal channel leaves τ, the path and so the
    # weight error (almost) untouched.
    from pathsc_apps.experiments.evaluation import MapSpec, SweepConfig, evaluate_map

    spec = MapSpec("rural", 101)
    lossless = SweepConfig(
        maps=(spec,),
        snrs=(60.0,),
        channels=("ideal",),
        codecs=("jpeg_capacity_bound",),
        budgets=(),
        ablations=False,
        pairs=1,
        jpeg_quality=98,
    )
    (row,) = evaluate_map(spec, lossless)
    assert row["relative_weight_error"] < 0.01 and row["non_traversable_traversals"] == 0


def test_deit_sc_over_an_ideal_channel_is_no_worse_than_over_0_db():
    # Our from-scratch DeiT-SC reconstructs at ~24 dB PSNR, so its error is not near zero even
    # on an ideal channel (the paper's fine-tuned DeiT is far sharper); it must still be no
    # worse than over a 0 dB channel, and never cross an obstacle.
    from pathsc_apps.experiments.evaluation import MapSpec, SweepConfig, evaluate_map

    spec = MapSpec("rural", 101)
    rows = {}
    for channel, snr in (("ideal", 60.0), ("awgn", 0.0)):
        config = SweepConfig(
            maps=(spec,),
            snrs=(snr,),
            channels=(channel,),
            codecs=("deit_sc",),
            ablations=False,
            pairs=1,
            budgets=(),
        )
        (rows[channel],) = evaluate_map(spec, config)
    assert rows["ideal"]["weight_error"] <= rows["awgn"]["weight_error"] + 1e-9
    assert rows["ideal"]["non_traversable_traversals"] == 0


def test_one_run_recomputed_directly():
    from pathsc.channels import ChannelConfig
    from pathsc.codecs import load_transceiver
    from pathsc.link import Uplink
    from pathsc.metrics import compare_paths
    from pathsc.pipeline import send_map
    from pathsc.planning import CostModel, choose_endpoints, shortest_path
    from pathsc.tiling import TileGrid
    from pathsc.traversability import estimate_traversability
    from pathsc_apps.experiments.evaluation import (
        MapSpec,
        SweepConfig,
        channel_seed,
        evaluate_map,
    )

    spec = MapSpec("urban", 201)
    link = ChannelConfig("awgn", 6.0)
    config = SweepConfig(
        maps=(spec,),
        snrs=(6.0,),
        channels=("awgn",),
        codecs=("mae_sc",),
        ablations=False,
        pairs=1,
        budgets=(),
    )
    (row,) = evaluate_map(spec, config)
    image = spec.load()
    model = CostModel()
    tau = estimate_traversability(image)
    costs = model.vertex_costs(tau)
    start, goal = choose_endpoints(model.traversable(tau), seed=0)
    reference = shortest_path(costs, start, goal).vertices
    sent = send_map(
        load_transceiver("mae_sc"),
        TileGrid(1500, 1500),
        image,
        np.ones(16),
        Uplink(ChannelConfig("awgn", 6.0), "ldpc", channel_seed(0, spec.label, link)),
    )
    received_costs = model.vertex_costs(estimate_traversability(sent.assembled.image))
    planned = shortest_path(received_costs, start, goal).vertices
    expected = compare_paths(costs, ~model.traversable(tau), reference, planned)
    assert row["weight_error"] == pytest.approx(expected.weight_error)
    assert row["non_traversable_traversals"] == expected.non_traversable_traversals
    assert row["data_kb"] == pytest.approx(sent.assembled.data_bits / 1e3)


def test_each_map_meets_its_own_channel_and_every_codec_on_it_the_same():
    from pathsc.channels import ChannelConfig
    from pathsc.codecs.base import Packet
    from pathsc.link import Uplink
    from pathsc_apps.experiments.evaluation import channel_seed, default_maps

    link = ChannelConfig("rayleigh_block", 6.0)
    packet = Packet("jpeg", 1.0, 8, 8, payload=b"x" * 10, payload_bits=80)

    def fades(label: str, snr: float = 6.0) -> list[float]:
        config = ChannelConfig("rayleigh_block", snr)
        uplink = Uplink(config, "capacity_bound", channel_seed(0, label, config))
        return [uplink.send(packet.with_channel(uav_id=k)).fading_gain for k in range(16)]

    labels = [spec.label for spec in default_maps()]
    assert len({channel_seed(0, label, link) for label in labels}) == len(labels)
    assert fades(labels[0]) != fades(labels[1])  # maps do not share their 16 fades
    assert fades(labels[0], 6.0) != fades(labels[0], 12.0)  # nor SNRs
