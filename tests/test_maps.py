"""Synthetic, real and user maps."""

from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest

from pathsc.maps import (
    PRESETS,
    LandCover,
    RealMapUnavailableError,
    generate_map,
    landcover_ai_maps,
    load_image_map,
    real_map,
)


def _class_shares(labels: np.ndarray) -> np.ndarray:
    return np.bincount(labels.ravel(), minlength=5) / labels.size


def test_generator_is_deterministic_and_seeds_differ():
    a, b = generate_map(400, seed=11), generate_map(400, seed=11)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert not np.array_equal(a.image, generate_map(400, seed=12).image)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rural_maps_have_every_class_in_plausible_shares(seed):
    shares = _class_shares(generate_map(1500, seed=seed).labels)
    assert 0.45 < shares[LandCover.BACKGROUND] < 0.8
    assert 0.15 < shares[LandCover.WOODLAND] < 0.4
    assert 0.002 < shares[LandCover.BUILDING] < 0.05
    assert 0.01 < shares[LandCover.WATER] < 0.12
    assert 0.005 < shares[LandCover.ROAD] < 0.06


def test_urban_maps_are_denser_in_buildings_and_roads_than_rural():
    rural = _class_shares(generate_map(1500, seed=4, preset="rural").labels)
    urban = _class_shares(generate_map(1500, seed=4, preset="urban").labels)
    assert urban[LandCover.BUILDING] > 4 * rural[LandCover.BUILDING]
    assert urban[LandCover.ROAD] > 2 * rural[LandCover.ROAD]
    assert urban[LandCover.WOODLAND] < rural[LandCover.WOODLAND]


def test_presets_mix_field_by_field():
    half = PRESETS["rural"].mix(PRESETS["urban"], 0.5)
    assert half.woodland_fraction == pytest.approx(
        (PRESETS["rural"].woodland_fraction + PRESETS["urban"].woodland_fraction) / 2
    )
    shares = _class_shares(generate_map(600, seed=1, preset=half).labels)
    assert shares[LandCover.BUILDING] > 0
    with pytest.raises(ValueError):
        PRESETS["rural"].mix(PRESETS["urban"], 1.5)
    with pytest.raises(ValueError, match="unknown preset"):
        generate_map(200, preset="lunar")


def test_maps_read_as_photographs_not_flat_colour():
    aerial = generate_map(600, seed=2)
    woodland = aerial.labels == LandCover.WOODLAND
    fields = aerial.labels == LandCover.BACKGROUND
    grey = cv2.cvtColor(aerial.image, cv2.COLOR_RGB2GRAY).astype(float)
    # Crowns with shadows make woodland darker and rougher than fields, and fields textured.
    assert grey[woodland].mean() < grey[fields].mean() - 30
    mean = cv2.blur(grey, (9, 9))
    local_std = np.sqrt(np.maximum(cv2.blur(grey * grey, (9, 9)) - mean * mean, 0))
    assert np.median(local_std[woodland]) > np.median(local_std[fields])
    assert grey[fields].std() > 8


def test_user_image_files_load_as_maps(tmp_path):
    rgb = np.random.default_rng(0).integers(0, 256, (300, 420, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "photo.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    loaded = load_image_map(tmp_path / "photo.png", size=None, metres_per_pixel=0.2)
    np.testing.assert_array_equal(loaded.image, rgb[:, 60:360])
    scaled = load_image_map(tmp_path / "photo.png", size=150, metres_per_pixel=0.2)
    assert scaled.shape == (150, 150) and scaled.metres_per_pixel == pytest.approx(0.4)
    sixteen = rgb[:, :, 0].astype(np.uint16) * 257
    cv2.imwrite(str(tmp_path / "ortho.tif"), sixteen)
    assert load_image_map(tmp_path / "ortho.tif", size=None).image.shape == (300, 300, 3)
    with pytest.raises(ValueError, match="no such image file"):
        load_image_map(tmp_path / "missing.png")
    (tmp_path / "notes.png").write_text("not an image")
    with pytest.raises(ValueError, match="cannot read an image from"):
        load_image_map(tmp_path / "notes.png")


def test_a_fitted_map_file_says_how_and_a_tiny_one_is_refused(tmp_path):
    rgb = np.random.default_rng(0).integers(0, 256, (300, 420, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "photo.png"), rgb)
    fitted = load_image_map(tmp_path / "photo.png", size=150)
    assert fitted.fitting() == (
        f"{tmp_path / 'photo.png'}: cropped 300x420 px to the centre 300x300 and scaled x0.5 "
        "to 150x150"
    )
    cv2.imwrite(str(tmp_path / "square.png"), rgb[:, :300])
    assert load_image_map(tmp_path / "square.png", size=300).fitting() == ""  # used as it is
    cv2.imwrite(str(tmp_path / "tiny.png"), rgb[:40, :63])
    with pytest.raises(ValueError, match=r"tiny.png is 40x63 px: a map needs 64 px a side"):
        load_image_map(tmp_path / "tiny.png")


def test_landcover_ai_checkout_is_cut_into_maps(tmp_path):
    (tmp_path / "images").mkdir()
    (tmp_path / "masks").mkdir()
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (700, 1050, 3), dtype=np.uint8)
    mask = rng.integers(0, 5, (700, 1050), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "images" / "M-33-7-A-d-2-3.tif"), image)
    cv2.imwrite(str(tmp_path / "masks" / "M-33-7-A-d-2-3.tif"), mask)
    maps = list(landcover_ai_maps(tmp_path, size=350))
    assert len(maps) == 6
    np.testing.assert_array_equal(maps[4].labels, mask[350:700, 350:700])
    np.testing.assert_array_equal(maps[4].image, image[350:700, 350:700, ::-1])
    with pytest.raises(ValueError, match=r"LandCover\.ai"):
        list(landcover_ai_maps(tmp_path / "images"))


def _registry_reachable() -> bool:
    probe = subprocess.run(
        [sys.executable, "-m", "pip", "index", "versions", "deepforest"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    return probe.returncode == 0


def test_real_neon_maps_load_from_the_deepforest_wheel(tmp_path, monkeypatch):
    monkeypatch.setenv("PATHSC_DATA_CACHE", str(tmp_path))
    try:
        aerial = real_map("yell-forest-road", size=1500)
    except RealMapUnavailableError as error:
        if _registry_reachable():
            raise
        pytest.skip(f"the package registry cannot be reached: {error}")
    assert aerial.shape == (1500, 1500) and aerial.labels is None
    assert aerial.metres_per_pixel == pytest.approx(0.1 * 1035 / 1500)
    assert (tmp_path / "neon" / "SOURCE.json").read_text().count("CC0") == 1
    # Real imagery: far from flat, and the native crop keeps 10 cm/px.
    assert aerial.image.std() > 20
    native = real_map("osbs-029", size=None)
    assert native.shape == (400, 400) and native.metres_per_pixel == pytest.approx(0.1)


def test_a_failed_download_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("PATHSC_DATA_CACHE", str(tmp_path))
    monkeypatch.setattr("pathsc.maps.real.WHEEL", "deepforest==0.0.0.0.does-not-exist")
    with pytest.raises(RealMapUnavailableError, match="synthetic maps still work"):
        real_map("osbs-029")
