"""The calibration grid: Path-SC measured at every δ, the fixed-ratio codecs once per SNR."""

from __future__ import annotations

import numpy as np

from pathsc_apps.experiments.calibration import _grid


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
