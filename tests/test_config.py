"""One configuration: every node parameter and every run_system flag comes from
:class:`pathsc.config.SystemConfig` (or the launcher's own options), and bad values fail with
the setting's name and range."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from pathsc.config import ConfigError, SystemConfig, describe, settings
from pathsc.planning import CostModel
from pathsc.traversability.hints import HintReading

ROOT = Path(__file__).resolve().parents[1]
# Parameters rclpy declares on every node by itself.
ROS_OWN = {"use_sim_time", "start_type_description_service"}


def _node(kind: str, context: object):
    from channel_sim_node.node import ChannelSimNode
    from uav_encoder_node.node import UavEncoderNode
    from ugv_decoder_node.node import UgvDecoderNode
    from ugv_planner_node.node import UgvPlannerNode

    small = {"grid_n": 2, "map_size": 256}
    classes = {
        "uav": (UavEncoderNode, {**small, "codec": "jpeg", "map_source": "topic"}),
        "channel": (ChannelSimNode, {"grid_n": 2}),
        "decoder": (UgvDecoderNode, small),
        "planner": (UgvPlannerNode, small),
    }
    cls, overrides = classes[kind]
    namespace = "/uav_0" if kind == "uav" else "/"  # UAV k lives in <system>/uav_<k>
    return cls(overrides=overrides, namespace=namespace, context=context)


@pytest.mark.ros
@pytest.mark.parametrize("kind", ["uav", "channel", "decoder", "planner"])
def test_every_node_parameter_comes_from_the_configuration(ros_context, kind):
    node = _node(kind, ros_context)
    try:
        declared = set(node._parameters) - ROS_OWN
        assert declared == {s.name for s in settings(kind)}
        for item in settings(kind):
            descriptor = node.describe_parameter(item.name)
            assert descriptor.description == item.help
            # run-time settings are writable only with runtime_changes (off by default)
            assert descriptor.read_only is True
            if item.low is not None and item.type is float:
                (span,) = descriptor.floating_point_range
                assert (span.from_value, span.to_value) == (item.low, item.high)
            if item.low is not None and item.type is int:
                (span,) = descriptor.integer_range
                assert (span.from_value, span.to_value) == (item.low, item.high)
            if item.choices is not None:
                assert all(c in descriptor.additional_constraints for c in item.choices)
    finally:
        node.destroy_node()


@pytest.mark.ros
def test_a_node_rejects_an_out_of_range_override_by_name(ros_context):
    from channel_sim_node.node import ChannelSimNode

    with pytest.raises(ConfigError, match=r"parameter snr_db=99.0: must be in \[-30, 60\]"):
        ChannelSimNode(overrides={"snr_db": 99.0}, context=ros_context)


@pytest.mark.ros
def test_the_link_cannot_be_changed_at_run_time_unless_allowed(ros_context):
    """Anyone on the domain could otherwise set erasure_probability to 1 and starve the UGV."""
    from rclpy.parameter import Parameter

    from channel_sim_node.node import ChannelSimNode

    node = ChannelSimNode(overrides={"grid_n": 2}, context=ros_context)
    try:
        (refused,) = node.set_parameters([Parameter("erasure_probability", value=1.0)])
        assert not refused.successful and "read-only" in refused.reason
        assert node.uplink.config.erasure_probability == 0.0
    finally:
        node.destroy_node()


@pytest.mark.ros
def test_a_run_time_change_is_checked_and_a_read_only_one_refused(ros_context):
    from rclpy.parameter import Parameter

    from channel_sim_node.node import ChannelSimNode

    node = ChannelSimNode(overrides={"grid_n": 2, "runtime_changes": True}, context=ros_context)
    try:
        (bad,) = node.set_parameters([Parameter("snr_db", value=99.0)])
        assert not bad.successful and "snr_db" in bad.reason
        (good,) = node.set_parameters([Parameter("snr_db", value=3.0)])
        assert good.successful and node.config.snr_db == 3.0 and node.uplink.config.snr_db == 3.0
        (frozen,) = node.set_parameters([Parameter("bandwidth_hz", value=1e6)])
        assert not frozen.successful and node.config.bandwidth_hz == 10e6
    finally:
        node.destroy_node()


def test_every_run_system_flag_comes_from_a_configuration():
    from pathsc_apps.system.launcher import LaunchOptions, build_parser

    parser = build_parser()
    dests = {a.dest for a in parser._actions if a.option_strings and a.dest != "help"}
    described = [*settings(), *describe(LaunchOptions)]
    assert dests == {s.name for s in described if s.flag is not None}
    by_dest = {a.dest: a for a in parser._actions}
    for item in described:
        if item.flag is not None:
            assert by_dest[item.name].option_strings == [item.flag]
            assert by_dest[item.name].help == item.help


def test_algorithm_defaults_are_referred_to_not_repeated():
    config = SystemConfig()
    assert (config.kappa, config.tau_min) == (CostModel().kappa, CostModel().tau_min)
    changed = SystemConfig(kappa=2.5, n_paths=64, budget=0.4, start=(3, 4), snr_db=6.0)
    planner = changed.planner_config()
    assert planner.cost.kappa == 2.5 and planner.allocation.n_paths == 64
    assert planner.allocation.budget == 0.4 and planner.start == (3, 4) and planner.goal is None
    assert changed.channel_config().snr_db == 6.0
    assert SystemConfig().planner_config().allocation.budget is None
    assert SystemConfig().hint_reading() is None
    topic_fed = SystemConfig(obstacle_hints=True, map_source="topic", hint_margin_px=0)
    assert topic_fed.hint_reading() == HintReading("rgb", CostModel().tau_min, 10, 0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"snr_db": 61.0}, r"snr_db=61.0: must be in \[-30, 60\]"),
        ({"codec": "h264"}, "codec='h264': must be one of path_sc, deit_sc, mae_sc, jpeg"),
        ({"grid_n": 2, "uav_id": 4}, "uav_id 4 outside a 2x2 grid"),
        ({"start": (1, 2, 3)}, "start: expected ROW,COL"),
        ({"delta_min": 0.8, "delta_max": 0.5}, "delta_min 0.8 above delta_max 0.5"),
        ({"hint_margin_px": -1}, r"hint_margin_px=-1: must be in \[0"),
        (
            {"obstacle_hints": True, "map_source": "topic"},
            "sees its tile alone: obstacle hints with a 40 px footprint margin need a held map",
        ),
    ],
)
def test_bad_values_fail_with_the_setting_and_its_range(changes, message):
    with pytest.raises(ConfigError, match=message):
        SystemConfig(**changes)


def test_node_parameters_cover_exactly_the_kind():
    params = SystemConfig(grid_n=2).node_parameters("uav", uav_id=3)
    assert params["uav_id"] == 3 and params["grid_n"] == 2 and "snr_db" not in params
    with pytest.raises(ConfigError, match="unknown node kind 'ugv'"):
        list(settings("ugv"))


def test_a_bad_flag_is_one_line_and_exit_code_2_before_anything_starts():
    result = subprocess.run(
        [str(ROOT / "scripts" / "run_system"), "--snr-db", "99"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1] == (
        "scripts/run_system: error: argument --snr-db: '99' must be in [-30, 60] (see --help)"
    )
    assert "Traceback" not in result.stderr and "[run_system]" not in result.stderr
