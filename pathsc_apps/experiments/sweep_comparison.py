"""Two sweeps that differ in one part, compared unit by unit: a candidate against the shipped.

A candidate checkpoint, a refitted table or another planner option changes some codecs' runs
and leaves the others' alone: with the same maps, pairs, seeds and channel draws, DeiT-SC's
runs are identical in both sweeps when only Path-SC's transceiver changed. This checks that
(the ``same`` codecs' outcomes must match unit for unit, or the sweeps differ in more than
the candidate) and then, per map group (runs.csv's ``group``) and for each codec both ran
whose runs changed, sets the two sweeps' figures side by side on the same (map, pair) units: the
map-bootstrap statistics of each, the crossing runs of each and of both, how many maps the
candidate lowers and raises (per-map mean differences), one-sided Wilcoxon tests both ways
over the map-level differences, and both sweeps' development goal figures
(``by_map_group_awgn_12db`` of their summaries) where the condition is the goals'.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pathsc_apps.experiments.evaluation.summary import TABLE_I_CONDITION, is_budget_row
from pathsc_apps.experiments.statistics import describe, paired_test

Unit = tuple[str, int]  # (map, pair)
# What a run's outcome is (its timings differ from run to run and are not compared)
OUTCOMES = ("weight_error", "non_traversable_traversals", "channel_uses", "data_kb", "mean_delta")
SIDES = ("base", "candidate")
# The columns each metric scores a route by: (weight error, crossings). The paper's is against
# the UGV's estimator on the original; the truth's against τ* from the land-cover labels, the
# one that compares sweeps whose estimators differ (their paper's references differ too).
METRICS = {
    "paper": ("weight_error", "non_traversable_traversals"),
    "truth": ("truth_weight_error", "truth_crossings"),
}


class SweepComparisonError(ValueError):
    """The sweeps cannot be compared as the same sweep with one part changed."""


def condition_runs(
    folder: Path,
    channel: str,
    snr_db: float,
    codecs: set[str] | None = None,
    groups: set[str] | None = None,
) -> dict[str, dict[Unit, dict]]:
    """The main (not budgeted) runs.csv rows of one sweep at (``channel``, ``snr_db``), by
    codec (those in ``codecs``, or every codec) and unit, of the map groups in ``groups``
    (or of every group)."""
    path = folder / "runs.csv"
    try:
        with path.open(newline="") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as error:
        raise SweepComparisonError(f"{path}: {error.strerror or error}") from error
    runs: dict[str, dict[Unit, dict]] = {codec: {} for codec in codecs or ()}
    for row in rows:
        if (
            (codecs is None or row["codec"] in codecs)
            and (groups is None or row.get("group") in groups)
            and row["channel"] == channel
            and float(row["snr_db"]) == snr_db
            and not is_budget_row(row)
        ):
            runs.setdefault(row["codec"], {})[(row["map"], int(row["pair"]))] = row
    return runs


def read_summary(folder: Path) -> dict:
    path = folder / "summary.json"
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise SweepComparisonError(f"{path}: unreadable ({error})") from error


def crossed(row: dict, metric: str = "paper") -> bool:
    """The run's route crossed a cell that is blocked on the original (the paper's metric)
    or on the ground (the truth)."""
    return int(float(row[METRICS[metric][1]] or 0)) > 0


def differing_units(a: Mapping[Unit, dict], b: Mapping[Unit, dict]) -> list[Unit]:
    """The units whose outcomes (:data:`OUTCOMES`) differ between two codecs' runs, or that
    only one of them ran."""
    return sorted(
        u
        for u in a.keys() | b.keys()
        if u not in a or u not in b or any(a[u][f] != b[u][f] for f in OUTCOMES)
    )


def compare_sweeps(
    base: Path,
    candidate: Path,
    same: Sequence[str] = ("deit_sc",),
    channel: str = TABLE_I_CONDITION[0],
    snr_db: float = TABLE_I_CONDITION[1],
    sources: Mapping[str, str] | None = None,
    groups: Sequence[str] | None = None,
    metric: str = "paper",
) -> dict:
    """The comparison of the sweeps in ``base`` and ``candidate`` (each with runs.csv and
    summary.json) over the map ``groups`` (default: all); ``same`` names the codecs the change
    must not touch there, ``sources`` says how each side was made (keys ``base``,
    ``candidate``). A change that reaches every codec of some groups (a refitted grey-camera
    cue moves every codec's grey maps) is compared on the other groups. ``metric`` names the
    columns routes are scored by (:data:`METRICS`)."""
    if metric not in METRICS:
        raise SweepComparisonError(f"unknown metric {metric!r}: expected one of {sorted(METRICS)}")
    folders = dict(zip(SIDES, (base, candidate), strict=True))
    chosen = set(groups) if groups else None
    runs = {
        side: condition_runs(folder, channel, snr_db, groups=chosen)
        for side, folder in folders.items()
    }
    summaries = {side: read_summary(folder) for side, folder in folders.items()}
    for codec in same:
        if not runs["base"].get(codec):
            raise SweepComparisonError(f"{base}: no {codec} runs at {channel} {snr_db:g} dB")
        if changed := differing_units(runs["base"][codec], runs["candidate"].get(codec, {})):
            raise SweepComparisonError(
                f"{codec} differs between the sweeps in {len(changed)} units (first "
                f"{changed[0]}): they differ in more than the candidate"
            )
    shared = sorted(runs["base"].keys() & runs["candidate"].keys())
    changed = [c for c in shared if differing_units(runs["base"][c], runs["candidate"][c])]
    for codec in changed:
        if sorted(runs["base"][codec]) != sorted(runs["candidate"][codec]):
            raise SweepComparisonError(f"the sweeps ran {codec} on other (map, pair) units")
    goals = (channel, snr_db) == TABLE_I_CONDITION
    return {
        "what": (
            f"two sweeps at {channel} {snr_db:g} dB paired by (map, pair): the codecs whose "
            f"runs changed, per map group, on the {metric} metric; "
            + (f"{', '.join(same)} identical in both (checked)" if same else "no codec checked")
        ),
        "metric": metric,
        "sources": {side: (sources or {}).get(side, str(folders[side])) for side in SIDES},
        "groups": sorted(chosen) if chosen else "all",
        "wall_s": {side: summaries[side].get("timing", {}).get("wall_s") for side in SIDES},
        "unchanged": [c for c in shared if c not in changed],
        "only_in": {
            side: sorted(runs[side].keys() - runs[other].keys())
            for side, other in zip(SIDES, reversed(SIDES), strict=True)
        },
        "changed": {
            codec: _by_group(runs["base"][codec], runs["candidate"][codec], codec, metric)
            for codec in changed
        },
        "goals": (
            {side: summaries[side].get("by_map_group_awgn_12db") for side in SIDES}
            if goals
            else None
        ),
    }


def _by_group(
    base: Mapping[Unit, dict], candidate: Mapping[Unit, dict], codec: str, metric: str
) -> dict:
    error_column = METRICS[metric][0]
    groups: dict[str, list[Unit]] = {}
    for unit, row in base.items():
        groups.setdefault(str(row.get("group") or ""), []).append(unit)
    out = {}
    for group, units in sorted(groups.items()):
        units.sort()
        maps = [u[0] for u in units]
        weight = {
            side: {u: float(rows[u][error_column]) for u in units}
            for side, rows in zip(SIDES, (base, candidate), strict=True)
        }
        per_map: dict[str, list[float]] = {}
        for u in units:
            per_map.setdefault(u[0], []).append(weight["candidate"][u] - weight["base"][u])
        differences = np.array([np.mean(v) for v in per_map.values()])
        name = f"compare/{codec}/{group}"
        lower = paired_test(weight["candidate"], weight["base"], name=f"{name}/lower")
        higher = paired_test(weight["base"], weight["candidate"], name=f"{name}/higher")
        out[group or "maps"] = {
            "units": len(units),
            "maps": len(per_map),
            "weight_error": {
                side: describe(list(weight[side].values()), maps, f"{name}/{side}")
                for side in SIDES
            },
            "mean_delta": {
                side: float(np.mean([float(rows[u]["mean_delta"] or "nan") for u in units]))
                for side, rows in zip(SIDES, (base, candidate), strict=True)
            },
            "crossing_runs": {
                "base": sum(crossed(base[u], metric) for u in units),
                "candidate": sum(crossed(candidate[u], metric) for u in units),
                "both": sum(
                    crossed(base[u], metric) and crossed(candidate[u], metric) for u in units
                ),
            },
            "maps_lower": int((differences < 0).sum()),
            "maps_higher": int((differences > 0).sum()),
            "candidate_below_base": lower.as_dict() if lower else None,
            "base_below_candidate": higher.as_dict() if higher else None,
        }
    return out
