"""The DDS environment every Path-SC process runs with.

Set before ``rclpy.init``: Fast DDS reads these when the participant is created.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import IO

FASTDDS_PROFILE = Path(__file__).with_name("fastdds_profile.xml")  # loopback only
FASTDDS_NETWORK_PROFILE = Path(__file__).with_name("fastdds_profile_network.xml")
# Across hosts over a lossy radio: UDP only, 1400-byte fragments, 5 ms heartbeats (see the file).
FASTDDS_DEPLOYMENT_PROFILE = Path(__file__).with_name("fastdds_profile_deployment.xml")
DDS_PROFILES = {
    "loopback": FASTDDS_PROFILE,
    "network": FASTDDS_NETWORK_PROFILE,
    "deployment": FASTDDS_DEPLOYMENT_PROFILE,
}
# Every tool and node uses ROS_DOMAIN_ID when it is set, and otherwise ROS 2's own default,
# so that run_system, the bag tools, a node started by hand and a user's own rclpy script
# all meet on one domain. Tests and the scripts that start a system of their own (the demo,
# the benches, the ROS check) claim a free domain instead (claim_domain_id).
DEFAULT_DOMAIN_ID = 0
# Fast DDS gives domain d the ports 7400 + 250 d and up: above 232 they pass 65535.
MAX_DOMAIN_ID = 232
# Domains a process claims for itself (claim_domain_id): tests, and the scripts that start a
# system of their own (run_system, the demo, the system and soak benches, the ROS check).
# Every one keeps its RTPS ports (rtps_ports) below Linux's ephemeral range, which starts at
# 32768: above it a socket's ephemeral port can land on a domain's port (a test's participant
# was found holding 0.0.0.0:33908, an ephemeral port, inside domain 106's range). ROS 2's
# advice for Linux is a domain in 0-101 for the same reason.
TEST_DOMAINS = (11, 56)
APP_DOMAINS = (60, 99)

# Defaults, not overrides: a user deploying on real hosts sets
# ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (and their own profile) in the environment.
_DEFAULTS = {
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
}


class DomainError(ValueError):
    """A ROS domain id that is not one: not an integer, or past Fast DDS's ports."""


def check_domain_id(domain_id: int) -> int:
    if not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise DomainError(
            f"ROS domain id must be in [0, {MAX_DOMAIN_ID}] (Fast DDS runs out of ports above "
            f"{MAX_DOMAIN_ID}), got {domain_id}"
        )
    return domain_id


def domain_from(env: Mapping[str, str] | None = None) -> tuple[int, str]:
    """The ROS domain a process on ``env`` (default: ``os.environ``) joins, and where it
    comes from (``ROS_DOMAIN_ID`` or the default); a bad ``ROS_DOMAIN_ID`` raises
    :class:`DomainError`."""
    text = (os.environ if env is None else env).get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return DEFAULT_DOMAIN_ID, "the default; set ROS_DOMAIN_ID for another"
    try:
        value = int(text)
    except ValueError:
        raise DomainError(
            f"ROS_DOMAIN_ID={text!r} is not a domain id: expected an integer in "
            f"[0, {MAX_DOMAIN_ID}]"
        ) from None
    try:
        return check_domain_id(value), "ROS_DOMAIN_ID"
    except DomainError as error:
        raise DomainError(f"ROS_DOMAIN_ID={text}: {error}") from None


def describe_domain(env: Mapping[str, str] | None = None) -> str:
    """``ROS domain 0 (the default; ...)``: what a tool says at start."""
    domain, source = domain_from(env)
    return f"ROS domain {domain} ({source})"


def ros_environment(
    base: Mapping[str, str] | None = None,
    domain_id: int | None = None,
    profile: str | None = None,
) -> dict[str, str]:
    """Return ``base`` (default: ``os.environ``) completed with the Path-SC DDS defaults.

    ``domain_id`` overrides any inherited ``ROS_DOMAIN_ID`` (otherwise checked, or the
    default); ``profile`` (a key of :data:`DDS_PROFILES`) overrides the Fast DDS profile.
    Raises :class:`DomainError` for a bad domain id.
    """
    env = dict(os.environ if base is None else base)
    if profile is not None:
        if profile not in DDS_PROFILES:
            raise ValueError(
                f"DDS profile must be one of {', '.join(DDS_PROFILES)}, not {profile!r}"
            )
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(DDS_PROFILES[profile])
    for key, value in _DEFAULTS.items():
        env.setdefault(key, value)
    if domain_id is None:
        domain_id, _ = domain_from(env)  # a bad ROS_DOMAIN_ID: DomainError, before DDS
    # The profile follows the discovery range: loopback-bound ports for LOCALHOST.
    local = env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    env.setdefault(
        "FASTRTPS_DEFAULT_PROFILES_FILE", str(FASTDDS_PROFILE if local else FASTDDS_NETWORK_PROFILE)
    )
    env["ROS_DOMAIN_ID"] = str(check_domain_id(domain_id))
    return env


def apply_ros_environment(domain_id: int | None = None) -> None:
    """Put the Path-SC DDS defaults into this process's environment."""
    os.environ.update(ros_environment(domain_id=domain_id))


def rtps_ports(domain_id: int) -> range:
    """The UDP ports RTPS reserves for a domain: PB + DG·d + 0..249 (7400 + 250·d + ...), its
    participants' discovery and user ports among them."""
    return range(7400 + 250 * domain_id, 7400 + 250 * (domain_id + 1))


_DOMAIN_LOCK_DIR = Path(os.environ.get("TMPDIR", "/tmp")) / "pathsc-ros-domains"
_held_domain_locks: list[IO[str]] = []  # open lock files: a claim lasts as long as the process


def claim_domain_id(first: int = TEST_DOMAINS[0], last: int = TEST_DOMAINS[1]) -> int:
    """Claim a ROS domain id no other Path-SC process on this machine holds.

    The claim is an exclusive ``flock`` held until this process exits, so parallel test
    workers, concurrent test runs and demos never share a domain.
    """
    import fcntl

    _DOMAIN_LOCK_DIR.mkdir(parents=True, exist_ok=True)
    for domain_id in range(first, last + 1):
        handle = open(_DOMAIN_LOCK_DIR / f"{domain_id}.lock", "w")  # noqa: SIM115 (held open)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        _held_domain_locks.append(handle)
        return domain_id
    raise RuntimeError(f"every ROS domain id in [{first}, {last}] is held by another process")


LAUNCHER_PID = "PATHSC_LAUNCHER_PID"  # set by the launcher for the node processes it starts
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_launcher() -> None:
    """In a node process started by ``scripts/run_system``: have the kernel kill it when the
    launcher dies, however it dies (SIGKILL included), and exit at once if it already has.

    SIGKILL, not SIGTERM: a launcher that stops normally has already stopped its nodes with
    SIGINT, so this only fires when the launcher itself was killed. A clean shutdown of 19
    nodes on two cores took 1.9 s idle and more than 2 s under load; the Fast DDS files they
    leave are reclaimed by the next run (``reclaim_stale_shm``). Does nothing outside a
    launcher (no ``PATHSC_LAUNCHER_PID``) or off Linux.
    """
    parent = os.environ.get(LAUNCHER_PID)
    if not parent or not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != int(parent):  # the launcher died before the request took effect
        raise SystemExit(f"the launcher (pid {parent}) is gone")


SHM_MODE = 0o600


def restrict_shm_files() -> list[Path]:
    """Make the Fast DDS shared-memory files this process maps readable by its own user only.

    Fast DDS 2.14 creates its segments and port files 0644 whatever the umask (measured with
    umask 077), and has no setting for it, so any local user could read the tiles and packets
    passing through them. The nodes all run as one user, which keeps its access. Returns the
    files changed; files that vanished meanwhile are skipped.
    """
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:  # not Linux
        return []
    changed = []
    for name in {line.split()[-1] for line in maps.splitlines() if "/dev/shm/fastrtps" in line}:
        path = Path(name)
        try:
            if path.stat().st_mode & 0o777 != SHM_MODE:
                path.chmod(SHM_MODE)
                changed.append(path)
        except OSError:
            continue
    return changed
