"""Epoch windows: no single message can move a node's running epoch, and a real jump still can;
and the assembler that publishes each epoch's map: when it goes out, who it waits for."""

from __future__ import annotations

import numpy as np
import pytest

from pathsc.assembly import EpochAssembler
from pathsc.epochs import EPOCH_LIMIT, Admission, EpochWindow
from pathsc.tiling import TileGrid

GRID = TileGrid(750, 750, 2)  # 4 UAVs: a quorum of 2
TILE = np.zeros((375, 375, 3), np.uint8)


def _running(epoch: int, **kwargs: int) -> EpochWindow:
    window = EpochWindow(**kwargs)
    window.advance(epoch)
    return window


@pytest.mark.parametrize("epoch", [-1, EPOCH_LIMIT, 2**32 - 1])
def test_epochs_no_uint32_successor_can_hold_are_out_of_range_even_first(epoch):
    assert EpochWindow().admit(epoch) is Admission.OUT_OF_RANGE
    assert EpochWindow().admit(EPOCH_LIMIT - 1) is Admission.IN_WINDOW  # the control


def test_one_far_epoch_is_dropped_however_often_it_is_repeated():
    window = _running(40)
    for _ in range(5):
        assert window.admit(1_000_040) is Admission.OUTSIDE_WINDOW
    assert window.current == 40
    assert window.admit(48) is Admission.IN_WINDOW and window.admit(32) is Admission.IN_WINDOW
    assert window.admit(49) is Admission.OUTSIDE_WINDOW
    assert window.admit(31) is Admission.OUTSIDE_WINDOW


def test_two_epochs_in_a_row_from_elsewhere_move_a_single_source_window():
    window = _running(500)
    assert window.admit(0) is Admission.OUTSIDE_WINDOW
    assert window.admit(1) is Admission.RESYNC and window.current == 1
    assert window.admit(2) is Admission.IN_WINDOW


def test_an_advance_in_the_window_discards_the_evidence_gathered_so_far():
    window = _running(500)
    assert window.admit(0) is Admission.OUTSIDE_WINDOW
    window.advance(501)
    assert window.admit(1) is Admission.OUTSIDE_WINDOW  # 0 and 1 are not in a row any more
    assert window.admit(2) is Admission.RESYNC  # 1 and 2 are


def test_a_quorum_window_needs_that_many_sources_not_that_many_messages():
    window = _running(500, quorum=3, confirmations=3)
    for _ in range(4):
        assert window.admit(0, source=7) is Admission.OUTSIDE_WINDOW  # one UAV, repeated
    assert window.admit(0, source=1) is Admission.OUTSIDE_WINDOW
    assert window.admit(1, source=2) is Admission.RESYNC and window.current == 1


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"look_ahead": 0}, "look_ahead must be at least 1, not 0"),
        ({"quorum": 0}, "need 1 <= quorum <= confirmations, not 0 and 2"),
        ({"quorum": 3, "confirmations": 2}, "need 1 <= quorum <= confirmations, not 3 and 2"),
    ],
)
def test_bad_window_settings_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        EpochWindow(**kwargs)


def _send(assembler: EpochAssembler, epoch: int, uavs, now: float = 0.0) -> list:
    maps = []
    for k in uavs:
        maps += assembler.add(epoch, k, TILE, 0.5, 10, 5, 0.0, now=now)
    return maps


def test_forged_epochs_open_no_map_and_overtake_none():
    assembler = EpochAssembler(GRID, timeout_s=2.0)
    assert [m.epoch for m in _send(assembler, 0, range(4))] == [0]
    assert _send(assembler, 1, (0, 1, 2)) == []  # UAV 3's tile is on its way
    assert _send(assembler, 2**32 - 1, (3,)) == []
    assert _send(assembler, 1_000_001, (3,)) == []
    assert _send(assembler, 5, (0,)) == []  # in the window, but one tile overtakes nothing
    (one,) = _send(assembler, 1, (3,))
    assert one.epoch == 1 and one.complete
    assert [m.epoch for m in _send(assembler, 2, range(4))] == [2]
    assert assembler.drops["epoch_out_of_range"] == 1
    assert assembler.drops["epoch_outside_window"] == 1


def test_a_map_goes_out_once_every_missing_uav_has_sent_a_newer_epoch():
    assembler = EpochAssembler(GRID, timeout_s=60.0)
    assert _send(assembler, 0, (0, 1, 2)) == []  # UAV 3's tile of epoch 0 is not in
    assert _send(assembler, 1, (0, 1)) == []  # the others moving on proves nothing
    (zero,) = _send(assembler, 1, (3,))  # UAV 3 moved on: its tile of epoch 0 was lost
    assert zero.epoch == 0 and zero.received.tolist() == [True, True, True, False]
    assert assembler.absent == set()  # it is not down: nobody waits a timeout for it
    assert assembler.timeouts == 0


def test_a_map_overtaken_by_newer_epochs_goes_out_before_its_timeout_and_is_not_one():
    assembler = EpochAssembler(GRID, timeout_s=60.0, max_open=3)
    assert _send(assembler, 0, (0, 1, 2)) == []
    for epoch in (1, 2):
        assert _send(assembler, epoch, (0, 1)) == []  # half the fleet: a quorum
    (zero,) = _send(assembler, 3, (0, 1), now=1.0)  # three newer epochs: long before 60 s
    assert zero.epoch == 0 and zero.received.tolist() == [True, True, True, False]
    assert assembler.timeouts == 0


def test_an_absent_uav_costs_one_timeout_not_one_per_epoch():
    assembler = EpochAssembler(GRID, timeout_s=2.0)
    assert _send(assembler, 0, (0, 1, 2), now=0.0) == []  # UAV 3 is down
    assert assembler.poll(now=1.9) == [] and assembler.timeouts == 0
    (first,) = assembler.poll(now=2.0)  # the one timeout it costs
    assert first.received.tolist() == [True, True, True, False] and assembler.absent == {3}
    assert assembler.timeouts == 1
    (second,) = _send(assembler, 1, (0, 1, 2), now=2.1)  # no waiting: out with the third tile
    assert second.epoch == 1 and not second.complete
    # Its late tile of a published map: still absent.
    assert _send(assembler, 0, (3,), now=2.15) == []
    assert assembler.absent == {3} and assembler.drops["stale_epoch"] == 1
    # A UAV that is not absent is still waited for.
    assert _send(assembler, 2, (0, 1), now=2.2) == []
    (third,) = _send(assembler, 2, (3, 2), now=2.3)  # UAV 3 is back: expected again
    assert third.complete and assembler.absent == set()
    assert _send(assembler, 3, (0, 1, 2), now=2.4) == []  # and waited for again
    assert assembler.timeouts == 1  # the maps of epochs 1-2 went out without it


def test_a_uav_just_late_for_two_maps_is_alive_and_waited_for_again():
    """Once absent, a UAV whose tiles come every epoch but just after the others' (a fresh-
    clone CI run saw 4 of 16 UAVs left out of every map for 60 s) gets back into the maps."""
    assembler = EpochAssembler(GRID, timeout_s=2.0)
    _send(assembler, 0, (0, 1, 2), now=0.0)
    (first,) = assembler.poll(now=2.0)
    assert first.received.tolist() == [True, True, True, False] and assembler.absent == {3}
    # Late for the map just out: could be a dead one's.
    assert _send(assembler, 0, (3,), now=2.05) == []
    assert assembler.absent == {3}  # the control: one late packet brings nobody back
    (second,) = _send(assembler, 1, (0, 1, 2), now=2.1)  # not waited for
    assert second.epoch == 1 and second.received.tolist() == [True, True, True, False]
    assert _send(assembler, 1, (3,), now=2.15) == []  # just late again: it is alive
    assert assembler.absent == set() and assembler.drops["stale_epoch"] == 2
    assert _send(assembler, 2, (0, 1, 2), now=2.2) == []  # waited for again
    (third,) = _send(assembler, 2, (3,), now=2.4)
    assert third.complete


def test_a_uav_timing_out_beside_an_absent_one_leaves_both_absent():
    assembler = EpochAssembler(GRID, timeout_s=2.0)
    _send(assembler, 0, (0, 1, 2), now=0.0)
    assembler.poll(now=2.0)
    assert assembler.absent == {3}
    _send(assembler, 1, (0, 1), now=2.1)  # UAV 2 is down too
    (second,) = assembler.poll(now=4.2)
    assert second.epoch == 1 and assembler.absent == {2, 3}
    (third,) = _send(assembler, 2, (0, 1), now=4.3)  # neither is waited for: no third timeout
    assert third.epoch == 2 and not third.complete and assembler.timeouts == 2


def test_an_epoch_opened_far_ahead_before_any_map_is_given_up_with_the_first_map():
    assembler = EpochAssembler(GRID, timeout_s=2.0)
    assert _send(assembler, 1_000_000, (2,)) == []  # no reference yet: admitted
    assert [m.epoch for m in _send(assembler, 0, range(4))] == [0]
    assert assembler.drops["epoch_outside_window"] == 1
    assert assembler.poll(now=10.0) == []  # nothing of it left to time out


def test_a_fleet_restarted_at_zero_moves_the_window_once_half_of_it_sends():
    assembler = EpochAssembler(GRID, timeout_s=2.0)
    for epoch in range(498, 501):
        assert [m.epoch for m in _send(assembler, epoch, range(4))] == [epoch]
    assert _send(assembler, 501, (0, 1)) == []  # open when the fleet restarted
    assert _send(assembler, 0, (0,)) == []
    finished = _send(assembler, 0, (1,))  # the second UAV of four: the window moves
    assert [(m.epoch, m.complete) for m in finished] == [(501, False)]
    assert _send(assembler, 0, (2, 3)) == []  # UAV 0's tile went before the window moved
    (restarted,) = _send(assembler, 1, (0,))
    assert restarted.epoch == 0 and restarted.received.tolist() == [False, True, True, True]
    assert [m.epoch for m in _send(assembler, 1, (1, 2, 3))] == [1]
