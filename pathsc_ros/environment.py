"""The DDS environment every Path-SC process runs with.

Set before ``rclpy.init``: Fast DDS reads these when the participant is created.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import IO

FASTDDS_PROFILE = Path(__file__).with_name("fastdds_profile.xml")
# Scripts use this domain unless ROS_DOMAIN_ID is set; tests pick their own per worker.
DEFAULT_DOMAIN_ID = 57

# Defaults, not overrides: a user deploying on real hosts sets
# ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (and their own profile) in the environment.
_DEFAULTS = {
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
    "FASTRTPS_DEFAULT_PROFILES_FILE": str(FASTDDS_PROFILE),
    "ROS_DOMAIN_ID": str(DEFAULT_DOMAIN_ID),
}


def ros_environment(
    base: Mapping[str, str] | None = None, domain_id: int | None = None
) -> dict[str, str]:
    """Return ``base`` (default: ``os.environ``) completed with the Path-SC DDS defaults.

    ``domain_id`` overrides any inherited ``ROS_DOMAIN_ID``.
    """
    env = dict(os.environ if base is None else base)
    for key, value in _DEFAULTS.items():
        env.setdefault(key, value)
    if domain_id is not None:
        if not 0 <= domain_id <= 232:
            raise ValueError(f"ROS domain id must be in [0, 232], got {domain_id}")
        env["ROS_DOMAIN_ID"] = str(domain_id)
    return env


def apply_ros_environment(domain_id: int | None = None) -> None:
    """Put the Path-SC DDS defaults into this process's environment."""
    os.environ.update(ros_environment(domain_id=domain_id))


_DOMAIN_LOCK_DIR = Path(os.environ.get("TMPDIR", "/tmp")) / "pathsc-ros-domains"
_held_domain_locks: list[IO[str]] = []  # open lock files: a claim lasts as long as the process


def claim_domain_id(first: int = 100, last: int = 200) -> int:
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
