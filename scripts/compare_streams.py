#!/usr/bin/env python3
"""Compare sweeps that differ only in their MC-LBC sampler stream (``--sampler-stream K``).

    scripts/compare_streams.py OUT_DIR [OUT_DIR ...] --out FILE [--source K=TEXT ...]
        [--codec VARIANT]

Each OUT_DIR is a sweep's output folder (runs.csv and summary.json); its stream is read from
its summary. Writes FILE (JSON): the closed loop's figures per stream (Path-SC's, or a planner
extension's with --codec), overall and per map group, the unit-by-unit differences against
the lowest stream, and every unit averaged over the streams
(``pathsc_apps.experiments.sampler_streams``). Exit status 2, with the reason, when the sweeps
are not streams of one sweep (for example when DeiT-SC's runs differ between them).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc_apps.cli import add_comparison_arguments, make_parser


def _source(text: str) -> tuple[int, str]:
    stream, sep, source = text.partition("=")
    if not sep or not stream.strip().isdigit():
        raise argparse.ArgumentTypeError(f"expected K=TEXT with a stream number K, got {text!r}")
    return int(stream), source


def main() -> int:
    parser = make_parser("scripts/compare_streams.py", __doc__)
    parser.add_argument("folders", type=Path, nargs="+", metavar="OUT_DIR", help="sweep outputs")
    add_comparison_arguments(
        parser,
        _source,
        "K=TEXT",
        "how stream K's sweep was run, recorded in the JSON (default: its folder)",
    )
    from pathsc_apps.experiments.evaluation import variants as registry
    from pathsc_apps.experiments.sampler_streams import StreamComparisonError, compare_streams

    parser.add_argument(
        "--codec",
        choices=registry.closed_loops(),
        default="path_sc",
        help="the closed-loop variant compared (its sweeps must have run it)",
    )
    args = parser.parse_args()
    try:
        result = compare_streams(
            args.folders, dict(args.source), args.channel, args.snr_db, args.codec
        )
    except StreamComparisonError as error:
        print(f"scripts/compare_streams.py: {error}", file=sys.stderr)
        return 2
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    for stream, figures in result["streams"].items():
        weight = figures[f"{args.codec}_weight_error"]
        print(
            f"stream {stream}: mean {weight['mean']:.1f}, median {weight['median']:.1f}, "
            f"{figures['ratio_of_means_to_deit_sc']:.2f} x DeiT-SC"
        )
        for group, ratios in figures["by_group"].items():
            print(
                f"  {group or 'maps'}: mean {ratios['mean_ratio_to_deit_sc']:.3f} x, median "
                f"{ratios['median_ratio_to_deit_sc']:.3f} x DeiT-SC's; crossing in "
                f"{100 * ratios['crossing_share']:.1f} % of {ratios['units']} units"
            )
    average = result["stream_average"][f"{args.codec}_weight_error"]
    print(
        f"average: mean {average['mean']:.1f} [{average['ci_low']:.1f}, "
        f"{average['ci_high']:.1f}], median {average['median']:.1f}; wrote {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
