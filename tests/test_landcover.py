"""The learned land-cover model: τ from its classes by the truth's own rule, measured against
the labels of held-out maps beside the hand-made estimator, and its failure paths."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from pathsc.maps import LandCover, generate_map, panchromatic
from pathsc.planning import CostModel
from pathsc.traversability import estimate_traversability, grid_shape, label_traversability
from pathsc.traversability.cells import cell_means, pad_to_cells
from pathsc.traversability.labels import (
    BLOCKED_TAU,
    CLASS_TRAVERSABILITY,
    cell_shares,
    obstacles_from_shares,
    traversability_from_shares,
    true_obstacles,
)
from pathsc.traversability.landcover import (
    CLASSES,
    SHIPPED_MODEL,
    LandCoverConfig,
    LandCoverModelError,
    LandCoverNet,
    load_landcover,
    save_landcover,
)
from pathsc_apps.experiments.landcover_card import CARD_PAGE, card_page
from pathsc_apps.experiments.map_sets import calibration_seed

ROOT = Path(__file__).resolve().parent.parent
TAU_MIN = CostModel().tau_min


@pytest.fixture(scope="module")
def held_out():
    """A held-out urban map (calibration seeds: never trained on)."""
    return generate_map(1500, seed=calibration_seed(40), preset="urban")


def _recall_precision(tau: np.ndarray, labels: np.ndarray) -> tuple[float, float]:
    seen, truth = tau < TAU_MIN, true_obstacles(labels)
    hits = float(np.sum(seen & truth))
    return hits / truth.sum(), hits / max(seen.sum(), 1)


def test_the_truths_rule_on_the_labels_shares_is_the_per_pixel_table_averaged():
    labels = generate_map(200, seed=1, preset="urban").labels
    lookup = np.zeros(256, np.float32)
    for cover, tau in CLASS_TRAVERSABILITY.items():
        lookup[int(cover)] = tau
    per_pixel = cell_means(pad_to_cells(lookup[labels], 10), 10)
    expected = np.where(true_obstacles(labels), BLOCKED_TAU, per_pixel)
    np.testing.assert_allclose(traversability_from_shares(cell_shares(labels)), expected, atol=1e-6)
    np.testing.assert_array_equal(
        label_traversability(labels), traversability_from_shares(cell_shares(labels))
    )


@pytest.mark.parametrize(
    ("cover", "share", "blocked"),
    [
        (LandCover.BUILDING, 0.25, False),
        (LandCover.BUILDING, 0.26, True),
        (LandCover.WATER, 0.26, True),
        (LandCover.WOODLAND, 0.74, False),
        (LandCover.WOODLAND, 0.75, True),
    ],
)
def test_an_obstacle_is_a_quarter_building_or_water_or_three_quarters_woodland(
    cover, share, blocked
):
    shares = np.zeros((1, 1, len(LandCover)), np.float32)
    shares[..., cover] = share
    shares[..., LandCover.BACKGROUND] = 1.0 - share
    assert bool(obstacles_from_shares(shares)[0, 0]) is blocked


def test_the_model_reads_a_held_out_maps_obstacles_the_handmade_estimator_misses(held_out):
    recall, precision = _recall_precision(estimate_traversability(held_out.image), held_out.labels)
    handmade_recall, _ = _recall_precision(
        estimate_traversability(held_out.image, estimator="handmade"), held_out.labels
    )
    # Measured: recall 0.889 at precision 0.905; the hand-made estimator 0.036 (the control)
    assert recall >= 0.87 and precision >= 0.89
    assert handmade_recall < 0.05


@pytest.mark.parametrize(
    ("degrade", "least_recall", "least_precision"),
    [
        # Measured: 0.915 at 0.824 (blurred), 0.854 at 0.765 (one band)
        pytest.param(lambda image: cv2.GaussianBlur(image, (0, 0), 4), 0.90, 0.80, id="blur_4px"),
        pytest.param(panchromatic, 0.83, 0.74, id="grey"),
    ],
)
def test_the_model_keeps_reading_obstacles_on_degraded_and_one_band_images(
    held_out, degrade, least_recall, least_precision
):
    sensor = "grey" if degrade is panchromatic else "rgb"
    tau = estimate_traversability(degrade(held_out.image), sensor=sensor)
    recall, precision = _recall_precision(tau, held_out.labels)
    assert recall >= least_recall and precision >= least_precision


def test_a_cells_shares_are_a_distribution_and_ragged_maps_get_one_value_per_cell():
    image = generate_map(1500, seed=2).image[:997, :1003]
    tau = estimate_traversability(image)
    assert tau.shape == grid_shape(image.shape, 10) and tau.dtype == np.float32
    model = load_landcover()
    shares = model.shares(cv2.resize(image[:990, :1000], (500, 495), interpolation=cv2.INTER_AREA))
    assert shares.shape == (99, 100, len(CLASSES))
    np.testing.assert_allclose(shares.sum(-1), 1.0, atol=1e-5)
    with pytest.raises(ValueError, match=r"analysis image \(13, 10\) is not whole 5 px cells"):
        model.shares(np.zeros((13, 10, 3), np.uint8))


def test_an_unknown_estimator_is_refused_with_the_choices():
    with pytest.raises(
        ValueError, match=r"unknown estimator 'oracle': expected one of \('learned', 'handmade'\)"
    ):
        estimate_traversability(np.zeros((20, 20, 3), np.uint8), estimator="oracle")


def test_missing_unreadable_and_mismatched_checkpoints_raise_land_cover_errors(tmp_path):
    with pytest.raises(LandCoverModelError, match=r"no land-cover model at .*train_landcover\.py"):
        load_landcover(tmp_path / "absent.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint")
    with pytest.raises(LandCoverModelError, match="is unreadable"):
        load_landcover(garbage)
    other = tmp_path / "other.pt"
    torch.save({"format": 7}, other)
    with pytest.raises(LandCoverModelError, match="is not a land-cover checkpoint"):
        load_landcover(other)
    wrong_classes = tmp_path / "classes.pt"
    save_landcover(wrong_classes, LandCoverNet(), {})
    data = torch.load(wrong_classes, weights_only=True)
    torch.save({**data, "classes": ["road", "field"]}, wrong_classes)
    with pytest.raises(LandCoverModelError, match=r"predicts classes \['road', 'field'\]"):
        load_landcover(wrong_classes)
    narrow = tmp_path / "narrow.pt"
    save_landcover(narrow, LandCoverNet(LandCoverConfig(width=16)), {})
    data = torch.load(narrow, weights_only=True)
    torch.save({**data, "config": LandCoverConfig().as_dict()}, narrow)
    with pytest.raises(LandCoverModelError, match="the weights do not fit the network"):
        load_landcover(narrow)


def test_a_saved_model_loads_back_with_its_architecture_and_outputs(tmp_path):
    network = LandCoverNet(LandCoverConfig(width=8, dilations=(1, 3))).eval()
    save_landcover(tmp_path / "m.pt", network, {"note": "x"})
    loaded = load_landcover(tmp_path / "m.pt")
    assert loaded.network.config == network.config and loaded.metadata == {"note": "x"}
    images = torch.rand(1, 3, 40, 60)
    with torch.inference_mode():
        np.testing.assert_array_equal(loaded.network(images).numpy(), network(images).numpy())


def test_the_model_card_page_is_generated_from_the_shipped_models_json():
    card = json.loads((ROOT / "docs" / "results" / "landcover_card.json").read_text())
    assert CARD_PAGE.read_text() == card_page(card, "docs/results/landcover_card.json")
    # The card describes the shipped checkpoint
    assert load_landcover(SHIPPED_MODEL).metadata["commit"] == card["commit"]


@pytest.mark.parametrize("estimator", ["learned", "handmade"])
def test_the_planner_reads_tau_with_the_estimator_the_system_names(estimator):
    from pathsc.config import SystemConfig
    from pathsc.pipeline import DirectPipeline

    image = generate_map(752, seed=5, preset="urban").image
    config = SystemConfig(seed=5, map_size=752, estimator=estimator)
    epoch = DirectPipeline(image.shape[:2], config).run_epoch(image)
    received = epoch.assembled.image
    np.testing.assert_array_equal(
        epoch.plan.tau, estimate_traversability(received, estimator=estimator)
    )
    other = "handmade" if estimator == "learned" else "learned"
    assert not np.array_equal(epoch.plan.tau, estimate_traversability(received, estimator=other))
