"""The estimator stays meaningful on greyscale (panchromatic) imagery: grey-level land-cover
cues on held-out grey maps, original, blurred, JPEG'd and sent at low δ; the colour estimator
on the same input is the control that fails."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pathsc.maps import LandCover, generate_map, panchromatic
from pathsc.traversability import (
    GreyCuesError,
    estimate_traversability,
    label_traversability,
    load_grey_cues,
)
from pathsc.traversability.grey_cues import SHIPPED_MODEL
from pathsc.traversability.labels import BLOCKED_BY_WOODLAND, blocking_cover
from pathsc_apps.experiments.grey_cues import (
    Samples,
    cell_classes,
    degrade,
    fit,
    held_out_figures,
)
from pathsc_apps.experiments.mlp_fit import roc_auc

TAU_MIN = 0.1
OPEN, WOODLAND, WATER = 0, 1, 2  # indices into grey_cues.CLASSES


@pytest.fixture(scope="module")
def grey_rural():
    # Seed 5: a benchmark seed, neither a training (10000+) nor a calibration (300+) map.
    aerial = generate_map(1500, seed=5, preset="rural")
    return aerial, panchromatic(aerial.image), cell_classes(aerial.labels)


@pytest.fixture(scope="module")
def received(grey_rural):
    _, grey, _ = grey_rural
    codecs: dict = {}
    return {
        variant: degrade(grey, variant, "test-rural-5", codecs)
        for variant in ("blur_8px", "jpeg_10", "path_sc_0.17")
    }


def test_panchromatic_is_one_band_in_three_channels(grey_rural):
    aerial, grey, _ = grey_rural
    assert grey.shape == aerial.image.shape and grey.dtype == np.uint8
    assert np.array_equal(grey[..., 0], grey[..., 1]) and np.array_equal(grey[..., 1], grey[..., 2])
    # luminance: green weighs most (BT.601: 0.299, 0.587, 0.114)
    pixel = np.array([[[0, 255, 0]]], np.uint8)
    assert int(panchromatic(pixel)[0, 0, 0]) == 150


def test_grey_cues_order_the_land_cover_like_the_labels(grey_rural):
    aerial, grey, classes = grey_rural
    tau = estimate_traversability(grey, sensor="grey", estimator="handmade")
    assert np.median(tau[classes == OPEN]) > 0.8
    assert 0.15 < np.median(tau[classes == WOODLAND]) < 0.45
    assert np.mean(tau[classes == WATER] < TAU_MIN) > 0.6
    # Against the ground truth off dense woodland, which no estimator of ours blocks (the
    # colour estimator's test keeps that on record)
    seen = blocking_cover(aerial.labels) != BLOCKED_BY_WOODLAND
    truth = (label_traversability(aerial.labels) < TAU_MIN)[seen]
    agreement = np.mean((tau < TAU_MIN)[seen] == truth)
    assert agreement > 0.95
    # The control: the colour estimator on the same grey map has no forest or water cue.
    colour = estimate_traversability(grey, estimator="handmade")
    assert np.median(colour[classes == WOODLAND]) > 0.45
    assert np.mean(colour[classes == WATER] < TAU_MIN) < 0.2
    assert agreement > np.mean((colour < TAU_MIN)[seen] == truth) + 0.02


# The least AUC of τ (open ground against woodland) on the held-out rural map: measured
# 0.994, 0.913 and 0.852 with the shipped model, against 0.902, 0.851 and 0.764 for the colour
# estimator on the same input.
@pytest.mark.parametrize(
    ("variant", "least_auc"), [("blur_8px", 0.95), ("jpeg_10", 0.88), ("path_sc_0.17", 0.80)]
)
def test_grey_cues_tell_a_blurred_forest_from_a_field(grey_rural, received, variant, least_auc):
    _, _, classes = grey_rural
    image = received[variant]
    tau = estimate_traversability(image, sensor="grey", estimator="handmade")
    colour = estimate_traversability(image, estimator="handmade")
    is_open, is_wood = classes == OPEN, classes == WOODLAND
    grey_auc = roc_auc(tau[is_open], tau[is_wood])
    colour_auc = roc_auc(colour[is_open], colour[is_wood])
    assert grey_auc is not None and colour_auc is not None
    assert grey_auc >= least_auc
    assert grey_auc >= colour_auc + 0.05
    if not variant.startswith("path_sc"):  # at δ 0.17 half the forest still reads open
        assert np.median(tau[is_wood]) < 0.45


def test_grey_cues_keep_the_blocked_class_of_the_grey_original(grey_rural, received):
    _, grey, _ = grey_rural
    original = estimate_traversability(grey, sensor="grey", estimator="handmade") < TAU_MIN
    for variant in ("blur_8px", "jpeg_10"):
        sent = (
            estimate_traversability(received[variant], sensor="grey", estimator="handmade")
            < TAU_MIN
        )
        assert np.mean(sent == original) > 0.96, variant


def test_roc_auc_matches_pairwise_counting():
    rng = np.random.default_rng(4)
    positive, negative = rng.normal(1, 1, 40).round(1), rng.normal(0, 1, 30).round(1)
    wins = (positive[:, None] > negative[None, :]).sum()
    ties = (positive[:, None] == negative[None, :]).sum()
    assert roc_auc(positive, negative) == pytest.approx((wins + 0.5 * ties) / (40 * 30))
    assert roc_auc(positive, negative[:0]) is None


def test_cell_classes_merge_road_into_open_ground():
    labels = np.zeros((10, 40), np.uint8)
    labels[:, 10:20] = LandCover.ROAD
    labels[:, 20:30] = LandCover.WOODLAND
    labels[:6, 30:] = LandCover.BUILDING  # 60 % of the cell
    assert cell_classes(labels).tolist() == [[OPEN, OPEN, WOODLAND, 3]]


def test_a_fit_on_one_map_generalises_to_another():
    # The fitting pipeline end to end on a small case: one training map (original and
    # blurred), scored on another map's blurred version against the chance level.
    codecs: dict = {}
    train, test = Samples([], [], [], []), Samples([], [], [], [])
    for samples, seed in ((train, 11), (test, 12)):
        aerial = generate_map(600, seed=seed, preset="rural")
        grey = panchromatic(aerial.image)
        for variant in ("original", "blur_4px") if samples is train else ("blur_4px",):
            image = degrade(grey, variant, str(seed), codecs)
            samples.add(image, cell_classes(aerial.labels), variant)
    model = fit(train, hidden=8, iterations=60)
    figures = held_out_figures(model, test)["blur_4px"]
    majority_share = np.bincount(test.classes[0]).max() / len(test.classes[0])
    assert figures["accuracy"] > majority_share + 0.03
    assert figures["auc_woodland"] > 0.9


def test_unknown_sensor_is_refused():
    image = np.zeros((40, 40, 3), np.uint8)
    with pytest.raises(ValueError, match="unknown sensor 'ir'"):
        estimate_traversability(image, sensor="ir")


def test_missing_or_malformed_model_files_raise_grey_cue_errors(tmp_path):
    with pytest.raises(GreyCuesError, match="no grey-cue model at"):
        load_grey_cues(tmp_path / "absent.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(GreyCuesError, match="unreadable grey-cue model") as caught:
        load_grey_cues(broken)
    assert isinstance(caught.value.__cause__, json.JSONDecodeError)
    stale = tmp_path / "stale.json"
    document = json.loads(SHIPPED_MODEL.read_text())
    document["model"]["features"] = document["model"]["features"][:-1]
    stale.write_text(json.dumps(document))
    with pytest.raises(GreyCuesError, match="refit it"):
        load_grey_cues(stale)
    reshaped = tmp_path / "reshaped.json"
    shutil.copy(SHIPPED_MODEL, reshaped)
    document = json.loads(reshaped.read_text())
    document["model"]["out_bias"] = [0.0, 0.0]
    reshaped.write_text(json.dumps(document))
    with pytest.raises(GreyCuesError, match=r"out_bias has shape \(2,\), expected \(4,\)"):
        load_grey_cues(reshaped)


def test_a_grey_fleet_photographs_one_band_and_plans_on_grey_cues(grey_rural):
    from pathsc.config import SystemConfig
    from pathsc.pipeline import DirectPipeline

    aerial, grey, _ = grey_rural

    def epoch(image: np.ndarray, sensor: str):
        config = SystemConfig(seed=3, sensor=sensor, estimator="handmade")
        pipeline = DirectPipeline(image.shape[:2], config)
        return pipeline.run_epoch(image)

    colour_seen_grey = epoch(aerial.image, "grey")
    grey_seen_grey = epoch(grey, "grey")
    colour_seen_rgb = epoch(aerial.image, "rgb")

    def kept(result) -> list[list[int]]:
        return [list(p.kept_indices) for p in result.packets]

    # The UAVs encode what a one-band camera delivers, whatever the map's colours ...
    assert kept(colour_seen_grey) == kept(grey_seen_grey)
    assert kept(colour_seen_grey) != kept(colour_seen_rgb)
    # ... and the planner reads the grey cues on the map it received.
    received = colour_seen_grey.assembled.image
    grey_tau = estimate_traversability(received, sensor="grey", estimator="handmade")
    assert np.array_equal(colour_seen_grey.plan.tau, grey_tau)
    assert not np.array_equal(grey_tau, estimate_traversability(received, estimator="handmade"))
