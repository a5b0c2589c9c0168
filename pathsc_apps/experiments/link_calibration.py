"""Measure each MCS's threshold on our coded link: the SNR at which a code block fails at
most ``THRESHOLD_BLER`` of the time, for short (header-sized) and long code blocks, on AWGN
and on Rayleigh fast fading (block fading uses the AWGN column and an outage model, see
:mod:`pathsc.digital.mcs`)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from pathsc.digital.ldpc import block_error_rate
from pathsc.digital.mcs import MCS_TABLE, THRESHOLD_BLER, Mcs, column_name

BLOCK_BITS = {"short": 256, "long": 2048}
MODELS = ("awgn", "rayleigh_fast")
STEP_DB = 0.25
FADING_STEP_DB = 0.5


def shannon_limit_db(scheme: Mcs) -> float:
    """The SNR at which AWGN capacity equals the scheme's efficiency m·r."""
    return 10 * math.log10(2**scheme.efficiency - 1)


def threshold_curve(
    scheme: Mcs,
    model: str,
    block_bits: int,
    blocks: int,
    seed: int = 0,
    start_db: float | None = None,
    step_db: float = STEP_DB,
) -> tuple[float | None, list[tuple[float, int, int]]]:
    """Walk up from ``start_db`` (default: 0.5 dB below the Shannon limit) in ``step_db``
    steps until two consecutive SNRs meet the target; (threshold, [(snr_db, failed, sent)])."""
    if start_db is None:
        start_db = math.floor((shannon_limit_db(scheme) - 0.5) / step_db) * step_db
    curve: list[tuple[float, int, int]] = []
    met: list[float] = []
    for snr in np.arange(start_db, start_db + 16 + 1e-9, step_db):
        failed, sent = block_error_rate(scheme, float(snr), model, block_bits, blocks, seed)
        curve.append((float(snr), failed, sent))
        met = [*met, float(snr)] if failed <= THRESHOLD_BLER * sent else []
        if len(met) == 2:
            return met[0], curve
    return None, curve


def measure_thresholds(
    blocks: int = 200,
    seed: int = 0,
    progress: Callable[[], None] | None = None,
    models: tuple[str, ...] = MODELS,
) -> dict:
    thresholds: dict[str, list[float | None]] = {}
    curves: dict[str, dict[str, list]] = {}
    for model in models:
        for length, block_bits in BLOCK_BITS.items():
            column = column_name(model, length)
            thresholds[column], curves[column] = [], {}
            for scheme in MCS_TABLE:
                start, step = None, STEP_DB
                if model == "rayleigh_fast":  # fading costs dB: start 1 dB above capacity
                    start, step = shannon_limit_db(scheme) + 1.0, FADING_STEP_DB
                value, curve = threshold_curve(scheme, model, block_bits, blocks, seed, start, step)
                thresholds[column].append(value)
                curves[column][scheme.name] = curve
                if progress:
                    progress()
    return {
        "threshold_bler": THRESHOLD_BLER,
        "block_bits": BLOCK_BITS,
        "blocks_per_point": {model: blocks for model in models},
        "step_db": {"awgn": STEP_DB, "rayleigh_fast": FADING_STEP_DB},
        "schemes": [s.name for s in MCS_TABLE],
        "threshold_db": thresholds,
        "curves": curves,
    }
