"""Shipped checkpoints: fp16 state dicts with their architecture, checked on load."""

from __future__ import annotations

import pickle
from pathlib import Path

import torch
from torch import nn

from pathsc.codecs.vit import ModelConfig


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable, or does not match the architecture asked for."""


def save_checkpoint(
    path: Path, config: ModelConfig, modules: dict[str, nn.Module], metadata: dict
) -> None:
    state = {
        name: {
            k: v.detach().half() if v.is_floating_point() else v
            for k, v in module.state_dict().items()
        }
        for name, module in modules.items()
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(
        {"format": 1, "config": config.as_dict(), "state": state, "metadata": metadata}, path
    )


def read_checkpoint(path: Path) -> dict:
    if not path.exists():
        raise CheckpointError(f"checkpoint {path} not found; train it with scripts/train.py")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, OSError, EOFError, ValueError, pickle.UnpicklingError) as error:
        raise CheckpointError(f"checkpoint {path} is unreadable: {error}") from error
    if not isinstance(data, dict) or data.get("format") != 1 or "config" not in data:
        raise CheckpointError(f"{path} is not a Path-SC checkpoint")
    return data


def load_modules(path: Path, modules: dict[str, nn.Module], expected: ModelConfig) -> dict:
    """Load fp16 weights into ``modules`` (as float32); returns the checkpoint's metadata."""
    data = read_checkpoint(path)
    stored = ModelConfig.from_dict(data["config"])
    if stored != expected:
        raise CheckpointError(f"{path} holds architecture {stored}, expected {expected}")
    for name, module in modules.items():
        if name not in data["state"]:
            raise CheckpointError(f"{path} has no weights for {name!r}")
        state = {
            k: v.float() if v.is_floating_point() else v for k, v in data["state"][name].items()
        }
        try:
            module.load_state_dict(state, strict=True)
        except RuntimeError as error:
            raise CheckpointError(f"{path}: weights for {name!r} do not fit: {error}") from error
    return data.get("metadata", {})
