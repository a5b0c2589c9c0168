"""The model card (``docs/model_card.md``): architecture, training and held-out quality of the
shipped codecs, measured on maps never trained on (synthetic seeds 300+, the real
yell-forest-road image)."""

from __future__ import annotations

import logging

import numpy as np

from pathsc.codecs import Transceiver
from pathsc.codecs.base import CHECKPOINT_DIR
from pathsc.codecs.checkpoints import read_checkpoint
from pathsc.maps import generate_map
from pathsc_apps.experiments.calibration import measure
from pathsc_apps.experiments.map_sets import calibration_seed

LOG = logging.getLogger(__name__)

CARD_SNRS = (0.0, 6.0, 12.0, 18.0)
CARD_CHANNELS = ("awgn", "rayleigh_block")


def held_out_maps(count: int) -> list[np.ndarray]:
    presets = ("rural", "urban")
    return [
        generate_map(1500, seed=calibration_seed(i), preset=presets[i % 2]).image
        for i in range(count)
    ]


def real_held_out() -> list[np.ndarray]:
    try:
        from pathsc.maps.real import RealMapUnavailableError, real_map

        return [real_map("yell-forest-road", size=1500).image]
    except RealMapUnavailableError as error:
        LOG.warning("no real held-out map: %s", error)
        return []


def model_card(
    codecs: dict[str, Transceiver], synthetic: list[np.ndarray], real: list[np.ndarray]
) -> str:
    lines = ["# Model card: Path-SC, DeiT-SC and MAE-SC transceivers", ""]
    lines += [
        "**Deviation from the paper.** The paper fine-tunes a pretrained DeiT (12 encoder and 8 "
        "decoder layers, 12 heads). No pretrained weights can be fetched on these machines, so "
        "every model here is trained from scratch, smaller, on CPU: see the architecture and "
        "training rows below.",
        "",
        "## Architecture",
        "",
        "| | value |",
        "|---|---|",
    ]
    config = codecs["path_sc"].config
    for key, value in config.as_dict().items():
        lines.append(f"| {key} | {value} |")
    lines += [
        f"| tokens per 375x375 tile | {config.tokens} |",
        f"| bits per token | {config.symbol_dim} reals x 8 bits = {config.symbol_dim * 8} |",
        "",
    ]
    lines += [
        "## Training",
        "",
        "| codec | steps | wall time (s) | hardware | final MSE |",
        "|---|---|---|---|---|",
    ]
    for name in ("deit_sc", "mae_sc", "path_sc"):
        meta = read_checkpoint(CHECKPOINT_DIR / f"{name}.pt")["metadata"]
        final = (meta.get("final_loss") or {}).get("mse", float("nan"))
        lines.append(
            f"| {name} | {meta['steps']} | {meta['wall_s']} | {meta['hardware']} | {final:.4f} |"
        )
    lines += checkpoint_lines(
        {
            name: read_checkpoint(CHECKPOINT_DIR / f"{name}.pt")["metadata"]
            for name in ("deit_sc", "mae_sc", "path_sc")
        }
    )
    train = read_checkpoint(CHECKPOINT_DIR / "path_sc.pt")["metadata"]["train_config"]
    lines += [
        "",
        f"Data: {train['maps']} synthetic training maps (seeds 10000+, rural and "
        f"urban), random 375 px windows with flips and rotations, plus the NEON "
        f"yell-grassland orthophoto ({train['real_share']:.0%} of samples). SNR uniform "
        f"in [{train['snr_low']}, {train['snr_high']}] dB, AWGN or Rayleigh block "
        f"fading with equal odds; Path-SC δ uniform in [{train['delta_low']}, 1]. "
        "Held out: synthetic seeds 300+ and 101-204 (evaluation), the NEON "
        "yell-forest-road image and the 400 px crops.",
        "",
    ]
    if train.get("topk_steps", 0) > 0:
        lines += [
            f"Path-SC: {train['steps']} steps with independent hard Gumbel-softmax decisions "
            f"(the paper's recipe), then {train['topk_steps']} steps with Gumbel-top-k "
            f"decisions (exactly the inference counts, noise annealed to 0, learning rate "
            f"{train['topk_lr']:g} on a fresh cosine schedule) and the drop-cost ranking loss "
            f"(λ = {train['lambda_rank']:g}), our addition for train-inference consistency; "
            "see `pathsc_apps/experiments/training.py`. Before that phase, Path-SC's top-k "
            "kept bright tokens and dropped whole lakes: at δ = 0.5 it reached 18.2 dB and "
            "class agreement 0.982 on the held-out maps, no better than MAE-SC.",
            "",
        ]
    for title, images in (
        ("Held-out synthetic maps", synthetic),
        ("Held-out real map (NEON yell-forest-road)", real),
    ):
        if not images:
            lines += [f"## {title}", "", "not measured (no registry access)", ""]
            continue
        lines += [
            f"## {title}",
            "",
            "Class agreement: share of grid cells whose "
            "traversable/non-traversable class under the default estimator matches the "
            "original's. Path-SC at δ = 0.5. PSNR, class agreement and τ MAE are taken over "
            "the tiles that arrived; tiles lost: the share that did not (under block fading, "
            "a tile whose coded side information falls in an outage).",
            "",
            "| codec | channel | SNR (dB) | PSNR (dB) | class agreement | τ MAE | tiles lost "
            "| kb/map |",
            "|---|---|---|---|---|---|---|---|",
        ]
        at_12_db = {}
        for name in ("deit_sc", "path_sc", "mae_sc"):
            for channel in CARD_CHANNELS:
                for snr in CARD_SNRS:
                    q = measure(codecs[name], images, 0.5, channel, snr)
                    if (channel, snr) == ("awgn", 12.0):
                        at_12_db[name] = q.class_agreement
                    lines.append(
                        f"| {name} | {channel} | {snr:g} | {q.psnr_db:.2f} | "
                        f"{q.class_agreement:.4f} | {q.tau_mae:.4f} | {q.tiles_lost:.3f} | "
                        f"{q.bits_per_map / 1e3:.1f} |"
                    )
        lines += ["", *quality_bars(at_12_db), ""]
    return "\n".join(lines)


def checkpoint_lines(metadata: dict[str, dict]) -> list[str]:
    """Per codec, the figures ``scripts/train.py`` recorded at each saved state: step, wall
    time and PSNR on held-out tiles through 12 dB AWGN at each keep ratio measured."""
    lines = ["", "### Held-out figures per checkpoint", ""]
    for name, meta in metadata.items():
        records = meta.get("checkpoints") or []
        if not records:
            lines += [f"{name}: not recorded (trained before checkpoints carried them).", ""]
            continue
        keeps = list(records[-1]["held_out_psnr_db"])
        lines += [
            f"{name}, held-out PSNR (dB) at 12 dB AWGN:",
            "",
            "| step | wall time (s) | " + " | ".join(f"δ = {k}" for k in keeps) + " |",
            "|---|---|" + "---|" * len(keeps),
        ]
        for record in records:
            psnr = record["held_out_psnr_db"]
            cells = " | ".join(f"{psnr[k]:.2f}" if k in psnr else "" for k in keeps)
            lines.append(f"| {record['step']} | {record['wall_s']} | {cells} |")
        lines.append("")
    return lines


def quality_bars(agreement: dict[str, float]) -> list[str]:
    """The codec issue's bars on class agreement at 12 dB AWGN, Path-SC at δ = 0.5."""
    deit, path, mae = agreement["deit_sc"], agreement["path_sc"], agreement["mae_sc"]
    bars = [
        (f"DeiT-SC ≥ 0.90: {deit:.4f}", deit >= 0.90),
        (f"Path-SC within 0.03 of DeiT-SC: {deit - path:+.4f}", deit - path <= 0.03),
        (f"MAE-SC lower than Path-SC: {mae:.4f} vs {path:.4f}", mae < path),
    ]
    return ["Bars at 12 dB AWGN:", ""] + [
        f"- {text} ({'met' if met else 'missed'})" for text, met in bars
    ]
