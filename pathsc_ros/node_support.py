"""What every Path-SC node shares: parameters with descriptors and checks, counted drops with
one log line per cause, a diagnostics publisher, topic names, epochs in frame ids, and
``main`` that runs nodes on one executor and shuts down cleanly."""

from __future__ import annotations

import os
import re
import sys
from collections import Counter
from collections.abc import Callable, Iterable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from pathsc_ros.environment import apply_ros_environment

_EPOCH_FRAME = re.compile(r"pathsc_epoch_(\d+)$")


def epoch_frame_id(epoch: int) -> str:
    """Tiles carry their epoch in ``header.frame_id`` so that every UAV agrees on it."""
    return f"pathsc_epoch_{epoch}"


def parse_epoch(frame_id: str) -> int | None:
    match = _EPOCH_FRAME.search(frame_id)
    return int(match.group(1)) if match else None


def uav_topic(uav_id: int, name: str) -> str:
    return f"/uav_{uav_id}/{name}"


class DropCounter:
    """Counts dropped or clamped input per cause and logs each cause once."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.counts: Counter[str] = Counter()

    def drop(self, cause: str, detail: str = "") -> None:
        if self.counts[cause] == 0:
            self.node.get_logger().warning(
                f"dropping input: {cause}{f' ({detail})' if detail else ''}; "
                "further drops of this kind are only counted"
            )
        self.counts[cause] += 1

    @property
    def total(self) -> int:
        return sum(self.counts.values())


class PathScNode(Node):
    """A Node with checked parameters, drop counters and a /diagnostics heartbeat."""

    def __init__(self, name: str, **kwargs: object) -> None:
        super().__init__(name, **kwargs)
        self.drops = DropCounter(self)
        self._checks: dict[str, Callable[[object], str | None]] = {}
        self._on_change: dict[str, Callable[[object], None]] = {}
        self._diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(1.0, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._validate)

    def declare(
        self,
        name: str,
        default: object,
        description: str,
        check: Callable[[object], str | None] | None = None,
        read_only: bool = True,
        on_change: Callable[[object], None] | None = None,
    ) -> object:
        """Declare a parameter; ``check`` returns an error text for a bad value."""
        if check is not None:
            self._checks[name] = check
        value = self.declare_parameter(
            name, default, ParameterDescriptor(description=description, read_only=read_only)
        ).value
        if check is not None and (error := check(value)) is not None:
            raise ValueError(f"parameter {name}={value!r}: {error}")
        if on_change is not None:  # only for later changes, not the declaration itself
            self._on_change[name] = on_change
        return value

    def declare_map_geometry(self, get: Callable[[str, object], object]) -> tuple[int, int]:
        """``grid_n`` (tiles per map side) and ``map_size`` (pixels), as every node needs."""
        grid_n = int(
            self.declare("grid_n", get("grid_n", 4), "tiles per map side", in_range(1, 16))
        )
        size = int(
            self.declare(
                "map_size", get("map_size", 1500), "map side in pixels", in_range(64, 10000)
            )
        )
        return grid_n, size

    def _validate(self, parameters: Sequence[rclpy.parameter.Parameter]) -> SetParametersResult:
        for parameter in parameters:
            check = self._checks.get(parameter.name)
            error = check(parameter.value) if check else None
            if error is not None:
                return SetParametersResult(successful=False, reason=f"{parameter.name}: {error}")
        for parameter in parameters:
            if parameter.name in self._on_change:
                self._on_change[parameter.name](parameter.value)
        return SetParametersResult(successful=True)

    def diagnostics_values(self) -> dict[str, object]:
        """Extra key-values for /diagnostics; nodes override to add their own."""
        return {}

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus(name=self.get_fully_qualified_name(), hardware_id="pathsc")
        status.level = DiagnosticStatus.WARN if self.drops.total else DiagnosticStatus.OK
        status.message = f"{self.drops.total} inputs dropped"
        values = {
            **{f"dropped.{k}": v for k, v in self.drops.counts.items()},
            **self.diagnostics_values(),
        }
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)


def in_range(low: float, high: float) -> Callable[[object], str | None]:
    return lambda v: None if low <= v <= high else f"must be in [{low}, {high}]"


def one_of(choices: Iterable[str]) -> Callable[[object], str | None]:
    options = tuple(choices)
    return lambda v: None if v in options else f"must be one of {options}"


EXECUTOR_KINDS = ("events", "single")


def make_executor(context: rclpy.Context | None = None, kind: str = "events") -> Executor:
    """The executor of a process that runs many nodes and spins it with ``spin_once``.

    ``events`` is rclpy's EventsExecutor (``rclpy.experimental``, in Jazzy since 7.1.4): its
    loop is C++ and reacts to each entity's event instead of rebuilding a wait set over
    every subscription, timer and service of every node at each spin, which is what costs
    the most when 19 nodes share one executor. ``single`` is the classic
    SingleThreadedExecutor. Only ``spin_once`` loops use the events kind: its ``spin()``
    (rclpy 7.1.x, measured here) keeps a core busy and does not return after shutdown, so
    the one-node processes of :func:`run` stay on the classic executor.
    """
    if kind not in EXECUTOR_KINDS:
        raise ValueError(f"executor must be one of {EXECUTOR_KINDS}, got {kind!r}")
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:  # an rclpy older than 7.1.4
            return SingleThreadedExecutor(context=context)
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def run(factories: Sequence[Callable[[], Node]], args: list[str] | None = None) -> int:
    """Create the nodes on one executor and spin until Ctrl-C or an external shutdown."""
    apply_ros_environment()
    rclpy.init(args=args if args is not None else sys.argv)
    executor = SingleThreadedExecutor()
    nodes: list[Node] = []
    try:
        for factory in factories:
            nodes.append(factory())
            executor.add_node(nodes[-1])
        if "torch" in sys.modules:  # one thread per node process: 16 of them share 2 cores
            sys.modules["torch"].set_num_threads(int(os.environ.get("PATHSC_TORCH_THREADS", "1")))
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return 0
