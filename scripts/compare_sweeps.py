#!/usr/bin/env python3
"""Compare two sweeps that differ in one part: a candidate checkpoint, a refitted table.

    scripts/compare_sweeps.py BASE_DIR CANDIDATE_DIR --out FILE [--same CODEC ...]
        [--group GROUP ...] [--source base=TEXT] [--source candidate=TEXT]

Each DIR is a sweep's output folder (runs.csv and summary.json) over the same maps, pairs and
seeds. Writes FILE (JSON): per map group and for each codec whose runs changed, both sweeps'
map-bootstrap figures on the same (map, pair) units, their crossing runs, the maps the
candidate lowers and raises, one-sided Wilcoxon tests both ways, and both sweeps'
development goal figures (``pathsc_apps.experiments.sweep_comparison``). Exit status 2, with
the reason, when a --same codec's runs differ between the sweeps (they differ in more than
the candidate).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc_apps.cli import add_comparison_arguments, make_parser

SIDES = ("base", "candidate")


def _source(text: str) -> tuple[str, str]:
    side, sep, source = text.partition("=")
    if not sep or side not in SIDES:
        raise argparse.ArgumentTypeError(f"expected base=TEXT or candidate=TEXT, got {text!r}")
    return side, source


def main() -> int:
    parser = make_parser("scripts/compare_sweeps.py", __doc__)
    parser.add_argument("base", type=Path, metavar="BASE_DIR", help="the sweep compared against")
    parser.add_argument("candidate", type=Path, metavar="CANDIDATE_DIR", help="the changed sweep")
    parser.add_argument(
        "--same",
        action="append",
        metavar="CODEC",
        help="a codec the change must leave alone, checked unit by unit (default: deit_sc)",
    )
    parser.add_argument(
        "--every-codec-changes",
        action="store_true",
        help="the change reaches every codec (another estimator): check none as unchanged",
    )
    parser.add_argument(
        "--metric",
        choices=("paper", "truth"),
        default="paper",
        help="score routes on the paper's metric or on the truth (land-cover labels)",
    )
    parser.add_argument(
        "--group",
        action="append",
        metavar="GROUP",
        help="a map group compared (runs.csv's group; default: every group)",
    )
    add_comparison_arguments(
        parser,
        _source,
        "SIDE=TEXT",
        "how a side was made, recorded in the JSON (default: its folder)",
    )
    args = parser.parse_args()

    from pathsc_apps.experiments.sweep_comparison import SweepComparisonError, compare_sweeps

    try:
        result = compare_sweeps(
            args.base,
            args.candidate,
            () if args.every_codec_changes else tuple(args.same or ("deit_sc",)),
            args.channel,
            args.snr_db,
            dict(args.source),
            args.group,
            args.metric,
        )
    except SweepComparisonError as error:
        print(f"scripts/compare_sweeps.py: {error}", file=sys.stderr)
        return 2
    args.out.write_text(json.dumps(result, indent=1, ensure_ascii=False) + "\n")
    for codec, groups in result["changed"].items():
        for group, figures in groups.items():
            weight = figures["weight_error"]
            crossing = figures["crossing_runs"]
            print(
                f"{codec} / {group}: mean {weight['base']['mean']:.1f} -> "
                f"{weight['candidate']['mean']:.1f}, median {weight['base']['median']:.1f} -> "
                f"{weight['candidate']['median']:.1f}, crossing runs {crossing['base']} -> "
                f"{crossing['candidate']}; lower on {figures['maps_lower']} maps, higher on "
                f"{figures['maps_higher']}"
            )
    print(f"unchanged: {', '.join(result['unchanged']) or 'none'}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
