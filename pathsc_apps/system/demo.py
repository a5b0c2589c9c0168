"""The README's first command: the closed δ_k loop over ROS for a few epochs (``scripts/demo``).

All 19 nodes run on one executor in this process (the quickest start on two cores), on the
default map (synthetic rural, seed 0) at 12 dB AWGN with Path-SC. Per epoch it prints δ_k per
UAV, the data volume against what DeiT-SC would send, the planned path's weight error and
non-traversable traversals on the paper's metric (against the UGV's estimator on the original
map) and on the truth (τ* from the map's land-cover labels, against the best route there),
and the UGV's timings; it records an MCAP bag and draws a picture.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pathsc.maps import generate_map, panchromatic
from pathsc.metrics import compare_paths
from pathsc.planning import shortest_path
from pathsc.traversability import estimate_traversability, label_traversability
from pathsc_apps.cli import add_system_arguments, in_range, make_parser, system_config
from pathsc_ros.environment import APP_DOMAINS, apply_ros_environment, claim_domain_id

# The demo's own Foxglove channel: each epoch's weight errors (JSON)
ROUTE_QUALITY = "/demo/route_quality"


def deit_bits(grid_n: int) -> int:
    """What DeiT-SC sends for a map: every token of every tile at 8 bits per real."""
    from pathsc.codecs.semantic import architecture  # torch: not needed for --help

    config = architecture("deit_sc")
    return grid_n * grid_n * config.tokens * config.symbol_dim * 8


def draw(
    path: Path,
    original: np.ndarray,
    received: np.ndarray | None,
    tau: np.ndarray,
    reference: np.ndarray,
    planned: np.ndarray,
    delta: np.ndarray,
    cell: int,
    title: str,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 3, figsize=(15, 10))
    panels = [
        (original, "original map"),
        (received if received is not None else np.zeros_like(original), "received map"),
        (tau, "traversability τ (received)"),
    ]
    for axis, (image, name) in zip(axes[0], panels, strict=True):
        axis.imshow(
            image,
            cmap="viridis" if image.ndim == 2 else None,
            vmin=0 if image.ndim == 2 else None,
            vmax=1 if image.ndim == 2 else None,
        )
        axis.set_title(name)
        axis.axis("off")
    for axis, background in zip(axes[1][:2], (original, received), strict=True):
        if background is None:
            continue
        axis.imshow(background)
        for vertices, style, width, label in (
            (reference, "w-", 2.5, "reference p* (original map)"),
            (planned, "r--", 2.0, "planned p̂* (received map)"),
        ):
            centres = (vertices + 0.5) * cell  # cell centres in pixels
            axis.plot(centres[:, 1], centres[:, 0], style, lw=width, label=label)
        axis.legend(loc="lower left", fontsize=8)
        axis.axis("off")
    axes[1][0].set_title("paths on the original map")
    axes[1][1].set_title("paths on the received map")
    n = int(np.sqrt(len(delta)))
    heat = axes[1][2].imshow(delta.reshape(n, n), cmap="magma", vmin=0, vmax=1)
    for k, value in enumerate(delta):
        axes[1][2].text(
            k % n,
            k // n,
            f"{value:.2f}",
            ha="center",
            va="center",
            color="w" if value < 0.6 else "k",
        )
    axes[1][2].set_xticks(range(n), [f"col {c}" for c in range(n)])
    axes[1][2].set_yticks(range(n), [f"row {r}" for r in range(n)])
    axes[1][2].set_title("δ_k per UAV (next epoch)")
    figure.colorbar(heat, ax=axes[1][2], fraction=0.046)
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=80)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    parser = make_parser("scripts/demo", __doc__, summary_only=True)
    add_system_arguments(parser)
    parser.add_argument(
        "--epochs",
        type=in_range(int, 1, 1000),
        metavar="N",
        default=4,
        help="closed-loop epochs to run (1-1000)",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("out/demo"), help="folder for the picture and the bag"
    )
    parser.add_argument(
        "--foxglove",
        type=in_range(int, 0, 65535),
        nargs="?",
        const=8765,
        metavar="PORT",
        help="also serve the system live to Foxglove on 127.0.0.1:PORT (8765 if no port is "
        "given), with each epoch's weight errors on /demo/route_quality",
    )
    args = parser.parse_args(argv)
    config = system_config(parser, args)
    args.out.mkdir(parents=True, exist_ok=True)
    apply_ros_environment(domain_id=claim_domain_id(*APP_DOMAINS))

    from nav_msgs.msg import Path as PathMsg
    from pathsc_msgs.msg import PlanStats
    from sensor_msgs.msg import Image

    from pathsc_apps.system.composition import InProcessSystem
    from pathsc_ros.bags import SYSTEM_TOPICS, Recorder
    from pathsc_ros.conversions import cell_of, from_msg_array, image_from_msg
    from pathsc_ros.names import (
        DIAGNOSTICS,
        UGV_MAP_IMAGE,
        UGV_PATH,
        UGV_PLAN_STATS,
        UGV_RX_PACKET,
        UGV_TRAVERSABILITY,
    )

    aerial = generate_map(config.map_size, seed=config.map_seed, preset=config.map_preset)
    # What the UAVs photograph: the map as their camera sees it.
    photographed = panchromatic(aerial.image) if config.sensor == "grey" else aerial.image
    model, cell = config.planner_config().cost, config.cell_px
    tau_original = estimate_traversability(photographed, cell, sensor=config.sensor)
    costs_original = model.vertex_costs(tau_original)
    blocked = ~model.traversable(tau_original)
    # The ground truth of the synthetic map: its land-cover labels
    tau_truth = label_traversability(aerial.labels, cell)
    costs_truth, obstacles = model.vertex_costs(tau_truth), ~model.traversable(tau_truth)
    resolution = cell * config.metres_per_pixel  # metres per planner cell

    def cells(msg: PathMsg) -> np.ndarray:
        rows = tau_original.shape[0]
        return np.array(
            [cell_of(p.pose.position.x, p.pose.position.y, rows, resolution) for p in msg.poses]
        )

    started = time.monotonic()
    print("starting 19 nodes ...", flush=True)
    system = InProcessSystem(config, "demo_observer")
    bridge = None
    if args.foxglove is not None:
        from pathsc_apps.system.foxglove_bridge import FoxgloveBridge

        bridge = FoxgloveBridge(config.namespace, port=args.foxglove, context=system.context)
        system.executor.add_node(bridge)
        print(
            f"Foxglove: open ws://127.0.0.1:{bridge.port} with docs/foxglove_layout.json",
            flush=True,
        )
    stats = system.collect(PlanStats, UGV_PLAN_STATS)
    paths = system.collect(PathMsg, UGV_PATH, transform=cells)
    maps = system.collect(Image, UGV_MAP_IMAGE, transform=image_from_msg)
    bag_path = args.out / "demo_bag"
    if bag_path.exists():
        import shutil

        shutil.rmtree(bag_path)
    recorder = Recorder(
        system.observer,
        bag_path,
        {
            t: SYSTEM_TOPICS[t]
            for t in (
                f"/{UGV_PLAN_STATS}",
                f"/{UGV_PATH}",
                f"/{UGV_TRAVERSABILITY}",
                f"/{UGV_MAP_IMAGE}",  # the received map: scripts/render_bag draws it under the grid
                f"/{UGV_RX_PACKET}",
                DIAGNOSTICS,
            )
        },
        namespace=config.namespace,
    )
    print(
        f"{len(system.nodes)} nodes up in {time.monotonic() - started:.1f} s; codec "
        f"{config.codec}, {config.channel_model} {config.snr_db} dB",
        flush=True,
    )
    print("weight error and non-traversable entries: the paper's metric, then the truth")
    print(
        f"{'epoch':>5} {'kb':>8} {'/DeiT':>6} {'W paper':>9} {'rel':>6} {'NT':>3} "
        f"{'W truth':>9} {'NT':>3} {'UGV ms':>7}  δ_k per UAV"
    )
    rows: list = []
    reference: list[np.ndarray] = []
    best: list[np.ndarray] = []  # the best route on the truth
    # disable=None: a bar on a terminal only, never interleaved with a piped table
    bar = tqdm(total=args.epochs, desc="closed loop", unit="epoch", leave=False, disable=None)

    def report() -> None:
        while len(rows) < min(len(stats), len(paths)):
            s, planned = stats[len(rows)], paths[len(rows)]
            if not reference:
                start, goal = tuple(planned[0]), tuple(planned[-1])
                reference.append(shortest_path(costs_original, start, goal).vertices)
                best.append(shortest_path(costs_truth, start, goal).vertices)
            comparison = compare_paths(costs_original, blocked, reference[0], planned)
            truth = compare_paths(costs_truth, obstacles, best[0], planned)
            delta = from_msg_array(s.delta, np.float32)
            rows.append((s, comparison, delta))
            if bridge is not None:
                bridge.log_json(
                    ROUTE_QUALITY,
                    {
                        "epoch": int(s.epoch),
                        "weight_error_paper": float(comparison.weight_error),
                        "weight_error_truth": float(truth.weight_error),
                        "crossings_truth": int(truth.non_traversable_traversals),
                    },
                )
            bar.update(1)
            bar.clear()
            print(
                f"{s.epoch:>5} {s.data_volume_bits / 1e3:>8.1f} "
                f"{s.data_volume_bits / deit_bits(config.grid_n):>6.2f} "
                f"{comparison.weight_error:>9.1f} {comparison.relative_weight_error:>6.3f} "
                f"{comparison.non_traversable_traversals:>3} {truth.weight_error:>9.1f} "
                f"{truth.non_traversable_traversals:>3} {s.ugv_ms:>7.1f}  "
                + " ".join(f"{d:.2f}" for d in delta),
                flush=True,
            )

    try:
        system.spin_until(
            lambda: len(rows) >= args.epochs, timeout_s=170.0, period_s=0.05, on_spin=report
        )
        # The recorder's subscription may not have run for the last PlanStats yet.
        system.spin_until(lambda: recorder.counts[f"/{UGV_PLAN_STATS}"] >= len(stats), 5.0)
    finally:
        bar.close()
        recorder.close()
        if bridge is not None:
            system.executor.remove_node(bridge)
            bridge.destroy_node()
        system.close()
    if not rows:
        print("demo: no epoch was planned in time", file=sys.stderr)
        return 1
    last, comparison, delta = rows[-1]
    tau_received = (
        estimate_traversability(maps[-1], cell, sensor=config.sensor) if maps else tau_original
    )
    figure = args.out / "demo.png"
    draw(
        figure,
        photographed,
        maps[-1] if maps else None,
        tau_received,
        reference[0],
        paths[len(rows) - 1],
        delta,
        cell,
        f"Path-SC ROS demo: epoch {last.epoch}, {config.codec}, {config.channel_model} "
        f"{config.snr_db} dB, {last.data_volume_bits / 1e3:.0f} kb "
        f"({last.data_volume_bits / deit_bits(config.grid_n):.2f} of DeiT-SC), "
        f"weight error {comparison.weight_error:.1f} (paper's metric)",
    )
    print(
        f"picture: {figure}\nbag: {bag_path} ({recorder.count} messages)\n"
        f"total {time.monotonic() - started:.0f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
