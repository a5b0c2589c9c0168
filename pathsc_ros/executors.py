"""The executor of a process that runs many nodes.

Light to import: rclpy loads only when an executor is made, so launchers can offer the kinds
in ``--help`` without a ROS set-up.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.executors import Executor

EXECUTOR_KINDS = ("events", "single")


def make_executor(context: Context | None = None, kind: str = "events") -> Executor:
    """The executor of a process that runs many nodes and spins it with ``spin_once``.

    ``events`` is rclpy's EventsExecutor (``rclpy.experimental``, in Jazzy since 7.1.4): its
    loop is C++ and reacts to each entity's event instead of rebuilding a wait set over
    every subscription, timer and service of every node at each spin, which is what costs
    the most when 19 nodes share one executor. ``single`` is the classic
    SingleThreadedExecutor. Only ``spin_once`` loops use the events kind: its ``spin()``
    (rclpy 7.1.x, measured here) keeps a core busy and does not return after shutdown, so
    the one-node processes of :func:`pathsc_ros.node_support.run` stay on the classic executor.
    """
    from rclpy.executors import SingleThreadedExecutor

    if kind not in EXECUTOR_KINDS:
        raise ValueError(f"executor must be one of {EXECUTOR_KINDS}, got {kind!r}")
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:  # an rclpy older than 7.1.4
            return SingleThreadedExecutor(context=context)
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)
