#!/usr/bin/env python3
"""Draw the development goals' figures per map group for chosen variants, from results files.

    scripts/plot_goals.py VARIANT=FILE [VARIANT=FILE ...] --out PNG [--title TEXT]

FILE is a sweep's summary.json or a results file with its ``by_map_group_awgn_12db``
section; VARIANT is path_sc or a planner extension that file measured. One bar per variant in
the order given: mean and median weight-error ratios to DeiT-SC and the share of runs
crossing an obstacle, per map group, against the goals (``pathsc_apps.experiments.goal_figure``).
Exit status 2, with the reason, when a file lacks a variant's figures.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc_apps.cli import make_parser


def _source(text: str) -> tuple[str, Path]:
    variant, sep, path = text.partition("=")
    if not sep or not variant or not path:
        raise argparse.ArgumentTypeError(f"expected VARIANT=FILE, got {text!r}")
    return variant, Path(path)


def main() -> int:
    parser = make_parser("scripts/plot_goals.py", __doc__)
    parser.add_argument(
        "sources", type=_source, nargs="+", metavar="VARIANT=FILE", help="what to draw"
    )
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    parser.add_argument("--title", default="", help="the figure's first title line")
    args = parser.parse_args()

    from pathsc_apps.experiments.goal_figure import GoalFigureError, draw_goals

    try:
        draw_goals(args.sources, args.out, args.title)
    except GoalFigureError as error:
        print(f"scripts/plot_goals.py: {error}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
