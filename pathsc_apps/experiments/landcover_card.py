"""The land-cover model's card (``docs/landcover_model_card.md``), generated from the JSON
``scripts/train_landcover.py`` writes: no figure on the page is typed by hand."""

from __future__ import annotations

from pathlib import Path

from pathsc.traversability.landcover import CLASSES, LandCoverConfig

ROOT = Path(__file__).resolve().parents[2]
CARD_PAGE = ROOT / "docs" / "landcover_model_card.md"


def _row(name: str, figures: dict) -> str:
    cells = [
        figures["obstacle_recall"],
        figures["obstacle_precision"],
        figures["handmade_obstacle_recall"],
        figures["handmade_obstacle_precision"],
        *(figures[f"iou_{c}"] for c in CLASSES),
        figures["mean_iou"],
    ]
    return f"| {name} | " + " | ".join(f"{v:.3f}" for v in cells) + " |"


def _provenance(record: dict) -> str:
    commit = (record.get("commit") or "?")[:12]
    return (
        f"commit {commit}, {'a clean tree' if record.get('clean_tree') else 'uncommitted changes'}"
    )


def card_page(card: dict, source: str) -> str:
    """The card as Markdown, every figure read from ``card``."""
    config = LandCoverConfig()
    settings = card["settings"]
    held_out = card["held_out"]
    header = " | ".join(
        [
            "input",
            "obstacle recall",
            "obstacle precision",
            "hand-made recall",
            "hand-made precision",
            *(f"IoU {c}" for c in CLASSES),
            "mean IoU",
        ]
    )
    lines = [
        "# Land-cover model card",
        "",
        f"Generated from `{source}` by `scripts/train_landcover.py`: do not edit, rerun it. "
        f"Trained at {_provenance(card)}; the figures measured at "
        f"{_provenance(card['measured'])}.",
        "",
        "## What it is",
        "",
        "A per-cell land-cover classifier (`pathsc/traversability/landcover.py`) over the "
        f"LandCover.ai classes ({', '.join(CLASSES)}): {card['parameters']:,} parameters. Each "
        f"cell's {config.cell}x{config.cell} analysis pixels (a 10 px cell at half resolution) "
        f"are unfolded into one vector; residual dilated blocks (dilations "
        f"{list(config.dilations)}) and a branch pooled over {config.pool}x{config.pool} cells "
        "add context. Its softmax is read as each cell's class shares; τ and the obstacles "
        "follow by the ground truth's own rule (`pathsc/traversability/labels.py`). It is the "
        'default estimator (`estimate_traversability(..., estimator="learned")`); the '
        'hand-made one stays selectable (`estimator="handmade"`, `--estimator handmade`).',
        "",
        "## Training data and licences",
        "",
        f"- {len(card['training_maps'])} synthetic maps of the project's own generator "
        f"({card['training_maps'][0]} to {card['training_maps'][-1]}, training seeds, presets "
        f"in turn), each as the original and three drawn degradations (blur, JPEG, sensor noise, "
        "Path-SC, DeiT-SC or MAE-SC receptions over AWGN 6/12/18 dB or Rayleigh block 12 dB): "
        f"{card['training_images']} images, the project's own licence.",
        "- No real labelled scene: none with an open licence is reachable from this machine "
        "(the search is in `docs/research_log.md`). The real-scene figures are therefore "
        "absent, not zero, and the real-scene goals cannot be judged.",
        f"- {settings['steps']} steps of {settings['batch']} crops of "
        f"{settings['crop_cells']}x{settings['crop_cells']} cells, soft cross-entropy against "
        f"the labels' shares with obstacle cells weighted {settings['obstacle_weight']:g}x, "
        f"{settings['grey_share']:.0%} of crops made grey; colour gain, contrast, brightness, "
        f"noise, flips and quarter turns. {card['train_s'] / 60:.1f} min on {card['threads']} "
        f"CPU threads (rendering the maps: {card['render_s'] / 60:.1f} min).",
        "",
        "## Held-out figures (synthetic)",
        "",
        f"On {len(card['held_out_maps'])} calibration-seed maps "
        f"({', '.join(card['held_out_maps'])}), never trained on, as each input reached the "
        "estimator. An obstacle is a cell more than a quarter building or water, or at least "
        "three quarters woodland: the model's predicted shares go through that rule, the "
        "hand-made estimator's cells count where τ < τ_min. IoU is per class of each cell's "
        "majority class.",
        "",
        f"| {header} |",
        "|" + "---|" * (6 + len(CLASSES)),
        *(_row(name, figures) for name, figures in held_out.items()),
        "",
        "## Speed",
        "",
        f"{card['single_core_ms_1500px']:.1f} ms per 1,500 px map on one thread "
        f"(`single_core_ms_1500px`, on the {card['measured']['single_core_machine']['cpu']} "
        f"machine with {', '.join(card['measured']['single_core_machine']['simd'])}).",
        "",
    ]
    return "\n".join(lines)


def write_card_page(card: dict, source: Path, page: Path = CARD_PAGE) -> None:
    try:
        shown = source.resolve().relative_to(ROOT)
    except ValueError:
        shown = source
    page.write_text(card_page(card, str(shown)))
