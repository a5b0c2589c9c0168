"""Seeded synthetic aerial maps with ground-truth land cover.

The scene is painted in the order a real landscape stacks up, each layer writing its class
into the label image as it goes: a patchwork of textured field parcels with hedgerows,
lakes and a river, woodland made of individual crowns with cast shadows, roads with verges,
and buildings with gable roofs and cast shadows. The sun is in the north-west, so every
shadow falls to the south-east. Everything is drawn with vectorised numpy or OpenCV
primitives: a 1500x1500 map takes well under a second.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import cv2
import numpy as np
from scipy.spatial import cKDTree

from pathsc.maps.base import AerialMap, LandCover

# The sun's direction as a unit (row, col) offset: shadows fall this way.
_SHADOW_DIRECTION = np.array([0.7, 0.7])

_FIELD_COLOURS = np.array(
    [
        (96, 128, 60),  # young crop
        (140, 160, 82),  # light green crop
        (188, 170, 104),  # ripe wheat
        (142, 112, 82),  # ploughed soil
        (178, 164, 126),  # stubble
        (112, 140, 72),  # meadow
        (160, 150, 90),  # hay
    ],
    dtype=np.float32,
)
_LOT_COLOURS = np.array(
    [(128, 126, 118), (146, 142, 130), (104, 128, 74), (120, 116, 104)], dtype=np.float32
)
_CROWN_COLOURS = np.array(
    [(52, 82, 40), (62, 94, 46), (44, 72, 38), (74, 100, 52), (58, 78, 44)], dtype=np.float32
)
_ROOF_COLOURS = np.array(
    [(150, 72, 56), (124, 82, 62), (122, 122, 128), (84, 84, 92), (172, 166, 160)],
    dtype=np.float32,
)


@dataclass(frozen=True)
class Preset:
    """How much of each land cover a map gets. Presets mix linearly with :meth:`mix`."""

    woodland_fraction: float
    lake_fraction: float
    river_probability: float
    main_roads: int
    street_spacing_px: float  # 0 for no street grid
    buildings_per_megapixel: float
    parcels: int
    scattered_trees: int
    paved_share: float  # share of parcels that are yards and lots rather than crops

    def mix(self, other: Preset, weight: float) -> Preset:
        """``(1 - weight) * self + weight * other``, field by field."""
        if not 0.0 <= weight <= 1.0:
            raise ValueError(f"mix weight must be in [0, 1], got {weight}")
        values = {}
        for field in fields(self):
            a, b = getattr(self, field.name), getattr(other, field.name)
            if field.name == "street_spacing_px":
                # A street grid is there or not; its spacing does not blend into "no grid".
                values[field.name] = b if weight >= 0.5 else a
            else:
                mixed = (1.0 - weight) * a + weight * b
                values[field.name] = round(mixed) if isinstance(a, int) else mixed
        return replace(self, **values)


PRESETS: dict[str, Preset] = {
    "rural": Preset(
        woodland_fraction=0.28,
        lake_fraction=0.035,
        river_probability=0.5,
        main_roads=2,
        street_spacing_px=0.0,
        buildings_per_megapixel=22.0,
        parcels=34,
        scattered_trees=160,
        paved_share=0.0,
    ),
    "urban": Preset(
        woodland_fraction=0.07,
        lake_fraction=0.012,
        river_probability=0.25,
        main_roads=2,
        street_spacing_px=210.0,
        buildings_per_megapixel=260.0,
        parcels=40,
        scattered_trees=260,
        paved_share=0.45,
    ),
}
# Suburban: a village edge, half way between the two (the evaluation's "mixed" maps).
PRESETS["mixed"] = PRESETS["rural"].mix(PRESETS["urban"], 0.5)


def generate_map(size: int = 1500, seed: int = 0, preset: str | Preset = "rural") -> AerialMap:
    """A ``size`` x ``size`` synthetic aerial map, identical for identical arguments."""
    if size < 64:
        raise ValueError(f"map size must be at least 64 px, got {size}")
    if isinstance(preset, str):
        if preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
        name, preset = preset, PRESETS[preset]
    else:
        name = "custom"
    rng = np.random.default_rng(seed)
    painter = _Painter(size, rng)
    painter.fields(preset.parcels, preset.paved_share)
    painter.water(preset.lake_fraction, preset.river_probability)
    painter.woodland(preset.woodland_fraction, preset.scattered_trees)
    painter.roads(preset.main_roads, preset.street_spacing_px)
    painter.buildings(preset.buildings_per_megapixel)
    image = painter.finish()
    return AerialMap(
        image=image,
        labels=painter.labels,
        name=f"synthetic-{name}-{size}-seed{seed}",
        source="pathsc synthetic generator",
        metres_per_pixel=0.25,
    )


def fractal_noise(
    shape: tuple[int, int], rng: np.random.Generator, base_cells: int, octaves: int = 4
) -> np.ndarray:
    """Smooth value noise in [0, 1]: bicubically upsampled random grids, halving per octave."""
    height, width = shape
    total = np.zeros(shape, dtype=np.float32)
    amplitude, cells, norm = 1.0, base_cells, 0.0
    for _ in range(octaves):
        grid = rng.random((cells + 3, cells + 3)).astype(np.float32)
        # Oversized grid cropped by one cell hides the border artefacts of the resize.
        up = cv2.resize(
            grid,
            (width * (cells + 3) // (cells + 1), height * (cells + 3) // (cells + 1)),
            interpolation=cv2.INTER_CUBIC,
        )
        offset_r = (up.shape[0] - height) // 2
        offset_c = (up.shape[1] - width) // 2
        total += amplitude * up[offset_r : offset_r + height, offset_c : offset_c + width]
        norm += amplitude
        amplitude *= 0.5
        cells *= 2
    total /= norm
    low, high = total.min(), total.max()
    return (total - low) / max(high - low, 1e-6)


class _Painter:
    """Paints one map layer by layer into ``image`` (float RGB) and ``labels``."""

    def __init__(self, size: int, rng: np.random.Generator) -> None:
        self.size = size
        self.rng = rng
        self.image = np.zeros((size, size, 3), dtype=np.float32)
        self.labels = np.zeros((size, size), dtype=np.uint8)
        self.road_mask = np.zeros((size, size), dtype=np.uint8)

    def fields(self, parcels: int, paved_share: float) -> None:
        size, rng = self.size, self.rng
        seeds = rng.random((max(parcels, 1), 2)) * size
        # Parcel ids on a quarter-resolution grid, upsampled: Voronoi cells with straight edges.
        coarse = max(size // 4, 16)
        axis = (np.arange(coarse) + 0.5) * (size / coarse)
        grid = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
        _, nearest = cKDTree(seeds).query(grid)
        parcel = cv2.resize(
            nearest.reshape(coarse, coarse).astype(np.int32),
            (size, size),
            interpolation=cv2.INTER_NEAREST,
        )
        n = len(seeds)
        colour = _FIELD_COLOURS[rng.integers(0, len(_FIELD_COLOURS), n)]
        paved = rng.random(n) < paved_share
        colour[paved] = _LOT_COLOURS[rng.integers(0, len(_LOT_COLOURS), int(paved.sum()))]
        colour = colour * rng.uniform(0.9, 1.1, (n, 1)).astype(np.float32)
        angle = rng.uniform(0, np.pi, n)
        period = rng.uniform(4.0, 9.0, n)
        amplitude = rng.uniform(3.0, 11.0, n).astype(np.float32)
        amplitude[paved] = 1.5  # lots and lawns have no furrows

        rows, cols = np.mgrid[0:size, 0:size].astype(np.float32)
        phase = (rows * np.sin(angle)[parcel] + cols * np.cos(angle)[parcel]) / period[parcel]
        stripes = np.sin(2 * np.pi * phase).astype(np.float32) * amplitude[parcel]
        shading = (fractal_noise((size, size), rng, 5) - 0.5) * 26.0
        grain = rng.normal(0.0, 4.0, (size, size)).astype(np.float32)
        self.image[:] = colour[parcel] + (stripes + shading + grain)[..., None]

        # Hedgerows: a dark, ragged line along parcel boundaries.
        border: np.ndarray = np.zeros((size, size), dtype=np.uint8)
        border[:-1, :] |= (parcel[:-1, :] != parcel[1:, :]).astype(np.uint8)
        border[:, :-1] |= (parcel[:, :-1] != parcel[:, 1:]).astype(np.uint8)
        border = cv2.dilate(border, np.ones((3, 3), np.uint8))
        hedge = border.astype(bool) & (fractal_noise((size, size), rng, 40, 2) > 0.35)
        self.image[hedge] = np.array((62, 84, 46), np.float32) + grain[hedge, None]

    def water(self, lake_fraction: float, river_probability: float) -> None:
        size, rng = self.size, self.rng
        mask = np.zeros((size, size), dtype=np.uint8)
        if lake_fraction > 0:
            noise = fractal_noise((size, size), rng, 3, 3)
            mask |= (noise > np.quantile(noise, 1.0 - lake_fraction)).astype(np.uint8)
        if rng.random() < river_probability:
            points = self._meander(rng.integers(0, 2) == 0, amplitude=0.12)
            width = int(rng.integers(14, 28))
            cv2.polylines(mask, [points], False, 1, thickness=width, lineType=cv2.LINE_AA)
        if not mask.any():
            return
        depth = cv2.distanceTransform(mask, cv2.DIST_L2, 3)
        t = np.clip(depth / 14.0, 0.0, 1.0)[..., None]
        shore, deep = np.array((86, 104, 92), np.float32), np.array((26, 50, 70), np.float32)
        ripple = (fractal_noise((size, size), rng, 60, 2)[..., None] - 0.5) * 8.0
        water = shore * (1 - t) + deep * t + ripple
        inside = mask.astype(bool)
        self.image[inside] = water[inside]
        self.labels[inside] = LandCover.WATER

    def woodland(self, fraction: float, scattered_trees: int) -> None:
        size, rng = self.size, self.rng
        free = self.labels == LandCover.BACKGROUND
        crowns: list[tuple[float, float]] = []
        if fraction > 0:
            noise = fractal_noise((size, size), rng, 5, 4)
            threshold = np.quantile(noise[free], 1.0 - min(fraction / max(free.mean(), 1e-6), 1.0))
            forest = free & (noise > threshold)
            understory = np.array((34, 52, 30), np.float32)
            self.image[forest] = understory + rng.normal(0, 4, (int(forest.sum()), 1))
            self.labels[forest] = LandCover.WOODLAND
            mean_radius = 7.5
            count = int(forest.sum() / (np.pi * mean_radius**2) * 1.6)
            candidates = rng.random((count, 2)) * size
            keep = forest[candidates[:, 0].astype(int), candidates[:, 1].astype(int)]
            crowns.extend(map(tuple, candidates[keep]))
        # Lone trees in the fields, where the ground is still open.
        loose = rng.random((scattered_trees, 2)) * size
        keep = free[loose[:, 0].astype(int), loose[:, 1].astype(int)]
        crowns.extend(map(tuple, loose[keep]))
        self._draw_crowns(np.array(crowns, dtype=np.float32).reshape(-1, 2))

    def _draw_crowns(self, centres: np.ndarray) -> None:
        rng, image, labels = self.rng, self.image, self.labels
        radii = rng.uniform(4.5, 10.5, len(centres))
        colours = _CROWN_COLOURS[rng.integers(0, len(_CROWN_COLOURS), len(centres))]
        colours = colours * rng.uniform(0.85, 1.15, (len(centres), 1)).astype(np.float32)
        # Shadows first, all of them, so that no crown is painted over by a neighbour's shadow.
        for (row, col), radius in zip(centres, radii, strict=True):
            shadow = (int(col + radius * 0.6), int(row + radius * 0.6))
            cv2.circle(image, shadow, int(radius), (20, 30, 18), -1, cv2.LINE_AA)
            cv2.circle(labels, shadow, int(radius * 0.8), int(LandCover.WOODLAND), -1)
        for (row, col), radius, colour in zip(centres, radii, colours, strict=True):
            centre = (int(col), int(row))
            cv2.circle(image, centre, int(radius), colour.tolist(), -1, cv2.LINE_AA)
            lit = (int(col - radius * 0.3), int(row - radius * 0.3))
            cv2.circle(
                image, lit, max(int(radius * 0.5), 1), (colour * 1.25).tolist(), -1, cv2.LINE_AA
            )
            cv2.circle(labels, centre, int(radius), int(LandCover.WOODLAND), -1)

    def roads(self, main_roads: int, street_spacing: float) -> None:
        size, rng = self.size, self.rng
        lines: list[tuple[np.ndarray, int]] = []
        for index in range(main_roads):
            lines.append((self._meander(index % 2 == 0, amplitude=0.08), int(rng.integers(10, 15))))
        if street_spacing > 0:
            for horizontal in (True, False):
                position = rng.uniform(0.3, 0.7) * street_spacing
                while position < size:
                    offset = int(position + rng.normal(0, street_spacing * 0.08))
                    ends = [(0, offset), (size - 1, offset)]
                    points = np.array(ends if horizontal else [e[::-1] for e in ends], np.int32)
                    lines.append((points, int(rng.integers(8, 12))))
                    position += street_spacing * rng.uniform(0.8, 1.2)
        verge = np.zeros((self.size, self.size), dtype=np.uint8)
        for points, width in lines:
            cv2.polylines(verge, [points], False, 1, thickness=width + 8)
            cv2.polylines(self.road_mask, [points], False, 1, thickness=width)
        grain = rng.normal(0, 5, (size, size)).astype(np.float32)
        on_verge = verge.astype(bool) & ~self.road_mask.astype(bool)
        self.image[on_verge] = np.array((150, 146, 112), np.float32) + grain[on_verge, None]
        asphalt = self.road_mask.astype(bool)
        self.image[asphalt] = np.array((104, 104, 106), np.float32) + grain[asphalt, None]
        self.labels[on_verge & (self.labels == LandCover.WOODLAND)] = LandCover.BACKGROUND
        self.labels[asphalt] = LandCover.ROAD

    def buildings(self, per_megapixel: float) -> None:
        size, rng = self.size, self.rng
        count = int(per_megapixel * size * size / 1e6)
        if count == 0:
            return
        to_road = cv2.distanceTransform(1 - self.road_mask, cv2.DIST_L2, 5)
        near = (to_road > 14) & (to_road < 70) & (self.labels == LandCover.BACKGROUND)
        rows, cols = np.nonzero(near)
        if len(rows) == 0:
            return
        picks = rng.choice(len(rows), size=min(count * 3, len(rows)), replace=False)
        grad_r, grad_c = np.gradient(to_road)
        shadow_mask = np.zeros((size, size), dtype=np.uint8)
        roofs: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        occupied = np.zeros((size, size), dtype=np.uint8)
        for pick in picks:
            if len(roofs) >= count:
                break
            row, col = int(rows[pick]), int(cols[pick])
            length, depth = rng.uniform(16, 40), rng.uniform(11, 24)
            # Long side parallel to the road: perpendicular to the distance gradient.
            angle = np.degrees(np.arctan2(grad_r[row, col], grad_c[row, col])) + 90.0
            box = cv2.boxPoints(((col, row), (length, depth), angle))
            corners = np.round(box).astype(np.int32)
            lo, hi = corners.min(axis=0) - 4, corners.max(axis=0) + 4
            if lo.min() < 0 or hi.max() >= size:
                continue
            window = (slice(lo[1], hi[1]), slice(lo[0], hi[0]))
            if (
                occupied[window].any()
                or (self.labels[window] != LandCover.BACKGROUND).mean() > 0.05
            ):
                continue
            cv2.fillPoly(occupied, [corners], 1)
            reach = 0.35 * depth + 3.0
            shift = np.round(_SHADOW_DIRECTION[::-1] * reach).astype(np.int32)
            # The shadow is the footprint swept along the sun direction: the hull of both.
            hull = cv2.convexHull(np.concatenate([corners, corners + shift]))
            cv2.fillConvexPoly(shadow_mask, hull, 1)
            roofs.append((box, corners, _ROOF_COLOURS[rng.integers(0, len(_ROOF_COLOURS))]))
        shade = shadow_mask.astype(bool) & (self.labels != LandCover.WATER)
        self.image[shade] *= 0.55
        for box, corners, colour in roofs:
            # Gable roof: the two halves either side of the ridge catch the sun differently.
            a, b, c, d = box
            long_first = np.linalg.norm(b - a) >= np.linalg.norm(c - b)
            if long_first:
                ridge = ((a + d) / 2, (b + c) / 2)
                halves = [
                    np.array([a, b, ridge[1], ridge[0]]),
                    np.array([ridge[0], ridge[1], c, d]),
                ]
            else:
                ridge = ((a + b) / 2, (d + c) / 2)
                halves = [
                    np.array([a, ridge[0], ridge[1], d]),
                    np.array([ridge[0], b, c, ridge[1]]),
                ]
            for half, light in zip(halves, (1.12, 0.82), strict=True):
                cv2.fillConvexPoly(
                    self.image,
                    np.round(half).astype(np.int32),
                    (colour * light).tolist(),
                    cv2.LINE_AA,
                )
            cv2.polylines(
                self.image,
                [np.round(np.array(ridge)).astype(np.int32)],
                False,
                (colour * 0.6).tolist(),
                1,
                cv2.LINE_AA,
            )
            cv2.fillConvexPoly(self.labels, corners, int(LandCover.BUILDING))

    def _meander(self, horizontal: bool, amplitude: float) -> np.ndarray:
        """A smooth polyline crossing the map edge to edge, as (x, y) int32 points."""
        size, rng = self.size, self.rng
        along = np.linspace(-0.05 * size, 1.05 * size, 200)
        knots = rng.normal(0.0, amplitude * size, 7)
        knots[0] += rng.uniform(0.2, 0.8) * size
        knots[1:] += knots[0]
        across = np.interp(along, np.linspace(along[0], along[-1], len(knots)), knots)
        kernel = np.exp(-0.5 * (np.arange(-24, 25) / 8.0) ** 2)
        across = np.convolve(np.pad(across, 24, mode="edge"), kernel / kernel.sum(), "valid")
        xy = np.stack([along, across], axis=1) if horizontal else np.stack([across, along], 1)
        return np.round(xy).astype(np.int32)

    def finish(self) -> np.ndarray:
        image = cv2.GaussianBlur(self.image, (0, 0), sigmaX=0.7)
        image += self.rng.normal(0.0, 2.5, image.shape).astype(np.float32)  # type: ignore[attr-defined]
        return np.clip(image, 0, 255).astype(np.uint8)
