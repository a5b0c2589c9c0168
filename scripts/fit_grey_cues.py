#!/usr/bin/env python3
"""Fit the traversability estimator's grey-level land-cover cues (the ``sensor="grey"`` path).

Builds greyscale versions of training-seed synthetic maps as the UGV would receive them
(original, blurred, JPEG, Path-SC and DeiT-SC reconstructions at 12 dB AWGN), fits the
classifier of pathsc.traversability.grey_cues on their labels, measures it on held-out
calibration-seed maps and writes the model with those figures. Refit after retraining the
transceivers.
"""

from __future__ import annotations

import json
import sys
import time

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc.traversability.grey_cues import SHIPPED_MODEL, load_grey_cues
from pathsc_apps.cli import cue_fit_parser


def main() -> int:
    parser = cue_fit_parser(
        "scripts/fit_grey_cues.py", __doc__, maps=12, held_out=6, hidden=32, out=SHIPPED_MODEL
    )
    args = parser.parse_args()

    import torch

    from pathsc_apps.experiments.grey_cues import (
        VARIANTS,
        collect,
        fit,
        held_out_figures,
    )
    from pathsc_apps.experiments.map_sets import held_out_seeds, training_seeds

    torch.set_num_threads(2)
    t0 = time.perf_counter()
    previous = json.loads(args.out.read_text()) if args.measure_only else None
    if previous is not None:
        model = load_grey_cues(args.out)
    else:
        print(f"training maps ({args.maps}):", flush=True)
        train = collect(training_seeds(args.maps), progress=lambda line: print(line, flush=True))
        print("fitting ...", flush=True)
        model = fit(train, hidden=args.hidden)
    print(f"held-out maps ({args.held_out}):", flush=True)
    held_out = collect(held_out_seeds(args.held_out), progress=lambda line: print(line, flush=True))
    figures = held_out_figures(model, held_out)
    if previous is not None:
        previous.update(
            held_out_maps=[f"{p}-{s}" for p, s in held_out_seeds(args.held_out)],
            held_out=figures,
        )
        args.out.write_text(json.dumps(previous, indent=1) + "\n")
        print_figures(figures)
        print(f"model: {args.out} (figures measured again)")
        return 0
    document = {
        "what": "grey-level land-cover classifier of pathsc.traversability.grey_cues",
        "training_maps": [f"{p}-{s}" for p, s in training_seeds(args.maps)],
        "held_out_maps": [f"{p}-{s}" for p, s in held_out_seeds(args.held_out)],
        "variants": [name for name, _, _ in VARIANTS],
        "hidden": args.hidden,
        "fit_seconds": round(time.perf_counter() - t0, 1),
        "held_out": figures,
        "model": model.as_dict(),
    }
    args.out.write_text(json.dumps(document, indent=1) + "\n")
    print_figures(figures)
    print(f"model: {args.out}")
    return 0


def print_figures(figures: dict) -> None:
    print(f"{'variant':14s} {'accuracy':>8s} {'AUC wood':>8s} {'τ AUC grey':>10s} {'colour':>7s}")
    for variant, row in figures.items():
        print(
            f"{variant:14s} {row['accuracy']:8.3f} {row['auc_woodland']:8.3f} "
            f"{row['auc_open_vs_woodland_grey_cue_tau']:10.3f} "
            f"{row['auc_open_vs_woodland_colour_estimator_tau']:7.3f}"
        )


if __name__ == "__main__":
    sys.exit(main())
