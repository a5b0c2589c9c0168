"""Epoch windows: which epoch numbers a node believes, so that one message cannot stall it.

Every node that keeps a running epoch (the UAV its commands, the decoder its packets, the
planner its maps) admits an epoch only within ``look_ahead`` of that running epoch, on either
side. A number outside the window is dropped and counted, never adopted on its own: an epoch
of 2³² − 1, or of one million ahead, from one forged or corrupt message changes nothing.

A genuine jump (a fleet restarted at epoch 0 while the UGV is at 500) still has to be
followed, so the window moves when enough independent evidence agrees, as RTP's sequence
numbers do (RFC 3550, A.1: a new sequence is believed after consecutive packets confirm it):
out-of-window epochs from at least ``quorum`` distinct sources, counting ``confirmations``
distinct (source, epoch) pairs, all within ``look_ahead`` of each other. One source needs two
epochs in a row (a forged message repeated is one pair, not two); the decoder asks for a
majority of the UAVs. An in-window epoch that advances the running epoch discards the
evidence collected so far, so stray messages spread over time never add up.

Epochs at or above :data:`EPOCH_LIMIT` (2³¹) are out of range: every admitted epoch leaves room
for ``+ 1`` in the messages' ``uint32`` fields, so no node's next epoch can wrap to 0 (2³¹
epochs at ten per second last 6.8 years).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from enum import Enum

EPOCH_LIMIT = 2**31


class Admission(Enum):
    IN_WINDOW = "in_window"  # within look_ahead of the running epoch (the caller judges
    # whether it is new, stale or a duplicate)
    RESYNC = "resync"  # outside, but confirmed: the window moved to this epoch
    OUT_OF_RANGE = "epoch_out_of_range"  # negative or >= EPOCH_LIMIT: never valid
    OUTSIDE_WINDOW = "epoch_outside_window"  # dropped, kept as evidence for a resync


@dataclass
class EpochWindow:
    look_ahead: int = 8
    quorum: int = 1  # distinct sources needed to move the window
    confirmations: int = 2  # distinct (source, epoch) pairs needed to move it
    current: int = -1  # the running epoch; -1 before the first admitted one
    _evidence: deque[tuple[int, int]] = field(default_factory=deque, repr=False)

    def __post_init__(self) -> None:
        if self.look_ahead < 1:
            raise ValueError(f"look_ahead must be at least 1, not {self.look_ahead}")
        if not 1 <= self.quorum <= self.confirmations:
            raise ValueError(
                f"need 1 <= quorum <= confirmations, not {self.quorum} and {self.confirmations}"
            )
        self._evidence = deque(maxlen=4 * self.confirmations)

    def admit(self, epoch: int, source: int = 0) -> Admission:
        """Judge ``epoch`` from ``source``; a RESYNC has already moved ``current`` there."""
        if not 0 <= epoch < EPOCH_LIMIT:
            return Admission.OUT_OF_RANGE
        if self.current < 0 or abs(epoch - self.current) <= self.look_ahead:
            return Admission.IN_WINDOW
        self._evidence.append((source, epoch))
        agreeing = {(s, e) for s, e in self._evidence if abs(e - epoch) <= self.look_ahead}
        if len({s for s, _ in agreeing}) >= self.quorum and len(agreeing) >= self.confirmations:
            self.current = max(e for _, e in agreeing)
            self._evidence.clear()
            return Admission.RESYNC
        return Admission.OUTSIDE_WINDOW

    def advance(self, epoch: int) -> None:
        """The owner moved on to ``epoch`` (in-window): forget older out-of-window evidence."""
        if epoch > self.current:
            self.current = epoch
            self._evidence.clear()
