"""Comparing a candidate's sweep with the shipped one (scripts/compare_sweeps.py)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from pathsc_apps.experiments.sweep_comparison import SweepComparisonError, compare_sweeps

ROOT = Path(__file__).resolve().parents[1]
UNITS = [(f"m{m}", pair) for m in range(1, 7) for pair in (0, 1)]
GROUPS = {"m1": "synthetic", "m2": "synthetic", "m3": "synthetic", "m4": "synthetic"}
DEIT = [float(10 * (i + 1)) for i in range(len(UNITS))]


def _sweep(folder: Path, codecs: dict[str, list[float]], crossed: dict[str, set[int]]) -> Path:
    """A sweep's output folder at 12 dB AWGN (maps m5, m6: group real), with a budgeted run
    and a run at another SNR that the comparison must leave out."""
    folder.mkdir()
    rows = []
    for codec, values in codecs.items():
        for i, ((name, pair), value) in enumerate(zip(UNITS, values, strict=True)):
            rows.append(
                dict(
                    map=name,
                    group=GROUPS.get(name, "real"),
                    pair=pair,
                    codec=codec,
                    channel="awgn",
                    snr_db=12.0,
                    budget="",
                    weight_error=value,
                    non_traversable_traversals=int(i in crossed.get(codec, set())),
                    # The truth's columns: another scale, and crossings on other units
                    truth_weight_error=3 * value,
                    truth_crossings=int(i in crossed.get(codec, set()) or i == 11),
                    channel_uses=100 + i,
                    data_kb=1.0,
                    mean_delta=0.5 if codec != "deit_sc" else 1.0,
                )
            )
    rows.append({**rows[-1], "budget": 30000, "weight_error": 1e9})
    rows.append({**rows[-1], "snr_db": 6.0, "weight_error": 1e9})
    with (folder / "runs.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    summary = {"timing": {"wall_s": 7.5}, "by_map_group_awgn_12db": {"synthetic": {"x": 1}}}
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder


SHIPPED = [15.0, 25.0, 30.0, 45.0, 60.0, 55.0, 80.0, 85.0, 100.0, 90.0, 130.0, 110.0]


def test_a_candidate_is_set_beside_the_shipped_sweep_on_the_same_units(tmp_path):
    # The candidate lowers m1-m3 (8 units), raises m4 and leaves the real maps (m5, m6) alone.
    candidate = [5.0, 15.0, 20.0, 35.0, 50.0, 45.0, 90.0, 95.0, 100.0, 90.0, 130.0, 110.0]
    base = _sweep(
        tmp_path / "base",
        {"path_sc": SHIPPED, "deit_sc": DEIT, "mae_sc": [1e3] * 12},
        {"path_sc": {0, 1, 6}},
    )
    cand = _sweep(
        tmp_path / "cand",
        {"path_sc": candidate, "deit_sc": DEIT, "mae_sc": [1e3] * 12},
        {"path_sc": {1, 7}},
    )
    result = compare_sweeps(base, cand, sources={"candidate": "fine-tuned"})
    assert result["unchanged"] == ["deit_sc", "mae_sc"] and list(result["changed"]) == ["path_sc"]
    assert result["sources"] == {"base": str(base), "candidate": "fine-tuned"}
    synthetic = result["changed"]["path_sc"]["synthetic"]
    assert (synthetic["units"], synthetic["maps"]) == (8, 4)
    assert synthetic["weight_error"]["base"]["mean"] == pytest.approx(sum(SHIPPED[:8]) / 8)
    assert synthetic["weight_error"]["candidate"]["mean"] == pytest.approx(sum(candidate[:8]) / 8)
    assert synthetic["crossing_runs"] == {"base": 3, "candidate": 2, "both": 1}
    assert (synthetic["maps_lower"], synthetic["maps_higher"]) == (3, 1)
    lower = synthetic["candidate_below_base"]
    assert (lower["wins"], lower["losses"], lower["maps"]) == (6, 2, 4)
    assert lower["p_value"] < synthetic["base_below_candidate"]["p_value"]
    real = result["changed"]["path_sc"]["real"]
    assert (real["maps_lower"], real["maps_higher"], real["candidate_below_base"]["ties"]) == (
        0,
        0,
        4,
    )
    assert result["goals"] == {side: {"synthetic": {"x": 1}} for side in ("base", "candidate")}
    assert result["wall_s"] == {"base": 7.5, "candidate": 7.5}


def test_sweeps_whose_unchanged_codec_differs_differ_in_more_than_the_candidate(tmp_path):
    other = [*DEIT[:3], DEIT[3] + 1.0, *DEIT[4:]]
    base = _sweep(tmp_path / "a", {"path_sc": SHIPPED, "deit_sc": DEIT}, {})
    cand = _sweep(tmp_path / "b", {"path_sc": SHIPPED, "deit_sc": other}, {})
    with pytest.raises(
        SweepComparisonError,
        match=r"^deit_sc differs between the sweeps in 1 units \(first \('m2', 1\)\)",
    ):
        compare_sweeps(base, cand)
    # The control: with --same naming only a codec that did not change, they compare.
    assert list(compare_sweeps(base, cand, same=("path_sc",))["changed"]) == ["deit_sc"]
    # DeiT-SC differs on a synthetic map only: the real maps compare, DeiT-SC unchanged there.
    real = compare_sweeps(base, cand, groups=["real"])
    assert real["unchanged"] == ["deit_sc", "path_sc"] and real["groups"] == ["real"]
    # A codec only one sweep ran is listed, not compared.
    lone = _sweep(tmp_path / "c", {"path_sc": SHIPPED, "deit_sc": DEIT, "mae_sc": DEIT}, {})
    assert compare_sweeps(base, lone)["only_in"] == {"base": [], "candidate": ["mae_sc"]}
    with pytest.raises(SweepComparisonError, match=r"a: no jpeg runs at awgn 12 dB$"):
        compare_sweeps(base, cand, same=("jpeg",))
    with pytest.raises(SweepComparisonError, match=r"missing.runs\.csv"):
        compare_sweeps(tmp_path / "missing", cand)


def test_the_script_writes_the_comparison_and_exits_2_with_the_reason(tmp_path):
    base = _sweep(tmp_path / "a", {"path_sc": SHIPPED, "deit_sc": DEIT}, {})
    cand = _sweep(tmp_path / "b", {"path_sc": [v + 1.0 for v in SHIPPED], "deit_sc": DEIT}, {})
    script = [sys.executable, str(ROOT / "scripts" / "compare_sweeps.py")]
    done = subprocess.run(
        [*script, str(base), str(cand), "--out", str(tmp_path / "c.json")],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "path_sc / synthetic: mean 49.4 -> 50.4" in done.stdout
    assert json.loads((tmp_path / "c.json").read_text())["unchanged"] == ["deit_sc"]
    refused = subprocess.run(
        [*script, str(base), str(cand), "--out", str(tmp_path / "d.json"), "--same", "path_sc"],
        capture_output=True,
        text=True,
    )
    assert refused.returncode == 2 and not (tmp_path / "d.json").exists()
    assert "path_sc differs between the sweeps in 12 units" in refused.stderr


def test_sweeps_whose_every_codec_changed_compare_on_the_truth(tmp_path):
    # Another estimator moves every codec, and the paper's reference with it: the truth is
    # the metric both sides share.
    lowered = [v - 5.0 for v in SHIPPED]
    base = _sweep(tmp_path / "base", {"path_sc": SHIPPED, "deit_sc": DEIT}, {"path_sc": {0}})
    cand = _sweep(tmp_path / "cand", {"path_sc": lowered, "deit_sc": [v + 1 for v in DEIT]}, {})
    with pytest.raises(
        SweepComparisonError, match="deit_sc differs between the sweeps in 12 units"
    ):
        compare_sweeps(base, cand)
    result = compare_sweeps(base, cand, same=(), metric="truth")
    assert result["metric"] == "truth" and sorted(result["changed"]) == ["deit_sc", "path_sc"]
    synthetic = result["changed"]["path_sc"]["synthetic"]
    assert synthetic["weight_error"]["base"]["mean"] == pytest.approx(3 * sum(SHIPPED[:8]) / 8)
    assert synthetic["weight_error"]["candidate"]["mean"] == pytest.approx(3 * sum(lowered[:8]) / 8)
    # truth crossings: unit 0 (crossed) in the base only; unit 11 is a real map
    assert synthetic["crossing_runs"] == {"base": 1, "candidate": 0, "both": 0}
    assert result["changed"]["path_sc"]["real"]["crossing_runs"]["both"] == 1
    with pytest.raises(SweepComparisonError, match=r"unknown metric 'paperish': expected one of"):
        compare_sweeps(base, cand, same=(), metric="paperish")
