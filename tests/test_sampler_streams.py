"""Comparing sweeps that differ only in their sampler stream (scripts/compare_streams.py)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from pathsc_apps.experiments.sampler_streams import StreamComparisonError, compare_streams

ROOT = Path(__file__).resolve().parents[1]
FIELDS = (
    "map",
    "group",
    "pair",
    "codec",
    "channel",
    "snr_db",
    "budget",
    "weight_error",
    "non_traversable_traversals",
    "channel_uses",
    "data_kb",
    "mean_delta",
    "ugv_ms",
)
UNITS = [(f"m{m}", pair) for m in (1, 2, 3, 4) for pair in (0, 1)]
GROUPS = {"m1": "synthetic", "m2": "synthetic", "m3": "real", "m4": "real"}
DEIT = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0]


def _sweep(
    folder: Path,
    stream: int,
    path_sc: list[float],
    deit: list[float] | None = None,
    crossed: tuple[int, ...] = (),
    ugv_ms: float = 5.0,
    codec: str = "path_sc",
) -> Path:
    """A sweep's output folder with Path-SC and DeiT-SC runs at 12 dB AWGN, a budgeted run and
    a run at another SNR that the comparison must leave out."""
    folder.mkdir()
    rows = []
    for name_of_codec, values in ((codec, path_sc), ("deit_sc", deit or DEIT)):
        for i, ((name, pair), value) in enumerate(zip(UNITS, values, strict=True)):
            crossing = int(name_of_codec == codec and i in crossed)
            rows.append(
                dict(
                    map=name,
                    group=GROUPS[name],
                    pair=pair,
                    codec=name_of_codec,
                    channel="awgn",
                    snr_db=12.0,
                    budget="",
                    weight_error=value,
                    non_traversable_traversals=crossing,
                    channel_uses=100 + i,
                    data_kb=1.0,
                    mean_delta=0.5,
                    ugv_ms=ugv_ms,
                )
            )
    rows.append({**rows[0], "budget": 30000, "weight_error": 1e9})
    rows.append({**rows[0], "snr_db": 6.0, "weight_error": 1e9})
    with (folder / "runs.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    summary = {"sweep": {"sampler_stream": stream}, "timing": {"wall_s": 12.5}}
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


def test_streams_are_compared_unit_by_unit_and_averaged(tmp_path):
    zero = [10.0, 20.0, 30.0, 40.0, 50.0, 600.0, 70.0, 80.0]
    one = [10.0, 22.0, 31.0, 38.0, 51.0, 60.0, 69.0, 80.0]  # zero − one: 0 -2 -1 2 -1 540 1 0
    result = compare_streams(
        [_sweep(tmp_path / "b", 1, one, ugv_ms=9.0), _sweep(tmp_path / "a", 0, zero, crossed=(5,))],
        sources={0: "the first sweep"},
    )
    assert list(result["streams"]) == ["0", "1"]  # ordered by stream, not by argument
    first, second = result["streams"]["0"], result["streams"]["1"]
    assert first["source"] == "the first sweep" and second["source"] == str(tmp_path / "b")
    assert first["path_sc_weight_error"]["mean"] == pytest.approx(900 / 8)
    assert first["ratio_of_means_to_deit_sc"] == pytest.approx(900 / 360)
    assert (first["units_below_deit_sc"], first["units_above_deit_sc"]) == (0, 1)
    assert (second["units_below_deit_sc"], second["units_above_deit_sc"]) == (2, 3)
    assert (first["path_sc_crossing_runs"], second["path_sc_crossing_runs"]) == (1, 0)
    assert first["path_sc_channel_uses_mean"] == pytest.approx(103.5)
    assert first["wall_s"] == 12.5
    between = result["between_streams"]["0-1"]
    assert between["identical_units"] == 2 and between["units"] == 8
    assert between["mean_difference"] == pytest.approx(539 / 8)
    assert (between["top_5_units"][0]["map"], between["top_5_units"][0]["pair"]) == ("m3", 1)
    assert between["top_5_units"][0]["weight_error"] == [600.0, 60.0]
    assert between["share_of_absolute_difference_in_top_5_units"] == pytest.approx(546 / 547)
    assert result["spread"]["mean_min"] == pytest.approx(361 / 8)
    assert result["spread"]["mean_max"] == pytest.approx(900 / 8)
    average = result["stream_average"]["path_sc_weight_error"]
    assert average["mean"] == pytest.approx((900 + 361) / 16)
    assert average["median"] == pytest.approx((39 + 50.5) / 2)  # of 10 21 30.5 39 50.5 ...
    assert average["maps"] == 4 and average["runs"] == 8
    assert result["stream_average"]["ratio_of_means_to_deit_sc"] == pytest.approx(78.8125 / 45)
    # Per map group, as the goals are set: stream 0's synthetic runs equal DeiT-SC's, its real
    # ones hold the outlier (600 against 60) and the one crossing.
    assert first["by_group"] == {
        "real": {
            "units": 4,
            "mean_ratio_to_deit_sc": pytest.approx(200 / 65),
            "median_ratio_to_deit_sc": pytest.approx(75 / 65),  # of 50 70 80 600
            "crossing_share": 0.25,
        },
        "synthetic": {
            "units": 4,
            "mean_ratio_to_deit_sc": pytest.approx(1.0),
            "median_ratio_to_deit_sc": pytest.approx(1.0),
            "crossing_share": 0.0,
        },
    }
    assert second["by_group"]["synthetic"]["mean_ratio_to_deit_sc"] == pytest.approx(101 / 100)
    assert second["by_group"]["real"]["median_ratio_to_deit_sc"] == pytest.approx(64.5 / 65)


def test_a_planner_extension_is_compared_under_its_own_name(tmp_path):
    zero, one = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0], [20.0] * 8
    folders = [
        _sweep(tmp_path / "a", 0, zero, codec="path_sc_expected"),
        _sweep(tmp_path / "b", 1, one, codec="path_sc_expected", crossed=(0,)),
    ]
    result = compare_streams(folders, codec="path_sc_expected")
    second = result["streams"]["1"]
    assert second["path_sc_expected_weight_error"]["mean"] == pytest.approx(20.0)
    assert second["path_sc_expected_crossing_runs"] == 1
    assert second["by_group"]["synthetic"]["crossing_share"] == 0.25
    assert result["what"].startswith("path_sc_expected's closed loop")
    # The control: the same sweeps hold no plain Path-SC runs to compare.
    with pytest.raises(StreamComparisonError, match=r"a: no path_sc runs at awgn 12 dB$"):
        compare_streams(folders)
    with pytest.raises(
        StreamComparisonError, match=r"^'deit_sc' draws no MC-LBC walks: expected one of path_sc, "
    ):
        compare_streams(folders, codec="deit_sc")


def test_sweeps_whose_control_codec_differs_are_not_streams_of_one_sweep(tmp_path):
    path_sc = [1.0] * 8
    other = [10.0, 20.0, 31.0, 40.0, 50.0, 60.0, 70.0, 80.0]
    folders = [_sweep(tmp_path / "a", 0, path_sc), _sweep(tmp_path / "b", 1, path_sc, deit=other)]
    with pytest.raises(
        StreamComparisonError,
        match=r"^deit_sc differs between streams 0 and 1 "
        r"in 1 units \(first \('m2', 0\)\): the sweeps differ in more than the "
        r"sampler$",
    ):
        compare_streams(folders)
    # The control: DeiT-SC's timings differ between any two runs; its outcomes do not.
    timed = [_sweep(tmp_path / "c", 0, path_sc), _sweep(tmp_path / "d", 1, path_sc, ugv_ms=99.0)]
    assert compare_streams(timed)["between_streams"]["0-1"]["identical_units"] == 8


def test_two_sweeps_of_one_stream_and_a_lone_sweep_are_refused(tmp_path):
    a = _sweep(tmp_path / "a", 2, [1.0] * 8)
    b = _sweep(tmp_path / "b", 2, [1.0] * 8)
    with pytest.raises(StreamComparisonError, match=r"a and .*b are both stream 2$"):
        compare_streams([a, b])
    with pytest.raises(
        StreamComparisonError, match=r"^needs sweeps of two streams or more, got 1$"
    ):
        compare_streams([a])
    with pytest.raises(StreamComparisonError, match=r"missing.summary\.json: unreadable"):
        compare_streams([a, tmp_path / "missing"])
    alone = [_sweep(tmp_path / f"alone{k}", k, [1.0] * 8) for k in (0, 1)]
    for folder in alone:  # Path-SC's runs without DeiT-SC's: nothing to compare it with
        runs = (folder / "runs.csv").read_text().splitlines(keepends=True)
        (folder / "runs.csv").write_text("".join(r for r in runs if ",deit_sc," not in r))
    with pytest.raises(StreamComparisonError, match=r"^no \(map, pair\) unit has both path_sc"):
        compare_streams(alone)


def test_the_command_line_says_why_in_one_line_with_status_2(tmp_path):
    a = _sweep(tmp_path / "a", 0, [1.0] * 8)
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "compare_streams.py"),
            str(a),
            "--out",
            str(tmp_path / "out.json"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2, result.stderr
    assert (
        result.stderr == "scripts/compare_streams.py: needs sweeps of two streams or more, got 1\n"
    )
    assert not (tmp_path / "out.json").exists()
