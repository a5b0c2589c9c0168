"""What every Path-SC node shares: parameters declared from the system configuration, counted
drops with one log line per cause, a diagnostics publisher, and ``run`` that spins nodes on
one executor and shuts down cleanly (topic names and frame ids: :mod:`pathsc_ros.names`)."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from pathsc.config import ConfigError, Setting, SystemConfig, settings
from pathsc.epochs import Admission, EpochWindow
from pathsc_ros.environment import (
    DomainError,
    apply_ros_environment,
    die_with_launcher,
    restrict_shm_files,
)
from pathsc_ros.names import DIAGNOSTICS
from pathsc_ros.qos import DIAGNOSTICS_QOS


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
    """A Node whose parameters come from :class:`pathsc.config.SystemConfig`, with drop
    counters and a /diagnostics heartbeat that turns ERROR when the node is starved: nothing
    received (good or bad, see :meth:`heard`) for ``starvation_s``."""

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.drops = DropCounter(self)
        self._last_heard = time.monotonic()
        self._starvation_s = SystemConfig.starvation_s
        self._starved = False
        self._settings: dict[str, Setting] = {}
        self._writable: set[str] = set()  # run-time settings this node lets change
        self._on_change: dict[str, Callable[[Any], None]] = {}
        self._ticks = 0
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.create_timer(1.0, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._validate)

    def declare_settings(
        self, kind: str, overrides: Mapping[str, Any] | None = None
    ) -> SystemConfig:
        """Declare every parameter of node ``kind`` from the system configuration.

        ``overrides`` replace the configuration's defaults (the in-process composition passes
        a node's values this way); ``-p`` arguments on the command line win over both. The
        descriptors carry each setting's help, range and choices, so ROS tools can show them.
        Settings that may change at run time are writable only when ``runtime_changes`` (declared
        before them) is on; otherwise they are read-only like the rest.
        Raises :class:`ConfigError` for a value outside its range or choices.
        """
        defaults = SystemConfig()
        values: dict[str, Any] = {}
        for item in settings(kind):
            if item.runtime and not values.get("runtime_changes", False):
                item = dataclasses.replace(item, runtime=False)  # declared read-only
            elif item.runtime:
                self._writable.add(item.name)
            value = (overrides or {}).get(item.name, getattr(defaults, item.name))
            if (error := item.check(value)) is not None:  # before rclpy's own range check
                raise ConfigError(f"parameter {item.name}={value!r}: {error}")
            self._settings[item.name] = item
            try:
                values[item.name] = self.declare_parameter(
                    item.name, _ros_value(item, value), _descriptor(item)
                ).value
            except ParameterException as refused:  # a -p value outside the range, or mistyped
                raise ConfigError(self._refused(item, refused)) from refused
            if (error := item.check(values[item.name])) is not None:  # choices from -p
                raise ConfigError(f"parameter {item.name}={values[item.name]!r}: {error}")
        config = defaults.replace(**values)
        self._starvation_s = config.starvation_s
        return config

    def _refused(self, item: Setting, error: ParameterException) -> str:
        """One line for a ``-p`` value rclpy refused: the value, and what the setting takes."""
        given = self._parameter_overrides.get(item.name)
        if given is None:
            return f"parameter {item.name}: {error}"
        reason = None
        with contextlib.suppress(TypeError):  # a string for a number: no range to compare
            reason = item.check(given.value)
        if reason is None:
            reason = f"must be of type {_type_name(item)}"
        return f"parameter {item.name}={given.value!r} (from -p): {reason}"

    def heard(self) -> None:
        """Note that input arrived (call it first in every subscription callback)."""
        self._last_heard = time.monotonic()
        if self._starved:
            self._starved = False
            self.get_logger().info("input arrives again")

    def admit_epoch(
        self, window: EpochWindow, epoch: int, what: str, running: int
    ) -> Admission | None:
        """Judge the epoch of an incoming ``what`` (command, map) through ``window``: one
        outside it is dropped and counted (None); a confirmed jump is logged (RESYNC)."""
        admission = window.admit(epoch)
        if admission in (Admission.OUT_OF_RANGE, Admission.OUTSIDE_WINDOW):
            self.drops.drop(admission.value, f"{what} of epoch {epoch} at epoch {running}")
            return None
        if admission is Admission.RESYNC:
            self.get_logger().warning(f"{what}s moved from epoch {running} to {epoch}")
        return admission

    def on_change(self, name: str, callback: Callable[[Any], None]) -> None:
        """Call ``callback(value)`` after a run-time change of setting ``name`` (nothing to do
        when run-time changes are off for this node)."""
        if not any(s.name == name and s.runtime for s in settings()):
            raise ConfigError(f"parameter {name} cannot change at run time")
        if name in self._writable:
            self._on_change[name] = callback

    def _validate(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            item = self._settings.get(parameter.name)
            error = item.check(parameter.value) if item else None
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
        self._ticks += 1
        if self._ticks <= 5:  # the participant's files exist once the first ticks run
            restrict_shm_files()
        status = DiagnosticStatus(name=self.get_fully_qualified_name(), hardware_id="pathsc")
        status.level = DiagnosticStatus.WARN if self.drops.total else DiagnosticStatus.OK
        status.message = f"{self.drops.total} inputs dropped"
        silent = time.monotonic() - self._last_heard
        if silent > self._starvation_s:
            status.level = DiagnosticStatus.ERROR
            status.message = f"no input for {silent:.0f} s; {status.message}"
            if not self._starved:
                self._starved = True
                self.get_logger().error(f"no input for {silent:.1f} s (starvation_s)")
        values = {
            **{f"dropped.{k}": v for k, v in self.drops.counts.items()},
            **self.diagnostics_values(),
        }
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)


def _ros_value(item: Setting, value: Any) -> Any:
    """The value in the parameter type ROS infers for the setting (12 -> 12.0 for a float)."""
    return list(item.type(value)) if isinstance(item.default, tuple) else item.type(value)


def _type_name(item: Setting) -> str:
    kind = item.type.__name__ if not isinstance(item.default, tuple) else "list"
    return {"float": "double", "str": "string", "int": "integer", "bool": "bool"}.get(kind, kind)


def _descriptor(item: Setting) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=item.help, read_only=not item.runtime)
    if item.choices is not None:
        descriptor.additional_constraints = f"one of: {', '.join(item.choices)}"
    if item.low is not None and item.high is not None:
        if item.type is float:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(item.low), to_value=float(item.high))
            ]
        elif item.type is int:
            descriptor.integer_range = [
                IntegerRange(from_value=int(item.low), to_value=int(item.high), step=1)
            ]
    return descriptor


def _program() -> str:
    main = sys.modules.get("__main__")
    return getattr(main, "__package__", None) or os.path.basename(sys.argv[0])


def run(factories: Sequence[Callable[[], Node]], args: list[str] | None = None) -> int:
    """Create the nodes on one executor and spin until Ctrl-C or an external shutdown
    (SIGTERM); a node process whose launcher dies is killed with it (``die_with_launcher``)."""
    die_with_launcher()
    try:
        apply_ros_environment()
    except DomainError as error:  # before DDS, which would fail with its own traceback
        print(f"[{_program()}] {error}", file=sys.stderr, flush=True)
        return 2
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
    except ConfigError as error:  # a bad parameter or map: one line, no traceback
        print(f"[{_program()}] {error}", file=sys.stderr, flush=True)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    return 0
