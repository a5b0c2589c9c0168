"""scripts/run_system, the launcher: both process layouts, signals, SIGKILL, leftovers and
restarts."""

from __future__ import annotations

import contextlib
import functools
import os
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[1]


def _run_system(*flags: str, max_seconds: float = 150) -> list[str]:
    """run_system with JPEG over an ideal code, which never fails on AWGN: every tile of
    every epoch must arrive unless a node is missing."""
    common = ["--codec", "jpeg", "--digital-link", "capacity_bound"]
    return [
        str(ROOT / "scripts" / "run_system"),
        *common,
        "--max-seconds",
        str(max_seconds),
        *flags,
    ]


# What the launcher's signal and restart handling is tested on: 4 UAVs (of the usual 375 px
# tiles) and the UGV's 3 nodes, 7 processes. Starting 19 node processes was most of these
# tests' time and CPU; the whole 19-process system has a test of its own.
SMALL_FLEET = ("--grid-n", "2", "--map-size", "750")
SMALL_FLEET_NODES = 4 + 3


def _launcher_env() -> dict[str, str]:
    """This test process's own domain (conftest): the launcher joins ROS_DOMAIN_ID, as
    every tool does."""
    return dict(os.environ)


def _no_leftovers(before: set[str]) -> None:
    leftovers = subprocess.run(
        ["pgrep", "-f", "uav_encoder_node --ros-args"], capture_output=True, text=True
    )
    assert leftovers.stdout.strip() == ""
    # Files other tests' live participants hold are theirs; nothing of ours may be left over.
    from pathsc_apps.system.launcher import shm_files_in_use

    in_use = shm_files_in_use()
    leftover = [
        p
        for p in Path("/dev/shm").glob("fastrtps_*")
        if p.name not in before and str(p) not in in_use and "port" not in p.name
    ]
    assert leftover == []


def test_run_system_single_process_runs_its_epochs_and_cleans_up(exclusive_launcher):
    before = {p.name for p in Path("/dev/shm").glob("*fastrtps*")}
    result = subprocess.run(
        _run_system("--single-process", "--epochs", "5"),
        capture_output=True,
        text=True,
        timeout=200,
        env=_launcher_env(),
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "single process" in result.stderr
    # Every node is built before the executor spins; a loaded machine may still time out
    # epoch 0 on a UAV whose first encode ran late.
    planned = _epochs(result.stderr.splitlines())
    assert sorted(planned) == [0, 1, 2, 3, 4], planned
    first = min((e for e, tiles in planned.items() if tiles == 16), default=99)
    assert first <= 2 and all(planned[e] == 16 for e in range(first, 5)), planned
    assert "exited with code" not in result.stderr
    _no_leftovers(before)


def test_run_system_one_process_per_node_closes_the_loop_and_cleans_up(exclusive_launcher):
    """19 processes, each loading torch: UAVs that are still loading join at the running
    epoch (on a loaded machine they trickled in over many epochs), so the test waits for the
    first epoch with all 16 tiles; every later epoch has all of them, and no node exits."""
    before = {p.name for p in Path("/dev/shm").glob("*fastrtps*")}
    running = _Launcher()

    def complete_and_two_more() -> bool:
        planned = _epochs(running.lines)
        complete = [e for e, tiles in planned.items() if tiles == 16]
        return bool(complete) and max(planned) >= min(complete) + 2

    try:
        assert running.wait_for(complete_and_two_more, 150), "".join(running.lines[-20:])
    finally:
        running.stop(signal.SIGINT)
    assert running.process.returncode == 0, "".join(running.lines[-20:])
    assert any("one process per node" in line for line in running.lines)
    planned = _epochs(running.lines)
    first = min(e for e, tiles in planned.items() if tiles == 16)
    assert all(tiles == 16 for e, tiles in planned.items() if e >= first), planned
    assert not any("exited with code" in line for line in running.lines)
    _no_leftovers(before)


class _Launcher:
    """``scripts/run_system`` in the background, its stderr collected line by line."""

    def __init__(self, *flags: str, max_seconds: float = 150) -> None:
        self.process = subprocess.Popen(
            _run_system(*flags, max_seconds=max_seconds),
            stderr=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            text=True,
            env=_launcher_env(),
        )
        self.lines: list[str] = []
        self.reader = threading.Thread(
            target=lambda: self.lines.extend(self.process.stderr), daemon=True
        )
        self.reader.start()

    def wait_for(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self.process.poll() is None:
            if predicate():
                return True
            time.sleep(0.1)
        return predicate()

    def wait_for_a_plan(self) -> None:
        assert self.wait_for(lambda: bool(_epochs(self.lines)), 150), "".join(self.lines[-20:])

    def stop(self, stop_signal: int) -> None:
        if self.process.poll() is None:
            self.process.send_signal(stop_signal)
        try:
            self.process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=30)
            self.reader.join(timeout=5)
            raise AssertionError(
                "the launcher did not stop within 60 s; its last lines:\n"
                + "".join(self.lines[-30:])
            ) from None
        self.reader.join(timeout=5)


def _node_processes() -> list[str]:
    """PIDs of node processes any launcher started (python -m <package>_node --ros-args)."""
    found = subprocess.run(["pgrep", "-f", "_node --ros-args"], capture_output=True, text=True)
    return found.stdout.split()


@pytest.mark.parametrize("stop_signal", [signal.SIGHUP, signal.SIGTERM], ids=["hup", "term"])
def test_a_signal_to_the_launcher_stops_every_node_and_cleans_up(exclusive_launcher, stop_signal):
    """SIGHUP is what closing the terminal sends; SIGTERM what a process manager sends."""
    running = _Launcher(*SMALL_FLEET)
    try:
        running.wait_for_a_plan()
        assert len(_node_processes()) == SMALL_FLEET_NODES  # the control: they are running
    finally:
        running.stop(stop_signal)
    assert running.process.returncode == 0, "".join(running.lines[-20:])
    assert any("[run_system] stopped in" in line and "removed" in line for line in running.lines)
    assert _node_processes() == []


def test_sigkill_of_the_launcher_leaves_no_node_running_within_2_s(exclusive_launcher):
    running = _Launcher(*SMALL_FLEET)
    try:
        running.wait_for_a_plan()
        assert len(_node_processes()) == SMALL_FLEET_NODES
        running.process.kill()  # no handler runs: only the kernel's parent-death signal
        deadline = time.monotonic() + 2.0
        while _node_processes() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _node_processes() == []
    finally:
        running.stop(signal.SIGKILL)
        for pid in _node_processes():  # never leave a stray node to later tests
            with contextlib.suppress(ProcessLookupError):
                os.kill(int(pid), signal.SIGKILL)


def _inode(path: Path) -> int | None:
    try:
        return path.stat().st_ino
    except FileNotFoundError:
        return None


def test_the_next_run_reclaims_the_segments_of_a_killed_single_process_run(exclusive_launcher):
    from pathsc_apps.system.launcher import shm_files_in_use, shm_files_of

    running = _Launcher("--single-process")
    running.wait_for_a_plan()
    # The killed run's own files, by what its one process held. Not "new since the start":
    # the other worker's participants come and go meanwhile, and a file of theirs idle at the
    # kill can be in use again, and rightly kept, when the next run looks (the likely cause
    # of a fresh-clone CI failure).
    held = {Path(p) for p in shm_files_of(running.process.pid) if "fastrtps" in p}
    running.stop(signal.SIGKILL)  # no clean-up at all
    in_use = shm_files_in_use()
    # By inode: the next run, likely on the same domain, makes its port files under the
    # names it reclaimed.
    inodes = {p: _inode(p) for p in held if str(p) not in in_use}
    left = {p: inode for p, inode in inodes.items() if inode is not None}
    assert left, "the killed run left no segment behind: nothing to reclaim"
    for path in left:  # as if the crash were a minute old
        os.utime(path, (time.time() - 60, time.time() - 60))
    result = subprocess.run(
        _run_system("--single-process", "--epochs", "1"),
        capture_output=True,
        text=True,
        timeout=200,
        env=_launcher_env(),
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "reclaimed" in result.stderr
    kept = [p for p, inode in left.items() if _inode(p) == inode]
    assert kept == [], f"{len(kept)} of the killed run's {len(left)} files were kept"


def _epochs(lines: list[str]) -> dict[int, int]:
    """{epoch: tiles received} from run_system's progress lines."""
    found = (re.search(r"\] epoch (\d+): (\d+) tiles", line) for line in lines)
    return {int(m.group(1)): int(m.group(2)) for m in found if m}


def test_run_system_restarts_a_killed_uav_and_it_rejoins_the_loop(exclusive_launcher):
    """kill -9 of one UAV process under --restart: the launcher says so, starts it again, and
    a later epoch has all 4 tiles again (the new process rejoined the running epochs)."""
    running = _Launcher(*SMALL_FLEET, "--restart", "--timeout-s", "1.0", max_seconds=240)
    lines, wait_for = running.lines, running.wait_for
    try:
        # Epoch 0 may miss a UAV still loading torch: wait for the first complete map.
        assert wait_for(lambda: 4 in _epochs(lines).values(), 150), "".join(lines[-20:])
        victim = subprocess.run(
            ["pgrep", "-f", "uav_encoder_node --ros-args -r __ns:=/uav_2 "],
            capture_output=True,
            text=True,
        ).stdout.split()
        assert len(victim) == 1, victim
        os.kill(int(victim[0]), signal.SIGKILL)
        assert wait_for(lambda: any("restarting uav_2 (restart 1)" in ln for ln in lines), 30)
        restarted_at = next(i for i, ln in enumerate(lines) if "restarting uav_2" in ln)
        planned_before = max(_epochs(lines[:restarted_at]))
        # An epoch two past the last one reported before the restart cannot have been sent
        # by the killed process: all 4 tiles in it mean the new uav_2 rejoined.
        assert wait_for(
            lambda: any(
                epoch >= planned_before + 2 and tiles == 4
                for epoch, tiles in _epochs(lines[restarted_at + 1 :]).items()
            ),
            60,
        ), "".join(lines[-20:])
        assert 3 in _epochs(lines).values()  # the kill did cost its tile for a while
        assert any("node uav_2 exited with code -9" in line for line in lines)
    finally:
        running.stop(signal.SIGINT)
    assert running.process.returncode == 0, "".join(lines[-30:])


def _call(executor, send, node_name: str, attempts: int = 3, timeout_s: float = 20.0):
    """The response to ``send()``'s request, sent up to ``attempts`` times, each answer
    awaited ``timeout_s``; fails naming the node that never answered."""
    for _ in range(attempts):
        future = send()
        executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if future.done():
            return future.result()
    raise AssertionError(f"{node_name} did not answer {attempts} requests of {timeout_s:g} s")


def _parameters(executor, node, names: tuple[str, ...]) -> dict[str, dict[str, object]]:
    """Each Path-SC node's values of ``names`` (those it declares), read through its
    parameter services as any ROS tool would."""
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    found: dict[str, dict[str, object]] = {}
    for name, namespace in node.get_node_names_and_namespaces():
        if name not in ("uav_encoder", "ugv_planner", "ugv_decoder", "channel_sim"):
            continue
        full = f"{namespace.rstrip('/')}/{name}"
        client = AsyncParameterClient(node, full)
        assert client.wait_for_services(timeout_sec=20.0), full
        # A request sent as soon as the service is discovered can lose its response while
        # the server has not yet matched this client's response reader (a DDS discovery
        # race, likelier on a loaded machine): each call is sent again, a bounded number
        # of times.
        listed = _call(executor, functools.partial(client.list_parameters, list(names), 1), full)
        declared = [n for n in listed.result.names if n in names]
        got = _call(executor, functools.partial(client.get_parameters, declared), full)
        found[full] = {
            n: parameter_value_to_python(v) for n, v in zip(declared, got.values, strict=True)
        }
    return found


@pytest.mark.parametrize("layout", [(), ("--single-process",)], ids=["processes", "single"])
def test_ros_args_after_the_launchers_own_reach_every_node(
    exclusive_launcher, ros_context, executor, tmp_path, layout
):
    """-p, --params-file and -r after --ros-args, as on a node started by hand; a -p wins
    over the launcher's flag of the same setting. (--log-level has its own test: rcl's debug
    flood from every process kept a UAV from answering its parameter services on a loaded
    machine.)"""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    from pathsc_ros.qos import DIAGNOSTICS_QOS

    params = tmp_path / "params.yaml"
    params.write_text("/**:\n  ros__parameters:\n    kappa: 3.5\n")
    flags = ["--tau-min", "0.3", "--ros-args", "-p", "tau_min:=0.2", "--params-file"]
    flags += [str(params), "-r", "/diagnostics:=/fleet_diagnostics"]
    node = rclpy.create_node("ros_args_probe", context=ros_context)
    executor.add_node(node)
    heard: dict[str, list] = {"/fleet_diagnostics": [], "/diagnostics": []}
    for topic, received in heard.items():
        node.create_subscription(DiagnosticArray, topic, received.append, DIAGNOSTICS_QOS)
    running = _Launcher(*SMALL_FLEET, *layout, *flags)
    try:
        running.wait_for_a_plan()
        values = _parameters(executor, node, ("tau_min", "kappa"))
        deadline = time.monotonic() + 10
        while not heard["/fleet_diagnostics"] and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
    finally:
        running.stop(signal.SIGINT)
    assert running.process.returncode == 0, "".join(running.lines[-20:])
    uavs = [n for n in values if n.endswith("/uav_encoder")]
    planners = [n for n in values if n.endswith("/ugv_planner")]
    assert len(uavs) == 4 and len(planners) == 1, sorted(values)
    for name in uavs:
        assert values[name] == {"tau_min": 0.2}, name
    assert values[planners[0]] == {"tau_min": 0.2, "kappa": 3.5}
    # The remap moved every node's diagnostics; nothing is left on the old topic
    assert heard["/fleet_diagnostics"] and not heard["/diagnostics"]

    # Nothing at debug level unless asked for (the control of the test below)
    assert not any("[DEBUG]" in line and "[rcl]" in line for line in running.lines)


def test_a_log_level_after_ros_args_reaches_every_node(exclusive_launcher):
    """rcl's debug log, off by default, from every node process (each process's lines
    carry its label)."""
    running = _Launcher(*SMALL_FLEET, "--ros-args", "--log-level", "rcl:=debug")
    try:
        running.wait_for_a_plan()
    finally:
        running.stop(signal.SIGINT)
    assert running.process.returncode == 0, "".join(running.lines[-20:])
    debug = [line for line in running.lines if "[DEBUG]" in line and "[rcl]" in line]
    labels = {line.split("]")[0].lstrip("[") for line in debug}
    assert {"uav_0", "uav_1", "uav_2", "uav_3", "channel_sim", "ugv_decoder"} <= labels
    assert "ugv_planner" in labels
