"""Aerial maps: synthetic (seeded, with land cover), real NEON orthophotos, and user files."""

from pathsc.maps.base import AerialMap, LandCover, panchromatic
from pathsc.maps.files import landcover_ai_maps, load_image_map
from pathsc.maps.real import RealMapUnavailableError, real_map, real_map_names
from pathsc.maps.synthetic import PRESETS, Preset, generate_map

__all__ = [
    "PRESETS",
    "AerialMap",
    "LandCover",
    "Preset",
    "RealMapUnavailableError",
    "generate_map",
    "landcover_ai_maps",
    "load_image_map",
    "panchromatic",
    "real_map",
    "real_map_names",
]
