#!/usr/bin/env python3
"""Train the semantic transceivers and export the shipped fp16 checkpoints.

    scripts/train.py deit_sc [--steps 2500] [--batch 8] [--device cpu|cuda] [--threads 2]
    scripts/train.py all        # deit_sc, then mae_sc and path_sc (which start from it)

Resumable: the full training state is saved in --run-dir every few hundred steps and a
rerun continues from it. Seeded. Progress bar on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)
import torch

from pathsc.codecs.checkpoints import CHECKPOINT_DIR
from pathsc_apps.experiments.training import TrainConfig, run_training

ORDER = ("deit_sc", "mae_sc", "path_sc")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("codec", choices=(*ORDER, "all"))
    defaults = TrainConfig(codec="deit_sc")
    for field in fields(TrainConfig):
        if field.name in ("codec",):
            continue
        parser.add_argument(
            f"--{field.name.replace('_', '-')}",
            type=type(getattr(defaults, field.name)),
            default=None,
        )
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--run-dir", type=Path, default=Path("runs"))
    parser.add_argument("--output-dir", type=Path, default=CHECKPOINT_DIR)
    args = parser.parse_args()
    if args.device and args.device.startswith("cuda") and not torch.cuda.is_available():
        parser.error("--device cuda asked for, but no GPU is available")
    torch.set_num_threads(args.threads)
    overrides = {
        f.name: getattr(args, f.name)
        for f in fields(TrainConfig)
        if f.name != "codec" and getattr(args, f.name) is not None
    }
    for codec in ORDER if args.codec == "all" else (args.codec,):
        config = TrainConfig(codec=codec, **overrides)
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
