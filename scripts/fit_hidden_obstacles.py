#!/usr/bin/env python3
"""Fit the expected-cost planner's hidden-obstacle model (``--obstacle-risk``).

Receives training-seed synthetic maps through the shipped Path-SC at mixed δ over AWGN and
block-Rayleigh links, with a colour and a grey camera; fits, per camera, the probability that
a cell the received map calls traversable is an obstacle on the original
(pathsc.allocation.hidden_obstacles); with --recalibration-maps N, Platt-recalibrates it on N
further training-seed maps the network did not see (off in the shipped model: it calibrated
the cells but raised both planners' error on most held-out maps; README, "The same sweep on
the recalibrated model"); with --route-share S, gives the cells of routes planned on the
training maps the share S of the fit's weight (off in the shipped model: README, "A fit
weighted to the routes, not shipped"); measures it on held-out calibration-seed maps, cells
and routes, before and after any recalibration, and writes the model with those figures.
Refit after retraining the transceivers.
"""

from __future__ import annotations

import json
import sys
import time

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc.allocation.hidden_obstacles import SHIPPED_MODEL, load_hidden_obstacles
from pathsc_apps.cli import cue_fit_parser, in_range


def main() -> int:
    parser = cue_fit_parser(
        "scripts/fit_hidden_obstacles.py",
        __doc__,
        maps=24,
        held_out=12,
        hidden=16,
        out=SHIPPED_MODEL,
    )
    parser.add_argument(
        "--recalibration-maps",
        type=in_range(int, 0, 1000),
        metavar="N",
        default=0,
        help="training-seed maps after the fit's own that Platt-recalibrate it (0: none)",
    )
    parser.add_argument(
        "--route-share",
        type=in_range(float, 0.0, 0.99),
        metavar="S",
        default=0.0,
        help="share of the fit's weight on the cells of routes planned on the training maps "
        "(0: every cell alike)",
    )
    args = parser.parse_args()

    import torch

    from pathsc_apps.experiments.hidden_obstacles import (
        RECEPTIONS,
        collect,
        fit,
        held_out_figures,
        recalibrate,
        without_recalibration,
    )
    from pathsc_apps.experiments.map_sets import held_out_seeds, training_seeds

    torch.set_num_threads(2)
    t0 = time.perf_counter()

    def progress(line: str) -> None:
        print(line, flush=True)

    unrecalibrated = None  # the network before its recalibration, where the model has one
    document = json.loads(args.out.read_text()) if args.measure_only else None
    if document is not None:
        model = load_hidden_obstacles(args.out)
        if document.get("recalibration"):
            unrecalibrated = without_recalibration(model, document["recalibration"])
    else:
        progress(f"training maps ({args.maps}):")
        train = collect(training_seeds(args.maps), progress=progress)
        progress("fitting ...")
        network = fit(train, hidden=args.hidden, route_share=args.route_share)
        model, recalibration, recalibration_maps = network, {}, []
        if args.recalibration_maps:
            recalibration_maps = training_seeds(args.maps + args.recalibration_maps)[args.maps :]
            progress(f"recalibration maps ({args.recalibration_maps}):")
            model, recalibration = recalibrate(network, collect(recalibration_maps, progress))
            unrecalibrated = network
        document = {
            "what": "P(obstacle on the original | received) of pathsc.allocation.hidden_obstacles",
            "codec": "path_sc",
            "training_maps": [f"{p}-{s}" for p, s in training_seeds(args.maps)],
            "recalibration_maps": [f"{p}-{s}" for p, s in recalibration_maps],
            "recalibration": recalibration,
            "receptions": [name for name, _, _ in RECEPTIONS],
            "hidden": args.hidden,
            "route_share": args.route_share,
            "fit_seconds": round(time.perf_counter() - t0, 1),
            "model": model.as_dict(),
        }
    progress(f"held-out maps ({args.held_out}):")
    held_out = collect(held_out_seeds(args.held_out), progress=progress)
    figures = held_out_figures(model, held_out)
    document.update(
        held_out_maps=[f"{p}-{s}" for p, s in held_out_seeds(args.held_out)], held_out=figures
    )
    if unrecalibrated is not None:
        document["held_out_before_recalibration"] = held_out_figures(unrecalibrated, held_out)
        print("before the recalibration:")
        print_figures(document["held_out_before_recalibration"])
        print("after:")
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
