#!/usr/bin/env python3
"""Measure the σ² table, the frontier's noise levels and the model card's held-out figures.

σ²(codec, δ, SNR, channel) = Var(τ̂ − τ) on held-out synthetic maps (seeds 300+, never
trained on); the frontier's noise level is the 99.9th percentile of |τ̂_a − τ̂_b| for a map
sent twice at the same δ through independent channel draws; the model card adds PSNR,
traversability class agreement and τ MAE at SNR 0/6/12/18 dB, AWGN and Rayleigh, on those
maps and on the held-out real map.
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc.allocation.frontier import SHIPPED_NOISE_TABLE
from pathsc.allocation.perturbation import SHIPPED_TABLE, calibrated_file
from pathsc.traversability import DEFAULT_ESTIMATOR, ESTIMATORS
from pathsc_apps.cli import in_range, make_parser

ROOT = Path(__file__).resolve().parents[1]
DELTAS = (0.1, 0.3, 0.5, 0.7, 1.0)
SNRS = (0.0, 6.0, 12.0, 18.0)
CHANNELS = ("awgn", "rayleigh_block")


def main() -> int:
    parser = make_parser("scripts/calibrate.py", __doc__)
    parser.add_argument(
        "--maps",
        type=in_range(int, 1, 100),
        metavar="N",
        default=2,
        help="calibration maps to measure on (seeds 300-399, reserved: never evaluated on)",
    )
    parser.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default=DEFAULT_ESTIMATOR,
        help="whose τ̂ the tables describe; another than the default writes its tables beside "
        "the default's (NAME.<estimator>.json) and no model card",
    )
    parser.add_argument(
        "--table", type=Path, help="σ² table to write (default: the estimator's shipped one)"
    )
    parser.add_argument(
        "--card", type=Path, default=ROOT / "docs" / "model_card.md", help="model card to write"
    )
    parser.add_argument(
        "--noise-table",
        type=Path,
        help="noise levels to write (default: the estimator's shipped ones)",
    )
    parser.add_argument("--skip-card", action="store_true", help="do not write the model card")
    parser.add_argument(
        "--frontier-only", action="store_true", help="measure only the frontier's noise levels"
    )
    args = parser.parse_args()
    args.table = args.table or calibrated_file(SHIPPED_TABLE, args.estimator)
    args.noise_table = args.noise_table or calibrated_file(SHIPPED_NOISE_TABLE, args.estimator)
    args.skip_card = args.skip_card or args.estimator != DEFAULT_ESTIMATOR
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")

    import torch
    from tqdm import tqdm

    from pathsc.codecs import load_transceiver
    from pathsc_apps.experiments.calibration import calibrate, frontier_noise
    from pathsc_apps.experiments.model_card import held_out_maps, model_card, real_held_out

    torch.set_num_threads(2)
    codecs = {name: load_transceiver(name) for name in ("path_sc", "deit_sc", "mae_sc")}
    images = held_out_maps(args.maps)
    bar = tqdm(
        total=len(SNRS) * len(CHANNELS) * (len(DELTAS) + 2), desc="frontier noise", disable=None
    )
    noise = frontier_noise(
        codecs, images, DELTAS, SNRS, CHANNELS, progress=bar.update, estimator=args.estimator
    )
    bar.close()
    noise.save(args.noise_table)
    print(f"frontier noise levels: {args.noise_table}")
    if args.frontier_only:
        return 0
    bar = tqdm(
        total=len(SNRS) * len(CHANNELS) * (len(DELTAS) + 2), desc="calibration", disable=None
    )
    table, measured = calibrate(
        codecs, images, DELTAS, SNRS, CHANNELS, progress=bar.update, estimator=args.estimator
    )
    bar.close()
    table.save(args.table)
    args.table.with_suffix(".measurements.json").write_text(json.dumps(measured, indent=1))
    print(f"σ² table: {args.table}")
    if not args.skip_card:
        args.card.parent.mkdir(parents=True, exist_ok=True)
        args.card.write_text(model_card(codecs, images, real_held_out()))
        print(f"model card: {args.card}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
