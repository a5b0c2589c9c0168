"""Benchmark suites behind ``scripts/bench.py``; each returns a JSON-ready dict."""

from __future__ import annotations

import platform

from pathsc.maps import generate_map
from pathsc.planning import CostModel, choose_endpoints, grid_graph, shortest_path
from pathsc.traversability import estimate_traversability
from pathsc_apps.experiments.timing import limit_to_one_core, median_ms


def planning(
    map_size: int = 1500, cell_sizes: tuple[int, ...] = (10, 5), repeats: int = 21, seed: int = 0
) -> dict:
    """UGV planning cost: traversability estimation, graph build and Dijkstra, per r."""
    limit_to_one_core()
    image = generate_map(map_size, seed=seed).image
    model = CostModel()
    result: dict = {
        "map_size": map_size,
        "repeats": repeats,
        "machine": platform.processor() or platform.machine(),
        "threads": 1,
    }
    for cell in cell_sizes:
        result[f"r{cell}"] = _planning_at(image, cell, model, repeats, seed)
    result["goal_total_ms_r10"] = 20.0
    if "r10" in result:
        result["goal_met"] = result["r10"]["total_ms"] <= 20.0
    return result


def _planning_at(image, cell: int, model: CostModel, repeats: int, seed: int) -> dict:
    tau = estimate_traversability(image, cell)
    costs = model.vertex_costs(tau)
    graph = grid_graph(costs)
    start, goal = choose_endpoints(model.traversable(tau), seed=seed)
    timings = {
        "traversability_ms": median_ms(lambda: estimate_traversability(image, cell), repeats),
        "graph_ms": median_ms(lambda: grid_graph(costs), repeats),
        "dijkstra_ms": median_ms(lambda: shortest_path(costs, start, goal, graph=graph), repeats),
    }
    return {**timings, "total_ms": sum(timings.values()), "vertices": int(tau.size)}


def allocation(map_size: int = 1500, repeats: int = 31, seed: int = 0) -> dict:
    """MC-LBC cost: offline over the full map, online in the window W_t, 16 UAVs, r = 10."""
    import numpy as np

    from pathsc.allocation import AllocationParams, EpochInputs, LinkState, MCLBCAllocator
    from pathsc.tiling import TileGrid

    limit_to_one_core()
    image = generate_map(map_size, seed=seed).image
    model = CostModel()
    tau = estimate_traversability(image, 10)
    start, goal = choose_endpoints(model.traversable(tau), seed=seed)
    # The next epoch's map: the same scene with one tile's traversability changed.
    changed = tau.copy()
    changed[40:55, 80:95] = np.clip(changed[40:55, 80:95] * 0.5, 0.01, 1.0)
    delta = np.full(16, 0.5)
    tiles = TileGrid(map_size, map_size)

    def run(params: AllocationParams) -> dict:
        allocator = MCLBCAllocator(tiles, model, params=params, seed=seed)
        prior = shortest_path(model.vertex_costs(tau), start, goal)
        current = shortest_path(model.vertex_costs(changed), start, goal)

        link = LinkState("path_sc", 12.0, "awgn")

        def offline():
            return allocator.offline(EpochInputs(tau, start, goal, delta, link, optimal=prior))

        def online():
            allocator.remember(tau)  # every repeat is the same epoch t-1 -> t
            return allocator.online(EpochInputs(changed, start, goal, delta, link, optimal=current))

        offline_ms = median_ms(offline, max(5, repeats // 3))
        offline_result = offline()
        online_ms = median_ms(online, repeats)
        online_result = online()
        return {
            "offline_ms": offline_ms,
            "online_ms": online_ms,
            "window_vertices": online_result.window_vertices,
            "total_vertices": online_result.total_vertices,
            "paths_sampled": online_result.paths_sampled,
            "paths_complete": online_result.paths_complete,
            "paths_kept": online_result.paths_kept,
            "offline_paths_kept": offline_result.paths_kept,
        }

    result: dict = {
        "map_size": map_size,
        "cell_px": 10,
        "uavs": 16,
        "threads": 1,
        **run(AllocationParams()),
    }
    # Online cost against the window size: widen the corridor and the window.
    result["scaling"] = [
        {
            key: value
            for key, value in run(AllocationParams(corridor_radius=rc, window_radius=3)).items()
            if key in ("online_ms", "window_vertices")
        }
        for rc in (1, 4, 12, 30)
    ]
    result["goal_online_ms"] = 10.0
    result["goal_offline_ms"] = 200.0
    result["goal_met"] = result["online_ms"] <= 10.0 and result["offline_ms"] <= 200.0
    return result


def codec(repeats: int = 9, seed: int = 7) -> dict:
    """Per codec and δ: encode/decode time per tile, encoder FLOPs, bits, PSNR at 12 dB AWGN."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from pathsc.channels import ChannelConfig
    from pathsc.codecs import load_transceiver
    from pathsc.link import Uplink
    from pathsc.tiling import TileGrid
    from pathsc_apps.experiments.calibration import psnr

    limit_to_one_core()
    tile = TileGrid(1500, 1500).split(generate_map(1500, seed=seed).image)[5]
    uplink = Uplink(ChannelConfig("awgn", 12.0), seed=seed)
    result: dict = {
        "tile": "375x375, held-out synthetic map seed 7, UAV 5",
        "threads": 1,
        "psnr_channel": "awgn 12 dB",
        "codecs": {},
    }
    for name in ("path_sc", "deit_sc", "mae_sc", "jpeg"):
        transceiver = load_transceiver(name)
        rows = {}
        for delta in (1.0, 0.7, 0.5, 0.3):
            packet = transceiver.encode(tile, delta)
            received = uplink.send(packet)
            row = {
                "encode_ms": median_ms(lambda t=transceiver, d=delta: t.encode(tile, d), repeats),
                "decode_ms": median_ms(lambda t=transceiver, r=received: t.decode(r), repeats),
                "bits_per_tile": int(packet.payload_bits),
                "psnr_db": psnr(transceiver.decode(received).image, tile),
                "tokens_sent": len(packet.kept_indices),
            }
            if name != "jpeg":
                images = torch.from_numpy(tile).permute(2, 0, 1)[None].float() / 255
                with FlopCounterMode(display=False) as counter:
                    if name == "mae_sc":
                        transceiver.encoder.forward_infer(images, 1.0, 0, 0.3)
                    else:
                        transceiver.encoder.forward_infer(
                            images, transceiver.effective_delta(delta)
                        )
                row["encoder_flops"] = int(counter.get_total_flops())
            rows[f"{delta:g}"] = row
        result["codecs"][name] = rows
    path_sc = result["codecs"]["path_sc"]
    result["path_sc_flops_ratio_0.5_vs_1.0"] = (
        path_sc["0.5"]["encoder_flops"] / path_sc["1"]["encoder_flops"]
    )
    result["goal_flops_ratio"] = 0.65
    result["goal_met"] = result["path_sc_flops_ratio_0.5_vs_1.0"] <= 0.65
    return result
