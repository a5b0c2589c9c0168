#!/usr/bin/env python3
"""Reproduce the paper's Figs. 4-6 and Table I, and compare every codec at equal channel-use
budgets.

Writes runs.csv, summary.json, the figures and table_i.md to --out (default out/eval);
--results-page also writes docs/results.md from this run. An interrupted sweep resumes from
its cache. --ros also checks that the ROS system gives the direct pipeline's metrics.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc_apps.cli import make_parser

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = make_parser("scripts/evaluate.py", __doc__)
    parser.add_argument(
        "--quick", action="store_true", help="2 maps, SNR {0, 12}, one budget: minutes"
    )
    parser.add_argument("--out", type=Path, default=Path("out/eval"), help="output folder")
    parser.add_argument(
        "--workers", type=int, choices=range(1, 65), metavar="N", default=2, help="processes"
    )
    parser.add_argument(
        "--no-ablations", action="store_true", help="skip the uniform/path-only/oracle re-sends"
    )
    parser.add_argument("--ros", action="store_true", help="also run the ROS equality check")
    parser.add_argument(
        "--results-page",
        action="store_true",
        help="write docs/results.md and docs/results/*.png from this run",
    )
    args = parser.parse_args()

    from pathsc_apps.experiments.evaluation import (
        SweepConfig,
        default_maps,
        quick_maps,
        run_sweep,
    )
    from pathsc_apps.experiments.evaluation_report import check_goals, results_page, write_outputs

    if args.quick:
        config = SweepConfig(
            maps=quick_maps(),
            snrs=(0.0, 12.0),
            pairs=1,
            epochs=2,
            # JPEG at quality 30 is 1.2 Mbit of LDPC decoding per map: the full run has it.
            codecs=("path_sc", "deit_sc", "mae_sc", "jpeg_capacity_bound"),
            budgets=(30_000,),
            workers=args.workers,
            ablations=not args.no_ablations,
        )
    else:
        config = SweepConfig(
            maps=default_maps(), workers=args.workers, ablations=not args.no_ablations
        )
    rows = run_sweep(config, args.out)
    summary = write_outputs(rows, args.out, "Path-SC evaluation")
    ros = None
    if args.ros:
        from pathsc_apps.system.ros_check import compare

        ros = compare()
        (args.out / "ros_check.json").write_text(json.dumps(ros, indent=1))
        print(f"ROS check: {'equal' if ros['equal'] else 'DIFFERENT'}")
    for line in check_goals(summary):
        print(line)
    if args.results_page:
        import shutil

        figures = ROOT / "docs" / "results"
        figures.mkdir(parents=True, exist_ok=True)
        for png in args.out.glob("*.png"):
            shutil.copy(png, figures / png.name)
        shutil.copy(args.out / "summary.json", figures / "summary.json")
        page = results_page(summary, args.out, config, ros, ROOT / "docs" / "results_discussion.md")
        (ROOT / "docs" / "results.md").write_text(page)
    print(f"outputs in {args.out}")
    return 0 if (ros is None or ros["equal"]) else 1


if __name__ == "__main__":
    sys.exit(main())
