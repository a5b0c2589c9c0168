"""Command-line bag tools: ``make`` tile bags, ``replay`` them into a system, ``record`` topics.

scripts/make_tile_bag OUT [--map-seed S] [--epochs N] [--changing] [--storage mcap|sqlite3]
scripts/replay_bag BAG [--rate 1.0 | --as-fast-as-consumed] [--loop]
scripts/record_bag OUT [--topics /ugv/plan_stats ...] [--seconds T]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from pathsc.config import namespace_problem, settings
from pathsc.maps import generate_map, load_image_map
from pathsc.maps.changes import CHANGE_KINDS, SceneChanges
from pathsc_apps.cli import add_settings, in_range, make_parser
from pathsc_ros.bags import (
    STORAGES,
    SYSTEM_TOPICS,
    UAV_TOPICS,
    BagError,
    BagMessage,
    BagReport,
    Recorder,
    expected_type,
    message_class,
    offered_profiles,
    read_bag,
    write_tile_bag,
)
from pathsc_ros.environment import DomainError, apply_ros_environment, describe_domain, domain_from
from pathsc_ros.names import (
    UAV_IMAGE,
    UGV_MAP_IMAGE,
    UGV_PATH,
    UGV_PLAN_STATS,
    UGV_RECEIVED_MAP,
    resolve,
    system_topic,
)


def _refuse_existing(tool: str, out: Path) -> bool:
    """Say so (one line) when ``out`` exists: bags are never overwritten."""
    if out.exists():
        print(f"{tool}: {out} exists already; not overwriting it", file=sys.stderr)
        return True
    return False


def make(args: argparse.Namespace) -> int:
    if _refuse_existing("make_tile_bag", args.out):
        return 2
    if args.map_file:
        try:
            aerial = load_image_map(args.map_file, size=args.map_size)
        except ValueError as error:
            print(f"make_tile_bag: {error}", file=sys.stderr)
            return 2
        if aerial.fitting():
            print(f"map {aerial.fitting()}")
        base = aerial.image
    else:
        base = generate_map(args.map_size, seed=args.map_seed, preset=args.map_preset).image
    changes = SceneChanges(tuple(args.change_kinds), args.changes_per_epoch, args.change_seed)
    maps = changes.scenes(base, args.epochs) if args.changing else [base] * args.epochs
    bar = tqdm(total=len(maps), desc="tile bag", unit="epoch", disable=None)  # TTY only
    count = write_tile_bag(
        args.out, maps, args.grid_n, args.storage, args.period_s, progress=lambda _: bar.update(1)
    )
    bar.close()
    print(f"wrote {count} tiles ({len(maps)} epochs) to {args.out} ({args.storage})")
    return 0


@dataclass
class Delivery:
    """One topic's replay: what was published, to whom, and what was acknowledged."""

    publisher: Any
    published: int = 0
    unmatched: int = 0  # published while no subscriber was matched: lost
    acknowledged: bool = True


def replay(args: argparse.Namespace) -> int:
    """Publish a bag; rc 0 only when every message was published to a matched subscriber and
    acknowledged (RELIABLE), 1 when a tile was lost (corrupt in the bag, or undelivered), 2
    when the bag is unreadable or not a Path-SC bag."""
    import rclpy
    from pathsc_msgs.msg import PlanStats
    from rclpy.duration import Duration
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    from pathsc_ros.qos import LATEST, STREAM

    if not _join_domain("replay_bag"):
        return 2
    rclpy.init()
    node = rclpy.create_node("bag_replay")
    # One executor for the whole replay, not rclpy.spin_once's global one: that one is
    # dropped at shutdown, and a SIGTERM between two spins made the next spin build a new one
    # on the dead context, which fails half-built and prints its own tracebacks.
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    planned: list[int] = []
    node.create_subscription(
        PlanStats,
        resolve(args.namespace, UGV_PLAN_STATS),
        lambda m: planned.append(m.epoch),
        LATEST,
    )
    topics: dict[str, Delivery] = {}
    report = BagReport()
    try:
        profiles = offered_profiles(args.bag)
        passes, first_wall = 0, 0.0
        span = LoopSpan()
        while True:
            if passes and args.as_fast_as_consumed:  # --loop: the last pass's epoch first
                _wait_for_plan(executor, planned, args.consume_timeout_s)
            shift_ns = passes * span.pass_ns
            # With recorded timing, pass k starts k bag spans (plus a period) after the first.
            if not passes:
                first_wall = time.monotonic()
            start_wall = first_wall + shift_ns / 1e9 / args.rate
            passes += 1
            start_bag, epoch = None, -1
            for message in read_bag(args.bag, report=report):
                if passes == 1:
                    span.add(message.timestamp_ns)
                if message.topic not in topics:
                    cls = message_class(message.msgtype)
                    topics[message.topic] = Delivery(
                        node.create_publisher(
                            cls,
                            system_topic(args.namespace, message.topic),
                            profiles.get(message.topic, STREAM),  # as recorded: latched again
                        )
                    )
                delivery = topics[message.topic]
                start_bag = message.timestamp_ns if start_bag is None else start_bag
                if args.as_fast_as_consumed:
                    stamp_epoch = message.timestamp_ns
                    if epoch != -1 and stamp_epoch != epoch:
                        _wait_for_plan(executor, planned, args.consume_timeout_s)
                    epoch = stamp_epoch
                else:
                    due = start_wall + (message.timestamp_ns - start_bag) / 1e9 / args.rate
                    while time.monotonic() < due:
                        executor.spin_once(timeout_sec=min(0.05, due - time.monotonic()))
                _wait_for_subscribers(executor, delivery, args.discovery_timeout_s)
                delivery.unmatched += delivery.publisher.get_subscription_count() == 0
                delivery.publisher.publish(
                    restamped(message, shift_ns) if shift_ns else message.data
                )
                delivery.published += 1
                executor.spin_once(timeout_sec=0)
            if not args.loop:
                break
        _wait_for_plan(executor, planned, args.consume_timeout_s if args.as_fast_as_consumed else 0)
        for delivery in topics.values():
            delivery.acknowledged = delivery.publisher.wait_for_all_acked(
                Duration(seconds=args.ack_timeout_s)
            )
    except BagError as error:
        sent = sum(d.published for d in topics.values())
        print(f"replay_bag: {error} (published {sent} messages before it)", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):  # Ctrl-C, SIGTERM: say what went
        pass
    except _rclpy.RCLError:
        # The signal's shutdown can land between two spins; the next call on a publisher
        # then fails on the invalid context. That is the same Ctrl-C, not a failure.
        if rclpy.ok():
            raise
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return _replay_summary(topics, report, planned)


@dataclass
class LoopSpan:
    """How far apart ``--loop`` passes are stamped: each pass is a new run of captures, one
    bag span plus one period after the last (1 s for a one-epoch bag), so that no capture
    repeats a stamp (a UAV drops an image with its last capture's stamp as a duplicate)."""

    first_ns: int | None = None
    last_ns: int = 0
    _seen: set[int] = field(default_factory=set)

    def add(self, timestamp_ns: int) -> None:
        self.first_ns = timestamp_ns if self.first_ns is None else self.first_ns
        self.last_ns = max(self.last_ns, timestamp_ns)
        self._seen.add(timestamp_ns)

    @property
    def pass_ns(self) -> int:
        first = self.first_ns or 0
        epochs = len(self._seen)
        period = (self.last_ns - first) // (epochs - 1) if epochs > 1 else 10**9
        return self.last_ns - first + max(period, 1)


def restamped(message: BagMessage, shift_ns: int) -> bytes:
    """The message with its header stamp ``shift_ns`` later (messages without a header as
    they are)."""
    from rclpy.serialization import deserialize_message, serialize_message

    cls = message_class(message.msgtype)
    msg = deserialize_message(message.data, cls)
    if not hasattr(msg, "header"):
        return message.data
    stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec + shift_ns
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
    return serialize_message(msg)


def _replay_summary(topics: dict[str, Delivery], report: BagReport, planned: list[int]) -> int:
    sent = sum(d.published for d in topics.values())
    unmatched = {t: d.unmatched for t, d in topics.items() if d.unmatched}
    unacknowledged = sorted(t for t, d in topics.items() if not d.acknowledged)
    print(
        f"published {sent} messages on {len(topics)} topics; delivered: "
        f"{sent - sum(unmatched.values())} to a matched subscriber, "
        f"{'all' if not unacknowledged else 'not all'} acknowledged; "
        f"skipped {report.corrupt_messages} corrupt ones ({report.corrupt_chunks} bad chunks)"
        + ("" if report.checksummed else "; this storage has no checksums")
    )
    # What the system made of it: the planner's epochs while the replay ran.
    print(
        f"consumed: the planner reported {len(planned)} epochs"
        + (f" ({planned[0]}-{planned[-1]})" if planned else "")
        + " while the replay ran"
    )
    lost = []
    if report.corrupt_messages:
        lost.append(f"{report.corrupt_messages} corrupt in the bag")
    if unmatched:
        lost.append(f"published with no subscriber: {unmatched}")
    if unacknowledged:
        lost.append(f"not acknowledged on {', '.join(unacknowledged)}")
    if lost:
        domain = domain_from()[0]
        print(
            f"replay_bag: messages lost: {'; '.join(lost)} (ROS domain {domain})", file=sys.stderr
        )
        return 1
    return 0


def _wait_for_subscribers(executor, delivery: Delivery, timeout_s: float) -> None:
    """Wait (bounded) for a subscriber to match; say so the first time a topic has none, so
    a replay into an empty or mistyped domain is visibly waiting, not hung."""
    publisher = delivery.publisher
    if publisher.get_subscription_count() == 0 and not delivery.published:
        print(
            f"replay_bag: waiting up to {timeout_s:g} s for a subscriber to "
            f"{publisher.topic_name} on ROS domain {domain_from()[0]}",
            file=sys.stderr,
            flush=True,
        )
    deadline = time.monotonic() + timeout_s
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)


# How long record_bag looks for a publisher of a topic that is not the system's own
DISCOVERY_S = 3.0
# When record_bag says how fast the bag grows
RATE_AFTER_S = 10.0
FULL_SIZE_IMAGES = (f"/{UGV_MAP_IMAGE}", f"/{UGV_RECEIVED_MAP}")


def _discover_types(node, executor, topics: list[str], namespace: str) -> dict[str, str]:
    """The type each of ``topics`` has on the graph (one type, installed here and known to
    the bag's type store), waiting up to :data:`DISCOVERY_S` for its publishers."""
    from rosbags.typesys import TypesysError

    from pathsc_ros.bags import message_class, typestore

    found: dict[str, str] = {}
    deadline = time.monotonic() + DISCOVERY_S
    while time.monotonic() < deadline and len(found) < len(topics):
        executor.spin_once(timeout_sec=0.1)
        graph = dict(node.get_topic_names_and_types())
        for topic in topics:
            kinds = graph.get(system_topic(namespace, topic), [])
            if topic in found or len(kinds) != 1:
                continue
            try:
                message_class(kinds[0])
                typestore().generate_msgdef(kinds[0], ros_version=2)
            except (ImportError, AttributeError, TypesysError):  # not installed here
                continue
            found[topic] = kinds[0]
    return found


def _join_domain(tool: str) -> bool:
    """Put the DDS environment in place and say which domain ``tool`` is on; a bad
    ROS_DOMAIN_ID is one line (False) before DDS starts."""
    try:
        domain = describe_domain()  # before the environment below fills in the default
    except DomainError as error:
        print(f"{tool}: {error}", file=sys.stderr)
        return False
    apply_ros_environment()
    print(f"{tool}: {domain}", file=sys.stderr, flush=True)
    return True


def _wait_for_plan(executor, planned: list[int], timeout_s: float) -> None:
    """Wait until the planner reports one more epoch (or the timeout)."""
    seen = len(planned)
    deadline = time.monotonic() + timeout_s
    while len(planned) == seen and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)


def record(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    if _refuse_existing("record_bag", args.out):
        return 2

    if not _join_domain("record_bag"):
        return 2
    rclpy.init()
    node = rclpy.create_node("bag_record")
    executor = SingleThreadedExecutor()  # its own, for the reason replay() gives
    executor.add_node(node)
    topics = {t: expected_type(t) or "" for t in args.topics}
    unknown = [t for t, kind in topics.items() if not kind]
    if unknown:  # another node's topic: its type from its publishers, if installed here
        topics.update(_discover_types(node, executor, unknown, args.namespace))
        missing = [t for t in unknown if not topics[t]]
        if missing:
            print(
                f"record_bag: no publisher with an installed type for {missing} on "
                f"{describe_domain()} within {DISCOVERY_S:g} s; the system's own topics need "
                f"none: {sorted(SYSTEM_TOPICS)} and /uav_<k>/{{{','.join(UAV_TOPICS)}}}",
                file=sys.stderr,
            )
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown()
            return 2
    for topic in topics:
        if topic in FULL_SIZE_IMAGES or topic.endswith("/" + UAV_IMAGE):
            print(
                f"record_bag: {topic} carries full-size images (a 1500 px map is 6.75 MB); "
                "the bag's rate is said after the first 10 s",
                file=sys.stderr,
            )
    recorder = Recorder(node, args.out, topics, args.storage, args.namespace)
    deadline = time.monotonic() + args.seconds if args.seconds else float("inf")
    started, reported = time.monotonic(), False
    try:
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            if not reported and time.monotonic() - started >= RATE_AFTER_S:
                reported = True
                megabytes = recorder.bytes / 1e6
                rate = megabytes * 60 / (time.monotonic() - started)
                print(
                    f"record_bag: {megabytes:.1f} MB in the first {RATE_AFTER_S:g} s: about "
                    f"{rate:,.0f} MB a minute",
                    file=sys.stderr,
                    flush=True,
                )
    except (KeyboardInterrupt, ExternalShutdownException):  # Ctrl-C, SIGTERM: close the bag
        pass
    finally:
        recorder.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"recorded {recorder.count} messages to {args.out}")
    return 0


def _make_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", type=Path, help="bag folder to create")
    add_settings(parser, (s for s in settings("uav") if s.name in MAP_SETTINGS))
    parser.add_argument("--map-file", type=Path, help="use this image instead of a synthetic map")
    parser.add_argument(
        "--epochs", type=in_range(int, 1, 100000), metavar="N", default=3, help="epochs"
    )
    parser.add_argument("--changing", action="store_true", help="the map changes every epoch")
    parser.add_argument(
        "--change-kinds",
        nargs="+",
        choices=CHANGE_KINDS,
        default=list(CHANGE_KINDS),
        help="--changing: what may happen (pathsc.maps.changes)",
    )
    parser.add_argument(
        "--changes-per-epoch",
        type=in_range(int, 0, 1000),
        default=1,
        help="--changing: changes added per epoch",
    )
    parser.add_argument(
        "--change-seed",
        type=in_range(int, 0, 2**31 - 1),
        default=0,
        help="--changing: seed of the changes' draws",
    )
    parser.add_argument(
        "--period-s", type=in_range(float, 1e-3, 3600.0), default=1.0, help="seconds between epochs"
    )
    parser.add_argument("--storage", default="mcap", choices=sorted(STORAGES), help="format")


def _add_namespace(parser: argparse.ArgumentParser) -> None:
    """The system's --namespace: the bag's topics (/ugv/path) live under it (/fleet_a/ugv/path)."""
    add_settings(parser, (s for s in settings() if s.name == "namespace"))


def _replay_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="bag folder to publish")
    _add_namespace(parser)
    parser.add_argument(
        "--rate", type=in_range(float, 1e-3, 1000.0), default=1.0, help="x recorded timing"
    )
    parser.add_argument(
        "--as-fast-as-consumed",
        action="store_true",
        help="next epoch's messages once the planner reported the previous one",
    )
    parser.add_argument("--loop", action="store_true", help="replay again from the start")
    parser.add_argument(
        "--consume-timeout-s",
        type=in_range(float, 0.0, 3600.0),
        default=30.0,
        help="--as-fast-as-consumed: give up on an epoch after this long",
    )
    parser.add_argument(
        "--discovery-timeout-s",
        type=in_range(float, 0.0, 3600.0),
        default=10.0,
        help="wait this long for the system's subscribers before publishing",
    )
    parser.add_argument(
        "--ack-timeout-s",
        type=in_range(float, 0.0, 3600.0),
        default=10.0,
        help="at the end, wait this long for every subscriber to acknowledge (RELIABLE)",
    )


def _record_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", type=Path, help="bag folder to create")
    _add_namespace(parser)
    parser.add_argument(
        "--topics",
        nargs="+",
        default=[f"/{UGV_PLAN_STATS}", f"/{UGV_PATH}"],
        help="topics to record, named relative to the system namespace",
    )
    parser.add_argument(
        "--seconds",
        type=in_range(float, 0.0, 1e9),
        default=0.0,
        help="stop after this long (0: Ctrl-C)",
    )
    parser.add_argument("--storage", default="mcap", choices=sorted(STORAGES), help="format")


def render_picture(args: argparse.Namespace) -> int:
    """Draw the bag's newest map, grid and path as a REP 103 viewer aligns them."""
    from pathsc_apps.system.bag_picture import newest_layers, render

    try:
        layers = newest_layers(args.bag)
    except (BagError, LookupError) as error:
        print(f"render_bag: {error}", file=sys.stderr)
        return 2
    render(layers, args.out)
    print(f"drew the layers stamped {layers.stamp_ns / 1e9:.3f} s to {args.out}")
    return 0


def _render_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "bag", type=Path, help="bag folder with /ugv/map/image, /ugv/traversability, /ugv/path"
    )
    parser.add_argument("out", type=Path, help="PNG to write")


# The system settings a tile bag's map is made from (pathsc.config.SystemConfig).
MAP_SETTINGS = ("map_seed", "map_preset", "map_size", "grid_n")
TOOLS: dict[str, tuple[str, Callable[[argparse.ArgumentParser], None], Callable[..., int]]] = {
    "make_tile_bag": ("a map (or a changing map) as a bag of per-UAV tiles", _make_parser, make),
    "replay_bag": ("publish a bag's topics into a running system", _replay_parser, replay),
    "record_bag": (
        "record system topics, pathsc_msgs definitions embedded",
        _record_parser,
        record,
    ),
    "render_bag": (
        "draw a bag's newest map, traversability grid and path in the map frame (REP 103)",
        _render_parser,
        render_picture,
    ),
}


def main(argv: list[str] | None = None) -> int:
    """``python -m pathsc_apps.system.bag_tools TOOL [ARGS]``, TOOL one of :data:`TOOLS`."""
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in TOOLS:
        print(f"usage: bag_tools {{{','.join(TOOLS)}}} ...", file=sys.stderr)
        return 2
    summary, build, run = TOOLS[argv[0]]
    parser = make_parser(f"scripts/{argv[0]}", summary)
    build(parser)
    args = parser.parse_args(argv[1:])
    if (problem := namespace_problem(getattr(args, "namespace", ""))) is not None:
        parser.error(f"--namespace {args.namespace!r}: {problem}")
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
