"""The TF tree of a Path-SC system (REP 105: ``map`` at the root), as tf2 and Foxglove read it.

- ``map``: the world-fixed frame the grid and path are published in (REP 103: x east, y
  north, z up; origin at the map's south-west corner, one metre per metre of ground).
- ``uav_<k>``: UAV k, hovering above its tile's centre at :data:`UAV_ALTITUDE_M`, axes as
  ``map``'s (heading north).
- ``uav_<k>/camera``: its nadir camera's mount, at the UAV's origin, axes as the UAV's.
- ``uav_<k>/camera_optical_frame``: the camera's optical frame (REP 103's optical
  convention: z out of the lens, x right, y down in the image), the frame of its images:
  looking straight down, z points down, x east (the image's columns) and y south (its rows).
- ``ugv/base_link``: the UGV, on the ground at its start cell (``/tf``, moved by whoever moves
  it: the planner publishes it where the route starts).

The UAVs' transforms are static (``/tf_static``, latched as tf2 latches it); each UAV node
publishes its own three, as a tf2 static broadcaster does, and a late subscriber receives
every UAV's.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from tf2_msgs.msg import TFMessage

from pathsc.tiling import TileGrid

MAP_FRAME = "map"
UGV_BASE_FRAME = "ugv/base_link"
# A nominal survey altitude: the 120 m ceiling that EU and US rules set for small UAVs. The
# images do not depend on it (the maps are given at metres_per_pixel); it places the UAVs in
# a 3D view.
UAV_ALTITUDE_M = 120.0
# The nadir camera's optical frame in the UAV's: half a turn about x (z down, y south)
NADIR_OPTICAL_ROTATION = (1.0, 0.0, 0.0, 0.0)  # quaternion x, y, z, w
IDENTITY_ROTATION = (0.0, 0.0, 0.0, 1.0)


def uav_frame(uav_id: int) -> str:
    return f"uav_{uav_id}"


def camera_frame(uav_id: int) -> str:
    return f"uav_{uav_id}/camera"


def optical_frame(uav_id: int) -> str:
    """The frame of UAV k's images and packets. A frame names a place, never an epoch: epochs
    live in the packets' own fields."""
    return f"uav_{uav_id}/camera_optical_frame"


@dataclass(frozen=True)
class Transform:
    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]  # quaternion x, y, z, w


def map_point(row_px: float, col_px: float, map_rows_px: int, metres_per_pixel: float):
    """A pixel position (row, column from the top-left) in ``map`` (x east, y north)."""
    return col_px * metres_per_pixel, (map_rows_px - row_px) * metres_per_pixel


def uav_transforms(grid: TileGrid, uav_id: int, metres_per_pixel: float) -> list[Transform]:
    """UAV k's static transforms: map -> uav_k -> camera -> optical frame."""
    rows, cols = grid.bounds(uav_id)
    x, y = map_point(
        (rows.start + rows.stop) / 2, (cols.start + cols.stop) / 2, grid.height, metres_per_pixel
    )
    return [
        Transform(MAP_FRAME, uav_frame(uav_id), (x, y, UAV_ALTITUDE_M), IDENTITY_ROTATION),
        Transform(uav_frame(uav_id), camera_frame(uav_id), (0.0, 0.0, 0.0), IDENTITY_ROTATION),
        Transform(
            camera_frame(uav_id), optical_frame(uav_id), (0.0, 0.0, 0.0), NADIR_OPTICAL_ROTATION
        ),
    ]


def ugv_transform(x: float, y: float) -> Transform:
    """The UGV on the ground at ``(x, y)`` in ``map``, heading east."""
    return Transform(MAP_FRAME, UGV_BASE_FRAME, (x, y, 0.0), IDENTITY_ROTATION)


def tf_message(transforms: Iterable[Transform], stamp: Time) -> TFMessage:
    message = TFMessage()
    for transform in transforms:
        stamped = TransformStamped()
        stamped.header.stamp, stamped.header.frame_id = stamp, transform.parent
        stamped.child_frame_id = transform.child
        t, r = stamped.transform.translation, stamped.transform.rotation
        t.x, t.y, t.z = transform.translation
        r.x, r.y, r.z, r.w = transform.rotation
        message.transforms.append(stamped)
    return message


def system_of(node_namespace: str) -> str:
    """The system namespace of a UAV node's ``<system>/uav_<k>``: where the tree's topics
    are (``/`` or ``/fleet_a``)."""
    parent = node_namespace.rstrip("/").rsplit("/", 1)[0]
    return parent or "/"
