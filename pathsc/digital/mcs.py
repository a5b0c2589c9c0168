"""Modulation-and-coding schemes and the link adaptation that picks one per packet.

The table spans BPSK to 256-QAM at code rates 1/3 to 5/6, the range of the 5G NR MCS tables
(TS 38.214, Table 5.1.3.1-2), on the 5G NR LDPC code. Each scheme's *threshold* is the SNR
per complex symbol at which one code block fails at most ``THRESHOLD_BLER`` of the time on
AWGN, measured with our own link (:func:`pathsc.digital.calibration.measure_thresholds`,
``mcs_thresholds.json``); a scheme without a measured threshold is never chosen.

Link adaptation (our reading of "a rate-adaptive link"): the transmitter knows the link's
mean SNR, not the fade of the packet it is about to send (no instantaneous CSI at the
transmitter). It picks the fastest scheme whose loss probability stays below
``target_loss``:

* AWGN: the threshold is at most the SNR.
* Rayleigh block fading (one h per packet): the packet is lost when |h|²·SNR falls below the
  threshold, P = 1 − exp(−threshold / SNR) for |h|² ~ Exp(1); that probability must stay
  below ``target_loss`` (the classic outage-constrained rate).
* Rayleigh fast fading: the code block sees many fades; its own measured threshold column.

Below the most robust scheme's threshold the link still sends with it, and loses packets.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from pathlib import Path

SHIPPED_THRESHOLDS = Path(__file__).with_name("mcs_thresholds.json")
THRESHOLD_BLER = 0.01  # code-block error rate that defines a scheme's threshold
SHORT_PAYLOAD_BITS = 512  # payloads up to this size use the short-block thresholds


def column_name(model: str, length: str) -> str:
    """The thresholds' column for a channel model and a block length class."""
    return f"{'rayleigh_fast' if model == 'rayleigh_fast' else 'awgn'}/{length}"


MODULATION_NAMES = {1: "BPSK", 2: "QPSK", 4: "16QAM", 6: "64QAM", 8: "256QAM"}


@dataclass(frozen=True)
class Mcs:
    index: int
    bits_per_symbol: int  # m: bits per complex channel use before coding
    code_rate: float  # r: information bits per coded bit

    @property
    def efficiency(self) -> float:
        """Information bits per complex channel use, m·r."""
        return self.bits_per_symbol * self.code_rate

    @property
    def constellation(self) -> str:
        """Sionna's constellation type: "pam" for BPSK (real), "qam" otherwise."""
        return "pam" if self.bits_per_symbol == 1 else "qam"

    @property
    def name(self) -> str:
        return f"{MODULATION_NAMES[self.bits_per_symbol]} r={self.code_rate:.3g}"


_SCHEMES = [
    (1, 1 / 3), (1, 1 / 2),
    (2, 1 / 3), (2, 1 / 2), (2, 2 / 3),
    (4, 1 / 2), (4, 2 / 3), (4, 3 / 4),
    (6, 2 / 3), (6, 3 / 4), (6, 5 / 6),
    (8, 3 / 4), (8, 5 / 6),
]  # fmt: skip
MCS_TABLE: tuple[Mcs, ...] = tuple(Mcs(i, m, r) for i, (m, r) in enumerate(_SCHEMES))


def mcs(index: int) -> Mcs:
    """The scheme of a table index; ``ValueError`` for one outside the table."""
    if not 0 <= index < len(MCS_TABLE):
        raise ValueError(f"MCS index {index} outside the table [0, {len(MCS_TABLE) - 1}]")
    return MCS_TABLE[index]


@functools.cache
def shipped_thresholds() -> dict[str, tuple[float, ...]]:
    """Measured thresholds (dB) per channel column, one per table entry (NaN: unmeasured)."""
    data = json.loads(SHIPPED_THRESHOLDS.read_text())
    return {
        column: tuple(float("nan") if v is None else float(v) for v in values)
        for column, values in data["threshold_db"].items()
    }


@dataclass(frozen=True)
class LinkAdaptation:
    """Chooses the MCS of a packet from the link's mean SNR and channel model."""

    target_loss: float = 0.1  # largest acceptable packet-loss probability

    def __post_init__(self) -> None:
        if not 0 < self.target_loss < 1:
            raise ValueError(f"target loss must be in (0, 1), got {self.target_loss}")

    def loss_probability(
        self, scheme: Mcs, snr_db: float, model: str, payload_bits: int = 8 * 1024
    ) -> float:
        """Predicted probability that a packet of ``payload_bits`` sent with ``scheme`` is
        lost (short payloads read the short-block thresholds: short codes need more SNR)."""
        length = "short" if payload_bits <= SHORT_PAYLOAD_BITS else "long"
        column = shipped_thresholds().get(column_name(model, length))
        threshold = float("nan") if column is None else column[scheme.index]
        if math.isnan(threshold):
            return 1.0
        if model == "ideal":
            return 0.0
        if model == "rayleigh_block":
            return 1.0 - math.exp(-(10 ** ((threshold - snr_db) / 10)))
        return 0.0 if threshold <= snr_db else 1.0

    def choose(self, snr_db: float, model: str, payload_bits: int = 8 * 1024) -> Mcs:
        """The fastest scheme whose predicted loss is within the target; else the most robust."""
        usable = [
            s
            for s in MCS_TABLE
            if self.loss_probability(s, snr_db, model, payload_bits) <= self.target_loss
        ]
        return max(usable, key=lambda s: s.efficiency) if usable else MCS_TABLE[0]
