"""Plan on every received map and send each UAV its δ_k for the next epoch.

Publishes ``/ugv/traversability`` (nav_msgs/OccupancyGrid as nav2 and RViz read it: 100 where
τ < τ_min, 0-99 for the rest, −1 on unknown tiles, REP 103 axes, TRANSIENT_LOCAL like nav2's
``/map``; see :func:`pathsc_ros.conversions.occupancy_values`), ``/ugv/path`` (nav_msgs/Path,
in the same ``map`` frame), ``/uav_<k>/delta`` (latched DeltaCommand) and ``/ugv/plan_stats``
(PlanStats). The commands of epoch t apply to epoch t + 1.

Map epochs pass an :class:`pathsc.epochs.EpochWindow` around the last planned epoch: a map far
from it is dropped and counted, and two maps in a row from elsewhere move the planner there (a
restarted decoder or fleet).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
from pathsc_msgs.msg import DeltaCommand, PlanStats, ReceivedMap
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage

from pathsc.allocation import LinkState
from pathsc.epochs import Admission, EpochWindow
from pathsc.planner import PlanResult, UgvPlanner
from pathsc.tiling import TileGrid
from pathsc.traversability.cells import grid_shape
from pathsc.traversability.hints import HintError, hint_map, split_hints
from pathsc_ros.conversions import (
    cell_centre,
    from_msg_array,
    image_from_msg,
    occupancy_values,
    to_msg_array,
)
from pathsc_ros.frames import MAP_FRAME, tf_message, ugv_transform
from pathsc_ros.names import (
    TF,
    UGV_PATH,
    UGV_PLAN_STATS,
    UGV_RECEIVED_MAP,
    UGV_TRAVERSABILITY,
    uav_topic,
)
from pathsc_ros.node_support import PathScNode, run
from pathsc_ros.qos import LATCHED, LATEST, MAP, TF_QOS


class UgvPlannerNode(PathScNode):
    def __init__(self, overrides: Mapping[str, Any] | None = None, **kwargs: Any) -> None:
        super().__init__("ugv_planner", **kwargs)
        self.config = self.declare_settings("planner", overrides)
        size = self.config.map_size
        self.grid = TileGrid(size, size, self.config.grid_n)
        self.planner = UgvPlanner(self.grid, self.config.planner_config())
        self.last_epoch = -1
        self.window = EpochWindow(self.config.epoch_look_ahead)
        self.traversability = self.create_publisher(OccupancyGrid, UGV_TRAVERSABILITY, MAP)
        self.path = self.create_publisher(Path, UGV_PATH, LATEST)
        self.stats = self.create_publisher(PlanStats, UGV_PLAN_STATS, LATEST)
        self.tf = self.create_publisher(TFMessage, TF, TF_QOS)
        self.commands = [
            self.create_publisher(DeltaCommand, uav_topic(k, "delta"), LATCHED)
            for k in range(self.grid.count)
        ]
        self.create_subscription(ReceivedMap, UGV_RECEIVED_MAP, self.on_map, LATEST)

    def on_map(self, msg: ReceivedMap) -> None:
        self.heard()
        try:
            image = image_from_msg(msg.image)
            if image.shape[:2] != (self.grid.height, self.grid.width) or image.ndim != 3:
                raise ValueError(
                    f"map {image.shape} is not {self.grid.height}x{self.grid.width} RGB"
                )
            received = np.array(msg.tile_received, dtype=bool)
            delta = from_msg_array(msg.delta, np.float32).astype(float)
            if received.size != self.grid.count or delta.size != self.grid.count:
                raise ValueError(f"{received.size} tile flags for {self.grid.count} tiles")
        except ValueError as error:
            self.drops.drop("bad_map", str(error))
            return
        epoch = int(msg.epoch)
        admission = self.admit_epoch(self.window, epoch, "map", self.last_epoch)
        if admission is None:
            return
        if admission is Admission.RESYNC:
            self.last_epoch = epoch - 1
        if epoch <= self.last_epoch:
            self.drops.drop("stale_map", f"epoch {epoch} after {self.last_epoch}")
            return
        delta = np.where(received, delta, np.nan)
        hints = self.hints(msg, image.shape)
        adaptive = msg.codec == "path_sc"
        if self.planner.config.adaptive != adaptive:
            self.planner.config = replace(self.planner.config, adaptive=adaptive)
        result = self.planner.plan(
            epoch,
            image,
            received,
            delta,
            LinkState(msg.codec, float(msg.snr_db), msg.channel_model or "awgn"),
            hints,
        )
        self.last_epoch = epoch
        self.window.advance(epoch)
        self.publish(msg, result, received)

    def hints(self, msg: ReceivedMap, shape: tuple[int, ...]) -> np.ndarray | None:
        """The UAVs' obstacle hints per cell (None: no UAV sent any); a hint that does not
        decode is dropped and counted, its cells left to the reconstruction."""
        lengths = [int(n) for n in msg.obstacle_hint_lengths]
        if not lengths:
            return None
        cells = grid_shape(shape, self.planner.config.cell_px)
        try:
            if len(lengths) != self.grid.count:
                raise HintError(f"{len(lengths)} hint lengths for {self.grid.count} tiles")
            hints, dropped = hint_map(
                split_hints(bytes(msg.obstacle_hints), lengths),
                self.grid,
                cells,
                self.config.hint_kind,
            )
        except HintError as error:
            self.drops.drop("bad_obstacle_hints", str(error))
            return None
        for uav_id, reason in dropped:
            self.drops.drop("bad_obstacle_hint", f"UAV {uav_id}: {reason}")
        return hints

    def publish(self, msg: ReceivedMap, result: PlanResult, received: np.ndarray) -> None:
        # Everything planned on a map carries its capture time, as the map does.
        stamp = msg.header.stamp
        for uav_id, publisher in enumerate(self.commands):
            publisher.publish(
                DeltaCommand(
                    header=Header(stamp=msg.header.stamp),  # no frame: a command has no place
                    uav_id=uav_id,
                    epoch=result.epoch,
                    delta=float(result.delta_next[uav_id]),
                    psi=float(result.tile_importance[uav_id]),
                )
            )
        resolution = self.config.cell_px * self.config.metres_per_pixel
        rows, cols = result.tau.shape
        grid = OccupancyGrid()
        grid.header.stamp, grid.header.frame_id = stamp, MAP_FRAME
        grid.info.map_load_time = stamp
        grid.info.resolution = resolution
        grid.info.height, grid.info.width = rows, cols
        grid.info.origin.orientation.w = 1.0  # origin at the map's south-west corner
        owners = self.grid.cell_owners(rows, cols)
        occupancy = occupancy_values(result.tau, received[owners], self.config.tau_min)
        grid.data = to_msg_array(occupancy.ravel(), np.int8)
        self.traversability.publish(grid)
        path = Path()
        path.header.stamp, path.header.frame_id = stamp, MAP_FRAME
        for row, col in result.path.vertices:
            pose = PoseStamped()
            pose.header = path.header
            pose.pose.position.x, pose.pose.position.y = cell_centre(row, col, rows, resolution)
            pose.pose.orientation.w = 1.0
            path.poses.append(pose)
        self.path.publish(path)
        if path.poses:  # the UGV where its route starts (pathsc_ros.frames)
            start = path.poses[0].pose.position
            self.tf.publish(tf_message([ugv_transform(start.x, start.y)], stamp))
        t = result.timings_ms
        stats = PlanStats(
            epoch=result.epoch,
            path_weight=result.path.weight,
            path_length=len(result.path.vertices),
            traversability_ms=t["traversability"],
            graph_ms=t["graph"],
            dijkstra_ms=t["dijkstra"],
            allocation_ms=t.get("allocation", 0.0),
            ugv_ms=result.ugv_ms,
            data_volume_bits=int(msg.data_volume_bits),
            channel_uses=int(msg.channel_uses),
            tiles_received=int(received.sum()),
            tiles_missing=int((~received).sum()),
            airtime_s=float(msg.airtime_s),
            dropped_messages=self.drops.total,
        )
        stats.header.stamp = stamp  # no frame: statistics have no place
        stats.delta = to_msg_array(result.delta_next, np.float32)
        stats.psi = to_msg_array(result.tile_importance, np.float32)
        self.stats.publish(stats)


def main(args: list[str] | None = None) -> int:
    return run([UgvPlannerNode], args)


if __name__ == "__main__":
    sys.exit(main())
