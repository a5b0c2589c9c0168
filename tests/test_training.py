"""Training: the tile sampler's augmentations (one-band tiles, colour jitter) and the held-out
figures recorded at each checkpoint."""

from __future__ import annotations

import numpy as np
import pytest

from pathsc_apps.experiments.training import TileSampler


def _tiles(**options) -> np.ndarray:
    sampler = TileSampler(maps=1, tile=64, seed=5, real_share=0.0, **options)
    return (sampler.batch(32).permute(0, 2, 3, 1).numpy() * 255).round()


def _chroma(tiles: np.ndarray) -> np.ndarray:
    return (tiles.max(axis=-1) - tiles.min(axis=-1)).mean(axis=(1, 2))


def test_grey_share_makes_that_share_of_tiles_one_band():
    plain = _tiles()
    assert np.all(_chroma(plain) > 1.0)  # the control: the synthetic map has colour
    assert np.all(_chroma(_tiles(grey_share=1.0)) == 0.0)
    some = _chroma(_tiles(grey_share=0.5)) == 0.0
    assert 6 <= some.sum() <= 26  # Binomial(32, 0.5): outside this range p < 1e-3


def test_jitter_moves_brightness_and_saturation_within_its_bounds():
    plain, jittered = _tiles(), _tiles(jitter=0.3)
    luminance = np.array([0.299, 0.587, 0.114])
    # Same windows (the jitter has its own random stream), other light: the saturation
    # keeps each pixel's luminance and the contrast its tile's mean, so the luminance moves
    # by the brightness factor, up to the contrast's small shift and the clipping.
    brightness = (jittered @ luminance).mean(axis=(1, 2)) / (plain @ luminance).mean(axis=(1, 2))
    assert np.all((brightness > 0.7 - 0.05) & (brightness < 1.3 + 0.05))
    assert np.std(brightness) > 0.05
    assert not np.allclose(_chroma(jittered), _chroma(plain), rtol=0.02)


def test_augmentation_options_outside_their_range_are_refused():
    with pytest.raises(ValueError, match=r"grey_share 1\.5 or jitter 0\.0 outside its range"):
        TileSampler(maps=1, tile=64, seed=0, real_share=0.0, grey_share=1.5)


def test_held_out_figures_leave_the_training_streams_alone(tmp_path):
    import torch

    from pathsc_apps.experiments.training import TrainConfig, Trainer

    config = TrainConfig(codec="deit_sc", steps=3, batch=2, lr=1e-3, maps=1, real_share=0.0)
    sampler = TileSampler(maps=1, tile=375, seed=0, real_share=0.0)
    images = sampler.batch(2)
    measured, plain = Trainer(config, tmp_path / "a"), Trainer(config, tmp_path / "b")
    figures = []
    for trainer in (measured, plain):
        torch.manual_seed(1)
        for _ in range(3):
            trainer.train_step(images)
            if trainer is measured:
                figures.append(trainer.held_out_psnr())
    for a, b in zip(measured.decoder.parameters(), plain.decoder.parameters(), strict=True):
        assert torch.equal(a, b)
    assert [set(f) for f in figures] == [{"1"}] * 3
    assert all(5.0 < f["1"] < 60.0 for f in figures)


def test_checkpoint_records_survive_a_resumed_run_and_reach_the_export(tmp_path):
    from pathsc.codecs.checkpoints import read_checkpoint
    from pathsc_apps.experiments.training import TrainConfig, run_training

    def train(steps: int) -> dict:
        config = TrainConfig(
            codec="deit_sc", steps=steps, batch=1, maps=1, real_share=0.0, checkpoint_every=2
        )
        run_training(config, tmp_path / "run", tmp_path / "deit_sc.pt", progress=False)
        return read_checkpoint(tmp_path / "deit_sc.pt")["metadata"]

    assert [c["step"] for c in train(2)["checkpoints"]] == [2]
    records = train(4)["checkpoints"]  # resumes at step 2
    assert [c["step"] for c in records] == [2, 4]
    assert records[1]["wall_s"] >= records[0]["wall_s"] > 0
    assert set(records[1]["held_out_psnr_db"]) == {"1"}


def test_the_model_card_tabulates_each_checkpoints_records():
    from pathsc_apps.experiments.model_card import checkpoint_lines

    records = [
        {"step": 250, "wall_s": 31.5, "held_out_psnr_db": {"0.25": 17.25, "1": 21.5}},
        {"step": 500, "wall_s": 63.0, "held_out_psnr_db": {"0.25": 18.75, "1": 22.0}},
    ]
    lines = checkpoint_lines({"path_sc": {"checkpoints": records}, "mae_sc": {}})
    assert "| 250 | 31.5 | 17.25 | 21.50 |" in lines
    assert "| 500 | 63.0 | 18.75 | 22.00 |" in lines
    assert "mae_sc: not recorded (trained before checkpoints carried them)." in lines


def test_held_out_tiles_are_the_tiles_a_uav_photographs():
    import torch

    from pathsc.config import SystemConfig
    from pathsc.maps import generate_map
    from pathsc.tiling import TileGrid
    from pathsc_apps.experiments.map_sets import calibration_seed
    from pathsc_apps.experiments.training import held_out_tiles

    system = SystemConfig()
    tiles = held_out_tiles(system.map_size // system.grid_n, count=2)
    urban = generate_map(system.map_size, seed=calibration_seed(1), preset="urban")
    first_uav = TileGrid(system.map_size, system.map_size, system.grid_n).split(urban.image)[0]
    assert torch.equal(tiles[1], torch.from_numpy(first_uav).permute(2, 0, 1).float() / 255.0)
    # The control: the same map generated at the tile's size, which once stood in for it,
    # is another picture (a whole map's layout at four times a UAV's density).
    small = generate_map(tiles.shape[-1], seed=calibration_seed(1), preset="urban").image
    assert np.abs(small.astype(float) - first_uav).mean() > 20.0


def _water_and_field(blue: float) -> np.ndarray:
    """(1, 3, 20, 40) image: a dark water cell of the given blue beside a bright field."""
    image = np.zeros((1, 3, 20, 40), np.float32)
    image[0, :, :, :20] = np.array([0.12, 0.16, blue])[:, None, None]  # water, dark
    image[0, :, :, 20:] = np.array([0.55, 0.6, 0.4])[:, None, None]  # open field, bright
    return image


def test_the_cue_term_weighs_the_cells_an_obstacle_cue_reads():
    import torch

    from pathsc_apps.experiments.training import cue_loss

    water = torch.from_numpy(_water_and_field(blue=0.45))
    greyed = torch.from_numpy(_water_and_field(blue=0.16))  # the water's blue lost
    assert cue_loss(water, water).item() == 0.0
    lost = cue_loss(greyed, water).item()
    # The same colour shift on the open field alone: weighed by its (zero) cue strength.
    shifted_field = water.clone()
    shifted_field[..., 20:] += torch.tensor([0.0, -0.2, 0.2])[:, None, None]
    assert lost > 0.5  # excess blue 0.55 -> 0.0: the water cue's whole range
    assert cue_loss(shifted_field, water).item() < 0.05 * lost
    # The gradient reaches the water's pixels and pushes their blue back up.
    greyed.requires_grad_(True)
    cue_loss(greyed, water).backward()
    assert greyed.grad[0, 2, :, :20].sum() < 0 and greyed.grad[0, :, :, 20:].abs().max() == 0


def test_the_colour_cues_read_the_same_from_numpy_and_torch():
    import torch

    from pathsc.traversability.estimator import EstimatorParams, colour_factor, colour_indices

    rgb = np.random.default_rng(3).random((40, 40, 3)).astype(np.float32) * 0.6
    factor = colour_factor(rgb, EstimatorParams())
    assert factor.min() < 0.1 < 0.9 < factor.max()  # cues that fire and cells they leave
    assert np.array_equal(factor, colour_factor(torch.from_numpy(rgb), EstimatorParams()).numpy())
    for a, b in zip(colour_indices(rgb), colour_indices(torch.from_numpy(rgb)), strict=True):
        assert np.array_equal(a, b.numpy())


def test_a_fine_tune_starts_from_its_checkpoint_and_refuses_another_architecture(tmp_path):
    import torch

    from pathsc.codecs.checkpoints import CheckpointError
    from pathsc.codecs.semantic import CHECKPOINT_DIR
    from pathsc_apps.experiments.training import TrainConfig, Trainer

    shipped = CHECKPOINT_DIR / "path_sc.pt"
    config = TrainConfig(codec="path_sc", steps=0, topk_steps=5, init_from=str(shipped))
    tuned = Trainer(config, tmp_path)
    fresh = Trainer(TrainConfig(codec="path_sc", steps=0, topk_steps=5), tmp_path)
    # The decoder starts as the shipped Path-SC's, not as the teacher's (fresh).
    tuned_w, fresh_w = tuned.decoder.state_dict(), fresh.decoder.state_dict()
    assert any(not torch.equal(tuned_w[k], fresh_w[k]) for k in tuned_w)
    assert tuned.topk_progress() == 0.0  # steps 0: the top-k phase from the first step
    with pytest.raises(CheckpointError, match="holds architecture"):
        Trainer(TrainConfig(codec="mae_sc", steps=0, init_from=str(shipped)), tmp_path)


def test_a_decoder_only_fine_tune_leaves_the_encoder_as_it_was(tmp_path):
    import torch

    from pathsc_apps.experiments.training import TrainConfig, Trainer

    images = TileSampler(maps=1, tile=375, seed=0, real_share=0.0).batch(2)
    moved = {}
    for decoder_only in (False, True):  # the control trains both
        config = TrainConfig(codec="deit_sc", steps=2, batch=2, lr=1e-3, decoder_only=decoder_only)
        trainer = Trainer(config, tmp_path / str(decoder_only))
        before = [
            p.detach().clone()
            for p in (*trainer.encoder.parameters(), *trainer.decoder.parameters())
        ]
        trainer.train_step(images)
        after = [*trainer.encoder.parameters(), *trainer.decoder.parameters()]
        encoder_count = len(list(trainer.encoder.parameters()))
        changed = [not torch.equal(a, b) for a, b in zip(before, after, strict=True)]
        moved[decoder_only] = (any(changed[:encoder_count]), any(changed[encoder_count:]))
    assert moved == {False: (True, True), True: (False, True)}
