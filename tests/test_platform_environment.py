"""The DDS environment is set by default and actually in force in a ROS process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from pathsc_ros.environment import (
    APP_DOMAINS,
    DEFAULT_DOMAIN_ID,
    FASTDDS_NETWORK_PROFILE,
    FASTDDS_PROFILE,
    TEST_DOMAINS,
    claim_domain_id,
    ros_environment,
    rtps_ports,
)

PROBE = Path(__file__).parent / "peers" / "dds_probe.py"
FASTDDS_NS = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def _metatraffic_multicast_port(domain_id: int) -> int:
    # RTPS well-known port: PB + DG * domain + d0 (7400 + 250 * domain + 0).
    return rtps_ports(domain_id).start


def _probe(env: dict[str, str]) -> dict:
    # A domain of its own: in a shared one the probe would also map the segments of the
    # participants it discovers (this worker's, with the 32 MB profile) and prove nothing.
    env = {**env, "ROS_DOMAIN_ID": str(claim_domain_id())}
    result = subprocess.run(
        [sys.executable, str(PROBE)], env=env, capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_defaults_keep_dds_on_loopback_with_the_project_profile():
    env = ros_environment(base={})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]) == FASTDDS_PROFILE


def test_user_settings_win_over_defaults_and_domain_override_is_checked():
    env = ros_environment(base={"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, domain_id=12)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    # Beyond one host, the profile without the loopback whitelist.
    assert Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]) == FASTDDS_NETWORK_PROFILE
    assert env["ROS_DOMAIN_ID"] == "12"
    with pytest.raises(ValueError, match="domain id"):
        ros_environment(base={}, domain_id=233)


def test_profile_sets_a_32_mb_shared_memory_segment():
    root = ET.parse(FASTDDS_PROFILE).getroot()
    sizes = [int(e.text) for e in root.iterfind(".//p:segment_size", FASTDDS_NS)]
    assert sizes == [32 * 1024 * 1024]


def test_domain_claims_are_exclusive_across_processes():
    mine = claim_domain_id()
    # Other test workers and launchers hold domains too: the child scans a range that starts
    # at ours and must skip it, whatever else is taken.
    code = (
        "from pathsc_ros.environment import claim_domain_id; "
        f"print(claim_domain_id(first={mine}, last={mine} + 50))"
    )
    other = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=30, check=True
    )
    assert mine < int(other.stdout) <= mine + 50
    # And a range holding only ours is refused, with the range in the message.
    only_mine = code.replace(f"last={mine} + 50", f"last={mine}")
    refused = subprocess.run([sys.executable, "-c", only_mine], capture_output=True, text=True)
    assert refused.returncode != 0
    assert f"every ROS domain id in [{mine}, {mine}] is held by another process" in refused.stderr


def test_localhost_discovery_and_profile_are_in_force_in_a_ros_process():
    report = _probe(dict(os.environ))
    domain_id = report["domain_id"]
    assert report["discovery_range"] == "LOCALHOST"
    # No socket on the discovery multicast port: nothing is announced beyond loopback.
    assert _metatraffic_multicast_port(domain_id) not in report["udp_ports"]
    assert max(report["shm_segment_bytes"]) >= 32 * 1024 * 1024


def test_the_probe_sees_the_default_segment_without_the_profile():
    # Control for the check above: Fast DDS's own default segment is far below 32 MB.
    env = {k: v for k, v in os.environ.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    report = _probe(env)
    assert max(report["shm_segment_bytes"]) < 32 * 1024 * 1024


def _rtps_sockets_off_loopback(report: dict) -> list:
    """Sockets on the domain's RTPS ports (where peers send: 7400 + 250 * domain + 0..249)
    bound anywhere but 127.0.0.1. The participant's sockets on ephemeral ports are not among
    them while the domain's ports lie below the ephemeral range (the test below)."""
    ports = rtps_ports(report["domain_id"])
    return [
        (address, port)
        for address, port in report["udp_sockets"]
        if port in ports and address != "127.0.0.1"
    ]


def test_every_domain_a_process_claims_keeps_its_ports_below_the_ephemeral_range():
    """A participant also holds sockets on ephemeral ports (on 0.0.0.0 and each interface):
    in a domain whose RTPS ports lie in the ephemeral range, one of them was seen on 33908,
    inside domain 106's ports, and another process's could take a port the domain needs."""
    first_ephemeral = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    tests, apps = (set(range(first, last + 1)) for first, last in (TEST_DOMAINS, APP_DOMAINS))
    assert not tests & apps
    assert max(rtps_ports(d).stop for d in tests | apps | {DEFAULT_DOMAIN_ID}) <= first_ephemeral
    assert rtps_ports(106).start >= first_ephemeral  # the control: the range tests used before


def test_every_port_a_participant_listens_on_is_bound_to_loopback():
    report = _probe(dict(os.environ))
    assert report["udp_sockets"] and _rtps_sockets_off_loopback(report) == []


def test_without_the_whitelist_the_listening_ports_are_bound_beyond_loopback():
    # Control for the check above: the network profile binds its unicast ports on 0.0.0.0.
    report = _probe({**os.environ, "FASTRTPS_DEFAULT_PROFILES_FILE": str(FASTDDS_NETWORK_PROFILE)})
    assert ("0.0.0.0", _metatraffic_multicast_port(report["domain_id"]) + 11) in (
        _rtps_sockets_off_loopback(report)
    )


def test_the_fast_dds_of_the_jazzy_wheels_has_no_dds_security():
    """DDS Security (SROS2) needs Fast DDS built with its security plugins, which register as
    builtin.PKI-DH, builtin.Access-Permissions and builtin.AES-GCM-GMAC. The libfastrtps of the
    ros-jazzy wheels holds none of those names, and its log text says security is disabled.
    README, 'Security': what a deployment does instead. When a wheel ships them, this fails:
    then wire up a keystore."""
    (library,) = Path(sys.prefix, "lib").glob("libfastrtps.so.*.*.*")
    binary = library.read_bytes()
    assert b"Received PID_PERMISSIONS_TOKEN but security is disabled" in binary  # searchable
    for plugin in (b"builtin.PKI-DH", b"builtin.Access-Permissions", b"builtin.AES-GCM-GMAC"):
        assert plugin not in binary, plugin
