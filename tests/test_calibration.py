"""The calibration grid: Path-SC measured at every δ, the fixed-ratio codecs once per SNR."""

from __future__ import annotations

import numpy as np
import pytest

from pathsc.channels import ChannelConfig
from pathsc.link import Uplink
from pathsc.pipeline import send_map
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability
from pathsc_apps.experiments.calibration import _grid, measure, noise_quantile


def test_the_grid_measures_path_sc_at_every_delta_and_fixed_codecs_once_at_full_delta():
    calls: list[tuple[str, float, str, float]] = []

    def value(name, codec, delta, channel, snr):
        calls.append((name, delta, channel, snr))
        return delta + snr / 100 + (0.5 if name == "deit_sc" else 0.0)

    ticks: list[None] = []
    table = _grid(
        {"path_sc": None, "deit_sc": None},
        (0.1, 0.5, 1.0),
        (0.0, 12.0),
        ("awgn", "rayleigh_block"),
        value,
        lambda: ticks.append(None),
    )
    assert sorted(table.tables) == [
        "deit_sc/awgn",
        "deit_sc/rayleigh",
        "path_sc/awgn",
        "path_sc/rayleigh",
    ]
    np.testing.assert_allclose(
        table.tables["path_sc/awgn"], [[0.1, 0.22], [0.5, 0.62], [1.0, 1.12]]
    )
    np.testing.assert_allclose(table.tables["deit_sc/rayleigh"], [[1.5, 1.62]] * 3)
    assert {delta for name, delta, _, _ in calls if name == "deit_sc"} == {1.0}
    assert len(calls) == len(ticks) == 2 * 2 * 3 + 2 * 2  # path_sc: 12 points, deit_sc: 4


# -- measurements over the tiles that arrived --------------------------------------------------
# Block Rayleigh at 0 dB: link adaptation's most robust scheme still leaves the side
# information of several tiles in an outage, so tiles are lost; AWGN at 12 dB loses none.


def _arrived_cells(received: np.ndarray, cells: tuple[int, int], size: int) -> np.ndarray:
    """Oracle of the cell -> tile ownership, from the cell centres' pixel rows and columns."""
    tile = size // 4
    centre_r = ((np.arange(cells[0]) + 0.5) * size / cells[0]).astype(int) // tile
    centre_c = ((np.arange(cells[1]) + 0.5) * size / cells[1]).astype(int) // tile
    return received.reshape(4, 4)[centre_r[:, None], centre_c[None, :]]


@pytest.fixture(scope="module")
def path_sc_and_map():
    from pathsc.codecs import load_transceiver
    from pathsc_apps.experiments.model_card import held_out_maps

    return load_transceiver("path_sc"), held_out_maps(1)[0]


def _send(codec, image, channel, snr_db, epoch=0):
    grid = TileGrid(image.shape[0], image.shape[1], 4)
    uplink = Uplink(ChannelConfig(channel, snr_db), "ldpc", 0)
    return send_map(codec, grid, image, np.full(grid.count, 0.5), uplink, epoch).assembled


@pytest.mark.parametrize(("channel", "snr_db"), [("rayleigh_block", 0.0), ("awgn", 12.0)])
def test_measure_takes_its_figures_over_the_tiles_that_arrived(path_sc_and_map, channel, snr_db):
    codec, image = path_sc_and_map
    assembled = _send(codec, image, channel, snr_db)
    tau = estimate_traversability(image)
    error = estimate_traversability(assembled.image) - tau
    arrived = _arrived_cells(assembled.received, tau.shape, image.shape[0])

    quality = measure(codec, [image], 0.5, channel, snr_db)

    lost = int(np.sum(~assembled.received))
    assert quality.tiles_lost == pytest.approx(lost / 16)
    assert quality.tau_variance == pytest.approx(np.var(error[arrived]), rel=1e-9)
    if channel == "awgn":  # control: nothing lost, so every cell counts
        assert lost == 0
        assert quality.tau_variance == pytest.approx(np.var(error), rel=1e-9)
    else:  # the mid-grey stand-ins of lost tiles would have inflated it
        assert lost >= 2
        assert np.var(error) > 1.1 * quality.tau_variance


def test_the_noise_level_leaves_out_tiles_lost_in_either_epoch(path_sc_and_map):
    codec, image = path_sc_and_map
    first, second = (_send(codec, image, "rayleigh_block", 0.0, epoch) for epoch in (0, 1))
    # The hand-made estimator: the learned one's τ̂ flips between obstacle and open ground,
    # and its noise level is about a flip, which a lost tile's stand-in hardly exceeds
    a, b = (estimate_traversability(m.image, estimator="handmade") for m in (first, second))
    both = _arrived_cells(first.received & second.received, a.shape, image.shape[0])
    assert not both.all()

    level = noise_quantile(codec, [image], 0.5, "rayleigh_block", 0.0, 0.999, estimator="handmade")

    assert level == pytest.approx(np.quantile(np.abs(a - b)[both], 0.999), rel=1e-9)
    assert np.quantile(np.abs(a - b), 0.999) > level + 0.2  # lost tiles would set it


def test_no_tile_arrived_is_an_error_not_a_figure(path_sc_and_map):
    codec, image = path_sc_and_map
    # -20 dB under block fading: every tile's side information is in an outage
    with pytest.raises(ValueError, match=r"no tile arrived at rayleigh_block -20 dB, δ = 0\.5"):
        measure(codec, [image], 0.5, "rayleigh_block", -20.0)


def test_the_shipped_tables_are_what_the_shipped_transceivers_measure(path_sc_and_map):
    """calibrate.py's files remeasured at the cells the planner reads most: a change of the
    link or of a codec that moves them means calibrate.py (and the fits that read its table,
    fit_hidden_obstacles.py) must be rerun. Found stale once: the σ² table and frontier levels
    predated the coded side information, which block fading can lose."""
    from pathsc.allocation.frontier import SHIPPED_NOISE_TABLE
    from pathsc.allocation.perturbation import SHIPPED_TABLE, CalibrationTable
    from pathsc_apps.experiments.model_card import held_out_maps

    codec, _ = path_sc_and_map
    images = held_out_maps(2)  # calibrate.py's default --maps
    sigma2, noise = (CalibrationTable.load(p) for p in (SHIPPED_TABLE, SHIPPED_NOISE_TABLE))
    half = np.array([0.5])
    for channel, snr_db in (("awgn", 12.0), ("rayleigh_block", 0.0)):
        measured = measure(codec, images, 0.5, channel, snr_db).tau_variance
        shipped = sigma2.lookup("path_sc", half, snr_db, channel)[0]
        assert measured == pytest.approx(shipped, rel=5e-3), (channel, snr_db)
    level = noise_quantile(codec, images, 0.5, "rayleigh_block", 0.0, 0.999)
    assert level == pytest.approx(noise.lookup("path_sc", half, 0.0, "rayleigh_block")[0], rel=1e-2)
