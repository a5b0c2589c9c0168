"""A learned land-cover model: the share of each LandCover class in every planning cell.

The hand-made estimator reads texture and colour; on real urban imagery it saw almost none of
the buildings, and on blurred receptions it called forests open ground. This model reads the
classes themselves, and τ follows from them through the ground truth's class table
(:func:`pathsc.traversability.labels.traversability_from_shares`): the estimator estimates the
very quantity the truth metric scores.

The network works on the estimator's analysis image (half resolution, so a 10 px cell is 5x5
analysis pixels) and predicts at cell resolution, which is all the planner reads:

  1. each cell's 5x5x3 pixels are unfolded into one 75-vector (``pixel_unshuffle``) and two
     1x1 layers turn it into a feature of the cell: its colour, texture and edges;
  2. three residual blocks of dilated depthwise-separable 3x3 convolutions (dilations 1, 2, 4)
     add context from neighbouring cells; a pooled branch at 1/4 cell resolution adds the
     wider context (about 20 cells) that tells a smooth blurred forest from a field;
  3. a 1x1 head gives one logit per class; the softmax is read as the cell's class shares,
     trained against the labels' shares (soft cross-entropy).

One model serves both cameras: it is trained with a share of greyscale inputs, and a one-band
camera's image is made grey before it is read (as the hand-made estimator does). The
checkpoint beside this module is written by ``scripts/train_landcover.py``; its model card is
``docs/landcover_model_card.md``.
"""

from __future__ import annotations

import functools
import pickle
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from pathsc.maps.base import LandCover

SHIPPED_MODEL = Path(__file__).with_name("landcover.pt")
CLASSES = tuple(cover.name.lower() for cover in LandCover)
CHECKPOINT_FORMAT = 1


class LandCoverModelError(RuntimeError):
    """The land-cover checkpoint is missing, unreadable or of another architecture."""


@dataclass(frozen=True)
class LandCoverConfig:
    """The network's architecture; stored in the checkpoint and checked on load."""

    cell: int = 5  # analysis pixels per cell side (10 px cells at half resolution)
    width: int = 32
    dilations: tuple[int, ...] = (1, 2, 4)
    pool: int = 4  # the context branch's pooling, in cells
    classes: int = len(CLASSES)

    def as_dict(self) -> dict:
        return {**asdict(self), "dilations": list(self.dilations)}

    @classmethod
    def from_dict(cls, data: dict) -> LandCoverConfig:
        return cls(**{**data, "dilations": tuple(data["dilations"])})


class _Residual(nn.Module):
    """x + ReLU(BN(pointwise(depthwise dilated 3x3 (x))))."""

    def __init__(self, width: int, dilation: int) -> None:
        super().__init__()
        self.depthwise = nn.Conv2d(
            width, width, 3, padding=dilation, dilation=dilation, groups=width, bias=False
        )
        self.pointwise = nn.Conv2d(width, width, 1, bias=False)
        self.norm = nn.BatchNorm2d(width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + F.relu(self.norm(self.pointwise(self.depthwise(x))))


class LandCoverNet(nn.Module):
    """(N, 3, R·cell, C·cell) images in [0, 1] -> (N, classes, R, C) logits per cell."""

    def __init__(self, config: LandCoverConfig = LandCoverConfig()) -> None:
        super().__init__()
        self.config = config
        width = config.width
        self.embed = nn.Sequential(
            nn.Conv2d(3 * config.cell**2, width, 1),
            nn.ReLU(),
            nn.Conv2d(width, width, 1),
            nn.ReLU(),
        )
        self.local = nn.Sequential(*(_Residual(width, d) for d in config.dilations))
        self.context = nn.Sequential(
            nn.Conv2d(width, width, 3, padding=1, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(),
            nn.Conv2d(width, width, 3, padding=1, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(),
        )
        self.mix = _Residual(width, 1)
        self.head = nn.Conv2d(width, config.classes, 1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        cells = F.pixel_unshuffle(images - 0.5, self.config.cell)
        x = self.local(self.embed(cells))
        pooled = F.avg_pool2d(x, self.config.pool, ceil_mode=True)
        wide = F.interpolate(self.context(pooled), scale_factor=self.config.pool, mode="nearest")
        x = x + wide[..., : x.shape[-2], : x.shape[-1]]
        return self.head(self.mix(x))


@dataclass(frozen=True)
class LandCoverModel:
    """The trained network with the metadata its checkpoint carries."""

    network: LandCoverNet
    metadata: dict

    def shares(self, analysis: np.ndarray) -> np.ndarray:
        """(R·cell, C·cell, 3) uint8 analysis image -> (R, C, classes) float32 class shares."""
        cell = self.network.config.cell
        if analysis.shape[0] % cell or analysis.shape[1] % cell:
            raise ValueError(f"analysis image {analysis.shape[:2]} is not whole {cell} px cells")
        images = torch.from_numpy(np.ascontiguousarray(analysis)).permute(2, 0, 1)[None]
        with torch.inference_mode():
            logits = self.network(images.float() / 255.0)
        return logits.softmax(dim=1)[0].permute(1, 2, 0).numpy().astype(np.float32)


def save_landcover(path: Path, network: LandCoverNet, metadata: dict) -> None:
    """Write ``network`` (float32 weights: the model is small) with its architecture."""
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {
        k: v.detach().float() if v.is_floating_point() else v
        for k, v in network.state_dict().items()
    }
    torch.save(
        {
            "format": CHECKPOINT_FORMAT,
            "config": network.config.as_dict(),
            "classes": list(CLASSES),
            "state": state,
            "metadata": metadata,
        },
        path,
    )


def load_landcover(path: Path = SHIPPED_MODEL) -> LandCoverModel:
    """The model at ``path`` (the shipped one by default), read once per process and file
    version."""
    path = Path(path)
    try:
        stamp = path.stat().st_mtime_ns
    except OSError as error:
        raise LandCoverModelError(
            f"no land-cover model at {path}: train one with scripts/train_landcover.py"
        ) from error
    return _load(path, stamp)


@functools.lru_cache(maxsize=4)
def _load(path: Path, _mtime_ns: int) -> LandCoverModel:
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, OSError, EOFError, ValueError, pickle.UnpicklingError) as error:
        raise LandCoverModelError(f"land-cover model {path} is unreadable: {error}") from error
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        raise LandCoverModelError(f"{path} is not a land-cover checkpoint")
    if data.get("classes") != list(CLASSES):
        raise LandCoverModelError(
            f"{path} predicts classes {data.get('classes')}, this code reads {list(CLASSES)}"
        )
    try:
        network = LandCoverNet(LandCoverConfig.from_dict(data["config"]))
        network.load_state_dict(data["state"], strict=True)
    except (KeyError, TypeError, RuntimeError) as error:
        raise LandCoverModelError(f"{path}: the weights do not fit the network: {error}") from error
    return LandCoverModel(network.eval(), dict(data.get("metadata", {})))
