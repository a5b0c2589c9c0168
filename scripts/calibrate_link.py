#!/usr/bin/env python3
"""Measure the MCS thresholds of the coded link (5G NR LDPC + QAM, Sionna) that link
adaptation reads: per scheme, block length and channel, the lowest SNR on a 0.25 dB grid
(0.5 dB for fast fading) at which at most 1 % of the code blocks fail, two grid points in a
row. About 15 minutes on one core; writes pathsc/digital/mcs_thresholds.json with every
measured point."""

from __future__ import annotations

import json
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc.digital.mcs import MCS_TABLE, SHIPPED_THRESHOLDS
from pathsc_apps.cli import in_range, make_parser


def merged(path: Path, table: dict) -> dict:
    """``table`` with the columns of an existing measured table at ``path`` that it lacks."""
    if not path.exists():
        return table
    old = json.loads(path.read_text())
    if old.get("provisional") or old.get("schemes") != table["schemes"]:
        return table
    for key in ("threshold_db", "curves", "blocks_per_point"):
        table[key] = {**old.get(key, {}), **table[key]}
    return table


def main() -> int:
    parser = make_parser("scripts/calibrate_link.py", __doc__)
    parser.add_argument(
        "--blocks", type=in_range(int, 1, 10**6), default=200, help="code blocks per SNR point"
    )
    parser.add_argument(
        "--seed", type=in_range(int, 0, 2**31 - 1), default=0, help="seed of payloads and noise"
    )
    parser.add_argument(
        "--models",
        nargs="+",
        default=["awgn", "rayleigh_fast"],
        choices=["awgn", "rayleigh_fast"],
        help="channel columns to measure; the table's other columns are kept",
    )
    parser.add_argument("--out", type=Path, default=SHIPPED_THRESHOLDS, help="table to write")
    args = parser.parse_args()

    import torch
    from tqdm import tqdm

    from pathsc_apps.experiments.link_calibration import BLOCK_BITS, measure_thresholds

    torch.set_num_threads(1)
    models = tuple(args.models)
    bar = tqdm(total=len(models) * len(BLOCK_BITS) * len(MCS_TABLE), desc="schemes", disable=None)
    table = measure_thresholds(args.blocks, args.seed, progress=bar.update, models=models)
    bar.close()
    table = merged(args.out, table)
    args.out.write_text(json.dumps(table, indent=1) + "\n")
    for column, values in table["threshold_db"].items():
        print(column, ", ".join("-" if v is None else f"{v:g}" for v in values))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
