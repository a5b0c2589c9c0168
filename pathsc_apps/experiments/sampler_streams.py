"""Path-SC under several MC-LBC sampler streams: how much of its figures the walks decide.

Sweeps that differ only in ``SweepConfig.sampler_stream`` (``scripts/evaluate.py
--sampler-stream K``) share maps, pairs and channel draws, so every other codec's runs are
identical between them and Path-SC's differ only by the Monte Carlo walks of MC-LBC. This
compares such sweeps at one condition (Table I's by default): each stream's Path-SC figures
with the statistics of the sweep itself (the same bootstrap keys, so stream 0's equal its
Table I row), the unit-by-unit differences against the lowest stream, and every unit averaged
over the streams, an estimate of Path-SC's figures with the walks' randomness averaged out.
Any closed-loop variant can be compared (``codec``: plain Path-SC or a planner extension),
with its ratios to DeiT-SC per map group (synthetic, real, ...), where the development goals
are set, so that a goal missed or met by a few hundredths can be set beside the walks' spread.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pathsc_apps.experiments.evaluation import variants as registry
from pathsc_apps.experiments.evaluation.summary import (
    ratio_or_none,
)
from pathsc_apps.experiments.statistics import describe, paired_test
from pathsc_apps.experiments.sweep_comparison import (
    OUTCOMES,
    SweepComparisonError,
    Unit,
    condition_runs,
    crossed,
    read_summary,
)

CONTROL = "deit_sc"
TOP_UNITS = 5  # units listed as carrying most of a difference


class StreamComparisonError(SweepComparisonError):
    """The sweeps cannot be compared as sampler streams of one sweep."""


def _runs(folder: Path, codec: str, channel: str, snr_db: float) -> dict[str, dict[Unit, dict]]:
    """``codec``'s and the control's main (not budgeted) runs at (``channel``, ``snr_db``), by
    codec and unit; runs.csv is read once for both."""
    try:
        return condition_runs(folder, channel, snr_db, {codec, CONTROL})
    except SweepComparisonError as error:
        raise StreamComparisonError(str(error)) from error


def _sweep(folder: Path) -> dict:
    try:
        return read_summary(folder)
    except SweepComparisonError as error:
        raise StreamComparisonError(str(error)) from error


def compare_streams(
    folders: Sequence[Path],
    sources: Mapping[int, str] | None = None,
    channel: str = "awgn",
    snr_db: float = 12.0,
    codec: str = "path_sc",
) -> dict:
    """The comparison of ``codec``'s runs in the sweeps in ``folders`` (each with runs.csv and
    summary.json); ``sources`` says, per stream, how its sweep was run."""
    if codec not in registry.closed_loops():
        raise StreamComparisonError(
            f"{codec!r} draws no MC-LBC walks: expected one of {', '.join(registry.closed_loops())}"
        )
    streams: dict[int, Path] = {}
    summaries: dict[int, dict] = {}
    for folder in folders:
        summary = _sweep(folder)
        stream = int(summary.get("sweep", {}).get("sampler_stream", 0))
        if stream in streams:
            raise StreamComparisonError(f"{streams[stream]} and {folder} are both stream {stream}")
        streams[stream], summaries[stream] = folder, summary
    if len(streams) < 2:
        raise StreamComparisonError(f"needs sweeps of two streams or more, got {len(streams)}")
    order = sorted(streams)
    runs = {k: _runs(streams[k], codec, channel, snr_db) for k in order}
    ours = {k: runs[k][codec] for k in order}
    control = {k: runs[k][CONTROL] for k in order}
    units = sorted(ours[order[0]])
    if not units:
        raise StreamComparisonError(
            f"{streams[order[0]]}: no {codec} runs at {channel} {snr_db:g} dB"
        )
    for k in order[1:]:
        if sorted(ours[k]) != units or sorted(control[k]) != sorted(control[order[0]]):
            raise StreamComparisonError(
                f"streams {order[0]} and {k} ran other (map, pair) units: not one sweep's streams"
            )
        changed = [
            u
            for u in control[k]
            if any(control[k][u][f] != control[order[0]][u][f] for f in OUTCOMES)
        ]
        if changed:
            raise StreamComparisonError(
                f"{CONTROL} differs between streams {order[0]} and {k} in {len(changed)} units "
                f"(first {changed[0]}): the sweeps differ in more than the sampler"
            )
    maps = [unit[0] for unit in units]
    weight = np.array([[float(ours[k][u]["weight_error"]) for u in units] for k in order])
    control_weight = {u: float(r["weight_error"]) for u, r in control[order[0]].items()}
    cell = f"{codec}/{channel}/{snr_db:g}"

    def figures(values: Sequence[float], name: str) -> dict:
        test = paired_test(dict(zip(units, map(float, values), strict=True)), control_weight)
        if test is None:
            raise StreamComparisonError(f"no (map, pair) unit has both {codec} and {CONTROL} runs")
        return {
            f"{codec}_weight_error": describe(values, maps, name),
            f"{CONTROL}_weight_error_mean": test.mean_b,
            f"ratio_of_means_to_{CONTROL}": test.ratio_of_means,
            f"units_below_{CONTROL}": test.wins,
            f"units_above_{CONTROL}": test.losses,
        }

    per_stream = {}
    for row, k in enumerate(order):
        crossing_runs = sum(crossed(ours[k][u]) for u in units)
        per_stream[str(k)] = {
            "source": (sources or {}).get(k, str(streams[k])),
            "wall_s": summaries[k].get("timing", {}).get("wall_s"),
            **figures(weight[row], f"{cell}/weight_error"),  # the sweep's own bootstrap key
            f"{codec}_channel_uses_mean": float(
                np.mean([float(ours[k][u]["channel_uses"]) for u in units])
            ),
            f"{codec}_crossing_runs": crossing_runs,
            "by_group": _by_group(ours[k], control[order[0]], units, weight[row]),
        }
    between = {}
    for row, k in enumerate(order[1:], start=1):
        difference = weight[0] - weight[row]
        largest = np.argsort(-np.abs(difference), kind="stable")[:TOP_UNITS]
        total = float(np.abs(difference).sum())
        between[f"{order[0]}-{k}"] = {
            "identical_units": int(np.sum(difference == 0.0)),
            "units": len(units),
            "mean_difference": float(difference.mean()),
            f"share_of_absolute_difference_in_top_{TOP_UNITS}_units": (
                float(np.abs(difference[largest]).sum()) / total if total else 0.0
            ),
            f"top_{TOP_UNITS}_units": [
                {
                    "map": units[i][0],
                    "pair": units[i][1],
                    "weight_error": [float(weight[0, i]), float(weight[row, i])],
                }
                for i in largest
            ],
        }
    means, medians = weight.mean(axis=1), np.median(weight, axis=1)
    return {
        "what": (
            f"{codec}'s closed loop at {channel} {snr_db:g} dB under {len(order)} MC-LBC "
            f"sampler streams (SweepConfig.sampler_stream): the same maps, pairs and channel "
            f"draws, other Monte Carlo walks; {CONTROL} identical in every stream (checked)"
        ),
        "streams": per_stream,
        "between_streams": between,
        "spread": {
            "mean_min": float(means.min()),
            "mean_max": float(means.max()),
            "median_min": float(medians.min()),
            "median_max": float(medians.max()),
        },
        "stream_average": {
            "what": (
                "each (map, pair) unit's weight error averaged over the streams, then the "
                "map-bootstrap statistics over the units: the walks' randomness averaged out"
            ),
            **figures(weight.mean(axis=0), f"{cell}/weight_error/stream_average"),
        },
    }


def _by_group(
    ours: Mapping[Unit, dict], control: Mapping[Unit, dict], units: list[Unit], weight: np.ndarray
) -> dict[str, dict]:
    """Per map group (runs.csv's ``group``), on the units both codecs ran: the ratios of the
    mean and of the median weight error to the control's, as ``group_goals`` states the
    goals, and the share of units whose route crossed a cell blocked on the original."""
    groups: dict[str, list[int]] = {}
    for i, unit in enumerate(units):
        if unit in control:
            groups.setdefault(str(ours[unit].get("group") or ""), []).append(i)
    out = {}
    for group, rows in sorted(groups.items()):
        mine = weight[rows]
        theirs = np.array([float(control[units[i]]["weight_error"]) for i in rows])
        medians = float(np.median(mine)), float(np.median(theirs))
        crossings = [crossed(ours[units[i]]) for i in rows]
        out[group] = {
            "units": len(rows),
            f"mean_ratio_to_{CONTROL}": ratio_or_none(float(mine.mean()), float(theirs.mean())),
            f"median_ratio_to_{CONTROL}": ratio_or_none(*medians),
            "crossing_share": float(np.mean(crossings)),
        }
    return out
