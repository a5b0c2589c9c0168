"""Channel-use budgets: what a codec may send per tile so that a map costs at most a budget.

A per-map budget B is split evenly over the n² tiles (the UAVs share one uplink and send one
tile each), b = floor(B / n²) complex channel uses per tile:

* semantic codecs keep the most tokens K whose analog symbols (K·C/2 uses) plus coded side
  information fit b; Path-SC's allocator then targets that keep ratio as its mean δ;
* digital codecs fit their bytes to b at link adaptation's MCS
  (:class:`pathsc.codecs.image.TileBudget`).
"""

from __future__ import annotations

from pathsc.codecs.base import index_side_bits
from pathsc.digital.accounting import analog_channel_uses, coded_channel_uses
from pathsc.digital.mcs import LinkAdaptation, Mcs


def side_information_bytes(kept: int, tokens: int) -> int:
    return -(-index_side_bits(kept, tokens) // 8)


def header_scheme(adaptation: LinkAdaptation, snr_db: float, model: str, tokens: int) -> Mcs:
    """The MCS the link gives a semantic packet's side information (a short payload)."""
    return adaptation.choose(snr_db, model, 8 * side_information_bytes(tokens // 2, tokens))


def semantic_channel_uses(
    kept: int, tokens: int, symbol_dim: int, header: Mcs, extra_side_bits: int = 0
) -> int:
    """Complex uses of one semantic packet: its analog symbols and its coded side
    information (sent as whole bytes, as :func:`pathsc.codecs.base.side_information`),
    with ``extra_side_bits`` riding in it (a UAV's obstacle hint)."""
    side = 8 * side_information_bytes(kept, tokens) + extra_side_bits
    return analog_channel_uses(kept * symbol_dim) + coded_channel_uses(side, header)


def kept_for_budget(
    tile_uses: int, tokens: int, symbol_dim: int, header: Mcs, extra_side_bits: int = 0
) -> int:
    """The most tokens (>= 1) whose packet, ``extra_side_bits`` in its side information,
    fits ``tile_uses``; 0 when not even one does."""
    fitting = [
        k
        for k in range(1, tokens + 1)
        if semantic_channel_uses(k, tokens, symbol_dim, header, extra_side_bits) <= tile_uses
    ]
    return max(fitting, default=0)


def tile_budget(map_uses: int, tiles: int) -> int:
    return map_uses // tiles
