"""What a ROS user types: one domain for every tool, and one line for every bad value, a
bad ROS_DOMAIN_ID or an out-of-range ``-p``, before any DDS participant starts."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from pathsc_ros.environment import DEFAULT_DOMAIN_ID, DomainError, domain_from

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[1]


def _env(**changes: str | None) -> dict[str, str]:
    env = dict(os.environ)
    for key, value in changes.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env


def _run(command: list[str], **env: str | None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        command, env=_env(**env), capture_output=True, text=True, timeout=120, cwd=ROOT
    )


def test_the_domain_is_ros_domain_id_or_ross_own_default():
    assert domain_from({}) == (DEFAULT_DOMAIN_ID, "the default; set ROS_DOMAIN_ID for another")
    # The default is rclpy's own, so a user's plain rclpy script meets the system
    plain = _run(
        [
            sys.executable,
            "-c",
            "import rclpy; rclpy.init(); print(rclpy.get_default_context().get_domain_id())",
        ],
        ROS_DOMAIN_ID=None,
    )
    assert plain.stdout.split() == [str(DEFAULT_DOMAIN_ID)], plain.stderr
    assert domain_from({"ROS_DOMAIN_ID": " "})[0] == DEFAULT_DOMAIN_ID
    assert domain_from({"ROS_DOMAIN_ID": "42"}) == (42, "ROS_DOMAIN_ID")
    assert domain_from({"ROS_DOMAIN_ID": "232"})[0] == 232
    with pytest.raises(DomainError, match=r"^ROS_DOMAIN_ID='abc' is not a domain id: expected"):
        domain_from({"ROS_DOMAIN_ID": "abc"})
    for bad in ("233", "-1"):
        with pytest.raises(DomainError, match=rf"^ROS_DOMAIN_ID={bad}: ROS domain id must be in"):
            domain_from({"ROS_DOMAIN_ID": bad})


MESSAGE_ABC = "ROS_DOMAIN_ID='abc' is not a domain id: expected an integer in [0, 232]"
MESSAGE_233 = (
    "ROS_DOMAIN_ID=233: ROS domain id must be in [0, 232] (Fast DDS runs out of ports above "
    "232), got 233"
)


@pytest.mark.parametrize(("value", "message"), [("abc", MESSAGE_ABC), ("233", MESSAGE_233)])
def test_a_bad_ros_domain_id_is_one_line_and_rc_2_from_every_tool(tmp_path, value, message):
    tools = {
        "run_system": ([str(ROOT / "scripts" / "run_system"), "--epochs", "1"], None),
        "record_bag": ([str(ROOT / "scripts" / "record_bag"), str(tmp_path / "bag")], None),
        "replay_bag": ([str(ROOT / "scripts" / "replay_bag"), str(tmp_path / "none")], None),
        "ugv_planner_node": ([sys.executable, "-m", "ugv_planner_node"], None),
    }
    for tool, (command, _) in tools.items():
        done = _run(command, ROS_DOMAIN_ID=value)
        assert done.returncode == 2, (tool, done.stderr)
        lines = done.stderr.splitlines()
        if tool == "run_system":
            assert lines == [f"scripts/run_system: error: {message} (see --help)"]
        elif tool == "ugv_planner_node":
            assert lines == [f"[ugv_planner_node] {message}"]
        else:
            assert lines == [f"{tool}: {message}"]
    assert not (tmp_path / "bag").exists()


def test_a_tool_says_which_domain_it_is_on(tmp_path):
    record = [str(ROOT / "scripts" / "record_bag"), str(tmp_path / "a")]
    default = _run([*record, "--topics", "/ugv/path", "--seconds", "0.2"], ROS_DOMAIN_ID=None)
    assert default.returncode == 0, default.stderr
    assert "record_bag: ROS domain 0 (the default; set ROS_DOMAIN_ID for another)" in (
        default.stderr.splitlines()
    )
    domain = os.environ["ROS_DOMAIN_ID"]  # this test process's own (conftest)
    record = [str(ROOT / "scripts" / "record_bag"), str(tmp_path / "b")]
    chosen = _run([*record, "--topics", "/ugv/path", "--seconds", "0.2"])
    assert f"record_bag: ROS domain {domain} (ROS_DOMAIN_ID)" in chosen.stderr.splitlines()


@pytest.mark.parametrize(
    ("value", "reason"),
    [
        ("1.7", "parameter delta=1.7 (from -p): must be in [0, 1]"),
        ("abc", "parameter delta='abc' (from -p): must be of type double"),
    ],
)
def test_a_node_started_by_hand_refuses_a_bad_p_value_in_one_line(value, reason):
    done = _run([sys.executable, "-m", "uav_encoder_node", "--ros-args", "-p", f"delta:={value}"])
    assert done.returncode == 2
    assert done.stderr.splitlines() == [f"[uav_encoder_node] {reason}"]


def test_record_bag_records_any_topic_whose_type_is_installed(tmp_path, ros_context, executor):
    import threading

    import rclpy
    from rosbags.highlevel import AnyReader

    talker = rclpy.create_node("rosout_talker", context=ros_context)
    executor.add_node(talker)
    talker.create_timer(0.1, lambda: talker.get_logger().info("a line for /rosout"))
    out = tmp_path / "bag"
    command = [str(ROOT / "scripts" / "record_bag"), str(out), "--topics", "/rosout"]
    done: dict[str, subprocess.CompletedProcess[str]] = {}
    recorder = threading.Thread(target=lambda: done.update(r=_run([*command, "--seconds", "4"])))
    recorder.start()
    while recorder.is_alive():
        executor.spin_once(timeout_sec=0.05)
    assert done["r"].returncode == 0, done["r"].stderr
    with AnyReader([out]) as reader:
        (connection,) = reader.connections
        assert (connection.topic, connection.msgtype) == ("/rosout", "rcl_interfaces/msg/Log")
        texts = [reader.deserialize(raw, c.msgtype).msg for c, _, raw in reader.messages()]
    assert "a line for /rosout" in texts


def test_record_bag_warns_before_recording_full_size_images(tmp_path):
    command = [str(ROOT / "scripts" / "record_bag"), str(tmp_path / "bag"), "--topics"]
    done = _run([*command, "/ugv/map/image", "/ugv/path", "--seconds", "0.2"])
    assert done.returncode == 0, done.stderr
    warned = [line for line in done.stderr.splitlines() if "full-size images" in line]
    assert warned == [
        "record_bag: /ugv/map/image carries full-size images (a 1500 px map is 6.75 MB); the bag's "
        "rate is said after the first 10 s"
    ]
