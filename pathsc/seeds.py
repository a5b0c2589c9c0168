"""Seeds derived from the identity of what a random draw belongs to.

A draw that comes from a process-wide stream depends on everything drawn before it in that
process: a run's result would change with the worker it lands on and the runs before it.
Every generator here is seeded instead by a hash of its owner's identity (map, pair, codec,
channel, SNR, budget, epoch, UAV, ...), so a run gives the same result alone, inside any
sweep, in any order and in any worker.
"""

from __future__ import annotations

import hashlib

Identity = int | float | str


def derive_seed(*identity: Identity) -> int:
    """A 63-bit seed (valid for numpy and torch) from an identity, stable across processes,
    platforms and Python versions (SHA-256, not ``hash``). Floats are written with ``repr``
    so that 0.1 and 0.10000001 stay apart."""
    text = "/".join(repr(part) if isinstance(part, float) else str(part) for part in identity)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") >> 1
