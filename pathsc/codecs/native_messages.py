"""What C libraries print while they decode: captured, counted, never raw on stderr.

libjpeg (inside OpenCV) reports recoverable damage, such as a JPEG whose bits were flipped on
the channel, by writing "Corrupt JPEG data: ..." straight to file descriptor 2. Dozens of
such lines interleaved with a progress bar say nothing about which tile or node they came
from. :func:`capture` runs a call with descriptor 2 pointed at a scratch file, counts the
library's lines in :data:`NATIVE_MESSAGES` (the decoder node reports them on /diagnostics,
the evaluation in its summary), and writes anything else that arrived meanwhile, another
thread's output say, back to stderr, so nothing is lost.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading
from collections import Counter
from collections.abc import Iterator
from typing import IO

# Counts per message kind (the text before the first ':'), for this process.
NATIVE_MESSAGES: Counter[str] = Counter()
_LIBRARY_PREFIXES = ("Corrupt JPEG data", "Premature end of JPEG file", "Invalid SOS parameters")
_lock = threading.Lock()  # one capture at a time: descriptor 2 is the process's
_scratch: IO[bytes] | None = None


@contextlib.contextmanager
def capture() -> Iterator[None]:
    """Run the body with file descriptor 2 captured; count the library's messages."""
    global _scratch
    with _lock:
        if _scratch is None:
            _scratch = tempfile.TemporaryFile()  # noqa: SIM115 (kept for the process: one per decode is waste)
        scratch = _scratch
        sys.stderr.flush()
        saved = os.dup(2)
        scratch.seek(0)
        scratch.truncate()
        os.dup2(scratch.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            scratch.seek(0)
            _account(scratch.read().decode(errors="replace"))


def _account(text: str) -> None:
    others = []
    for line in text.splitlines():
        if line.startswith(_LIBRARY_PREFIXES):
            NATIVE_MESSAGES[line.split(":", 1)[0]] += 1
        elif line:
            others.append(line)
    if others:
        sys.stderr.write("\n".join(others) + "\n")
        sys.stderr.flush()
