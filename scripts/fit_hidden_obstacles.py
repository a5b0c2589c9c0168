#!/usr/bin/env python3
"""Fit the expected-cost planner's hidden-obstacle model (``--obstacle-risk``).

Receives training-seed synthetic maps through the shipped Path-SC at mixed δ over AWGN and
block-Rayleigh links, with a colour and a grey camera; fits, per camera, the probability that
a cell the received map calls traversable is an obstacle on the ground (the maps' land-cover
labels), read with the default estimator and its σ² table (pathsc.planner.hidden_obstacles);
measures it on held-out calibration-seed maps, cells and routes, and writes the model with
those figures. Refit after retraining the transceivers or the land-cover model.
"""

from __future__ import annotations

import json
import sys
import time

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc.planner.hidden_obstacles import SHIPPED_MODEL, load_hidden_obstacles
from pathsc.traversability import DEFAULT_ESTIMATOR
from pathsc_apps.cli import cue_fit_parser


def main() -> int:
    parser = cue_fit_parser(
        "scripts/fit_hidden_obstacles.py",
        __doc__,
        maps=24,
        held_out=12,
        hidden=16,
        out=SHIPPED_MODEL,
    )
    args = parser.parse_args()

    import torch

    from pathsc_apps.experiments.hidden_obstacles import (
        RECEPTIONS,
        collect,
        fit,
        held_out_figures,
    )
    from pathsc_apps.experiments.map_sets import held_out_seeds, training_seeds

    torch.set_num_threads(2)
    t0 = time.perf_counter()

    def progress(line: str) -> None:
        print(line, flush=True)

    document = json.loads(args.out.read_text()) if args.measure_only else None
    if document is not None:
        model = load_hidden_obstacles(args.out)
    else:
        progress(f"training maps ({args.maps}):")
        train = collect(training_seeds(args.maps), progress=progress)
        progress("fitting ...")
        model = fit(train, hidden=args.hidden)
        document = {
            "what": "P(obstacle on the ground | received) of pathsc.planner.hidden_obstacles",
            "codec": "path_sc",
            "estimator": DEFAULT_ESTIMATOR,
            "target": "land-cover labels (pathsc.traversability.labels)",
            "training_maps": [f"{p}-{s}" for p, s in training_seeds(args.maps)],
            "receptions": [name for name, _, _ in RECEPTIONS],
            "hidden": args.hidden,
            "fit_seconds": round(time.perf_counter() - t0, 1),
            "model": model.as_dict(),
        }
        # Kept before the held-out figures, which take as long again
        args.out.write_text(json.dumps(document, indent=1) + "\n")
    progress(f"held-out maps ({args.held_out}):")
    held_out = collect(held_out_seeds(args.held_out), progress=progress)
    figures = held_out_figures(model, held_out)
    document.update(
        held_out_maps=[f"{p}-{s}" for p, s in held_out_seeds(args.held_out)], held_out=figures
    )
    args.out.write_text(json.dumps(document, indent=1) + "\n")
    print_figures(figures)
    print(f"model: {args.out}" + (" (figures measured again)" if args.measure_only else ""))
    return 0


def print_figures(figures: dict) -> None:
    print(
        f"{'camera/reception':24s} {'hidden':>7s} {'mean p':>7s} {'AUC':>6s} "
        f"{'plain mean/median, crossings':>30s} {'expected':>24s}"
    )
    for key, row in figures.items():
        print(
            f"{key:24s} {row['hidden_rate']:7.4f} {row['mean_p']:7.4f} {row['auc']:6.3f} "
            f"{row['plain_weight_error_mean']:10.0f} {row['plain_weight_error_median']:8.0f} "
            f"{row['plain_crossing_share']:8.1%}   "
            f"{row['expected_weight_error_mean']:8.0f} {row['expected_weight_error_median']:8.0f} "
            f"{row['expected_crossing_share']:6.1%}"
        )


if __name__ == "__main__":
    sys.exit(main())
