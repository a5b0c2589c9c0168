"""The ground truth from labels, and the hand-made estimator (the paper's, kept for its
reproduction) on original and degraded (received) maps; the learned default estimator is
tested in test_landcover.py."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pathsc.maps import LandCover, generate_map
from pathsc.traversability import (
    CLASS_TRAVERSABILITY,
    estimate_traversability,
    grid_shape,
    label_traversability,
)
from pathsc.traversability.labels import (
    BLOCKED_BY_BUILDING,
    BLOCKED_BY_WATER,
    BLOCKED_BY_WOODLAND,
    BLOCKED_TAU,
    NOT_BLOCKING,
    blocking_cover,
    true_obstacles,
)

TAU_MIN = 0.1


@pytest.fixture(scope="module")
def rural():
    return generate_map(1500, seed=3, preset="rural")


def _majority_class(labels: np.ndarray, cell: int = 10) -> np.ndarray:
    rows, cols = labels.shape[0] // cell, labels.shape[1] // cell
    blocks = labels[: rows * cell, : cols * cell].reshape(rows, cell, cols, cell)
    counts = np.stack([(blocks == c).sum(axis=(1, 3)) for c in range(5)])
    return counts.argmax(axis=0)


def _degraded(image: np.ndarray) -> dict[str, np.ndarray]:
    jpeg = cv2.imencode(
        ".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 10]
    )[1]
    noise = np.random.default_rng(0).normal(0, 15, image.shape)
    return {
        "blurred": cv2.GaussianBlur(image, (0, 0), 4),
        "jpeg_q10": cv2.cvtColor(cv2.imdecode(jpeg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB),
        "noisy": np.clip(image + noise, 0, 255).astype(np.uint8),
    }


def test_the_ground_truth_grades_open_ground_and_blocks_what_a_vehicle_cannot_cross():
    labels = np.zeros((20, 40), np.uint8)
    labels[:, 10:20] = LandCover.WOODLAND  # two cells wholly under canopy: dense woodland
    labels[10:20, 10:15] = LandCover.BACKGROUND  # ... the lower one half open: sparse
    labels[:, 20:30] = LandCover.ROAD
    labels[:3, 20:30] = LandCover.BUILDING  # 30 % of the upper road cell: blocked
    labels[:2, 30:40] = LandCover.WATER  # 20 % water: not blocked, graded
    tau = label_traversability(labels, cell_px=10)
    assert tau.shape == (2, 4)
    assert tau[1, 0] == pytest.approx(CLASS_TRAVERSABILITY[LandCover.BACKGROUND])
    assert tau[0, 1] == BLOCKED_TAU  # dense woodland
    assert tau[1, 1] == pytest.approx((0.8 + 0.3) / 2)  # sparse woodland: the classes' mean
    assert tau[1, 2] == pytest.approx(1.0)
    assert tau[0, 2] == BLOCKED_TAU
    assert tau[0, 3] == pytest.approx(0.8 * 0.8 + 0.2 * BLOCKED_TAU)
    assert true_obstacles(labels, 10).tolist() == [
        [False, True, True, False],
        [False, False, False, False],
    ]
    assert blocking_cover(labels, 10).tolist() == [
        [NOT_BLOCKING, BLOCKED_BY_WOODLAND, BLOCKED_BY_BUILDING, BLOCKED_BY_WATER],
        [NOT_BLOCKING, NOT_BLOCKING, NOT_BLOCKING, NOT_BLOCKING],
    ]


def test_handmade_estimator_grid_has_one_value_per_cell_and_handles_ragged_sizes():
    image = generate_map(400, seed=0).image[:397, :391]
    tau = estimate_traversability(image, cell_px=10, estimator="handmade")
    assert tau.shape == grid_shape(image.shape, 10) == (40, 40)
    assert np.all((tau > 0) & (tau <= 1))
    with pytest.raises(ValueError):
        estimate_traversability(image[:, :, 0], estimator="handmade")


def test_handmade_estimator_orders_the_land_cover_like_the_labels(rural):
    tau = estimate_traversability(rural.image, estimator="handmade")
    majority = _majority_class(rural.labels)
    median = {c: np.median(tau[majority == c]) for c in LandCover}
    assert median[LandCover.BACKGROUND] > 0.8
    assert 0.15 < median[LandCover.WOODLAND] < 0.45  # costly but traversable
    assert np.mean(tau[majority == LandCover.WATER] < TAU_MIN) > 0.8  # water is blocked
    assert np.mean(tau[majority == LandCover.WOODLAND] < TAU_MIN) < 0.05
    # Against the ground truth: the obstacles the estimator sees (water, buildings) agree;
    # dense woodland, an obstacle on the ground, it reads as costly but open (on record: a
    # UGV planning on it drives into forests the truth metric charges).
    truth = label_traversability(rural.labels) < TAU_MIN
    dense = blocking_cover(rural.labels) == BLOCKED_BY_WOODLAND
    assert np.mean((tau < TAU_MIN)[~dense] == truth[~dense]) > 0.95
    assert dense.mean() > 0.1 and np.mean(tau[dense] < TAU_MIN) < 0.05


@pytest.mark.parametrize("kind", ["blurred", "jpeg_q10", "noisy"])
def test_handmade_estimator_is_stable_on_degraded_maps(rural, kind):
    # A codec that blurs a forest must not turn it into open ground (colour cues), and the
    # traversable/non-traversable class must survive what the channel and codec do.
    original = estimate_traversability(rural.image, estimator="handmade")
    received = estimate_traversability(_degraded(rural.image)[kind], estimator="handmade")
    assert np.mean((received < TAU_MIN) == (original < TAU_MIN)) > 0.99
    woodland = _majority_class(rural.labels) == LandCover.WOODLAND
    assert np.median(received[woodland]) < 0.45


def test_texture_alone_would_fail_on_a_blurred_forest(rural):
    # The reason the colour cues exist: without them a blurred forest reads as open ground.
    from pathsc.traversability import EstimatorParams

    no_colour = EstimatorParams(vegetation_tau=1.0, water_tau=1.0, shadow_tau=1.0)
    blurred = _degraded(rural.image)["blurred"]
    woodland = _majority_class(rural.labels) == LandCover.WOODLAND
    assert (
        np.median(
            estimate_traversability(blurred, params=no_colour, estimator="handmade")[woodland]
        )
        > 0.6
    )
    assert np.median(estimate_traversability(blurred, estimator="handmade")[woodland]) < 0.45


def test_blocking_cover_names_the_obstacle_each_cell_holds_most_of():
    labels = np.full((20, 30), LandCover.BACKGROUND, np.uint8)  # 2 x 3 cells of 10 px
    labels[0:10, 0:3] = LandCover.WATER  # 30 water pixels
    labels[0:10, 3:5] = LandCover.BUILDING  # 20 building pixels: water wins
    labels[0:10, 10:12] = LandCover.WATER
    labels[0:10, 12:16] = LandCover.BUILDING  # building wins
    labels[10:20, 10:15] = LandCover.WOODLAND  # woodland blocks nothing
    labels[10:20, 20:25] = LandCover.WATER
    labels[10:20, 25:30] = LandCover.BUILDING  # a tie: water
    assert blocking_cover(labels, 10).tolist() == [
        [BLOCKED_BY_WATER, BLOCKED_BY_BUILDING, NOT_BLOCKING],
        [NOT_BLOCKING, NOT_BLOCKING, BLOCKED_BY_WATER],
    ]
