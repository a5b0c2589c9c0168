"""Help a person can use: every flag of every tool has help and shows its default, and
``--help`` loads neither torch nor rclpy (so it needs no ROS set-up and starts fast)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

# What each command line runs: a script file, or a module (the bash entry points exec these).
TOOLS = {
    "scripts/bench.py": ("path", "scripts/bench.py", []),
    "scripts/calibrate.py": ("path", "scripts/calibrate.py", []),
    "scripts/calibrate_link.py": ("path", "scripts/calibrate_link.py", []),
    "scripts/evaluate.py": ("path", "scripts/evaluate.py", []),
    "scripts/compare_streams.py": ("path", "scripts/compare_streams.py", []),
    "scripts/plan.py": ("path", "scripts/plan.py", []),
    "scripts/train.py": ("path", "scripts/train.py", []),
    "scripts/run_system": ("module", "pathsc_apps.system.launcher", []),
    "scripts/demo": ("module", "pathsc_apps.system.demo", []),
    "scripts/make_tile_bag": ("module", "pathsc_apps.system.bag_tools", ["make_tile_bag"]),
    "scripts/replay_bag": ("module", "pathsc_apps.system.bag_tools", ["replay_bag"]),
    "scripts/record_bag": ("module", "pathsc_apps.system.bag_tools", ["record_bag"]),
    "scripts/render_bag": ("module", "pathsc_apps.system.bag_tools", ["render_bag"]),
}

# Runs a tool up to its parse_args and reports its parser instead of parsing.
PROBE = """
import argparse, json, runpy, sys
kind, target, prefix = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
report = {}
def probe(self, args=None, namespace=None):
    report["prog"] = self.prog
    report["description"] = self.description or ""
    report["actions"] = [
        {"flags": a.option_strings, "dest": a.dest, "help": a.help, "required": a.required,
         "default": repr(a.default), "text": self.formatter_class("x")._get_help_string(a)}
        for a in self._actions if not isinstance(a, argparse._HelpAction)
    ]
    raise SystemExit(0)
argparse.ArgumentParser.parse_args = probe
sys.argv = [target, *prefix]
try:
    if kind == "path":
        sys.path.insert(0, "scripts")
        runpy.run_path(target, run_name="__main__")
    else:
        runpy.run_module(target, run_name="__main__")
except SystemExit:
    pass
report["heavy"] = sorted(m for m in ("torch", "rclpy") if m in sys.modules)
print(json.dumps(report))
"""


def _probe(tool: str) -> dict:
    return _probe_target(*TOOLS[tool])


def _probe_target(kind: str, target: str, prefix: list[str]) -> dict:
    result = subprocess.run(
        [sys.executable, "-c", PROBE, kind, target, json.dumps(prefix)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_every_flag_has_help_and_shows_its_default(tool):
    report = _probe(tool)
    assert report["prog"] == tool
    assert report["actions"], "the probe saw no parser"
    for action in report["actions"]:
        assert action["help"], f"{tool} {action['flags'] or action['dest']} has no help"
        shows_default = "(default: %(default)s)" in action["text"]
        # Nothing worth showing (none, a switch, an empty string), or the help states it
        trivial = (
            action["required"]
            or not action["flags"]
            or action["default"] in ("None", "False", "''")
            or "(default:" in action["help"]
        )
        assert shows_default != trivial, f"{tool} {action['flags']}: default shown {shows_default}"
    assert "``" not in report["description"] and ":mod:" not in report["description"]


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_help_loads_neither_torch_nor_rclpy(tool):
    assert _probe(tool)["heavy"] == []


def test_the_probe_sees_a_missing_help_text(tmp_path):
    """Control case: a parser with an undocumented flag is caught."""
    script = tmp_path / "tool.py"
    script.write_text(
        "import argparse\n"
        "p = argparse.ArgumentParser(prog='tool')\n"
        "p.add_argument('--bare', type=int, default=3)\n"
        "p.parse_args()\n"
    )
    (action,) = _probe_target("path", str(script), [])["actions"]
    assert action["flags"] == ["--bare"] and action["help"] is None


def test_help_prints_defaults_and_exits_zero():
    result = subprocess.run(
        [str(ROOT / "scripts" / "run_system"), "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0
    assert "--snr-db SNR_DB" in result.stdout and "(default: 12.0)" in result.stdout
    assert "``" not in result.stdout


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--map-source", "/nonexistent/map.png"], "map_source '/nonexistent/map.png': no such"),
        (["--uav-ids", "0-16"], "--uav-ids: '0-16' is outside the fleet's UAVs 0-15"),
        (["--uav-ids", "two"], "--uav-ids: 'two' is not a UAV id or a range like 0-7"),
        (["--role", "drone"], "argument --role: invalid choice: 'drone'"),
        (["--namespace", "fleet a"], "namespace 'fleet a': 'fleet a' is not a ROS name token"),
    ],
)
def test_run_system_refuses_bad_arguments_in_one_line_before_any_node(flags, message):
    started = time.monotonic()
    result = subprocess.run(
        [str(ROOT / "scripts" / "run_system"), *flags],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2 and message in result.stderr
    assert "Traceback" not in result.stderr and "[run_system]" not in result.stderr
    assert time.monotonic() - started < 30  # no node started: torch was never loaded


def test_roles_split_the_nodes_between_hosts():
    from pathsc.config import SystemConfig
    from pathsc_apps.system.roles import nodes_for_role, parse_uav_ids

    config = SystemConfig()
    labels = {role: [s.label for s in nodes_for_role(config, role)] for role in ("uav", "ugv")}
    assert labels["ugv"] == ["ugv_planner", "ugv_decoder", "channel_sim"]
    assert labels["uav"] == [f"uav_{k}" for k in range(16)]
    assert len(nodes_for_role(config, "all")) == 19
    half = nodes_for_role(config, "uav", parse_uav_ids("0-3,8", 16))
    assert [s.parameters["uav_id"] for s in half] == [0, 1, 2, 3, 8]
    assert parse_uav_ids("", 4) == frozenset(range(4))
    with pytest.raises(ValueError, match="role must be one of all, uav, ugv, not 'car'"):
        nodes_for_role(config, "car")
    fleet = {s.label: s.namespace for s in nodes_for_role(config.replace(namespace="fleet_a"))}
    assert fleet["ugv_planner"] == "/fleet_a" and fleet["uav_7"] == "/fleet_a/uav_7"
    assert {s.namespace for s in nodes_for_role(config)} >= {"/", "/uav_0"}


def test_bag_topics_map_into_a_system_namespace():
    from pathsc_ros.names import resolve, system_topic

    assert system_topic("fleet_a", "/ugv/path") == "/fleet_a/ugv/path"
    assert system_topic("/site/fleet_a", "/uav_3/image") == "/site/fleet_a/uav_3/image"
    assert system_topic("", "/ugv/path") == "/ugv/path"
    assert system_topic("fleet_a", "/diagnostics") == "/diagnostics"  # global by convention
    assert resolve("/", "ugv/plan_stats") == "/ugv/plan_stats"


def test_restarts_back_off_exponentially_and_give_up_with_the_reason():
    from pathsc_apps.system.launcher import ProcessGroup
    from pathsc_apps.system.roles import NodeSpec

    group = ProcessGroup([NodeSpec("crasher", "x", "/", {})], {}, True, 3, restart_delay_s=0.05)
    (member,) = group.members
    member.command = [sys.executable, "-c", "import sys; sys.exit(3)"]
    group.start()
    delays = []  # how long after each death the group schedules the restart
    deadline = time.monotonic() + 30
    while not group.gave_up and time.monotonic() < deadline:
        due = member.restart_at
        group.watch()
        if member.restart_at is not None and due is None:
            delays.append(member.restart_at - time.monotonic())
        time.sleep(0.002)
    assert group.gave_up == (
        "giving up: crasher died 4 times in a row (last exit code 3); see its output above"
    )
    assert member.restarts == 3 and np.allclose(delays, [0.05, 0.1, 0.2], atol=0.01), delays
    assert group.all_down()


def test_without_restart_a_dead_node_leaves_the_group_down():
    from pathsc_apps.system.launcher import ProcessGroup
    from pathsc_apps.system.roles import NodeSpec

    group = ProcessGroup([NodeSpec("crasher", "x", "/", {})], {}, False)
    group.members[0].command = [sys.executable, "-c", "raise SystemExit(1)"]
    group.start()
    deadline = time.monotonic() + 30
    while not group.all_down() and time.monotonic() < deadline:
        group.watch()
        time.sleep(0.01)
    assert group.failures == ["node crasher exited with code 1"] and not group.gave_up


def test_a_stop_names_the_node_that_ignores_sigint_and_sigterm_ends_it(tmp_path, capsys):
    from pathsc_apps.system.launcher import ProcessGroup
    from pathsc_apps.system.roles import NodeSpec

    # Each child sets its SIGINT disposition, as rclpy.init does in a real node: a runner
    # started in the background ("cmd &" in a script) passes SIGINT on ignored, and a plain
    # Python child would then ignore it too, and a stop would hang on it.
    node = (
        "import pathlib, signal, sys, time\n"
        "polite = sys.argv[2] == 'polite'\n"
        "signal.signal(signal.SIGINT, signal.default_int_handler if polite else signal.SIG_IGN)\n"
        "pathlib.Path(sys.argv[1]).touch()\n"
        "time.sleep(60)\n"
    )
    labels = ("stubborn", "polite")
    group = ProcessGroup([NodeSpec(label, "x", "/", {}) for label in labels], {}, False)
    for member in group.members:
        member.command = [sys.executable, "-c", node, str(tmp_path / member.label), member.label]
    group.start()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all((tmp_path / n).exists() for n in labels):
        time.sleep(0.02)
    assert all((tmp_path / label).exists() for label in labels)  # both are up
    group.stop(grace_s=5.0)
    said = [line for line in capsys.readouterr().err.splitlines() if "[run_system]" in line]
    assert said == ["[run_system] stubborn still running 5 s after SIGINT"]
    stubborn, polite = (member.process.returncode for member in group.members)
    assert stubborn == -signal.SIGTERM and polite == -signal.SIGINT  # not SIGKILL's -9


@pytest.mark.parametrize("stuck", [True, False], ids=["stuck", "in_time"])
def test_a_stop_that_outlasts_its_limit_dumps_the_stacks_and_exits_1(stuck):
    body = "time.sleep(30)" if stuck else "time.sleep(0.1)"
    code = (
        "import time\n"
        "from pathsc_apps.system.launcher import exit_if_stuck\n"
        "with exit_if_stuck(2.0):\n"
        f"    {body}\n"
        "time.sleep(2.5)\n"  # past the limit, outside the body: the watchdog is cancelled
    )
    started = time.monotonic()
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    if stuck:
        assert result.returncode == 1 and time.monotonic() - started < 20
        assert "Timeout (0:00:02)!" in result.stderr and 'File "<string>", line 4' in result.stderr
    else:
        assert result.returncode == 0 and result.stderr == ""


def test_bag_tools_refuse_an_existing_out_in_one_line(tmp_path):
    for tool in ("make_tile_bag", "record_bag"):
        result = subprocess.run(
            [str(ROOT / "scripts" / tool), str(tmp_path)], capture_output=True, text=True
        )
        assert result.returncode == 2, tool
        assert result.stderr == f"{tool}: {tmp_path} exists already; not overwriting it\n"


@pytest.mark.ros
def test_sigterm_stops_a_replay_with_its_summary_and_no_traceback(tmp_path):
    from pathsc.maps import generate_map
    from pathsc_ros.bags import write_tile_bag

    write_tile_bag(tmp_path / "tiles", [generate_map(600, seed=1).image], grid_n=2)
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}
    env["ROS_DOMAIN_ID"] = "231"  # nobody subscribes there: the replay waits for discovery
    replay = subprocess.Popen(
        [str(ROOT / "scripts" / "replay_bag"), str(tmp_path / "tiles")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    # SIGTERM once it is waiting (its handlers are installed by then), not after a fixed
    # sleep: a slow start would otherwise take the signal's default action, with no summary.
    before = []  # anything the start prints first (a library's warning) is kept for the message
    for line in replay.stderr:  # ends at EOF if the replay exits without waiting
        if line.startswith("replay_bag: waiting up to 10 s for a subscriber to /"):
            break
        before.append(line)
    else:
        pytest.fail(f"the replay exited without waiting for a subscriber: {''.join(before)}")
    replay.send_signal(signal.SIGTERM)
    out, err = replay.communicate(timeout=30)
    assert "Traceback" not in err, err
    assert "published 0 messages" in out


@pytest.mark.parametrize(
    ("command", "message"),
    [
        (["demo", "--epochs", "0"], "scripts/demo: error: argument --epochs: '0' is outside"),
        (["make_tile_bag", "OUT", "--epochs", "0"], "argument --epochs: '0' is outside [1,"),
        (["make_tile_bag", "OUT", "--period-s", "-1"], "--period-s: '-1' is outside [0.001,"),
        (["make_tile_bag", "OUT", "--map-file", "/nonexistent.png"], "no such image file"),
        (["replay_bag", "BAG", "--rate", "0"], "argument --rate: '0' is outside [0.001, 1000]"),
        (["render_bag", "/nonexistent", "OUT"], "render_bag: bag /nonexistent not found"),
        (
            ["record_bag", "OUT", "--topics", "/ugv/pathh"],
            "no publisher with an installed type for ['/ugv/pathh'] on ROS domain",
        ),
        (["evaluate.py", "--workers", "99"], "argument --workers: '99' is outside [1, 64]"),
        (["evaluate.py", "--extensions", "path_sc_x"], "unknown extensions ['path_sc_x']"),
        (["evaluate.py", "--sampler-stream", "-1"], "--sampler-stream: '-1' is outside [0,"),
        (["run_system", "--snr-db", "99"], "argument --snr-db: '99' must be in [-30, 60]"),
    ],
    ids=lambda value: value if isinstance(value, str) else "-".join(value[:2]),
)
def test_a_bad_argument_is_one_line_with_exit_status_2(tmp_path, command, message):
    """What a user sees for a mistake: one line that names it, no usage block, no traceback."""
    tool, *flags = command
    flags = [str(tmp_path / f) if f in ("OUT", "BAG") else f for f in flags]
    result = subprocess.run(
        [str(ROOT / "scripts" / tool), *flags], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2, result.stderr
    # A tool that joined the domain to look for a topic's publishers first says which domain
    said = [line for line in result.stderr.splitlines() if not DOMAIN_LINE.match(line)]
    assert len(said) == 1 and message in said[0], result.stderr
    assert not (tmp_path / "OUT").exists()


DOMAIN_LINE = re.compile(r"^\w+: ROS domain \d+ \((ROS_DOMAIN_ID|the default; .*)\)$")


@pytest.mark.parametrize("tool", ["run_system", "record_bag", "foxglove_bridge"])
def test_help_states_each_default_once_and_none_empty(tool):
    shown = subprocess.run(
        [str(ROOT / "scripts" / tool), "--help"], capture_output=True, text=True, timeout=60
    )
    assert shown.returncode == 0, shown.stderr
    text = " ".join(shown.stdout.split())
    assert "(default: )" not in text
    # Every flag's help is one sentence with at most one default: never two in a row
    assert not re.search(r"\(default: [^)]*\) \(default:", text)
    assert "(default: the root)" in text or tool == "foxglove_bridge"
