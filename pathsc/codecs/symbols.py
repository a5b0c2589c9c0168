"""Power normalisation and b-bit quantisation of the semantic symbols, for training and air.

Both run before the channel, so the decoder learns from exactly what is sent: per packet, the
kept tokens' reals are scaled to unit average power per complex symbol (1/2 per real), then
uniformly quantised to ``bits`` bits on [−CLIP, CLIP] (about 3.5 standard deviations).
"""

from __future__ import annotations

import torch

CLIP = 2.5
DEFAULT_BITS = 8


def normalise_and_quantise(
    symbols: torch.Tensor,
    keep: torch.Tensor | None = None,
    bits: int = DEFAULT_BITS,
    straight_through: bool = False,
) -> torch.Tensor:
    """(B, N, C) reals -> unit-power, quantised reals (zero where ``keep`` is 0).

    ``straight_through`` passes gradients through the rounding (training).
    """
    if keep is None:
        keep = torch.ones(symbols.shape[:2], dtype=symbols.dtype, device=symbols.device)
    mask = keep[..., None]
    reals_kept = (mask.sum(dim=(1, 2)) * symbols.shape[-1]).clamp_min(1.0)  # (B,)
    power = (symbols.square() * mask).sum(dim=(1, 2)) / reals_kept  # per real
    scaled = symbols * torch.rsqrt(2.0 * power.clamp_min(1e-12))[:, None, None]
    step = 2.0 * CLIP / (2**bits - 1)
    quantised = torch.round((scaled.clamp(-CLIP, CLIP) + CLIP) / step) * step - CLIP
    if straight_through:
        quantised = scaled + (quantised - scaled).detach()
    return quantised * mask
