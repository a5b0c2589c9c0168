"""Bytes across a real coded link: CRC, 5G NR LDPC and QAM from Sionna, our channel.

Transmitter: the payload's bits are split into code blocks (:func:`segment`), each gets a
CRC24A (``sionna.phy.fec.crc``), is LDPC-encoded (``LDPC5GEncoder``, with the 5G bit
interleaver for higher-order QAM) and Gray-mapped to a unit-power constellation
(``sionna.phy.mapping.Mapper``). Channel: :func:`pathsc.channels.transmit` (AWGN, Rayleigh
block or fast fading), equalised by zero forcing with the receiver's perfect CSI, so the
equalised symbol's noise variance is N0/|h|². Receiver: exact APP demapping with that noise
variance, belief-propagation decoding (``LDPC5GDecoder``, 20 iterations) and the CRC check.
A packet whose blocks do not all pass their CRC is lost, as on a real link: no genie compares
it with what was sent.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pathsc.channels import ChannelConfig, transmit
from pathsc.digital.accounting import CRC_BITS, Segmentation, segment
from pathsc.digital.mcs import Mcs

DECODER_ITERATIONS = 20
DECODE_BATCH = 16  # code blocks per decoder call: larger batches ran slower on this CPU


@dataclass(frozen=True)
class CodedOutput:
    payload: bytes | None  # None: a block failed its CRC, or the packet was erased
    channel_uses: int
    fading_gain: float  # |h| (block), mean |h| (fast), 1 otherwise
    failed_blocks: int
    blocks: int


@dataclass(frozen=True)
class _Code:
    """One (k, n, m) code: Sionna's blocks, built once and reused."""

    crc_encoder: Any
    crc_decoder: Any
    encoder: Any
    decoder: Any
    mapper: Any
    demapper: Any


@functools.lru_cache(maxsize=64)
def _code(block_bits: int, coded_bits: int, bits_per_symbol: int, constellation: str) -> _Code:
    from sionna.phy.fec.crc import CRCDecoder, CRCEncoder
    from sionna.phy.fec.ldpc import LDPC5GDecoder, LDPC5GEncoder
    from sionna.phy.mapping import Demapper, Mapper

    crc_encoder = CRCEncoder("CRC24A", k=block_bits - CRC_BITS)
    interleave = bits_per_symbol if bits_per_symbol > 1 else None
    encoder = LDPC5GEncoder(block_bits, coded_bits, num_bits_per_symbol=interleave)
    return _Code(
        crc_encoder,
        CRCDecoder(crc_encoder),
        encoder,
        LDPC5GDecoder(encoder, num_iter=DECODER_ITERATIONS, hard_out=True),
        Mapper(constellation, bits_per_symbol),
        Demapper("app", constellation, bits_per_symbol),
    )


def _blocks(payload: bytes, layout: Segmentation) -> np.ndarray:
    """(C, k − 24) information bits: the payload's bits in row-major order, zero-filled."""
    bits = np.unpackbits(np.frombuffer(payload, np.uint8))
    info = np.zeros(layout.blocks * (layout.block_bits - CRC_BITS), np.float32)
    info[: bits.size] = bits
    return info.reshape(layout.blocks, -1)


@dataclass(frozen=True)
class InFlight:
    """A payload between the channel and the decoder: the receiver's LLRs, or the outcome
    when it is known without decoding (an empty payload, an erasure, the ideal channel)."""

    payload: bytes
    uses: int
    fading_gain: float
    blocks: int
    code: _Code | None = None  # what decodes ``llr``; None: ``known`` is the outcome
    llr: Any = None  # (C, n) torch float32
    known: CodedOutput | None = None


class CodedLink:
    """Sends a byte payload with one MCS through the channel and decodes it.

    :meth:`send` is one payload. :meth:`transmit` and :meth:`receive` split it where the
    channel ends, so that payloads that cross together (an epoch's tiles) are decoded in one
    belief-propagation call: the decoder's 20 iterations over a handful of blocks cost the
    same for one block or sixteen (27 ms per side information decoded alone on this CPU), and
    each block's decoding is its own, so the results do not change."""

    def prepare(self) -> None:
        """Import Sionna now (seconds), not when the first packet is waiting."""
        _code(256, 768, 2, "qam")

    def send(
        self,
        payload: bytes,
        scheme: Mcs,
        config: ChannelConfig,
        rng: np.random.Generator,
        layout: Segmentation | None = None,
        gain: np.ndarray | None = None,
    ) -> CodedOutput:
        """``layout``: how to cut the payload into blocks, by default :func:`segment`'s;
        ``gain``: a block-fading coefficient already drawn for the packet."""
        return self.receive([self.transmit(payload, scheme, config, rng, layout, gain)])[0]

    def transmit(
        self,
        payload: bytes,
        scheme: Mcs,
        config: ChannelConfig,
        rng: np.random.Generator,
        layout: Segmentation | None = None,
        gain: np.ndarray | None = None,
    ) -> InFlight:
        """Encode, map and send ``payload``; demap what arrives (:meth:`send`'s arguments)."""
        import torch

        layout = layout or segment(8 * len(payload), scheme)
        uses = layout.channel_uses
        if not payload:
            return InFlight(payload, 0, 1.0, 0, known=CodedOutput(payload, 0, 1.0, 0, 0))
        code = _code(
            layout.block_bits, layout.coded_bits, scheme.bits_per_symbol, scheme.constellation
        )
        with torch.no_grad():
            words = code.crc_encoder(torch.from_numpy(_blocks(payload, layout)))  # (C, k)
            symbols = code.mapper(code.encoder(words))  # (C, n / m) complex
        sent = symbols.numpy().astype(np.complex128).ravel()
        out = transmit(sent, replace(config, equaliser="zf"), rng, gain)
        blocks = layout.blocks
        if out.erased:
            lost = CodedOutput(None, uses, out.fading_gain, blocks, blocks)
            return InFlight(payload, uses, out.fading_gain, blocks, known=lost)
        if config.model == "ideal":
            clean = CodedOutput(payload, uses, 1.0, 0, blocks)
            return InFlight(payload, uses, 1.0, blocks, known=clean)
        noise = np.broadcast_to(config.noise_power / np.abs(out.gain) ** 2, sent.shape)
        received = torch.from_numpy(out.symbols.astype(np.complex64).reshape(symbols.shape))
        variance = torch.from_numpy(noise.astype(np.float32).reshape(symbols.shape))
        with torch.no_grad():
            llr = code.demapper(received, variance)  # (C, n)
        return InFlight(payload, uses, out.fading_gain, blocks, code=code, llr=llr)

    def receive(self, flights: Sequence[InFlight]) -> list[CodedOutput]:
        """Decode and CRC-check payloads in flight, those of one code together, in
        ``DECODE_BATCH`` blocks per decoder call; outcomes in the order given."""
        import torch

        outcomes = {i: f.known for i, f in enumerate(flights) if f.known is not None}
        by_code: dict[int, list[int]] = {}
        for i, flight in enumerate(flights):
            if flight.known is None:
                by_code.setdefault(id(flight.code), []).append(i)
        for members in by_code.values():
            code = flights[members[0]].code
            assert code is not None  # only flights with LLRs are grouped
            llr = torch.cat([flights[i].llr for i in members])  # (Σ C, n)
            with torch.no_grad():
                decoded = torch.cat(
                    [code.decoder(chunk) for chunk in torch.split(llr, DECODE_BATCH)]
                )  # (Σ C, k) hard bits
                info, crc_ok = code.crc_decoder(decoded)
            offsets = np.cumsum([0] + [flights[i].blocks for i in members])
            for i, start, stop in zip(members, offsets[:-1], offsets[1:], strict=True):
                outcomes[i] = _outcome(flights[i], info[start:stop], crc_ok[start:stop])
        return [outcomes[i] for i in range(len(flights))]


def _outcome(flight: InFlight, info: Any, crc_ok: Any) -> CodedOutput:
    """One payload's decoded information bits and CRC flags -> what the receiver got."""
    failed = int((~crc_ok.bool()).sum())
    if failed:
        return CodedOutput(None, flight.uses, flight.fading_gain, failed, flight.blocks)
    bits = info.numpy().astype(np.uint8).ravel()[: 8 * len(flight.payload)]
    payload = np.packbits(bits).tobytes()
    return CodedOutput(payload, flight.uses, flight.fading_gain, 0, flight.blocks)


def block_error_rate(
    scheme: Mcs,
    snr_db: float,
    model: str = "awgn",
    block_bits: int = 1024,
    blocks: int = 200,
    seed: int = 0,
) -> tuple[int, int]:
    """(failed, sent) code blocks of ``block_bits`` information bits (CRC included) at one
    SNR: random payloads, one packet of ``blocks`` blocks per call of :meth:`CodedLink.send`."""
    payload_bytes = (block_bits - CRC_BITS) // 8
    if payload_bytes * 8 + CRC_BITS != block_bits:
        raise ValueError(f"block of {block_bits} bits is not 24 + a whole number of bytes")
    milli_db = round((snr_db + 100) * 1000)  # a seed must be non-negative
    rng = np.random.default_rng([seed, scheme.index, milli_db, block_bits])
    link, failed, sent = CodedLink(), 0, 0
    while sent < blocks:
        count = min(DECODE_BATCH * 4, blocks - sent)
        # One packet per batch of blocks, each block exactly one code block of the size asked.
        data = b"".join(
            rng.integers(0, 256, payload_bytes, dtype=np.uint8).tobytes() for _ in range(count)
        )
        layout = Segmentation.of_blocks(8 * len(data), count, block_bits, scheme)
        out = link.send(data, scheme, ChannelConfig(model, snr_db), rng, layout)
        failed, sent = failed + out.failed_blocks, sent + out.blocks
    return failed, sent
