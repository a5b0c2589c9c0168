#!/usr/bin/env python3
"""Train the semantic transceivers and export the shipped fp16 checkpoints.

    scripts/train.py deit_sc [--steps 2500] [--batch 8] [--device cpu|cuda] [--threads 2]
    scripts/train.py all        # deit_sc, then mae_sc and path_sc (which start from it)

Resumable: the full training state is saved in --run-dir every few hundred steps and a
rerun continues from it. Seeded. Progress bar on stderr.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc.codecs.base import CHECKPOINT_DIR
from pathsc.config import describe
from pathsc_apps.cli import add_settings, in_range, make_parser
from pathsc_apps.experiments.train_config import TrainConfig

ORDER = ("deit_sc", "mae_sc", "path_sc")


def main() -> int:
    parser = make_parser("scripts/train.py", __doc__)
    parser.add_argument(
        "codec", choices=(*ORDER, "all"), help="what to train; all: the three in order"
    )
    add_settings(parser.add_argument_group("training (TrainConfig)"), describe(TrainConfig))
    parser.add_argument(
        "--threads", type=in_range(int, 1, 256), default=2, help="torch CPU threads"
    )
    parser.add_argument(
        "--run-dir", type=Path, default=Path("runs"), help="resumable training states"
    )
    parser.add_argument(
        "--output-dir", type=Path, default=CHECKPOINT_DIR, help="where checkpoints are exported"
    )
    args = parser.parse_args()

    import torch

    from pathsc_apps.experiments.training import run_training

    if args.device.startswith("cuda") and not torch.cuda.is_available():
        parser.error("--device cuda asked for, but no GPU is available")
    torch.set_num_threads(args.threads)
    options = {s.name: getattr(args, s.name) for s in describe(TrainConfig) if s.flag}
    for codec in ORDER if args.codec == "all" else (args.codec,):
        config = replace(TrainConfig(**options), codec=codec)
        summary = run_training(
            config,
            args.run_dir,
            args.output_dir / f"{codec}.pt",
            teacher_checkpoint=args.output_dir / "deit_sc.pt",
        )
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
