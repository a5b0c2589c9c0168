#!/usr/bin/env python3
"""Train the land-cover model the default traversability estimator reads, and measure it.

Renders training-seed synthetic maps with their degradations (blur, JPEG, noise, and the
codecs' receptions over AWGN and Rayleigh links), trains the network of
pathsc.traversability.landcover on their labels' class shares, measures it on held-out
calibration-seed maps against the hand-made estimator, and writes the checkpoint (its
figures in its metadata), the model card's JSON and the card page generated from it.
The rendered data are cached in --run-dir, so a rerun trains without rendering again.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc.config import describe
from pathsc.traversability.landcover import SHIPPED_MODEL
from pathsc_apps.cli import add_settings, in_range, make_parser
from pathsc_apps.experiments.train_config import LandCoverTrainConfig

ROOT = Path(__file__).resolve().parent.parent
CARD_JSON = ROOT / "docs" / "results" / "landcover_card.json"


def main() -> int:
    parser = make_parser("scripts/train_landcover.py", __doc__)
    add_settings(
        parser.add_argument_group("training (LandCoverTrainConfig)"),
        describe(LandCoverTrainConfig),
    )
    parser.add_argument(
        "--threads", type=in_range(int, 1, 256), default=2, help="torch CPU threads for training"
    )
    parser.add_argument(
        "--workers", type=in_range(int, 1, 64), default=2, help="processes rendering the maps"
    )
    parser.add_argument(
        "--run-dir", type=Path, default=Path("runs/landcover"), help="cache of the rendered maps"
    )
    parser.add_argument("--out", type=Path, default=SHIPPED_MODEL, help="checkpoint to write")
    parser.add_argument("--card", type=Path, default=CARD_JSON, help="model card JSON to write")
    parser.add_argument(
        "--measure-only",
        action="store_true",
        help="keep the model in --out (and its training record) and measure its figures again",
    )
    args = parser.parse_args()

    import torch
    from tqdm import tqdm

    from pathsc.traversability.landcover import load_landcover, save_landcover
    from pathsc_apps.experiments.landcover import (
        Dataset,
        collect,
        held_out_figures,
        single_core_ms,
        train,
    )
    from pathsc_apps.experiments.landcover_card import write_card_page
    from pathsc_apps.experiments.map_sets import held_out_seeds, training_seeds
    from pathsc_apps.experiments.provenance import provenance
    from pathsc_apps.experiments.timing import machine_facts

    t0 = time.perf_counter()
    args.run_dir.mkdir(parents=True, exist_ok=True)

    def cached(name: str, seeds: list, held_out: bool) -> Dataset:
        path = args.run_dir / f"{name}-{len(seeds)}.npz"
        if path.exists() and not held_out:
            print(f"{name}: {path} (cached)", flush=True)
            return Dataset.load(path)
        print(f"{name} maps ({len(seeds)}):", flush=True)
        data = collect(seeds, held_out, args.workers, lambda line: print(line, flush=True))
        if not held_out:
            data.save(path)
        return data

    torch.set_num_threads(args.threads)
    if not args.measure_only:
        training = cached("train", training_seeds(args.maps), held_out=False)
        render_s = time.perf_counter() - t0
        settings = LandCoverTrainConfig(
            **{s.name: getattr(args, s.name) for s in describe(LandCoverTrainConfig) if s.flag}
        )
        bar = tqdm(total=settings.steps, desc="training", unit="step", file=sys.stderr)
        losses: list[float] = []

        def progress(step: int, loss: float) -> None:
            losses.append(loss)
            bar.update(1)
            if step % 50 == 0:
                bar.set_postfix(loss=f"{sum(losses[-50:]) / len(losses[-50:]):.3f}")

        t1 = time.perf_counter()
        network = train(training, settings, progress=progress)
        bar.close()
        train_s = time.perf_counter() - t1
        metadata = {
            "training_maps": [f"{p}-{s}" for p, s in training_seeds(args.maps)],
            "training_images": len(training.names),
            "settings": asdict(settings),
            "final_loss": sum(losses[-200:]) / len(losses[-200:]),
            "render_s": round(render_s, 1),
            "train_s": round(train_s, 1),
            "threads": args.threads,
            **provenance(),
        }
        save_landcover(args.out, network, metadata)
    model = load_landcover(args.out)
    held_out = cached("held-out", held_out_seeds(args.held_out), held_out=True)
    figures = held_out_figures(model, held_out)
    card = {
        **model.metadata,
        # The figures' own provenance: a model trained once may be measured again later
        "measured": {**provenance(), "single_core_machine": machine_facts()},
        "held_out_maps": [f"{p}-{s}" for p, s in held_out_seeds(args.held_out)],
        "held_out": figures,
        "real_held_out": None,
        "single_core_ms_1500px": single_core_ms(model),
        "parameters": sum(p.numel() for p in model.network.parameters()),
    }
    args.card.parent.mkdir(parents=True, exist_ok=True)
    args.card.write_text(json.dumps(card, indent=1) + "\n")
    write_card_page(card, args.card)
    for variant, row in figures.items():
        print(
            f"{variant:>20}: recall {row['obstacle_recall']:.3f} precision "
            f"{row['obstacle_precision']:.3f} mIoU {row['mean_iou']:.3f}  (hand-made recall "
            f"{row['handmade_obstacle_recall']:.3f} "
            f"precision {row['handmade_obstacle_precision']:.3f})"
        )
    print(f"model: {args.out}; card: {args.card}; {time.perf_counter() - t0:.0f} s in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
