"""``scripts/bench.py link``: what the coded link and the channel-use accounting cost.

* ``ldpc_encode_decode_ms_per_kbit``: CRC + LDPC encoding + QAM + channel + APP demapping +
  20 BP iterations + CRC check, per kbit of payload, for three schemes at an SNR 3 dB above
  their thresholds (one core);
* ``mcs_choose_ms``: one link adaptation decision; ``budget_fit_ms``: an image transmitter
  fitting one tile to a budget, with its operating points already tabulated and (``_table``)
  from scratch;
* ``channel_uses``: per codec, one held-out map (synthetic seed 7) sent at 12 dB AWGN, and
  how long the send took (encode, link, decode: the sweep's cost per map and condition; for
  the budgeted image codecs it includes tabulating every tile's operating points, which a
  sweep then reuses across its budgets and SNRs).
"""

from __future__ import annotations

import time

import numpy as np

from pathsc.channels import ChannelConfig
from pathsc.maps import generate_map
from pathsc_apps.experiments.timing import limit_to_one_core, median_ms

SCHEMES = (3, 7, 10)  # QPSK 1/2, 16QAM 3/4, 64QAM 5/6


def link(repeats: int = 5, seed: int = 7) -> dict:
    from pathsc.codecs import load_transceiver
    from pathsc.codecs.image import ImageTransceiver, TileBudget, best_fit
    from pathsc.digital.ldpc import CodedLink
    from pathsc.digital.mcs import LinkAdaptation, mcs, shipped_thresholds
    from pathsc.link import Uplink
    from pathsc.pipeline import send_map
    from pathsc.tiling import TileGrid

    limit_to_one_core()
    coded, adaptation = CodedLink(), LinkAdaptation()
    payload = np.random.default_rng(seed).integers(0, 256, 8192, dtype=np.uint8).tobytes()
    per_kbit = {}
    for index in SCHEMES:
        scheme = mcs(index)
        snr = shipped_thresholds()["awgn/long"][index] + 3.0
        config = ChannelConfig("awgn", snr)
        rng = np.random.default_rng(seed)
        elapsed = median_ms(lambda s=scheme, c=config, r=rng: coded.send(payload, s, c, r), repeats)
        per_kbit[scheme.name] = elapsed / (8 * len(payload) / 1e3)
    image = generate_map(1500, seed=seed).image
    grid = TileGrid(1500, 1500)
    tile = grid.split(image)[5]
    scheme = adaptation.choose(12.0, "awgn")
    budget = TileBudget(3600, scheme)  # DeiT-SC's cost per tile
    start = time.perf_counter()
    best_fit("avif", tile, budget.payload_bytes)  # rate control with nothing cached yet
    first_fit_ms = (time.perf_counter() - start) * 1e3
    fitter = ImageTransceiver("avif", budget=budget)
    uses: dict[str, dict] = {}
    link_12db = ChannelConfig("awgn", 12.0)
    senders = {
        "path_sc": (load_transceiver("path_sc"), "ldpc", 0.5),
        "deit_sc": (load_transceiver("deit_sc"), "ldpc", 1.0),
        "mae_sc": (load_transceiver("mae_sc"), "ldpc", 1.0),
        "jpeg_q30": (load_transceiver("jpeg"), "ldpc", 1.0),
        "avif_q30": (load_transceiver("avif"), "ldpc", 1.0),
        "jpeg_q30_capacity_bound": (load_transceiver("jpeg"), "capacity_bound", 1.0),
        "jpeg_at_deit_budget": (ImageTransceiver("jpeg", budget=budget), "ldpc", 1.0),
        "avif_at_deit_budget": (fitter, "ldpc", 1.0),
    }
    for name, (codec, digital, delta) in senders.items():
        start = time.perf_counter()
        sent = send_map(codec, grid, image, np.full(16, delta), Uplink(link_12db, digital, seed), 0)
        uses[name] = {
            "channel_uses": int(sent.assembled.channel_uses),
            "data_kb": sent.assembled.data_bits / 1e3,
            "tiles_lost": int((~sent.assembled.received).sum()),
            "send_map_s": time.perf_counter() - start,
        }
    return {
        "threads": 1,
        "ldpc_payload_bytes": len(payload),
        "ldpc_snr": "each scheme's AWGN long-block threshold + 3 dB",
        "ldpc_encode_decode_ms_per_kbit": per_kbit,
        "mcs_choose_ms": median_ms(lambda: adaptation.choose(12.0, "awgn"), 200),
        "budget_fit_ms": median_ms(lambda: fitter.choose(tile), 50),
        "budget_fit_ms_first": first_fit_ms,
        "map": "1500x1500 synthetic seed 7, 12 dB AWGN, δ 0.5 for Path-SC (epoch 0)",
        "channel_uses": uses,
    }
