#!/usr/bin/env python3
"""Reproduce the paper's Figs. 4-6 and Table I, and compare every codec at equal channel-use
budgets.

The default sweep: 104 held-out maps (100 synthetic, every real image training did not use)
x 4 start/goal pairs, every run seeded by its own identity. Writes runs.csv, summary.json
(per-cell means, medians, 90th percentiles and map-bootstrap CIs; a paired test for every
claim), the figures and tables to --out (default out/eval); --results-page also writes
docs/results.md, wholly from summary.json. The runs go to a local Dask cluster of --workers
processes, or to the cluster at --scheduler; an interrupted sweep resumes from its store.
--ros also checks that the ROS system gives the direct pipeline's metrics.

Design choices are made on these development maps. --test-set runs the locked test set
(100 synthetic maps with seeds nothing else draws) in two parts, each resumable: 'main'
(Table I, the claims and the map groups) and 'rate-task' (the rate-task grid on 40 of its
maps); it refuses a tree with code changes, and --results-page reports only its 'main' part.
A part too long for one sitting runs one condition at a time (--condition, --parts lists
them), each into the part's store, then once whole to write its summary.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc.traversability import DEFAULT_ESTIMATOR, ESTIMATORS
from pathsc_apps.cli import in_range, make_parser
from pathsc_apps.experiments.evaluation import variants as registry

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = make_parser("scripts/evaluate.py", __doc__)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="2 maps, 2 pairs, 2 epochs, no coded JPEG q30, the planner extensions and the "
        "budgets at 12 dB AWGN only: about 2 minutes (the tests' run)",
    )
    parser.add_argument(
        "--map-folder",
        type=Path,
        help="also evaluate on every image file in this folder (evaluation-only maps)",
    )
    parser.add_argument(
        "--landcover-ai",
        type=Path,
        help="also evaluate on every 1500 px window of this LandCover.ai checkout",
    )
    parser.add_argument(
        "--grey",
        action="store_true",
        help="also evaluate every map as a one-band (panchromatic) camera sees it; reported "
        "per map group, apart from Table I",
    )
    parser.add_argument(
        "--goal-condition",
        action="store_true",
        help="only the per-group goals' condition: 12 dB AWGN, Path-SC and its planner "
        "extensions, DeiT-SC (sent once, and every epoch with fusion as its control) and "
        "MAE-SC, no ablations, budgets or JPEG",
    )
    parser.add_argument(
        "--extensions",
        nargs="*",
        metavar="VARIANT",
        help=registry.extensions_help(),
    )
    parser.add_argument(
        "--sampler-stream",
        type=in_range(int, 0, 1_000_000),
        metavar="K",
        default=0,
        help="draw every MC-LBC sampler from stream K (0: the default seeds): the same maps, "
        "pairs and channel draws under other Monte Carlo walks",
    )
    parser.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default=DEFAULT_ESTIMATOR,
        help="how τ is read, by the UGV, for the paper's reference p* and by the UAVs' hints: "
        "the learned land-cover model or the paper's hand-made estimator",
    )
    parser.add_argument(
        "--out", type=Path, help="output folder (default: out/eval, or out/test/PART)"
    )
    parser.add_argument(
        "--workers",
        type=in_range(int, 1, 64),
        metavar="N",
        default=2,
        help="worker processes of the local Dask cluster (without --scheduler)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask cluster whose scheduler is at ADDRESS (tcp://HOST:8786) instead "
        "of a local one; its workers run this commit in the project's venv and read and write "
        "--out (a shared folder on a cluster)",
    )
    parser.add_argument(
        "--no-ablations", action="store_true", help="skip the uniform/path-only/oracle re-sends"
    )
    parser.add_argument(
        "--rate-task",
        action="store_true",
        help="the rate-task grid alone: every budget codec at 10-120 k channel uses, one-shot "
        "(a route's budget) at AWGN 0-18 dB and Rayleigh block 6 and 12 dB, steady state (an "
        "epoch's) at 12 dB on both channels; 2 pairs per map",
    )
    parser.add_argument(
        "--test-set",
        choices=("main", "rate-task"),
        metavar="PART",
        help="run one part of the locked test set, 'main' or 'rate-task', on a committed tree; "
        "default --out: out/test/PART",
    )
    parser.add_argument(
        "--condition",
        metavar="CHANNEL/SNR",
        help="run the sweep's runs at this one condition alone (awgn/12, rayleigh_block/6), "
        "into the same store: a part of a long sweep; the run without it then finds every "
        "part's runs there and writes the summary",
    )
    parser.add_argument(
        "--parts",
        action="store_true",
        help="list the sweep's conditions with the runs each holds, and run nothing",
    )
    parser.add_argument("--ros", action="store_true", help="also run the ROS equality check")
    parser.add_argument(
        "--results-page",
        action="store_true",
        help="write docs/results.md and docs/results/*.png from this run",
    )
    args = parser.parse_args()
    if args.results_page and args.test_set != "main":
        parser.error("--results-page reports the locked test set: run it with --test-set main")
    if args.test_set and (args.quick or args.map_folder or args.landcover_ai or args.rate_task):
        parser.error(
            "--test-set runs the locked maps and grid alone: drop --quick, "
            "--map-folder, --landcover-ai and --rate-task"
        )
    args.out = args.out or (Path("out/test") / args.test_set if args.test_set else Path("out/eval"))
    from pathsc_apps.experiments.provenance import DirtyTreeError, provenance, require_clean_tree

    try:  # the test set and the page it feeds must be rebuildable from a commit
        locked = args.test_set is not None and not args.parts  # a listing runs nothing
        source = (
            require_clean_tree(f"the locked test set ({args.test_set})") if locked else provenance()
        )
    except DirtyTreeError as error:
        parser.error(str(error))

    from pathsc_apps.experiments.evaluation.figures import write_figures
    from pathsc_apps.experiments.evaluation.maps import (
        default_maps,
        quick_maps,
        rate_task_test_maps,
        test_maps,
        user_maps,
    )
    from pathsc_apps.experiments.evaluation.outputs import write_outputs
    from pathsc_apps.experiments.evaluation.page import claim_sentences, results_page
    from pathsc_apps.experiments.evaluation.summary import group_lines
    from pathsc_apps.experiments.evaluation.sweep import (
        TEST_EXTENSION_CONDITIONS,
        SweepConfig,
        code_fingerprint,
        model_fingerprint,
        rate_task_config,
        run_sweep,
    )

    extensions = registry.extensions() if args.extensions is None else tuple(args.extensions)
    try:
        variants = registry.main_variants(extensions)
    except registry.UnknownVariantError as error:
        parser.error(f"--extensions: {error}")
    try:
        extra = user_maps(args.map_folder, args.landcover_ai)
    except (OSError, ValueError) as error:
        parser.error(str(error))
    if args.test_set == "main":
        base = test_maps()
    elif args.test_set == "rate-task":
        base = rate_task_test_maps()
    else:
        base = (quick_maps() if args.quick else default_maps()) + extra
    maps = base + tuple(spec.in_grey() for spec in base) if args.grey else base
    rate_task = args.rate_task or args.test_set == "rate-task"
    if rate_task:
        config = rate_task_config(
            maps, workers=args.workers, sampler_stream=args.sampler_stream, estimator=args.estimator
        )
    elif args.quick:
        config = SweepConfig(
            maps=maps,
            conditions=(("awgn", 0.0), ("awgn", 12.0), ("rayleigh_block", 12.0)),
            pairs=2,
            epochs=2,
            # JPEG at quality 30 is 1.2 Mbit of LDPC decoding per map: the full run has it.
            codecs=tuple(v for v in variants if v != "jpeg"),
            jpeg_conditions=(),
            # The extensions at the goals' condition only: they are most of the closed loops.
            extension_conditions=(("awgn", 12.0),),
            ablation_conditions=(("awgn", 12.0),),
            budget_conditions=(("awgn", 12.0),),
            workers=args.workers,
            ablations=not args.no_ablations,
            sampler_stream=args.sampler_stream,
            estimator=args.estimator,
        )
    elif args.goal_condition:
        config = SweepConfig(
            maps=maps,
            conditions=(("awgn", 12.0),),
            codecs=registry.main_variants(extensions, digital=False),
            ablation_conditions=(),
            jpeg_conditions=(),
            budget_conditions=(),
            ablations=False,
            workers=args.workers,
            sampler_stream=args.sampler_stream,
            estimator=args.estimator,
        )
    else:
        config = SweepConfig(
            maps=maps,
            codecs=variants,
            extension_conditions=TEST_EXTENSION_CONDITIONS if args.test_set == "main" else None,
            workers=args.workers,
            ablations=not args.no_ablations,
            sampler_stream=args.sampler_stream,
            estimator=args.estimator,
        )
    from pathsc_apps.experiments.evaluation.sweep import condition_name, parse_condition

    if args.parts:
        for condition in config.conditions:
            print(f"{condition_name(condition):20s} {config.at(condition).run_count():6d} runs")
        print(f"{'all':20s} {config.run_count():6d} runs")
        return 0
    whole = config
    if args.condition:
        try:
            config = config.at(parse_condition(args.condition))
        except ValueError as error:
            parser.error(f"--condition: {error}")
    from pathsc_apps.experiments.evaluation.engine import SchedulerError

    try:
        rows = run_sweep(config, args.out, scheduler=args.scheduler)
    except SchedulerError as error:
        print(f"evaluate.py: {error}", file=sys.stderr)
        return 2
    failed = json.loads((args.out / "failed.json").read_text())
    if failed:
        print(
            f"{len(failed)} runs failed every attempt (failed.json); their maps are left out; "
            "a rerun resumes with them",
            file=sys.stderr,
        )
    if not rows:
        print("no runs: every map was skipped (see skipped.json)", file=sys.stderr)
        return 1
    if config is not whole:  # one condition's part: its time, and no summary of a part
        timing = json.loads((args.out / "timing.json").read_text())
        parts = args.out / "parts"
        parts.mkdir(exist_ok=True)
        record = {**timing, "condition": args.condition, "runs": config.run_count(), **source}
        name = condition_name(parse_condition(args.condition)).replace("/", "_")
        (parts / f"{name}.json").write_text(json.dumps(record, indent=1))
        print(
            f"part {args.condition}: {record['runs']} runs, {timing['wall_s'] / 60:.1f} min "
            f"({parts / name}.json); run again without --condition to write the summary"
        )
        return 0 if not failed else 1
    summary = write_outputs(rows, args.out, config.describe())
    summary.update(source)
    summary["test_set"] = {
        "locked": args.test_set is not None,
        "part": args.test_set,
        "maps": len({r["map"] for r in rows}),
        "real_scenes": 0,  # none labelled is reachable here (docs/research_log.md)
        "code_fingerprint": code_fingerprint(),
        "model_fingerprint": model_fingerprint(),
    }
    summary["timing"] = json.loads((args.out / "timing.json").read_text())
    # The time of each part run one condition at a time into this store (--condition)
    summary["timing"]["parts"] = [
        json.loads(path.read_text()) for path in sorted((args.out / "parts").glob("*.json"))
    ]
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    ros = None
    if args.ros:
        from pathsc_apps.system.ros_check import compare

        ros = compare()
        (args.out / "ros_check.json").write_text(json.dumps(ros, indent=1))
        summary["ros_check"] = ros
        (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
        print(f"ROS check: {'equal' if ros['equal'] else 'DIFFERENT'}")
    print(
        f"{summary['claims_supported']} of {summary['claims_tested']} claims supported "
        f"({summary['maps']} maps, {summary['runs']} runs):"
    )
    for line in claim_sentences(summary):
        print(line)
    for line in group_lines(summary["by_map_group_awgn_12db"]):
        print(line)
    for name, goal in summary["rate_task_goals"].items():
        if goal is not None:
            print(f"rate-task goal {name}: {'met' if goal['met'] else 'missed'} ({goal})")
    if args.results_page:
        import shutil

        figures = ROOT / "docs" / "results"
        figures.mkdir(parents=True, exist_ok=True)
        for stale in figures.glob("*.png"):
            stale.unlink()
        write_figures(summary, figures)
        shutil.copy(args.out / "summary.json", figures / "summary.json")
        discussion = ROOT / "docs" / "results_discussion.md"
        (ROOT / "docs" / "results.md").write_text(results_page(summary, discussion))
    print(f"outputs in {args.out}")
    return 0 if (ros is None or ros["equal"]) and not failed else 1


if __name__ == "__main__":
    sys.exit(main())
