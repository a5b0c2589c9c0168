"""Judge a reduced decoder precision by the task (:mod:`pathsc.codecs.precision`).

On development maps (the first of each preset's evaluation seeds, in turn), Path-SC at a
uniform δ and DeiT-SC cross the 12 dB AWGN LDPC link once; the same received packets are
decoded in float32 and in the candidate precision. Per precision, over all maps and pairs:
the truth weight error of the route planned on the learned estimator's τ̂ (against τ* from
the labels), the estimator's obstacle recall against the true obstacles, and the PSNR of the
reconstruction. A candidate is accepted when each stays within
:data:`~pathsc.codecs.precision.ACCEPTANCE` of float32's. The decode time of each precision,
and of torch's dynamic int8 linear layers (the int8 candidate), is measured in the same run.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from pathsc.channels import ChannelConfig
from pathsc.codecs import load_transceiver
from pathsc.codecs.precision import ACCEPTANCE
from pathsc.codecs.semantic import SemanticTransceiver
from pathsc.link import Uplink
from pathsc.planning import CostModel, choose_endpoints, shortest_path
from pathsc.seeds import derive_seed
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability, label_traversability, true_obstacles
from pathsc_apps.experiments.evaluation.maps import MapSpec
from pathsc_apps.experiments.evaluation.runs import GroundTruth
from pathsc_apps.experiments.map_sets import EVALUATION_SEEDS

LINK = ChannelConfig("awgn", 12.0)
CODECS = (("path_sc", 0.3), ("deit_sc", 1.0))
PAIRS = 2


def development_maps(count: int) -> list[MapSpec]:
    presets = list(EVALUATION_SEEDS)
    return [
        MapSpec(presets[i % len(presets)], EVALUATION_SEEDS[presets[i % len(presets)]][i // 3])
        for i in range(count)
    ]


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return 10.0 * np.log10(255.0**2 / max(mse, 1e-12))


def check(
    candidates: tuple[str, ...] = ("bfloat16", "int8"),
    maps: int = 12,
    progress: Callable[[str], None] = print,
) -> dict:
    """Per precision: the task figures over every map, pair and codec, and the verdicts."""
    model = CostModel()
    totals: dict[str, dict[str, list[float]]] = {
        p: {"truth_error": [], "hits": [], "obstacles": [], "psnr": []}
        for p in ("float32", *candidates)
    }
    decode_ms: dict[str, list[float]] = {p: [] for p in ("float32", *candidates)}
    for index, spec in enumerate(development_maps(maps)):
        image, labels = spec.load_with_labels()
        assert labels is not None
        truth = GroundTruth(label_traversability(labels, 10))
        obstacles = true_obstacles(labels, 10)
        reference_tau = estimate_traversability(image, 10)
        pairs = [
            choose_endpoints(
                model.traversable(reference_tau) & ~truth.obstacles,
                seed=derive_seed("precision-check", spec.label, i),
            )
            for i in range(PAIRS)
        ]
        grid = TileGrid(image.shape[0], image.shape[1], 4)
        for name, delta in CODECS:
            base = load_transceiver(name)
            assert isinstance(base, SemanticTransceiver)
            uplink = Uplink(LINK, "ldpc", derive_seed("precision-check", spec.label, name))
            captured = []
            for k, tile in enumerate(grid.split(image)):
                row, col = grid.position(k)
                packet = base.encode(tile, delta, (spec.label, 0, k))
                captured.append(packet.with_channel(uav_id=k, epoch=0, tile_row=row, tile_col=col))
            packets = uplink.send_many(captured)
            codecs = {p: base.with_precision(p) for p in ("float32", *candidates)}
            for precision, codec in codecs.items():
                t0 = time.perf_counter()
                tiles = codec.decode_batch(packets)
                decode_ms[precision].append((time.perf_counter() - t0) * 1e3)
                received = grid.stitch([t.image if t.ok else None for t in tiles])
                tau = estimate_traversability(received, 10)
                seen = ~model.traversable(tau)
                row = totals[precision]
                row["psnr"].append(_psnr(received, image))
                row["hits"].append(float(np.sum(seen & obstacles)))
                row["obstacles"].append(float(obstacles.sum()))
                costs = model.vertex_costs(tau)
                for start, goal in pairs:
                    route = shortest_path(costs, start, goal).vertices
                    row["truth_error"].append(truth.score(start, goal, route).weight_error)
        progress(f"  map {index + 1}/{maps}: {spec.label}")
    figures = {
        p: {
            "truth_weight_error_mean": float(np.mean(t["truth_error"])),
            "obstacle_recall": float(np.sum(t["hits"]) / max(np.sum(t["obstacles"]), 1.0)),
            "psnr_db_mean": float(np.mean(t["psnr"])),
            "runs": len(t["truth_error"]),
        }
        for p, t in totals.items()
    }
    base_figures = figures["float32"]
    verdicts = {}
    for precision in candidates:
        f = figures[precision]
        error_ratio = abs(
            f["truth_weight_error_mean"] / base_figures["truth_weight_error_mean"] - 1
        )
        recall_ratio = abs(f["obstacle_recall"] / max(base_figures["obstacle_recall"], 1e-9) - 1)
        psnr_db = abs(f["psnr_db_mean"] - base_figures["psnr_db_mean"])
        verdicts[precision] = {
            "truth_error_ratio": error_ratio,
            "obstacle_recall_ratio": recall_ratio,
            "psnr_db": psnr_db,
            "accepted": error_ratio <= ACCEPTANCE["truth_error_ratio"]
            and recall_ratio <= ACCEPTANCE["obstacle_recall_ratio"]
            and psnr_db <= ACCEPTANCE["psnr_db"],
        }
    median_ms = {p: float(np.median(v)) for p, v in decode_ms.items()}
    return {
        "maps": [s.label for s in development_maps(maps)],
        "link": f"{LINK.model} {LINK.snr_db:g} dB, LDPC",
        "codecs": [f"{n} δ={d:g}" for n, d in CODECS],
        "pairs": PAIRS,
        "acceptance": ACCEPTANCE,
        "figures": figures,
        "verdicts": verdicts,
        "decode_ms_median": median_ms,
        **{f"{p}_over_float32": median_ms[p] / median_ms["float32"] for p in candidates},
    }
