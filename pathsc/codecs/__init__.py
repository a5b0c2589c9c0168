"""Transceivers: Path-SC, DeiT-SC and MAE-SC (ViT semantic codecs) and JPEG."""

from pathsc.codecs.base import CODECS, DecodedTile, Packet, Transceiver
from pathsc.codecs.registry import load_transceiver

__all__ = ["CODECS", "DecodedTile", "Packet", "Transceiver", "load_transceiver"]
