"""Start a whole Path-SC system without a launch file (``scripts/run_system``).

Default: one process per node (19 for a 4x4 grid), each with one torch thread, their output
prefixed with the node's label, watched by a health monitor that reports a node that dies and,
with ``--restart``, starts it again. ``--single-process`` builds every node on one executor in
this process instead (less memory and start-up; one Python interpreter does all the work).

Ctrl-C (or ``--epochs N`` reached) stops every node with SIGINT, then SIGTERM and SIGKILL for
any that lingers, and removes the Fast DDS shared-memory files this run left in /dev/shm.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from pathsc_apps.system.composition import SystemParams
from pathsc_ros.environment import claim_domain_id, ros_environment

SHM = Path("/dev/shm")


def add_system_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--codec", default="path_sc", choices=("path_sc", "deit_sc", "mae_sc", "jpeg")
    )
    parser.add_argument("--snr-db", type=float, default=12.0)
    parser.add_argument(
        "--channel", default="awgn", choices=("ideal", "awgn", "rayleigh_block", "rayleigh_fast")
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--map-source",
        default="synthetic",
        help="'synthetic', 'topic' (tiles from /uav_<k>/image) or an image path",
    )
    parser.add_argument("--map-seed", type=int, default=0)
    parser.add_argument("--map-preset", default="rural", choices=("rural", "urban"))
    parser.add_argument("--grid-n", type=int, default=4)
    parser.add_argument("--delta", type=float, default=0.5, help="δ of epoch 0")
    parser.add_argument("--pacing", default="event", choices=("event", "rate"))
    parser.add_argument("--rate-hz", type=float, default=1.0)
    parser.add_argument(
        "--timeout-s",
        type=float,
        default=2.0,
        help="decoder: publish an incomplete map this long after its first tile",
    )


def system_params(args: argparse.Namespace) -> SystemParams:
    return SystemParams(
        grid_n=args.grid_n,
        codec=args.codec,
        delta=args.delta,
        map_source=args.map_source,
        map_seed=args.map_seed,
        map_preset=args.map_preset,
        channel_model=args.channel,
        snr_db=args.snr_db,
        seed=args.seed,
        decoder_timeout_s=args.timeout_s,
        pacing=args.pacing,
        rate_hz=args.rate_hz,
    )


def _ros_args(namespace: str, parameters: dict) -> list[str]:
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
    process: subprocess.Popen | None = None
    restarts: int = 0
    reader: threading.Thread | None = field(default=None, repr=False)

    def start(self, output_lock: threading.Lock) -> None:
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


class ProcessGroup:
    """The node processes of one system: start, watch, restart, stop."""

    def __init__(self, params: SystemParams, env: dict[str, str], restart: bool) -> None:
        self.restart = restart
        self.lock = threading.Lock()
        self.members = [
            ManagedProcess(label, [sys.executable, "-m", module, *_ros_args(ns, parameters)], env)
            for label, module, ns, parameters in params.processes()
        ]
        self.failures: list[str] = []

    def start(self) -> None:
        for member in self.members:
            member.start(self.lock)

    def watch(self) -> None:
        """Report nodes that died; restart them when asked to."""
        for member in self.members:
            if member.process is not None and not member.alive():
                code = member.process.returncode
                message = f"node {member.label} exited with code {code}"
                if message not in self.failures:
                    self.failures.append(message)
                    with self.lock:
                        print(f"[run_system] {message}", file=sys.stderr, flush=True)
                if self.restart:
                    member.restarts += 1
                    with self.lock:
                        print(
                            f"[run_system] restarting {member.label} (restart {member.restarts})",
                            file=sys.stderr,
                            flush=True,
                        )
                    member.start(self.lock)
                    self.failures.remove(message)
                else:
                    member.process = None

    def stop(self, grace_s: float = 10.0) -> None:
        running = [m for m in self.members if m.alive()]
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            for member in running:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(member.process.pid, sig)
            deadline = time.monotonic() + (grace_s if sig == signal.SIGINT else 3.0)
            while time.monotonic() < deadline and any(m.alive() for m in running):
                time.sleep(0.05)
            running = [m for m in running if m.alive()]
            if not running:
                break
        for member in self.members:
            if member.reader is not None:
                member.reader.join(timeout=2.0)


def shm_files_in_use() -> set[str]:
    """Shared-memory files some live process still maps or holds open."""
    used: set[str] = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            maps = (proc / "maps").read_text()
        except OSError:
            continue
        used.update(line.split()[-1] for line in maps.splitlines() if "/dev/shm/" in line)
        try:
            for fd in (proc / "fd").iterdir():
                target = os.readlink(fd)
                if target.startswith("/dev/shm/"):
                    used.add(target)
        except OSError:
            continue
    return used


def remove_leftover_shm(before: set[Path]) -> list[Path]:
    """Delete the Fast DDS files that appeared since ``before`` and nobody uses any more."""
    in_use = shm_files_in_use()
    removed = []
    for path in set(SHM.glob("*fastrtps*")) - before:
        if str(path) not in in_use:
            try:
                path.unlink()
                removed.append(path)
            except OSError:
                pass
    return removed


def child_environment(domain_id: int | None) -> dict[str, str]:
    env = ros_environment(domain_id=domain_id)
    env.update(
        OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PATHSC_TORCH_THREADS="1", PYTHONUNBUFFERED="1"
    )
    return env


class EpochWatcher:
    """A small node in the launcher that follows /ugv/plan_stats (progress and --epochs)."""

    def __init__(self, context: object) -> None:
        import rclpy
        from pathsc_msgs.msg import PlanStats

        from pathsc_ros.qos import LATEST

        self.node = rclpy.create_node("run_system_watcher", context=context)
        self.stats: list[PlanStats] = []
        self.node.create_subscription(PlanStats, "/ugv/plan_stats", self.stats.append, LATEST)


def main(argv: list[str] | None = None) -> int:
    from pathsc_ros.node_support import EXECUTOR_KINDS, make_executor

    parser = argparse.ArgumentParser(prog="scripts/run_system", description=__doc__.split("\n")[0])
    add_system_arguments(parser)
    parser.add_argument(
        "--single-process", action="store_true", help="all nodes on one executor in this process"
    )
    parser.add_argument(
        "--executor",
        choices=EXECUTOR_KINDS,
        default="events",
        help="executor of this process, which runs every node with --single-process "
        "(events: rclpy.experimental.EventsExecutor); node processes use the classic one",
    )
    parser.add_argument("--restart", action="store_true", help="restart nodes that die")
    parser.add_argument("--epochs", type=int, default=0, help="stop after N planned epochs")
    parser.add_argument("--max-seconds", type=float, default=0.0, help="stop after this long")
    parser.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ROS domain (default: ROS_DOMAIN_ID, else a free one is claimed)",
    )
    args = parser.parse_args(argv)
    if args.domain_id is None and "ROS_DOMAIN_ID" not in os.environ:
        args.domain_id = claim_domain_id(first=60, last=99)
    params = system_params(args)
    env = child_environment(args.domain_id)
    os.environ.update(env)
    shm_before = set(SHM.glob("*fastrtps*"))

    import rclpy

    context = rclpy.Context()
    rclpy.init(
        context=context,
        domain_id=int(env["ROS_DOMAIN_ID"]),
        signal_handler_options=rclpy.SignalHandlerOptions.NO,
    )
    executor = make_executor(context, args.executor)
    watcher = EpochWatcher(context)
    executor.add_node(watcher.node)
    group = None
    nodes = []
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    started = time.monotonic()
    print(
        f"[run_system] {params.uavs} UAVs, codec {params.codec}, {params.channel_model} "
        f"{params.snr_db} dB, domain {env['ROS_DOMAIN_ID']}, "
        f"{'single process' if args.single_process else 'one process per node'}",
        file=sys.stderr,
        flush=True,
    )
    try:
        if args.single_process:
            import torch

            from pathsc_apps.system.composition import node_factories

            torch.set_num_threads(1)
            for factory in node_factories(params, context):
                nodes.append(factory())
                executor.add_node(nodes[-1])
        else:
            group = ProcessGroup(params, env, args.restart)
            group.start()
        reported = 0
        last_watch = 0.0
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
            if group is not None and time.monotonic() - last_watch > 0.5:
                group.watch()
                last_watch = time.monotonic()
            for stats in watcher.stats[reported:]:
                print(
                    f"[run_system] epoch {stats.epoch}: {stats.tiles_received} tiles, "
                    f"{stats.data_volume_bits / 1e3:.1f} kb, path weight "
                    f"{stats.path_weight:.1f}, UGV {stats.ugv_ms:.1f} ms",
                    file=sys.stderr,
                    flush=True,
                )
            reported = len(watcher.stats)
            if args.epochs and reported >= args.epochs:
                break
            if args.max_seconds and time.monotonic() - started > args.max_seconds:
                break
    finally:
        if group is not None:
            group.stop()
        for node in nodes:
            node.destroy_node()
        watcher.node.destroy_node()
        executor.shutdown()
        context.try_shutdown()
        removed = remove_leftover_shm(shm_before)
        print(
            f"[run_system] stopped; removed {len(removed)} leftover shared-memory files",
            file=sys.stderr,
            flush=True,
        )
    failed = group is not None and bool(group.failures)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
