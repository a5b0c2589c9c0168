"""Start a whole Path-SC system without a launch file (``scripts/run_system``).

Default: one process per node (19 for a 4x4 grid), each with one torch thread, their output
prefixed with the node's label, watched by a health monitor that reports a node that dies and,
with ``--restart``, starts it again. ``--single-process`` builds every node on one executor in
this process instead (less memory and start-up; one Python interpreter does all the work).

Ctrl-C, SIGTERM or SIGHUP (a closed terminal), or ``--epochs N`` reached, stops every node with
SIGINT, then SIGTERM and SIGKILL for any that lingers, and removes the Fast DDS shared-memory
files this run left in /dev/shm. The launcher owns its node processes: each asks the kernel
to kill it when the launcher dies (``PR_SET_PDEATHSIG``), so even a SIGKILL of the launcher
leaves no node running. At start it reclaims the Fast DDS files that earlier runs left and no
process uses any more. The stop itself is bounded (:func:`exit_if_stuck`): a launcher whose
shutdown outlasts ``SHUTDOWN_LIMIT_S`` writes every thread's stack to stderr and exits 1.

Everything after ``--ros-args`` (up to a ``--``) goes to every node it starts, as on a node
started by hand: ``-p name:=value``, ``--params-file FILE``, ``-r from:=to``, ``--log-level``.
A node process gets them after the launcher's own (so a ``-p`` wins over the flag of the same
setting); ``--single-process`` gives them to its ROS context, which every node reads.
"""

from __future__ import annotations

import argparse
import contextlib
import faulthandler
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pathsc.config import describe, setting
from pathsc_apps.cli import add_settings, add_system_arguments, make_parser, system_config
from pathsc_apps.system.roles import ROLES, NodeSpec, nodes_for_role, parse_uav_ids
from pathsc_ros.environment import (
    DDS_PROFILES,
    LAUNCHER_PID,
    MAX_DOMAIN_ID,
    DomainError,
    describe_domain,
    ros_environment,
)
from pathsc_ros.executors import EXECUTOR_KINDS, make_executor

if TYPE_CHECKING:
    from rclpy.context import Context


SHM = Path("/dev/shm")


@dataclass(frozen=True)
class LaunchOptions:
    """The launcher's own flags (the system's come from :class:`pathsc.config.SystemConfig`)."""

    single_process: bool = setting(False, "all nodes on one executor in this process")
    executor: str = setting(
        "events",
        "executor of this process, which runs every node with --single-process "
        "(events: rclpy's EventsExecutor); node processes use the classic one",
        choices=EXECUTOR_KINDS,
    )
    role: str = setting(
        "all",
        "the nodes this host runs: uav (encoders), ugv (channel, decoder, planner) or all; "
        "hosts find each other through DDS",
        choices=ROLES,
    )
    uav_ids: str = setting(
        "", "with --role uav or all: the UAVs this host runs, e.g. 0-7 or 0,2,5 (default: all)"
    )
    restart: bool = setting(
        False,
        "restart nodes that die, after 0.5 s doubling to 30 s for a node that keeps dying",
    )
    restart_limit: int = setting(
        5, "--restart: give up, stop and exit 1 after this many restarts in a row", low=1, high=1000
    )
    epochs: int = setting(0, "stop after N planned epochs (0: run until Ctrl-C)", low=0, high=2**31)
    max_seconds: float = setting(0.0, "stop after this long (0: no limit)", low=0.0, high=1e9)
    dds_profile: str = setting(
        "auto",
        "Fast DDS profile: deployment (UDP only, 1400-byte fragments, 5 ms heartbeats: for "
        "lossy links between hosts), network or loopback; auto: loopback under LOCALHOST "
        "discovery, network otherwise",
        choices=("auto", *DDS_PROFILES),
    )
    domain_id: int | None = setting(
        None,
        "ROS domain (default: ROS_DOMAIN_ID, else ROS's default 0, as for every other tool)",
        low=0,
        high=MAX_DOMAIN_ID,
    )


def build_parser() -> argparse.ArgumentParser:
    parser = make_parser("scripts/run_system", __doc__, summary_only=True)
    add_system_arguments(parser)
    add_settings(parser.add_argument_group("launcher"), describe(LaunchOptions))
    parser.epilog = (
        "ROS arguments for every node after --ros-args (up to --), as on a node started by "
        "hand: scripts/run_system --ros-args -p tau_min:=0.2 --params-file P.yaml "
        "-r from:=to --log-level warn"
    )
    return parser


def _ros_args(namespace: str, parameters: dict[str, Any]) -> list[str]:
    args = ["--ros-args", "-r", f"__ns:={namespace}"]
    for name, value in parameters.items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, (list, tuple)):
            text = "[" + ",".join(str(v) for v in value) + "]"
        else:
            text = str(value)
        args += ["-p", f"{name}:={text}"]
    return args


@dataclass
class ManagedProcess:
    label: str
    command: list[str]
    env: dict[str, str]
    process: subprocess.Popen[str] | None = None
    restarts: int = 0  # in a row: a node that stayed up for HEALTHY_S starts again at 0
    started_at: float = 0.0
    restart_at: float | None = None  # when a dead node is due to start again
    reader: threading.Thread | None = field(default=None, repr=False)

    def start(self, output_lock: threading.Lock) -> None:
        self.started_at, self.restart_at = time.monotonic(), None
        self.process = subprocess.Popen(
            self.command,
            env=self.env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        self.reader = threading.Thread(target=self._relay, args=(output_lock,), daemon=True)
        self.reader.start()

    def _relay(self, output_lock: threading.Lock) -> None:
        assert self.process is not None and self.process.stdout is not None
        for line in self.process.stdout:
            with output_lock:
                sys.stderr.write(f"[{self.label}] {line}")

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    @property
    def failure(self) -> str:
        """How its death is reported, before the exit code."""
        return f"node {self.label} exited with code"


RESTART_DELAY_S = 0.5  # the first restart; doubled for each restart in a row
MAX_RESTART_DELAY_S = 30.0
HEALTHY_S = 60.0  # a node that ran this long before dying starts its back-off again


class ProcessGroup:
    """The node processes of one host: start, watch, restart with back-off, stop."""

    def __init__(
        self,
        specs: list[NodeSpec],
        env: dict[str, str],
        restart: bool,
        restart_limit: int = 5,
        ros_args: list[str] | None = None,
        restart_delay_s: float = RESTART_DELAY_S,
    ) -> None:
        self.restart, self.restart_limit = restart, restart_limit
        self.restart_delay_s = restart_delay_s
        self.lock = threading.Lock()
        self.members = [
            ManagedProcess(
                spec.label,
                [
                    sys.executable,
                    "-m",
                    spec.module,
                    *_ros_args(spec.namespace, spec.parameters),
                    *(ros_args or ()),  # after the launcher's own: the user's -p wins
                ],
                env,
            )
            for spec in specs
        ]
        self.failures: list[str] = []
        self.gave_up: str | None = None  # why the group stopped restarting

    def start(self) -> None:
        for member in self.members:
            member.start(self.lock)

    def _say(self, message: str) -> None:
        with self.lock:
            print(f"[run_system] {message}", file=sys.stderr, flush=True)

    def watch(self) -> None:
        """Report nodes that died; restart them when asked to, backing off exponentially,
        and give up after ``restart_limit`` restarts in a row of one node."""
        now = time.monotonic()
        for member in self.members:
            if member.restart_at is not None and now >= member.restart_at:
                member.restarts += 1
                self._say(f"restarting {member.label} (restart {member.restarts})")
                member.start(self.lock)
                # A node that runs again is no failure of the run (the log keeps its death).
                self.failures = [f for f in self.failures if not f.startswith(member.failure)]
                continue
            if member.process is None or member.alive():
                continue
            code = member.process.returncode
            self.failures.append(f"{member.failure} {code}")
            self._say(self.failures[-1])
            member.process = None
            if not self.restart:
                continue
            if now - member.started_at >= HEALTHY_S:
                member.restarts = 0
            if member.restarts >= self.restart_limit:
                self.gave_up = (
                    f"giving up: {member.label} died {member.restarts + 1} times in a row "
                    f"(last exit code {code}); see its output above"
                )
                self._say(self.gave_up)
                return
            delay = min(self.restart_delay_s * 2**member.restarts, MAX_RESTART_DELAY_S)
            member.restart_at = now + delay

    def all_down(self) -> bool:
        """Every node is dead and none is due to restart: nothing left to run."""
        return all(m.process is None and m.restart_at is None for m in self.members)

    def stop(self, grace_s: float = 10.0) -> None:
        running = [m for m in self.members if m.alive()]
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            for member in running:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(member.process.pid, sig)
            wait_s = grace_s if sig == signal.SIGINT else 3.0
            deadline = time.monotonic() + wait_s
            while time.monotonic() < deadline and any(m.alive() for m in running):
                time.sleep(0.05)
            running = [m for m in running if m.alive()]
            if not running:
                break
            # Which node ignores a stop signal is what a hung shutdown's log needs first.
            labels = ", ".join(m.label for m in running)
            self._say(f"{labels} still running {wait_s:g} s after {sig.name}")
        deadline = time.monotonic() + 2.0  # for every relay together: their pipes are closed
        for member in self.members:
            if member.reader is not None:
                member.reader.join(timeout=max(0.0, deadline - time.monotonic()))


# The stop's own waits add up to 23 s (10 + 3 + 3 s of signals, 2 s of relays, 5 s for the
# executor); beyond this something blocks that has no timeout of its own.
SHUTDOWN_LIMIT_S = 40.0


@contextlib.contextmanager
def exit_if_stuck(limit_s: float) -> Iterator[None]:
    """Bound the body: past ``limit_s``, every thread's stack goes to stderr and the process
    exits with status 1.

    Why: once, under a loaded test machine, a launcher's stop never printed its last line
    and was killed 60 s after SIGINT; every wait of the stop in Python is bounded, so what
    blocked was inside rclpy or Fast DDS. faulthandler's watchdog is a C thread that needs no
    GIL, so it fires even when the main thread is stuck in an extension holding it.
    """
    faulthandler.dump_traceback_later(limit_s, exit=True)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


def shm_files_of(pid: int) -> set[str]:
    """Shared-memory files process ``pid`` maps or holds open (none if it is gone)."""
    proc = Path("/proc") / str(pid)
    try:
        maps = (proc / "maps").read_text()
    except OSError:
        return set()
    held = {line.split()[-1] for line in maps.splitlines() if "/dev/shm/" in line}
    try:
        for fd in (proc / "fd").iterdir():
            target = os.readlink(fd)
            if target.startswith("/dev/shm/"):
                held.add(target)
    except OSError:
        pass
    return held


def shm_files_in_use(ignore_pids: frozenset[int] = frozenset()) -> set[str]:
    """Shared-memory files some live process (other than ``ignore_pids``) still maps or
    holds open."""
    used: set[str] = set()
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit() and int(proc.name) not in ignore_pids:
            used |= shm_files_of(int(proc.name))
    return used


def remove_leftover_shm(before: set[Path]) -> list[Path]:
    """Delete the Fast DDS files that appeared since ``before`` and nobody uses any more.

    Called after this process's own participants are destroyed: a file that only this
    process still maps is its own participant's, which Fast DDS unlinks only at interpreter
    exit, if the exit gets that far; unlinking it now is safe (the mapping stays valid)."""
    in_use = shm_files_in_use(frozenset({os.getpid()}))
    removed = []
    for path in set(SHM.glob("*fastrtps*")) - before:
        if str(path) not in in_use:
            try:
                path.unlink()
                removed.append(path)
            except OSError:
                pass
    return removed


def reclaim_stale_shm(min_age_s: float = 10.0) -> list[Path]:
    """Delete the Fast DDS files in /dev/shm that no live process uses and that are older
    than ``min_age_s`` (a participant starting right now may not have mapped its file yet)."""
    in_use, now = shm_files_in_use(), time.time()
    removed = []
    for path in SHM.glob("*fastrtps*"):
        try:
            if str(path) not in in_use and now - path.stat().st_mtime > min_age_s:
                path.unlink()
                removed.append(path)
        except OSError:
            continue
    return removed


def child_environment(domain_id: int | None, profile: str | None = None) -> dict[str, str]:
    env = ros_environment(domain_id=domain_id, profile=profile)
    env.update(
        OMP_NUM_THREADS="1",
        MKL_NUM_THREADS="1",
        PATHSC_TORCH_THREADS="1",
        PYTHONUNBUFFERED="1",
        **{LAUNCHER_PID: str(os.getpid())},
    )
    return env


class EpochWatcher:
    """A small node in the launcher that follows ugv/plan_stats (progress and --epochs)."""

    def __init__(self, context: Context, namespace: str) -> None:
        import rclpy
        from pathsc_msgs.msg import PlanStats

        from pathsc_ros.names import UGV_PLAN_STATS, system_namespace
        from pathsc_ros.qos import LATEST

        self.node = rclpy.create_node(
            "run_system_watcher", namespace=system_namespace(namespace), context=context
        )
        self.stats: list[PlanStats] = []
        self.node.create_subscription(PlanStats, UGV_PLAN_STATS, self.stats.append, LATEST)


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """The launcher's own arguments and the ROS arguments for its nodes: everything after
    ``--ros-args`` up to a ``--`` (ROS's own convention), which ends them."""
    if "--ros-args" not in argv:
        return argv, []
    start = argv.index("--ros-args")
    rest = argv[start + 1 :]
    end = rest.index("--") if "--" in rest else len(rest)
    return argv[:start] + rest[end + 1 :], rest[:end]


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(own)
    config = system_config(parser, args)  # a bad value or a missing map file: one line, rc 2
    try:
        uav_ids = parse_uav_ids(args.uav_ids, config.uavs)
    except ValueError as error:
        parser.error(f"--uav-ids: {error}")
    specs = nodes_for_role(config, args.role, uav_ids)
    try:  # ROS_DOMAIN_ID, else ROS's default, as every other tool; checked before any node
        domain = (
            describe_domain()
            if args.domain_id is None
            else f"ROS domain {args.domain_id} (--domain-id)"
        )
    except DomainError as error:
        parser.error(str(error))
    profile = None if args.dds_profile == "auto" else args.dds_profile
    env = child_environment(args.domain_id, profile)
    os.environ.update({k: v for k, v in env.items() if k != LAUNCHER_PID})
    reclaimed = reclaim_stale_shm()
    if reclaimed:
        print(
            f"[run_system] reclaimed {len(reclaimed)} shared-memory files of earlier runs",
            file=sys.stderr,
            flush=True,
        )
    shm_before = set(SHM.glob("*fastrtps*"))

    import rclpy

    context = rclpy.Context()
    rclpy.init(
        # The nodes' ROS arguments are global to this context: the in-process nodes read them
        args=["run_system", "--ros-args", *ros_args] if ros_args else None,
        context=context,
        domain_id=int(env["ROS_DOMAIN_ID"]),
        signal_handler_options=rclpy.SignalHandlerOptions.NO,
    )
    executor = make_executor(context, args.executor)
    watcher = EpochWatcher(context, config.namespace)
    executor.add_node(watcher.node)
    group = None
    nodes = []
    stop = threading.Event()
    for stop_signal in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(stop_signal, lambda *_: stop.set())
    started = time.monotonic()
    print(
        f"[run_system] {config.uavs} UAVs, codec {config.codec}, {config.channel_model} "
        f"{config.snr_db} dB, {domain}, "
        f"{'single process' if args.single_process else 'one process per node'}, role "
        f"{args.role}: {len(specs)} nodes",
        file=sys.stderr,
        flush=True,
    )
    try:
        if args.single_process:
            import torch

            from pathsc_apps.system.composition import node_factories

            torch.set_num_threads(1)
            for factory in node_factories(config, context, specs):
                nodes.append(factory())
                executor.add_node(nodes[-1])
        else:
            group = ProcessGroup(specs, env, args.restart, args.restart_limit, ros_args)
            group.start()
        reported = 0
        last_watch = 0.0
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
            if group is not None and time.monotonic() - last_watch > 0.5:
                group.watch()
                last_watch = time.monotonic()
                if group.gave_up or group.all_down():
                    if not group.gave_up:
                        print(
                            "[run_system] every node of this host exited: stopping",
                            file=sys.stderr,
                            flush=True,
                        )
                    break
            for stats in watcher.stats:
                print(
                    f"[run_system] epoch {stats.epoch}: {stats.tiles_received} tiles, "
                    f"{stats.data_volume_bits / 1e3:.1f} kb, "
                    f"{stats.channel_uses / 1e3:.1f} k channel uses, path weight "
                    f"{stats.path_weight:.1f}, UGV {stats.ugv_ms:.1f} ms",
                    file=sys.stderr,
                    flush=True,
                )
            reported += len(watcher.stats)
            watcher.stats.clear()  # reported: a long run keeps no history
            if args.epochs and reported >= args.epochs:
                break
            if args.max_seconds and time.monotonic() - started > args.max_seconds:
                break
    finally:
        with exit_if_stuck(SHUTDOWN_LIMIT_S):
            stopping = time.monotonic()
            if group is not None:
                group.stop()
            stopped_nodes = time.monotonic()
            for node in nodes:
                node.destroy_node()
            watcher.node.destroy_node()
            executor.shutdown(timeout_sec=5.0)
            context.try_shutdown()
            removed = remove_leftover_shm(shm_before)
            print(
                f"[run_system] stopped in {time.monotonic() - stopping:.1f} s (node processes "
                f"{stopped_nodes - stopping:.1f} s); removed {len(removed)} leftover "
                "shared-memory files",
                file=sys.stderr,
                flush=True,
            )
    failed = group is not None and bool(group.failures)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
