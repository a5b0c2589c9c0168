"""Which nodes make a system, and which of them one host runs (light: no torch, no rclpy, so
the launcher's ``--help`` and argument checks stay fast)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pathsc.config import SystemConfig
from pathsc_ros.names import system_namespace, uav_namespace


@dataclass(frozen=True)
class NodeSpec:
    """One node of a system: its label, Python module, namespace and parameter values."""

    label: str
    module: str
    namespace: str
    parameters: dict[str, Any]


ROLES = ("all", "uav", "ugv")  # what one host runs: everything, the encoders, or the UGV side
UGV_MODULES = ("ugv_planner_node", "ugv_decoder_node", "channel_sim_node")


def parse_uav_ids(text: str, uavs: int) -> frozenset[int]:
    """``"0-7"``, ``"0,2,5"`` or ``"0-3,8"`` as a set of UAV ids below ``uavs``; ``""`` is all.
    Raises ``ValueError`` with the offending part."""
    if not text.strip():
        return frozenset(range(uavs))
    ids: set[int] = set()
    for part in text.split(","):
        first, _, last = part.strip().partition("-")
        try:
            low, high = int(first), int(last or first)
        except ValueError as error:
            raise ValueError(f"{part!r} is not a UAV id or a range like 0-7") from error
        if not 0 <= low <= high < uavs:
            raise ValueError(f"{part!r} is outside the fleet's UAVs 0-{uavs - 1}")
        ids.update(range(low, high + 1))
    return frozenset(ids)


def nodes_for_role(
    config: SystemConfig, role: str = "all", uav_ids: frozenset[int] | None = None
) -> list[NodeSpec]:
    """The nodes one host runs: the UGV side (channel, decoder, planner), some or all of the
    UAVs, or everything."""
    if role not in ROLES:
        raise ValueError(f"role must be one of {', '.join(ROLES)}, not {role!r}")
    wanted = set(range(config.uavs)) if uav_ids is None else uav_ids
    return [
        spec
        for spec in system_nodes(config)
        if (spec.module in UGV_MODULES and role in ("all", "ugv"))
        or (
            spec.module == "uav_encoder_node"
            and role in ("all", "uav")
            and spec.parameters["uav_id"] in wanted
        )
    ]


def system_nodes(config: SystemConfig) -> list[NodeSpec]:
    """Every node of the system, UGV side first, each with its namespace (under
    ``config.namespace``, see :mod:`pathsc_ros.names`) and its parameters from ``config``."""
    root = system_namespace(config.namespace)
    nodes = [
        NodeSpec("ugv_planner", "ugv_planner_node", root, config.node_parameters("planner")),
        NodeSpec("ugv_decoder", "ugv_decoder_node", root, config.node_parameters("decoder")),
        NodeSpec("channel_sim", "channel_sim_node", root, config.node_parameters("channel")),
    ]
    nodes += [
        NodeSpec(
            f"uav_{k}",
            "uav_encoder_node",
            uav_namespace(config.namespace, k),
            config.node_parameters("uav", uav_id=k),
        )
        for k in range(config.uavs)
    ]
    return nodes
