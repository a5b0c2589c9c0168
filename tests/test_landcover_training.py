"""The land-cover model's training data and loop (pathsc_apps.experiments.landcover)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pathsc.traversability.labels import cell_shares
from pathsc.traversability.landcover import LandCoverConfig, LandCoverModel
from pathsc_apps.experiments.landcover import (
    VARIANTS,
    Dataset,
    augment,
    drawn_variants,
    held_out_figures,
    render_map,
    train,
)
from pathsc_apps.experiments.train_config import LandCoverTrainConfig


@pytest.fixture(scope="module")
def rendered() -> Dataset:
    return render_map("urban", 10001, held_out=False)


def test_each_map_draws_its_own_degradations_the_same_wherever_it_is_built():
    first = drawn_variants("rural-10000")
    assert first == drawn_variants("rural-10000")
    assert first[0][1] == "original" and len(first) == 4
    assert len({variant for _, variant, _, _ in first}) == 4  # no variant twice
    assert all(variant in VARIANTS for _, variant, _, _ in first)
    others = [drawn_variants(f"urban-{10001 + i}") for i in range(6)]
    assert any(o != first for o in others)


def test_a_rendered_map_is_the_analysis_image_beside_its_labels_shares(rendered, tmp_path):
    data = rendered
    assert len(data.images) == 4 and data.names[0] == "urban-10001/original"
    assert data.images[0].shape == (750, 750, 3) and data.images[0].dtype == np.uint8
    assert data.shares[0].shape == (150, 150, 5)
    np.testing.assert_allclose(data.shares[0].astype(np.float32).sum(-1), 1.0, atol=2e-3)
    data.save(tmp_path / "d.npz")
    again = Dataset.load(tmp_path / "d.npz")
    assert again.names == data.names
    np.testing.assert_array_equal(again.images[2], data.images[2])


def test_augmentation_keeps_a_batch_in_range_and_greys_the_share_it_is_asked_to():
    images = torch.rand(64, 3, 10, 10)
    generator = torch.Generator().manual_seed(0)
    out = augment(images, generator, grey_share=0.5)
    assert out.shape == images.shape and out.min() >= 0 and out.max() <= 1
    # a grey image's channels differ only by the noise added after the greying
    spread = (out.max(1).values - out.min(1).values).amax(dim=(1, 2))
    greyed = int((spread < 0.2).sum())
    assert 20 <= greyed <= 44
    assert augment(images, generator, grey_share=0.0).shape == images.shape


def test_a_few_steps_of_training_lower_the_loss_and_the_figures_read_the_model(rendered):
    data = rendered
    settings = LandCoverTrainConfig(steps=40, batch=4, crop_cells=24, learning_rate=3e-3)
    losses: list[float] = []
    network = train(
        data, settings, LandCoverConfig(width=8), lambda step, loss: losses.append(loss)
    )
    assert len(losses) == 40
    assert np.mean(losses[-10:]) < np.mean(losses[:10])
    # the figures: a model whose shares are the labels' own reads every obstacle
    truth = Dataset(
        data.images[:1], data.shares[:1], ["urban-10001/original"], [np.ones((150, 150))]
    )

    class Oracle(LandCoverModel):
        def shares(self, analysis: np.ndarray) -> np.ndarray:
            return truth.shares[0].astype(np.float32)

    figures = held_out_figures(Oracle(network, {}), truth)
    assert figures["original"]["obstacle_recall"] == 1.0
    assert figures["original"]["obstacle_precision"] == 1.0
    assert figures["original"]["mean_iou"] == 1.0
    assert figures["original"]["handmade_obstacle_recall"] == 0.0  # τ = 1 everywhere
    assert figures["all"]["cells"] == 150 * 150
    assert cell_shares(np.zeros((20, 20), np.uint8)).shape == (2, 2, 5)
