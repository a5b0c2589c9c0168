"""The sweep's store of finished runs: one JSON file per run key, in a folder that every
worker and client can read (a local disk for one machine, a shared file system for a
cluster).

- A result is written to a temporary file in the same folder and renamed into place
  (``os.replace`` is atomic on POSIX file systems, NFS included), so a reader never sees half
  a file and a worker killed mid-write leaves no result behind.
- Before a worker runs a key, it takes the key's claim: a file created exclusively
  (``O_CREAT | O_EXCL``) that names its host and process, refreshed while it runs. Another
  worker, from the same or another client, waits for that result instead of running it
  again; a claim whose process is gone (same host) or that has not been refreshed for
  :data:`CLAIM_STALE_S` (any host) is taken over.
- ``computed.log`` gets one line per run computed (key, identity, host, process, seconds):
  what ran where, and a check that nothing ran twice.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

# A running claim is refreshed every CLAIM_REFRESH_S; one left unrefreshed for CLAIM_STALE_S
# belongs to a worker that died on another host (on this one, a dead process is seen at once).
CLAIM_REFRESH_S = 5.0
CLAIM_STALE_S = 60.0
# How often a worker that waits on another's claim looks for its result.
WAIT_POLL_S = 0.5


class StoreError(Exception):
    """A stored run that cannot be read back."""


class RunStore:
    """Finished runs under ``root`` (module docstring)."""

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root)
        self.results = self.root / "runs"
        self.claims = self.root / "claims"
        for folder in (self.results, self.claims):
            folder.mkdir(parents=True, exist_ok=True)

    def path(self, key: str) -> Path:
        return self.results / f"{key}.json"

    def get(self, key: str) -> list[dict] | None:
        """The rows stored under ``key``, or None if the run has not finished."""
        path = self.path(key)
        try:
            text = path.read_text()
        except FileNotFoundError:
            return None
        try:
            return json.loads(text)["rows"]
        except (json.JSONDecodeError, KeyError, TypeError) as error:
            raise StoreError(f"{path}: not a stored run ({error})") from error

    def put(self, key: str, identity: dict, rows: list[dict]) -> None:
        """Stores ``rows`` under ``key`` atomically (module docstring)."""
        path = self.path(key)
        temporary = path.with_name(f".{path.name}.{socket.gethostname()}.{os.getpid()}.tmp")
        temporary.write_text(json.dumps({"identity": identity, "rows": rows}))
        os.replace(temporary, path)

    def log_computed(self, key: str, identity: dict, seconds: float) -> None:
        line = json.dumps(
            {
                "key": key,
                "identity": identity,
                "host": socket.gethostname(),
                "pid": os.getpid(),
                "seconds": round(seconds, 3),
            }
        )
        # One short line in append mode: a single write, not interleaved with another's
        with open(self.root / "computed.log", "a") as log:
            log.write(line + "\n")

    def computed(self) -> list[dict]:
        """Every line of ``computed.log``: the runs computed into this store, in order."""
        try:
            text = (self.root / "computed.log").read_text()
        except FileNotFoundError:
            return []
        return [json.loads(line) for line in text.splitlines() if line]

    def running(self) -> int:
        """How many runs are being computed into this store now (claims held)."""
        return sum(1 for _ in self.claims.glob("*.claim"))

    @contextlib.contextmanager
    def claimed(self, key: str) -> Iterator[bool]:
        """Holds the claim of ``key`` for the body if it can be taken (yields True), and
        refreshes it meanwhile; yields False while another live worker holds it."""
        path = self.claims / f"{key}.claim"
        if not self._take(path):
            yield False
            return
        stop = threading.Event()
        refresher = threading.Thread(target=_refresh, args=(path, stop), daemon=True)
        refresher.start()
        try:
            yield True
        finally:
            stop.set()
            refresher.join()
            path.unlink(missing_ok=True)

    def _take(self, path: Path) -> bool:
        for _ in range(2):  # a stale claim is removed once, then taken like a free one
            try:
                descriptor = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                if not _stale(path):
                    return False
                path.unlink(missing_ok=True)
                continue
            with os.fdopen(descriptor, "w") as claim:
                json.dump({"host": socket.gethostname(), "pid": os.getpid()}, claim)
            return True
        return False


def _refresh(path: Path, stop: threading.Event) -> None:
    while not stop.wait(CLAIM_REFRESH_S):
        with contextlib.suppress(FileNotFoundError):
            os.utime(path)


def _stale(path: Path) -> bool:
    """Whether the claim at ``path`` belongs to nobody any more (module docstring)."""
    try:
        age = time.time() - path.stat().st_mtime
        holder = json.loads(path.read_text() or "{}")
    except FileNotFoundError:
        return True  # released meanwhile
    except json.JSONDecodeError:
        holder = {}  # being written this instant: judged by its age alone
    if age > CLAIM_STALE_S:
        return True
    if holder.get("host") == socket.gethostname() and isinstance(holder.get("pid"), int):
        return not _alive(holder["pid"])
    return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True
