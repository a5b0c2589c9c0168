"""Path-SC, DeiT-SC and MAE-SC: one ViT backbone, three ways of choosing the tokens sent.

* Path-SC keeps round(δ·N) tokens chosen by its prediction modules (δ given at run time).
* DeiT-SC sends all tokens (no prediction module); it is also Path-SC's teacher.
* MAE-SC keeps a fixed random 30 % of the tokens (the paper's data-volume ratio).

A tile of another size than the model's is resized to it and the reconstruction resized back.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from pathsc.codecs.base import (
    CHECKPOINT_DIR,
    SEMANTIC_CODECS,
    DecodedTile,
    Packet,
    grey_tile,
    index_side_bits,
)
from pathsc.codecs.checkpoints import load_modules
from pathsc.codecs.precision import decoding_at, int8_decoder, resolve_precision
from pathsc.codecs.symbols import DEFAULT_BITS, normalise_and_quantise
from pathsc.codecs.vit import ModelConfig, SemanticDecoder, SemanticEncoder, patches_to_pixels
from pathsc.seeds import Identity, derive_seed

DECODE_CHUNK = 4  # tiles per decoder forward (see SemanticTransceiver.decode_batch)
MAE_KEEP = 0.3


def architecture(name: str) -> ModelConfig:
    """The architecture of each semantic codec: identical but for the prediction modules."""
    if name not in SEMANTIC_CODECS:
        raise ValueError(f"unknown semantic codec {name!r}")
    return ModelConfig() if name == "path_sc" else ModelConfig(prune_after=())


class SemanticTransceiver:
    def __init__(
        self,
        name: str,
        encoder: SemanticEncoder,
        decoder: SemanticDecoder,
        bits: int = DEFAULT_BITS,
        seed: int = 0,
        precision: str = "auto",
    ) -> None:
        if name not in SEMANTIC_CODECS:
            raise ValueError(f"unknown semantic codec {name!r}")
        # The decoder's arithmetic (pathsc.codecs.precision), resolved for this machine once
        self.precision, self.precision_reason = resolve_precision(precision)
        self.name = name
        self.encoder = encoder.eval()
        self.decoder = decoder.eval()
        self.config = encoder.config
        self.bits = bits
        self.seed = seed
        self.mae_keep = MAE_KEEP  # MAE-SC's keep ratio (a budget sweep sets others)
        self.metadata: dict = {}

    @classmethod
    def load(
        cls, name: str, checkpoint: str | Path | None = None, **kwargs: Any
    ) -> SemanticTransceiver:
        path = Path(checkpoint) if checkpoint else CHECKPOINT_DIR / f"{name}.pt"
        encoder, decoder, metadata = _shared_modules(
            name, path.resolve(), path.stat().st_mtime_ns if path.exists() else 0
        )
        transceiver = cls(name, encoder, decoder, **kwargs)
        transceiver.metadata = dict(metadata)
        return transceiver

    def with_precision(self, precision: str) -> SemanticTransceiver:
        """This transceiver decoding at another precision, sharing its modules."""
        other = copy.copy(self)
        other.precision, other.precision_reason = resolve_precision(precision)
        return other

    def with_mae_keep(self, keep: float) -> SemanticTransceiver:
        """MAE-SC at another keep ratio, sharing this one's modules."""
        if not 0 < keep <= 1:
            raise ValueError(f"keep ratio {keep} outside (0, 1]")
        other = copy.copy(self)
        other.mae_keep = keep
        return other

    def effective_delta(self, delta: float) -> float:
        if self.name == "deit_sc":
            return 1.0
        if self.name == "mae_sc":
            return self.mae_keep
        return float(np.clip(delta, 0.0, 1.0))

    def _to_model(self, tile: np.ndarray) -> torch.Tensor:
        size = self.config.tile
        if tile.shape[:2] != (size, size):
            tile = cv2.resize(tile, (size, size), interpolation=cv2.INTER_AREA)
        return torch.from_numpy(np.ascontiguousarray(tile)).permute(2, 0, 1)[None].float() / 255

    def mask_seed(self, key: tuple[Identity, ...]) -> int:
        """MAE-SC's mask seed for the tile ``key`` names (e.g. map, epoch, UAV): keyed, not
        drawn from a stream, so a run's masks do not depend on what ran before it."""
        return derive_seed(self.seed, "mae-mask", float(self.mae_keep), *key)

    def encode(self, tile: np.ndarray, delta: float, key: tuple[Identity, ...] = ()) -> Packet:
        """``key``: the identity of this capture (at least epoch and UAV), which seeds
        every random draw of the encoding."""
        delta = self.effective_delta(delta)
        images = self._to_model(tile)
        with torch.inference_mode():
            if self.name == "mae_sc":
                seed = self.mask_seed(key)
                index, symbols = self.encoder.forward_infer(images, 1.0, seed, self.mae_keep)
            else:
                index, symbols = self.encoder.forward_infer(images, delta)
            sent = normalise_and_quantise(symbols, bits=self.bits)
        kept = index.shape[1]
        grid = self.config.grid
        return Packet(
            codec=self.name,
            delta=delta,
            tile_height=int(tile.shape[0]),
            tile_width=int(tile.shape[1]),
            token_rows=grid,
            token_cols=grid,
            kept_indices=index[0].numpy().astype(np.uint16),
            symbol_dim=self.config.symbol_dim,
            symbols=sent[0].numpy().astype(np.float32).ravel(),
            payload_bits=kept * self.config.symbol_dim * self.bits
            + index_side_bits(kept, self.config.tokens),
        )

    def decode(self, packet: Packet) -> DecodedTile:
        return self.decode_batch([packet])[0]

    def check(self, packet: Packet) -> None:
        """Raise ``ValueError`` for a packet this model cannot decode."""
        packet.validate()
        if (packet.token_rows, packet.token_cols, packet.symbol_dim) != (
            self.config.grid,
            self.config.grid,
            self.config.symbol_dim,
        ):
            raise ValueError(
                f"packet geometry {packet.token_rows}x{packet.token_cols}x"
                f"{packet.symbol_dim} does not match the {self.name} model"
            )

    def decode_batch(
        self, packets: Sequence[Packet], chunk: int = DECODE_CHUNK
    ) -> list[DecodedTile]:
        """Decoder forwards over the packets that arrived, ``chunk`` tiles at a time (erased
        ones come back grey).

        The decoder sees all N token positions of every tile (dropped ones masked), so tiles
        of any δ share one (B, N, C) batch. Outputs equal per-tile decoding to float rounding
        (a test checks it). Chunks of 4 rather than all 16, whose activations do not fit the
        caches: ``scripts/bench.py ugv`` times chunks of 1, 4 and 16
        (``decode_ms_by_chunk``).
        """
        for packet in packets:
            self.check(packet)
        live = [i for i, p in enumerate(packets) if not p.erased]
        tiles: list[DecodedTile] = [
            DecodedTile(grey_tile(p.tile_height, p.tile_width), ok=False) for p in packets
        ]
        if not live:
            return tiles
        for start in range(0, len(live), chunk):
            rows = live[start : start + chunk]
            for i, pixels in zip(rows, self._pixels([packets[i] for i in rows]), strict=True):
                packet = packets[i]
                if pixels.shape[:2] != (packet.tile_height, packet.tile_width):
                    pixels = cv2.resize(
                        pixels,
                        (packet.tile_width, packet.tile_height),
                        interpolation=cv2.INTER_CUBIC,
                    )
                tiles[i] = DecodedTile(pixels, ok=True)
        return tiles

    def _pixels(self, packets: Sequence[Packet]) -> np.ndarray:
        """(B, H, W, 3) uint8 reconstructions of B packets in one decoder forward."""
        tokens, channels = self.config.tokens, self.config.symbol_dim
        full = torch.zeros(len(packets), tokens, channels)  # (B, N, C), zero where dropped
        keep = torch.zeros(len(packets), tokens)  # (B, N)
        for row, packet in enumerate(packets):
            index = torch.from_numpy(np.asarray(packet.kept_indices, np.int64))
            symbols = torch.from_numpy(np.asarray(packet.symbols, np.float32))
            full[row, index] = symbols.view(len(index), channels)
            keep[row, index] = 1.0
        decoder = int8_decoder(self.decoder) if self.precision == "int8" else self.decoder
        with torch.inference_mode(), decoding_at(self.precision):
            patches = decoder.patches(full, keep)
        with torch.inference_mode():
            pixels = patches_to_pixels(patches.float(), self.config)
        return pixels.numpy()  # (B, H, W, 3) uint8, C-contiguous


@functools.lru_cache(maxsize=8)
def _shared_modules(
    name: str, path: Path, _mtime_ns: int
) -> tuple[SemanticEncoder, SemanticDecoder, dict]:
    """The modules of one checkpoint, loaded once per process and shared, read-only.

    Transceivers only run the modules in eval mode under ``inference_mode``, so the 16 UAV
    nodes of a single-process system can share one copy of the weights. With 16 copies
    every encode streamed its weights from memory again: that was most of the
    single-process ROS overhead (1.13-1.18x of direct, 0.99-1.07x with one copy, measured
    in one process each). The file's mtime is part of the key, so a retrained checkpoint
    is read again.
    """
    config = architecture(name)
    encoder, decoder = SemanticEncoder(config), SemanticDecoder(config)
    metadata = load_modules(path, {"encoder": encoder, "decoder": decoder}, config)
    for module in (encoder, decoder):
        module.eval().requires_grad_(False)
    return encoder, decoder, metadata
