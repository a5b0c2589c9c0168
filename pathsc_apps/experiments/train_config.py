"""The training run's options, each with its default and help (light: no torch), so that
``scripts/train.py --help`` and the model card read the same definitions."""

from __future__ import annotations

from dataclasses import dataclass

from pathsc.codecs.base import SEMANTIC_CODECS
from pathsc.config import setting


@dataclass(frozen=True)
class TrainConfig:
    codec: str = setting("deit_sc", "the codec to train", choices=SEMANTIC_CODECS, flag=False)
    steps: int = setting(
        2000,
        "optimiser steps (Path-SC: of the Gumbel-softmax phase; 0 with --topk-steps and "
        "--init-from: fine-tune in the top-k phase only)",
        low=0,
        high=10**7,
    )
    batch: int = setting(8, "tiles per step", low=1, high=4096)
    lr: float = setting(5e-4, "peak learning rate (cosine schedule)", low=1e-7, high=1.0)
    weight_decay: float = setting(0.02, "AdamW weight decay", low=0.0, high=1.0)
    snr_low: float = setting(0.0, "lowest training SNR, dB", low=-30.0, high=60.0)
    snr_high: float = setting(20.0, "highest training SNR, dB", low=-30.0, high=60.0)
    delta_low: float = setting(0.1, "lowest target keep ratio δ drawn", low=0.0, high=1.0)
    lambda_kl: float = setting(
        0.5, "weight of the KL term to the teacher (eq. 24)", low=0.0, high=1e3
    )
    lambda_delta: float = setting(2.0, "weight of the keep-ratio loss", low=0.0, high=1e3)
    lambda_distill: float = setting(0.5, "weight of the token distillation loss", low=0.0, high=1e3)
    task_weight: float = setting(
        0.0, "weight of the traversability (task) loss; 0: off", low=0.0, high=1e3
    )
    cue_weight: float = setting(
        0.0,
        "weight of the colour-cue term: per-cell brightness, excess green and excess blue, "
        "weighted by how strongly the cell carries a colour cue; 0: off",
        low=0.0,
        high=1e3,
    )
    maps: int = setting(24, "synthetic training maps", low=1, high=10**5)
    real_share: float = setting(0.25, "share of tiles from real NEON imagery", low=0.0, high=1.0)
    grey_share: float = setting(
        0.0,
        "share of training tiles made one-band (panchromatic), as a grey camera sees them",
        low=0.0,
        high=1.0,
    )
    jitter: float = setting(
        0.0,
        "colour jitter: each tile's brightness, contrast and saturation scaled by a factor "
        "drawn from [1 - J, 1 + J]; 0: off",
        low=0.0,
        high=0.9,
    )
    seed: int = setting(0, "seed of the map draws and the tile sampler", low=0, high=2**31 - 1)
    init_from: str = setting(
        "",
        "start from this checkpoint's weights (the same codec) instead of the teacher's: a "
        "fine-tune; empty: from the teacher (Path-SC, MAE-SC) or from scratch (DeiT-SC)",
    )
    decoder_only: bool = setting(
        False,
        "train the decoder alone, the encoder frozen and its top-k masks noise-free: a "
        "fine-tune that keeps which tokens a UAV sends and how, and changes what the UGV "
        "makes of them",
    )
    device: str = setting("cpu", "torch device: cpu or cuda")
    checkpoint_every: int = setting(250, "save a resumable state every N steps", low=1, high=10**7)
    topk_steps: int = setting(
        0, "Path-SC: Gumbel-top-k fine-tuning steps after --steps", low=0, high=10**7
    )
    topk_lr: float = setting(1.5e-4, "learning rate of the top-k phase", low=1e-7, high=1.0)
    lambda_rank: float = setting(
        0.05, "weight of the drop-cost ranking loss (top-k phase only)", low=0.0, high=1e3
    )

    @property
    def total_steps(self) -> int:
        return self.steps + self.topk_steps


@dataclass(frozen=True)
class LandCoverTrainConfig:
    """The land-cover model's training (``scripts/train_landcover.py``; the shipped model's
    run used these defaults)."""

    maps: int = setting(150, "training maps (seeds 10000+, presets in turn)", low=1, high=10**4)
    held_out: int = setting(
        12, "held-out maps the figures are measured on (calibration seeds)", low=1, high=100
    )
    steps: int = setting(8000, "optimiser steps", low=1, high=10**7)
    batch: int = setting(16, "crops per step", low=1, high=4096)
    crop_cells: int = setting(48, "crop side, in planning cells", low=8, high=150)
    learning_rate: float = setting(3e-3, "peak learning rate (one-cycle)", low=1e-7, high=1.0)
    obstacle_weight: float = setting(
        2.0, "loss weight of a cell that is an obstacle on the ground", low=1.0, high=100.0
    )
    grey_share: float = setting(
        0.3, "share of crops made one-band (panchromatic cameras)", low=0.0, high=1.0
    )
    seed: int = setting(0, "seed of the initialisation and the crop sampler", low=0, high=2**31 - 1)
