"""A bag's map, traversability grid and path drawn as a REP 103 viewer (RViz, Foxglove's 3D
panel) lays them out in the ``map`` frame (``scripts/render_bag``).

The grid's ``info`` places it: origin at the map's south-west corner, x east along a row,
y north across rows, ``resolution`` metres per cell; the path's poses are map-frame points.
The received map is a north-up photo of the same area, so its top row is drawn at the
grid's northern edge (its extent is the grid's: the planner's cells tile the map).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pathsc_ros.bags import read_bag
from pathsc_ros.names import UGV_MAP_IMAGE, UGV_PATH, UGV_TRAVERSABILITY


@dataclass(frozen=True)
class MapLayers:
    """One epoch's layers, as the bag stores them, matched by their header stamp."""

    stamp_ns: int
    image: np.ndarray  # H x W x 3, row 0 north
    grid: np.ndarray  # height x width OccupancyGrid values, row 0 south
    origin: tuple[float, float]  # of the grid's south-west corner in the map frame, metres
    resolution: float  # metres per grid cell
    path: np.ndarray  # N x 2 map-frame (x, y) of the path's poses


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 10**9 + int(header.stamp.nanosec)


def newest_layers(bag: Path) -> MapLayers:
    """The newest epoch for which the bag holds the map, the grid and the path. Raises
    ``LookupError`` when no epoch has all three (record /ugv/map/image, /ugv/traversability and
    /ugv/path)."""
    from nav_msgs.msg import OccupancyGrid
    from nav_msgs.msg import Path as PathMsg
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image

    from pathsc_ros.conversions import image_from_msg

    images: dict[int, np.ndarray] = {}
    grids: dict[int, OccupancyGrid] = {}
    paths: dict[int, np.ndarray] = {}
    for message in read_bag(
        bag, topics=[f"/{UGV_MAP_IMAGE}", f"/{UGV_TRAVERSABILITY}", f"/{UGV_PATH}"]
    ):
        if message.topic == f"/{UGV_MAP_IMAGE}":
            image = deserialize_message(message.data, Image)
            images[_stamp_ns(image.header)] = image_from_msg(image)
        elif message.topic == f"/{UGV_TRAVERSABILITY}":
            grid = deserialize_message(message.data, OccupancyGrid)
            grids[_stamp_ns(grid.header)] = grid
        else:
            path = deserialize_message(message.data, PathMsg)
            points = [(p.pose.position.x, p.pose.position.y) for p in path.poses]
            paths[_stamp_ns(path.header)] = np.array(points, dtype=float).reshape(-1, 2)
    complete = sorted(set(images) & set(grids) & set(paths))
    if not complete:
        raise LookupError(
            f"{bag}: no epoch with /{UGV_MAP_IMAGE}, /{UGV_TRAVERSABILITY} and /{UGV_PATH} "
            "all recorded"
        )
    stamp = complete[-1]
    grid = grids[stamp]
    values = np.asarray(grid.data, dtype=np.int8).reshape(grid.info.height, grid.info.width)
    origin = (grid.info.origin.position.x, grid.info.origin.position.y)
    return MapLayers(stamp, images[stamp], values, origin, grid.info.resolution, paths[stamp])


def render(layers: MapLayers, out: Path) -> None:
    """Draw the photo, the grid over it (lethal cells red, unknown ones hatched out) and the
    path, in map-frame metres."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, cols = layers.grid.shape
    x0, y0 = layers.origin
    extent = (x0, x0 + cols * layers.resolution, y0, y0 + rows * layers.resolution)
    figure, axes = plt.subplots(figsize=(7, 7))
    axes.imshow(layers.image, extent=extent, origin="upper")  # row 0 is north
    cost = np.ma.masked_where(layers.grid < 0, layers.grid.astype(float))
    axes.imshow(cost, extent=extent, origin="lower", cmap="magma_r", vmin=0, vmax=100, alpha=0.35)
    lethal = np.ma.masked_where(layers.grid != 100, np.ones_like(layers.grid, dtype=float))
    axes.imshow(lethal, extent=extent, origin="lower", cmap="autumn", alpha=0.5)
    if len(layers.path):
        axes.plot(layers.path[:, 0], layers.path[:, 1], color="cyan", linewidth=2, label="path")
        axes.plot(*layers.path[0], "o", color="lime", label="start")
        axes.plot(*layers.path[-1], "*", color="yellow", markersize=12, label="goal")
        axes.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3)
    axes.set_xlabel("x east [m] (map frame)")
    axes.set_ylabel("y north [m]")
    axes.set_title(f"bag layers at stamp {layers.stamp_ns / 1e9:.3f} s (REP 103)")
    figure.tight_layout()
    figure.savefig(out, dpi=90)
    plt.close(figure)
