"""scripts/demo: it runs, and writes its picture and a bag whose layers line up."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from ros_util import HAVE_PATH_SC
from scipy import ndimage

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[1]


def test_the_demo_runs_and_writes_its_picture_and_bag(tmp_path):
    if not HAVE_PATH_SC:
        pytest.skip("no shipped Path-SC checkpoint")
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    result = subprocess.run(
        # A long decoder timeout: on a loaded machine (the other test worker running a
        # system of its own) a 2 s one published maps with 2 of 16 tiles; every tile of the
        # demo's analog link arrives, so the layers can be compared on the whole map.
        [
            str(ROOT / "scripts" / "demo"),
            *("--epochs", "2", "--timeout-s", "30", "--out", str(tmp_path)),
        ],
        capture_output=True,
        text=True,
        timeout=200,
        env=env,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert (tmp_path / "demo.png").stat().st_size > 10_000
    assert "δ_k per UAV" in result.stdout
    # Both metrics, labelled, on every epoch's line
    assert "the paper's metric, then the truth" in result.stdout
    assert "W paper" in result.stdout and "W truth" in result.stdout
    # The bag holds every planned epoch's PlanStats (the last used to be missing), and the
    # diagnostics, with checksums that hold.
    from pathsc_msgs.msg import PlanStats
    from rclpy.serialization import deserialize_message

    from pathsc_ros.bags import BagReport, read_bag

    report = BagReport()
    messages = list(read_bag(tmp_path / "demo_bag", report=report))
    epochs = [
        deserialize_message(m.data, PlanStats).epoch
        for m in messages
        if m.topic == "/ugv/plan_stats"
    ]
    assert epochs == [0, 1] and report.checksummed and report.corrupt_messages == 0
    assert any(m.topic == "/diagnostics" for m in messages)
    _check_the_bag_layers_line_up(tmp_path / "demo_bag")
    picture = tmp_path / "layers.png"
    drawn = subprocess.run(
        [str(ROOT / "scripts" / "render_bag"), str(tmp_path / "demo_bag"), str(picture)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert drawn.returncode == 0, drawn.stderr
    assert picture.stat().st_size > 10_000


def _check_the_bag_layers_line_up(bag: Path) -> None:
    """Read with Foxglove's MCAP reader and ROS 2 decoder: the grid of an epoch is the
    traversability of that epoch's received map under REP 103 (grid row 0 = the photo's
    bottom row), not under the photo's own row order, and the path runs through free cells
    of the grid, one neighbouring cell at a time."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from pathsc.traversability import estimate_traversability

    layers: dict[str, dict[int, object]] = {"/ugv/map/image": {}, "/ugv/traversability": {}}
    paths: dict[int, object] = {}
    (file,) = bag.glob("*.mcap")
    with file.open("rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(
            topics=["/ugv/map/image", "/ugv/traversability", "/ugv/path"]
        ):
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            (paths if channel.topic == "/ugv/path" else layers[channel.topic])[stamp] = msg
    common = sorted(set(layers["/ugv/map/image"]) & set(layers["/ugv/traversability"]) & set(paths))
    assert len(common) == 2  # both epochs of the demo, each with its map, grid and path
    for stamp in common:
        image_msg, grid, path = (
            layers["/ugv/map/image"][stamp],
            layers["/ugv/traversability"][stamp],
            paths[stamp],
        )
        image = np.frombuffer(bytes(image_msg.data), np.uint8).reshape(
            image_msg.height, image_msg.width, 3
        )
        values = np.asarray(grid.data, dtype=np.int16).reshape(grid.info.height, grid.info.width)
        assert grid.header.frame_id == path.header.frame_id == image_msg.header.frame_id == "map"
        assert grid.info.resolution == pytest.approx(10 * 0.25)  # cell_px x metres_per_pixel
        tau = estimate_traversability(image, 10)  # row 0 = the photo's top (north)
        expected = np.where(tau < 0.1, 100, np.round(99 * (1 - np.clip(tau, 0, 1)) / 0.9))
        north_up = values[::-1]  # REP 103: grid row 0 is the south edge
        assert (north_up >= 0).all()  # every tile arrived: no unknown (−1) cell
        agree = np.mean(north_up == expected)
        mirrored = np.mean(values == expected)  # read in the photo's row order
        assert agree == 1.0 and mirrored < 0.5, (agree, mirrored)
        cells = [
            (
                int((p.pose.position.y - grid.info.origin.position.y) // grid.info.resolution),
                int((p.pose.position.x - grid.info.origin.position.x) // grid.info.resolution),
            )
            for p in path.poses
        ]  # (row from the south, column)
        assert len(cells) > 10
        # The path keeps to free cells wherever free cells join its ends (8-connected); where
        # the received map reads its ends apart, Dijkstra crosses the fewest blocked cells.
        components, _ = ndimage.label(values < 100, structure=np.ones((3, 3)))
        joined = components[cells[0]] != 0 and components[cells[0]] == components[cells[-1]]
        assert not joined or all(values[r, c] < 100 for r, c in cells)
        steps = np.abs(np.diff(np.array(cells), axis=0))
        assert steps.max() == 1
