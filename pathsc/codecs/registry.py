"""One place that knows how to build each codec by name."""

from __future__ import annotations

from pathlib import Path

from pathsc.codecs.base import CODECS, IMAGE_CODECS, JPEG_QUALITY, Transceiver


def load_transceiver(
    name: str,
    checkpoint: str | Path | None = None,
    jpeg_quality: int = JPEG_QUALITY,
    seed: int = 0,
    precision: str = "auto",
) -> Transceiver:
    """``path_sc``, ``deit_sc`` and ``mae_sc`` load their shipped checkpoint by default and
    decode at ``precision`` (:mod:`pathsc.codecs.precision`);
    ``jpeg`` and ``avif`` encode at ``jpeg_quality``; ``hints`` sends no image (the UAVs'
    obstacle hints alone)."""
    if name in IMAGE_CODECS:
        from pathsc.codecs.image import ImageTransceiver

        return ImageTransceiver(name, jpeg_quality)
    if name == "hints":
        from pathsc.codecs.hints_only import HintsOnlyTransceiver

        return HintsOnlyTransceiver()
    if name not in CODECS:
        raise ValueError(f"unknown codec {name!r}; choose from {CODECS}")
    from pathsc.codecs.semantic import SemanticTransceiver

    return SemanticTransceiver.load(name, checkpoint, seed=seed, precision=precision)
