"""Benchmark suites behind ``scripts/bench.py``; each returns a JSON-ready dict."""

from __future__ import annotations

import numpy as np

from pathsc.codecs.precision import native_bf16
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


def allocation(map_size: int = 1500, epochs: int = 8, repeats: int = 31, seed: int = 0) -> dict:
    """MC-LBC in the closed loop users run: Path-SC at 12 dB AWGN through ``DirectPipeline``
    (event pacing, epochs 0-7), on a static map and on one that changes every epoch; per
    epoch the window share |W_t|/|V|, the online and offline times and the recall of the
    cells whose true τ changed. The synthetic one-tile change of earlier benchmarks is kept
    under its own key, labelled as such."""
    from pathsc.maps.changes import SceneChanges

    limit_to_one_core()
    base = generate_map(map_size, seed=seed).image
    scenes = {
        "static": [base] * epochs,
        "changing": SceneChanges(seed=seed).scenes(base, epochs),
    }
    result: dict = {
        "loop": "DirectPipeline, Path-SC, awgn 12 dB, event pacing, 16 UAVs, r = 10",
        "epochs": epochs,
        "threads": 1,
        "changed_cell": f"|Δτ| > {TRUE_CHANGE} between the clean scenes of t − 1 and t",
    }
    for name, frames in scenes.items():
        result[name] = _closed_loop(frames, seed)
    # The ablations: the paper's frontier (|Δτ̂| > 1e-3) in the same loop on the static map,
    # and the changing map without the UAVs' refresh of a changed scene (pathsc.scene_change).
    result["static_paper_rule"] = _closed_loop(scenes["static"], seed, frontier_rule="paper")
    result["changing_without_refresh"] = _closed_loop(scenes["changing"], seed, refresh=False)
    static_later = [e for e in result["static"]["per_epoch"] if e["epoch"] >= 2]
    changing_later = [e for e in result["changing"]["per_epoch"] if e["epoch"] >= 1]
    recalls = [e["changed_recall"] for e in changing_later if e["changed_recall"] is not None]
    result["static_median_window_share_epochs_2_plus"] = _median(
        [e["window_share"] for e in static_later]
    )
    result["static_median_online_ms_epochs_2_plus"] = _median(
        [e["online_ms"] for e in static_later]
    )
    result["static_median_online_over_offline_epochs_2_plus"] = _median(
        [e["online_ms"] / e["offline_ms"] for e in static_later]
    )
    paper_later = [e for e in result["static_paper_rule"]["per_epoch"] if e["epoch"] >= 2]
    result["static_paper_rule_median_window_share_epochs_2_plus"] = _median(
        [e["window_share"] for e in paper_later]
    )
    result["changing_min_changed_recall"] = min(recalls) if recalls else None
    without = [
        e["changed_recall"]
        for e in result["changing_without_refresh"]["per_epoch"]
        if e["changed_recall"] is not None
    ]
    result["changing_without_refresh_min_changed_recall"] = min(without) if without else None
    # What the refreshes cost: the mean δ sent per epoch (channel uses follow it) on each map.
    for name in ("static", "changing", "changing_without_refresh"):
        result[f"{name}_median_mean_delta_sent_epochs_1_plus"] = _median(
            [e["mean_delta_sent"] for e in result[name]["per_epoch"] if e["epoch"] >= 1]
        )
    result["goal_window_share"] = 0.35
    result["goal_online_ms"] = 10.0
    result["goal_changed_recall"] = 0.95
    result["goal_met"] = (
        result["static_median_window_share_epochs_2_plus"] <= 0.35
        and result["static_median_online_ms_epochs_2_plus"] <= 10.0
        and result["changing_min_changed_recall"] is not None
        and result["changing_min_changed_recall"] >= 0.95
    )
    result["synthetic_one_tile_change"] = _synthetic_change(base, repeats, seed)
    # The machine's speed in this run (the planning suite's r = 10 case), so that figures from
    # runs on differently loaded machines can be compared as ratios.
    result["reference_planning_total_ms_r10"] = _planning_at(base, 10, CostModel(), repeats, seed)[
        "total_ms"
    ]
    return result


TRUE_CHANGE = 0.1  # |Δτ| on the clean scenes that counts as a true change of the ground


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else float("nan")


def _closed_loop(
    frames: list[np.ndarray], seed: int, frontier_rule: str = "noise", refresh: bool = True
) -> dict:
    """Run the loop over ``frames``; time an offline pass on each epoch's inputs beside it.
    ``refresh=False``: the UAVs send at the commanded δ even when their scene changed."""
    from pathsc.allocation import EpochInputs, LinkState, MCLBCAllocator
    from pathsc.config import SystemConfig
    from pathsc.pipeline import DirectPipeline

    config = SystemConfig(seed=seed, frontier_rule=frontier_rule)
    if not refresh:
        config = config.replace(refresh_delta=0.0)
    pipeline = DirectPipeline(frames[0].shape[:2], config)
    planner = pipeline.planner
    cell = config.cell_px
    rows, previous_truth, previous_tau = [], None, None
    for epoch, frame in enumerate(frames):
        result = pipeline.run_epoch(frame)
        plan, allocation = result.plan, result.plan.allocation
        assert allocation is not None  # Path-SC runs MC-LBC every epoch
        inputs = EpochInputs(
            plan.tau,
            plan.start,
            plan.goal,
            result.delta_sent,
            LinkState(config.codec, config.snr_db, config.channel_model),
            optimal=plan.path,
        )
        reference = MCLBCAllocator(
            pipeline.grid,
            planner.config.cost,
            planner.allocator.perturbation,
            planner.config.allocation,
            seed=seed,
        )
        offline_ms = median_ms(lambda r=reference, i=inputs: r.offline(i), 3, warmup=0)
        truth = estimate_traversability(frame, cell)
        changed = None if previous_truth is None else np.abs(truth - previous_truth) > TRUE_CHANGE
        window = allocation.window
        recall = received_change = changed_tiles = None
        if changed is not None and changed.any():
            covered = window if window is not None else np.ones_like(changed)
            recall = float((covered & changed).sum() / changed.sum())
            # What the received map shows of the change, and the δ its tiles were sent at.
            received_change = float(np.median(np.abs(plan.tau - previous_tau)[changed]))
            owners = pipeline.grid.cell_owners(*changed.shape)
            changed_tiles = {
                int(k): round(float(result.delta_sent[k]), 3) for k in np.unique(owners[changed])
            }
        rows.append(
            {
                "epoch": epoch,
                "mode": allocation.mode,
                "window_share": allocation.window_vertices / allocation.total_vertices,
                "online_ms": plan.timings_ms["allocation"] if allocation.mode == "online" else None,
                "offline_ms": offline_ms,
                "changed_cells": None if changed is None else int(changed.sum()),
                "changed_recall": recall,
                "changed_cells_received_change_median": received_change,
                "changed_tiles_delta_sent": changed_tiles,
                "mean_delta_sent": float(np.mean(result.delta_sent)),
            }
        )
        previous_truth, previous_tau = truth, plan.tau
    return {"per_epoch": rows}


def _synthetic_change(image: np.ndarray, repeats: int, seed: int) -> dict:
    """SYNTHETIC: one tile's τ halved between two otherwise identical epochs (no channel, no
    δ change): the online window of a pure scene change, timed over repeated calls."""
    from pathsc.allocation import AllocationParams, EpochInputs, LinkState, MCLBCAllocator
    from pathsc.tiling import TileGrid

    model = CostModel()
    tau = estimate_traversability(image, 10)
    start, goal = choose_endpoints(model.traversable(tau), seed=seed)
    changed = tau.copy()
    changed[40:55, 80:95] = np.clip(changed[40:55, 80:95] * 0.5, 0.01, 1.0)
    delta = np.full(16, 0.5)
    tiles = TileGrid(image.shape[0], image.shape[1])
    link = LinkState("path_sc", 12.0, "awgn")

    def run(params: AllocationParams) -> dict:
        allocator = MCLBCAllocator(tiles, model, params=params, seed=seed)
        prior = shortest_path(model.vertex_costs(tau), start, goal)
        current = shortest_path(model.vertex_costs(changed), start, goal)
        before = EpochInputs(tau, start, goal, delta, link, optimal=prior)

        def offline():
            return allocator.offline(before)

        def online():
            allocator.remember(before)  # every repeat is the same epoch t-1 -> t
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
        "label": "synthetic: one tile's τ halved, no channel noise",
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
    return result


def ugv(map_size: int = 1500, epochs: int = 8, threads: int = 2, seed: int = 0) -> dict:
    """The UGV's epoch end to end in the closed loop (Path-SC, 12 dB AWGN, static map): decode
    the 16 packets as one batch, stitch, traversability, graph, Dijkstra, MC-LBC, on
    ``threads`` threads; and the UAV's encode of one tile at δ 0.5 and 1.0 on one thread."""
    import cv2
    import torch

    from pathsc.codecs import load_transceiver
    from pathsc.config import SystemConfig
    from pathsc.pipeline import DirectPipeline
    from pathsc.tiling import TileGrid

    image = generate_map(map_size, seed=seed).image
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    pipeline = DirectPipeline(image.shape[:2], SystemConfig(seed=seed))
    rows = []
    for _ in range(epochs):
        epoch = pipeline.run_epoch(image)
        parts = {
            "decode_ms": epoch.decode_ms,
            "assemble_ms": epoch.assemble_ms,
            **{f"{k}_ms": v for k, v in epoch.plan.timings_ms.items()},
        }
        rows.append({"epoch": epoch.epoch, "ugv_epoch_ms": epoch.ugv_ms, **parts})
    later = rows[1:]  # epoch 0 also runs the offline pass
    codec = pipeline.codec
    by_chunk = {
        str(chunk): median_ms(lambda c=chunk: codec.decode_batch(epoch.packets, chunk=c), 5)
        for chunk in (1, 4, 16)
    }
    result: dict = {
        "loop": "DirectPipeline, Path-SC, awgn 12 dB, static map, 16 UAVs",
        "threads": threads,
        # The path this machine took (pathsc.codecs.precision) and the τ estimator it ran
        "decoder_precision": pipeline.codec.precision,
        "decoder_precision_reason": pipeline.codec.precision_reason,
        "estimator": pipeline.config.estimator,
        "per_epoch": rows,
        "ugv_epoch_ms": _median([r["ugv_epoch_ms"] for r in rows]),
        "ugv_epoch_ms_online_epochs": _median([r["ugv_epoch_ms"] for r in later]),
        "decode_ms_by_chunk": by_chunk,  # the last epoch's 16 packets, tiles per forward
        "parts_median_ms": {
            key: _median([r[key] for r in rows if key in r])
            for key in rows[-1]
            if key.endswith("_ms") and key != "ugv_epoch_ms"
        },
    }
    result["decoder_floor"] = _decoder_floor(codec, epoch.packets)
    limit_to_one_core()
    tile = TileGrid(map_size, map_size).split(image)[5]
    codec = load_transceiver("path_sc")
    result["uav_encode_ms"] = {
        f"{d:g}": median_ms(lambda d=d: codec.encode(tile, d), 9) for d in (0.5, 1.0)
    }
    result["uav_threads"] = 1
    # The machine's speed in this run, as in the allocation suite: this machine's speed
    # varies by 1.5x within an hour, so compare runs through this ratio.
    reference = _planning_at(image, 10, CostModel(), 15, seed)["total_ms"]
    result["reference_planning_total_ms_r10"] = reference
    result["ugv_epoch_over_reference"] = result["ugv_epoch_ms"] / reference
    # The goals (#48): 60 ms on a 2-core AVX-512 BF16 machine, 150 ms on an AVX2-only one
    goal = 60.0 if native_bf16() else 150.0
    result["goal_ugv_epoch_ms"] = goal
    result["goal_met"] = result["ugv_epoch_ms"] <= goal
    return result


def _decoder_floor(codec, packets) -> dict:
    """What the decoder's arithmetic alone costs on this machine, in the same run: its forward
    FLOPs over one epoch's packets (torch's flop counter) and the float32 matrix product
    rate at the shape of its MLP (the decode chunk's tokens x width x 4·width), on the
    threads the bench runs with. Their ratio is what the forward would take if all its
    products ran at that rate (its smaller attention products run slower)."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from pathsc.codecs.semantic import DECODE_CHUNK

    config = codec.config
    tokens = torch.zeros(len(packets), config.tokens, config.symbol_dim)
    keep = torch.ones(len(packets), config.tokens)
    with torch.inference_mode(), FlopCounterMode(display=False) as counter:
        codec.decoder.patches(tokens, keep)
    gflop = counter.get_total_flops() / 1e9
    rows = DECODE_CHUNK * config.tokens
    a = torch.randn(rows, config.decoder_dim)
    b = torch.randn(config.decoder_dim, int(config.decoder_dim * config.mlp_ratio))
    product_ms = median_ms(lambda: a @ b, 51)
    gflops = 2 * a.shape[0] * a.shape[1] * b.shape[1] / product_ms / 1e6
    return {
        "forward_gflop_per_epoch": gflop,
        "matmul_gflops": gflops,
        "forward_floor_ms": gflop / gflops * 1e3,
    }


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
