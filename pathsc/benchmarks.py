"""Benchmark suites behind ``scripts/bench.py``; each returns a JSON-ready dict."""

from __future__ import annotations

import platform

from pathsc.maps import generate_map
from pathsc.planning import CostModel, choose_endpoints, grid_graph, shortest_path
from pathsc.timing import limit_to_one_core, median_ms
from pathsc.traversability import estimate_traversability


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
