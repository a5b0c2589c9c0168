"""The node set of one Path-SC system: 16 UAVs, the channel, the UGV decoder and planner.

Used by ``scripts/run_system`` (one process per node, or all on one executor) and by the
integration tests, so that every way of starting the system builds the same nodes with the
same parameters.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from rclpy.node import Node


@dataclass(frozen=True)
class SystemParams:
    grid_n: int = 4
    codec: str = "path_sc"
    delta: float = 0.5
    map_source: str = "synthetic"
    map_seed: int = 0
    map_preset: str = "rural"
    map_size: int = 1500
    channel_model: str = "awgn"
    snr_db: float = 12.0
    seed: int = 0
    decoder_timeout_s: float = 2.0
    pacing: str = "event"
    rate_hz: float = 1.0
    extra: dict[str, dict] = field(default_factory=dict)  # per node kind: more parameters

    @property
    def uavs(self) -> int:
        return self.grid_n**2

    def uav_parameters(self, uav_id: int) -> dict:
        return {
            "uav_id": uav_id,
            "grid_n": self.grid_n,
            "codec": self.codec,
            "delta": self.delta,
            "map_source": self.map_source,
            "map_seed": self.map_seed,
            "map_preset": self.map_preset,
            "map_size": self.map_size,
            "pacing": self.pacing,
            "rate_hz": self.rate_hz,
            "seed": self.seed,
            **self.extra.get("uav", {}),
        }

    def channel_parameters(self) -> dict:
        return {
            "num_uavs": self.uavs,
            "channel_model": self.channel_model,
            "snr_db": self.snr_db,
            "seed": self.seed,
            **self.extra.get("channel", {}),
        }

    def decoder_parameters(self) -> dict:
        return {
            "grid_n": self.grid_n,
            "map_size": self.map_size,
            "timeout_s": self.decoder_timeout_s,
            "seed": self.seed,
            **self.extra.get("decoder", {}),
        }

    def planner_parameters(self) -> dict:
        return {
            "grid_n": self.grid_n,
            "map_size": self.map_size,
            "seed": self.seed,
            **self.extra.get("planner", {}),
        }

    def processes(self) -> list[tuple[str, str, str, dict]]:
        """(label, python module, namespace, parameters) of every node, UGV side first."""
        nodes = [
            ("ugv_planner", "ugv_planner_node", "/", self.planner_parameters()),
            ("ugv_decoder", "ugv_decoder_node", "/", self.decoder_parameters()),
            ("channel_sim", "channel_sim_node", "/", self.channel_parameters()),
        ]
        nodes += [
            (f"uav_{k}", "uav_encoder_node", f"/uav_{k}", self.uav_parameters(k))
            for k in range(self.uavs)
        ]
        return nodes


def node_factories(params: SystemParams, context: object | None = None) -> list[Callable[[], Node]]:
    """Constructors of every node of the system, for one executor in one process."""
    from channel_sim_node.node import ChannelSimNode
    from uav_encoder_node.node import UavEncoderNode
    from ugv_decoder_node.node import UgvDecoderNode
    from ugv_planner_node.node import UgvPlannerNode

    extra = {} if context is None else {"context": context}
    kinds = {
        "ugv_planner_node": UgvPlannerNode,
        "ugv_decoder_node": UgvDecoderNode,
        "channel_sim_node": ChannelSimNode,
        "uav_encoder_node": UavEncoderNode,
    }

    def factory(module: str, namespace: str, parameters: dict) -> Callable[[], Node]:
        return lambda: kinds[module](overrides=parameters, namespace=namespace, **extra)

    return [factory(module, ns, p) for _, module, ns, p in params.processes()]


class InProcessSystem:
    """Every node of a system on one executor in this process, plus an observer node.

    The runner behind ``--single-process``, the demo, the ROS check and the system benchmark::

        with InProcessSystem(params) as system:
            stats = system.collect(PlanStats, "/ugv/plan_stats")
            system.spin_until(lambda: len(stats) >= 3, timeout_s=120)
    """

    def __init__(
        self, params: SystemParams, observer_name: str = "observer", executor: str = "events"
    ) -> None:
        import rclpy
        import torch

        from pathsc_ros.node_support import make_executor

        torch.set_num_threads(1)
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = make_executor(self.context, executor)
        self.nodes: list[Node] = []
        self.observer = rclpy.create_node(observer_name, context=self.context)
        self.executor.add_node(self.observer)
        for factory in node_factories(params, self.context):
            self.nodes.append(factory())
            self.executor.add_node(self.nodes[-1])

    def collect(
        self,
        msg_type: type,
        topic: str,
        qos: object | None = None,
        transform: Callable | None = None,
    ) -> list:
        from pathsc_ros.qos import LATEST

        received: list = []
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
        import time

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
