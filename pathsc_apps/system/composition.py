"""The node set of one Path-SC system: 16 UAVs, the channel, the UGV decoder and planner.

Used by ``scripts/run_system`` (one process per node, or all on one executor) and by the
integration tests, so that every way of starting the system builds the same nodes with the
same parameters.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import rclpy
import torch
from rclpy.qos import QoSProfile

from channel_sim_node.node import ChannelSimNode
from pathsc.config import SystemConfig
from pathsc_apps.system.roles import NodeSpec, system_nodes
from pathsc_ros.executors import make_executor
from pathsc_ros.names import system_namespace
from pathsc_ros.node_support import PathScNode
from pathsc_ros.qos import LATEST
from uav_encoder_node.node import UavEncoderNode
from ugv_decoder_node.node import UgvDecoderNode
from ugv_planner_node.node import UgvPlannerNode

NODE_CLASSES: dict[str, type[PathScNode]] = {
    "ugv_planner_node": UgvPlannerNode,
    "ugv_decoder_node": UgvDecoderNode,
    "channel_sim_node": ChannelSimNode,
    "uav_encoder_node": UavEncoderNode,
}


def node_factories(
    config: SystemConfig,
    context: rclpy.Context | None = None,
    specs: list[NodeSpec] | None = None,
) -> list[Callable[[], PathScNode]]:
    """Constructors of the nodes (default: every node of the system), for one executor in one
    process."""
    extra = {} if context is None else {"context": context}

    def factory(spec: NodeSpec) -> Callable[[], PathScNode]:
        kind = NODE_CLASSES[spec.module]
        return lambda: kind(overrides=spec.parameters, namespace=spec.namespace, **extra)

    return [factory(spec) for spec in (system_nodes(config) if specs is None else specs)]


class InProcessSystem:
    """Every node of a system on one executor in this process, plus an observer node.

    The runner behind ``--single-process``, the demo, the ROS check and the system benchmark::

        with InProcessSystem(params) as system:
            stats = system.collect(PlanStats, UGV_PLAN_STATS)
            system.spin_until(lambda: len(stats) >= 3, timeout_s=120)
    """

    def __init__(
        self, config: SystemConfig, observer_name: str = "observer", executor: str = "events"
    ) -> None:
        torch.set_num_threads(1)
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = make_executor(self.context, executor)
        self.nodes: list[PathScNode] = []
        self.observer = rclpy.create_node(  # in the system namespace: relative names are its own
            observer_name, namespace=system_namespace(config.namespace), context=self.context
        )
        self.executor.add_node(self.observer)
        for factory in node_factories(config, self.context):
            self.nodes.append(factory())
            self.executor.add_node(self.nodes[-1])

    def collect(
        self,
        msg_type: type,
        topic: str,
        qos: QoSProfile | None = None,
        transform: Callable[[Any], Any] | None = None,
    ) -> list[Any]:
        received: list[Any] = []
        handler = (
            received.append if transform is None else (lambda msg: received.append(transform(msg)))
        )
        self.observer.create_subscription(msg_type, topic, handler, qos or LATEST)
        return received

    def spin_until(
        self,
        condition: Callable[[], bool],
        timeout_s: float,
        period_s: float = 0.02,
        on_spin: Callable[[], None] | None = None,
    ) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=period_s)
            if on_spin is not None:
                on_spin()
        return condition()

    def close(self) -> None:
        for node in [*self.nodes, self.observer]:
            node.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()

    def __enter__(self) -> InProcessSystem:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()
