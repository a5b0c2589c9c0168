"""The evaluation: --quick end to end, its schema and invariants, and one run recomputed."""

from __future__ import annotations

import csv
import fcntl
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pathsc.codecs.base import CHECKPOINT_DIR
from pathsc_apps.experiments.evaluation import variants as registry
from pathsc_apps.experiments.evaluation.run_ids import RunId

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(
    not (CHECKPOINT_DIR / "path_sc.pt").exists(), reason="no shipped checkpoints"
)


# Every budget scheme but DeiT-SC (57.6 k uses, which does not fit) at 30 k uses per route
BUDGETED_AT_30K = tuple(c for c in registry.BUDGET_CODECS if c != "deit_sc")


@pytest.fixture(scope="module")
def quick(tmp_path_factory, worker_id):
    # One sweep per test session: under xdist the first worker to need it runs it into the
    # session's shared folder and the others wait for it, instead of each running its own.
    base = tmp_path_factory.getbasetemp()
    out = (base.parent if worker_id != "master" else base) / "quick-eval"
    with open(f"{out}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / "summary.json").exists():
            result = subprocess.run(
                [
                    sys.executable,
                    str(ROOT / "scripts" / "evaluate.py"),
                    "--quick",
                    "--out",
                    str(out),
                ],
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
        "claims_forest.png",
        "crossing_anatomy.png",
        "budget_weight_error.png",
        "budget_non_traversable.png",
        "budget_cells.md",
        "claims.md",
        "table_i.md",
        "summary.json",
        "runs.csv",
    ):
        assert (out / name).stat().st_size > 0, name
    main = {r["codec"] for r in rows if not r["budget"]}
    # Every main variant of the registry ran, and the ablations; the coded JPEG q30 is off.
    assert main == (set(registry.main()) - {"jpeg"}) | set(registry.ablations())

    # The model's chance of crossing a hidden obstacle, for the routes of expected-cost planners
    # alone (it is theirs: the others read no hidden-obstacle model)
    for row in rows:
        modelled = row["modelled_crossing_chance"]
        if registry.variant(row["codec"]).planner.get("obstacle_risk"):
            assert 0.0 < float(modelled) <= 1.0, row
        else:
            assert modelled == "", row

    # Route first within a budget sends what the budget allows, which the free loop does not.
    route = [v.name for v in registry.REGISTRY if "budget" in v.allocation]
    assert route == ["path_sc_expected_route"]  # the control: the registry names the budget
    budgeted = [float(r["mean_delta"]) for r in rows if r["codec"] in route]
    free = [float(r["mean_delta"]) for r in rows if r["codec"] == "path_sc_expected"]
    assert budgeted and np.allclose(budgeted, 0.45, atol=1e-6), budgeted
    assert not np.allclose(free, 0.45, atol=1e-3), free

    # Only the hinted variants' UAVs sent obstacle hints, and they paid for them on the air:
    # DeiT-SC with hints crossed the same channel draws in more channel uses.
    for row in rows:
        hinted = registry.variant(row["codec"]).hints
        assert (int(row["hint_bits"]) > 0) == hinted, row
        assert int(row["hint_drops"]) == 0, row
    uses = {
        (r["codec"], r["map"]): int(r["channel_uses"])
        for r in rows
        if not r["budget"] and (r["channel"], r["snr_db"]) == ("awgn", "12.0")
    }
    for name in {r["map"] for r in rows}:
        assert uses["deit_sc_hints", name] > uses["deit_sc", name]

    # The ablations and the planner extensions (with fused planning's control) ran only where
    # asked (12 dB AWGN), the paper's variants everywhere.
    def where(codec: str) -> set[tuple[str, str]]:
        return {(r["channel"], r["snr_db"]) for r in rows if r["codec"] == codec}

    for codec in ("path_sc_oracle", *registry.extensions(), *registry.controls()):
        assert where(codec) == {("awgn", "12.0")}, codec
    for codec in ("path_sc", "deit_sc", "mae_sc"):
        assert where(codec) == {("awgn", "0.0"), ("awgn", "12.0"), ("rayleigh_block", "12.0")}
    # At 30 k uses per map DeiT-SC (57.6 k) does not fit: it is absent, not shrunk.
    budgeted = {r["codec"] for r in rows if r["budget"]}
    assert budgeted == set(BUDGETED_AT_30K)
    # AVIF with hints: the hints ride in the same budget, so it spends no more than AVIF's
    # budget, and its images leave them room
    for row in rows:
        if row["codec"] == "avif_hints" and row["budget"]:
            assert int(row["hint_bits"]) > 0 and int(row["channel_uses"]) <= int(row["budget"])
    for row in rows:
        if row["budget"]:
            assert int(row["channel_uses"]) <= int(row["budget"]), row
    # Path-SC with hints pays for them inside the budget: fewer tokens than Path-SC's loop
    # on the same map, pair and budget, its hints charged in every epoch
    loops = {
        (r["codec"], r["map"], r["pair"]): r
        for r in rows
        if r["budget"] and r["codec"] in ("path_sc", "path_sc_hints")
    }
    assert len(loops) == 2 * 2 * 2  # two loops, two maps, two pairs
    for (codec, name, pair), hinted in loops.items():
        if codec == "path_sc_hints":
            plain = loops["path_sc", name, pair]
            assert int(hinted["hint_bits"]) > 0 and int(plain["hint_bits"]) == 0
            assert float(hinted["mean_delta"]) < float(plain["mean_delta"])
    conditions = {(r["channel"], float(r["snr_db"])) for r in rows}
    assert conditions == {("awgn", 0.0), ("awgn", 12.0), ("rayleigh_block", 12.0)}
    assert (summary["maps"], summary["independent_units"], summary["pair_units"]) == (2, 2, 4)
    assert summary["runs"] == len(rows)
    # One row per map, pair, condition and variant: the closed loops are not sent once more.
    units = [
        (r["map"], r["pair"], r["channel"], r["snr_db"], r["codec"], r["budget"]) for r in rows
    ]
    assert len(units) == len(set(units))
    cell = summary["by_condition"]["path_sc/awgn/12"]["weight_error"]
    assert set(cell) == {"mean", "median", "p90", "ci_low", "ci_high", "runs", "maps"}
    assert (cell["runs"], cell["maps"]) == (4, 2)
    assert set(summary["table_i_awgn_12db"]) == main
    assert "| DeiT-SC |" in (out / "table_i.md").read_text()
    groups = summary["by_map_group_awgn_12db"]
    assert set(groups) == {"synthetic"} and groups["synthetic"]["pair_units"] == 4
    # One block of the same shape for every variant that ran, with its crossing anatomy
    blocks = groups["synthetic"]["variants"]
    at_table_i = {
        r["codec"]
        for r in rows
        if (r["channel"], float(r["snr_db"])) == ("awgn", 12.0) and not r["budget"]
    }
    assert set(blocks) == at_table_i
    assert at_table_i >= {*registry.SEMANTIC, *registry.extensions(), *registry.controls()}
    assert len({frozenset(block) for block in blocks.values()}) == 1
    for extension in registry.extensions():
        assert isinstance(blocks[extension]["goal_met"], bool)
    assert "median" in blocks["path_sc_fused"]["paper"]["ratios_to_controls"]["deit_sc_fused"]
    # The quick maps are synthetic, so labelled: every block has the truth beside the paper's
    assert all(b["truth"] is not None for b in blocks.values())
    assert groups["synthetic"]["floor"]["truth_weight_error_mean"] >= 0.0
    assert all(b["crossings"]["blocked_read_open"] is not None for b in blocks.values())
    # The quick sweep's budgets run at 12 dB AWGN only (the full sweep's at 0 dB too).
    assert set(summary["budget_sweep"]) == {f"{codec}/awgn/12/30000" for codec in BUDGETED_AT_30K}
    tested = {(c["key"], c["channel"], c["snr_db"], c["budget"]) for c in summary["claims"]}
    assert ("mclbc_vs_uniform", "awgn", 12.0, None) in tested
    assert ("path_sc_vs_avif_at_budget", "awgn", 12.0, 30000) in tested
    for claim in summary["claims"]:
        # Two maps cannot support anything: a one-sided signed-rank test on two units
        # stops at p = 1/4.
        assert claim["p_value"] >= 0.25 and not claim["supported"]


def test_quick_sweep_costs_and_the_analog_snr_trend(quick):
    _, rows, summary = quick
    for row in rows:
        # Only a budgeted image codec for which no tile fitted sends nothing at all.
        nothing_fitted = row["budget"] and row.get("tiles_unsent") == "16"
        assert (float(row["data_kb"]) > 0) != bool(nothing_fitted), row
    table = summary["table_i_awgn_12db"]
    volume = {codec: table[codec]["data_kb"]["mean"] for codec in table}
    assert volume["mae_sc"] < volume["path_sc"] < volume["deit_sc"]
    # DeiT-SC sends every token as analog symbols: 12 dB more SNR is 16 x less noise on
    # every symbol, so its received maps, and routes, get better on average.
    cells = summary["by_condition"]
    assert (
        cells["deit_sc/awgn/12"]["weight_error"]["mean"]
        < cells["deit_sc/awgn/0"]["weight_error"]["mean"]
    )


def test_an_ideal_channel_gives_near_zero_error_when_the_codec_keeps_the_image():
    # The machinery: a near-lossless JPEG over an ideal channel leaves τ, the path and so the
    # weight error (almost) untouched.
    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.runs import evaluate_map
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig

    spec = MapSpec("rural", 1000)
    lossless = SweepConfig(
        maps=(spec,),
        conditions=(("ideal", 60.0),),
        codecs=("jpeg_capacity_bound",),
        ablation_conditions=(),
        jpeg_conditions=(),
        budget_conditions=(),
        pairs=1,
        jpeg_quality=98,
    )
    (row,) = evaluate_map(spec, lossless)
    assert row["relative_weight_error"] < 0.01 and row["non_traversable_traversals"] == 0


def test_deit_sc_over_an_ideal_channel_is_no_worse_than_over_0_db():
    # Our from-scratch DeiT-SC reconstructs at ~24 dB PSNR, so its error is not near zero even
    # on an ideal channel (the paper's fine-tuned DeiT is far sharper); it must still be no
    # worse than over a 0 dB channel (it reads no more of the original's obstacles as open),
    # and never cross an obstacle.
    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.runs import evaluate_map
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig

    spec = MapSpec("rural", 1000)
    rows = {}
    for channel, snr in (("ideal", 60.0), ("awgn", 0.0)):
        config = SweepConfig(
            maps=(spec,),
            conditions=((channel, snr),),
            codecs=("deit_sc",),
            ablation_conditions=(),
            jpeg_conditions=(),
            budget_conditions=(),
            pairs=1,
        )
        (rows[channel],) = evaluate_map(spec, config)
    ideal, noisy = rows["ideal"], rows["awgn"]
    assert ideal["blocked_read_open"] <= noisy["blocked_read_open"]
    assert ideal["non_traversable_traversals"] == 0


def test_one_run_recomputed_directly():
    from pathsc.channels import ChannelConfig
    from pathsc.codecs import load_transceiver
    from pathsc.link import Uplink
    from pathsc.maps import LandCover, generate_map
    from pathsc.metrics import compare_paths
    from pathsc.pipeline import send_map
    from pathsc.planning import CostModel, choose_endpoints, shortest_path
    from pathsc.seeds import derive_seed
    from pathsc.tiling import TileGrid
    from pathsc.traversability import estimate_traversability, label_traversability
    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.runs import channel_seed, evaluate_map
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig

    spec = MapSpec("urban", 2000)
    link = ChannelConfig("awgn", 6.0)
    config = SweepConfig(
        maps=(spec,),
        conditions=(("awgn", 6.0),),
        codecs=("mae_sc",),
        ablation_conditions=(),
        jpeg_conditions=(),
        budget_conditions=(),
        pairs=1,
    )
    (row,) = evaluate_map(spec, config)
    image = spec.load()
    model = CostModel()
    tau = estimate_traversability(image)
    costs = model.vertex_costs(tau)
    labels = generate_map(1500, seed=2000, preset="urban").labels
    truth_tau = label_traversability(labels)
    truly_open = model.traversable(truth_tau)
    # The endpoints stand on ground open on the truth, whatever the estimator reads
    start, goal = choose_endpoints(truly_open, seed=derive_seed(0, spec.label, "pair", 0))
    reference = shortest_path(costs, start, goal).vertices
    sent = send_map(
        load_transceiver("mae_sc"),
        TileGrid(1500, 1500),
        image,
        np.ones(16),
        Uplink(ChannelConfig("awgn", 6.0), "ldpc", channel_seed(0, spec.label, link)),
        key=(0, spec.label),  # the sweep keys MAE-SC's masks by seed and map
    )
    received_costs = model.vertex_costs(estimate_traversability(sent.assembled.image))
    planned = shortest_path(received_costs, start, goal).vertices
    expected = compare_paths(costs, ~model.traversable(tau), reference, planned)
    assert row["weight_error"] == pytest.approx(expected.weight_error)
    assert row["non_traversable_traversals"] == expected.non_traversable_traversals
    assert row["data_kb"] == pytest.approx(sent.assembled.data_bits / 1e3)
    assert row["channel_uses"] == row["channel_uses_per_epoch"] == sent.assembled.channel_uses
    assert row["epochs_charged"] == 1  # sent once
    # The truth metric: the same route on τ* from the labels, against the best route there,
    # and the no-link floor, the estimator's own route on the original, scored the same way
    truth_costs = model.vertex_costs(truth_tau)
    best = shortest_path(truth_costs, start, goal).vertices
    truth = compare_paths(truth_costs, ~truly_open, best, planned)
    floor = compare_paths(truth_costs, ~truly_open, best, reference)
    assert row["truth_weight_error"] == pytest.approx(truth.weight_error)
    assert row["truth_crossings"] == truth.non_traversable_traversals
    assert row["floor_truth_weight_error"] == pytest.approx(floor.weight_error)
    assert row["floor_truth_crossings"] == floor.non_traversable_traversals
    # The crossing anatomy, recomputed from the labels and the two maps' τ
    received_tau = estimate_traversability(sent.assembled.image)
    blocked = ~model.traversable(tau)
    lost = blocked & model.traversable(received_tau)
    assert row["blocked_read_open"] == pytest.approx(lost.sum() / blocked.sum())
    crossed = planned[blocked[planned[:, 0], planned[:, 1]]]
    assert len(crossed) == row["non_traversable_vertices"] > 0  # MAE-SC at 6 dB crosses here
    counts = [
        ((cell == LandCover.WATER).sum(), (cell == LandCover.BUILDING).sum())
        for cell in (labels[r * 10 : r * 10 + 10, c * 10 : c * 10 + 10] for r, c in crossed)
    ]
    assert row["crossed_water"] == sum(w > 0 and w >= b for w, b in counts)
    assert row["crossed_building"] == sum(b > w for w, b in counts)
    assert row["crossed_tau_original_max"] == pytest.approx(tau[crossed[:, 0], crossed[:, 1]].max())
    assert row["crossed_tile_delta_min"] == pytest.approx(0.3)  # MAE-SC's keep ratio


def test_each_map_meets_its_own_channel_and_every_codec_on_it_the_same():
    from pathsc.channels import ChannelConfig
    from pathsc.codecs.base import Packet
    from pathsc.link import Uplink
    from pathsc_apps.experiments.evaluation.maps import default_maps
    from pathsc_apps.experiments.evaluation.runs import channel_seed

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


def test_the_results_page_is_written_from_the_summary_alone(quick):
    import copy
    import re

    from pathsc_apps.experiments.evaluation.page import results_page

    _, _, summary = quick
    discussion = ROOT / "docs" / "results_discussion.md"
    # The hand-written part quotes no figure: not one digit.
    assert not re.search(r"\d", discussion.read_text())
    page = results_page(summary, discussion)
    assert f"0 of {summary['claims_tested']} claims are supported" in page
    # Change one claim's verdict in the summary: the page follows it, nothing else does.
    changed = copy.deepcopy(summary)
    claim = next(c for c in changed["claims"] if c["key"] == "mclbc_vs_uniform")
    claim.update(supported=True, p_holm=0.001)
    changed["claims_supported"] = 1
    other = results_page(changed, discussion)
    assert f"1 of {summary['claims_tested']} claims are supported" in other
    sentence = "MC-LBC's δ beats a uniform δ at the same mean δ, AWGN 12 dB (the paper's metric, "
    assert f"{sentence}one-shot): **supported**" in other
    assert f"{sentence}one-shot): **not supported**" in page
    # Its twin on the truth is a claim of its own, untouched by the change
    truth = "MC-LBC's δ beats a uniform δ at the same mean δ, AWGN 12 dB (the truth, one-shot)"
    assert f"{truth}: **not supported**" in other


def test_a_change_to_the_algorithms_code_starts_the_sweep_cache_afresh(tmp_path, monkeypatch):
    # The sweep stores runs under run_key. A run made by other code (a sampler that draws
    # its walks differently) must not be reused: the key covers the sources of pathsc.
    import shutil

    import pathsc
    from pathsc_apps.experiments.evaluation import sweep as evaluation
    from pathsc_apps.experiments.evaluation.maps import MapSpec

    copy = tmp_path / "pathsc"
    shutil.copytree(
        Path(pathsc.__file__).parent, copy, ignore=shutil.ignore_patterns("*.pt", "__pycache__")
    )
    monkeypatch.setattr(pathsc, "__file__", str(copy / "__init__.py"))
    fingerprint = evaluation.code_fingerprint.__wrapped__
    same = fingerprint()
    assert same == evaluation.code_fingerprint()  # the control: an identical copy
    sampler = copy / "allocation" / "sampler.py"
    sampler.write_text(sampler.read_text() + "\n# an edit\n")
    assert fingerprint() != same
    spec = MapSpec("rural", 1001)
    config = evaluation.SweepConfig(maps=(spec,))
    run = RunId(spec.label, "awgn", 12.0, "path_sc", pair=0)
    key = config.run_key(spec, run)
    monkeypatch.setattr(evaluation, "code_fingerprint", lambda: "other code")
    assert config.run_key(spec, run) != key


def test_a_runs_key_follows_what_shapes_the_run_not_the_rest_of_the_sweep():
    import dataclasses

    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig

    spec = MapSpec("rural", 1001)
    run = RunId(spec.label, "awgn", 12.0, "path_sc", pair=0)
    config = SweepConfig(maps=(spec,))
    key = config.run_key(spec, run)
    # Other maps, conditions, variants or workers in the sweep leave the run alone
    larger = dataclasses.replace(
        config,
        maps=(spec, MapSpec("urban", 2001)),
        conditions=(*config.conditions, ("rayleigh_block", 6.0)),
        codecs=("path_sc", "deit_sc"),
        workers=7,
    )
    assert larger.run_key(spec, run) == key
    # Its own settings, identity and map do not
    assert dataclasses.replace(config, epochs=2).run_key(spec, run) != key
    assert dataclasses.replace(config, seed=1).run_key(spec, run) != key
    assert dataclasses.replace(config, sampler_stream=1).run_key(spec, run) != key
    assert dataclasses.replace(config, estimator="handmade").run_key(spec, run) != key
    assert config.run_key(spec, dataclasses.replace(run, pair=1)) != key
    assert config.run_key(spec.in_grey(), run) != key
    # Whether the plain loop replays its ablations here is part of it
    assert dataclasses.replace(config, ablations=False).run_key(spec, run) != key


def test_a_sweep_run_one_condition_at_a_time_holds_the_whole_sweeps_runs():
    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.run_ids import map_slots, unique_runs
    from pathsc_apps.experiments.evaluation.sweep import (
        SweepConfig,
        parse_condition,
        rate_task_config,
    )

    specs = (MapSpec("rural", 1001), MapSpec("urban", 2001))
    for whole in (SweepConfig(maps=specs), rate_task_config(specs)):

        def keys(config):
            return {
                config.run_key(spec, run)
                for spec in config.maps
                for run in unique_runs(map_slots(config, spec))
            }

        parts = [whole.at(condition) for condition in whole.conditions]
        counts = [part.run_count() for part in parts]
        assert sum(counts) == whole.run_count() and min(counts) > 0
        union = set().union(*(keys(part) for part in parts))
        assert union == keys(whole)  # the same runs under the same keys, none twice
        # The ablations, JPEG and the budgets stay at their own conditions in a part
        assert whole.at(("awgn", 0.0)).ablation_conditions == ()
    assert parse_condition("rayleigh_block/6") == ("rayleigh_block", 6.0)
    with pytest.raises(ValueError, match=r"rayleigh_block/18 is not among the sweep's conditions"):
        SweepConfig(maps=specs).at(("rayleigh_block", 18.0))
    with pytest.raises(ValueError, match="condition 'awgn': expected CHANNEL/SNR, as awgn/12"):
        parse_condition("awgn")


def test_the_cli_lists_a_sweeps_parts_and_refuses_a_condition_it_lacks():
    def evaluate(*args: str) -> subprocess.CompletedProcess:
        command = [sys.executable, str(ROOT / "scripts" / "evaluate.py"), "--quick", *args]
        return subprocess.run(command, capture_output=True, text=True, timeout=120)

    listed = evaluate("--parts")
    assert listed.returncode == 0, listed.stderr
    lines = [line.split() for line in listed.stdout.splitlines()]
    assert [line[0] for line in lines] == ["awgn/0", "awgn/12", "rayleigh_block/12", "all"]
    assert sum(int(line[1]) for line in lines[:-1]) == int(lines[-1][1]) > 0
    refused = evaluate("--condition", "rayleigh_block/18")
    assert refused.returncode == 2
    assert "--condition: rayleigh_block/18 is not among the sweep's conditions" in refused.stderr


def test_a_sweep_without_extensions_runs_the_papers_comparison_alone():
    from pathsc_apps.experiments.evaluation.variants import UnknownVariantError, main_variants

    assert main_variants(()) == ("path_sc", "deit_sc", "mae_sc", "jpeg", "jpeg_capacity_bound")
    assert main_variants((), digital=False) == ("path_sc", "deit_sc", "mae_sc")
    # An extension brings its controls; the order is the registry's whatever was asked.
    assert main_variants(("path_sc_fused_hints", "path_sc_expected"), digital=False) == (
        "path_sc",
        "path_sc_expected",
        "path_sc_fused_hints",
        "deit_sc",
        "deit_sc_fused",
        "deit_sc_hints",
        "mae_sc",
    )
    # The default, every extension, is every main variant.
    assert main_variants(registry.extensions()) == registry.main()
    with pytest.raises(UnknownVariantError, match=r"unknown extensions \['deit_sc'\]"):
        main_variants(("path_sc_expected", "deit_sc"))


def test_the_extensions_run_where_asked_and_only_at_a_sweeps_conditions():
    from pathsc.channels import ChannelConfig
    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig

    maps = (MapSpec("rural", 1000),)
    conditions = (("awgn", 0.0), ("awgn", 12.0))
    at = dict(maps=maps, conditions=conditions, jpeg_conditions=(), budget_conditions=())
    at.update(ablation_conditions=())
    every = SweepConfig(**at)
    only = SweepConfig(**at, extension_conditions=(("awgn", 12.0),))
    low = ChannelConfig("awgn", 0.0)
    # The control: by default an extension runs at every condition, as the paper's variants.
    assert every.runs_at("path_sc_expected", low) and every.runs_at("deit_sc_fused", low)
    assert not only.runs_at("path_sc_expected", low) and not only.runs_at("deit_sc_fused", low)
    assert only.runs_at("path_sc_expected", ChannelConfig("awgn", 12.0))
    assert only.runs_at("path_sc", low) and only.runs_at("deit_sc", low)
    with pytest.raises(ValueError, match=r"extension_conditions \[\('rayleigh_block', 6\.0\)\] "):
        SweepConfig(**at, extension_conditions=(("rayleigh_block", 6.0),))
