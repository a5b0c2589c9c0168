"""Obstacle hints: each UAV's own reading of which cells of its tile block the UGV (our extension).

The crossings left on the held-out maps are water that the decoder returns without its
colour, on tiles sent at δ = 1 as much as on low-δ ones: the full-token reconstruction
erases it too (``docs/results/map_groups_anatomy_awgn12.json``), so neither the allocator
nor a planner that models the reconstruction's errors can see it. The UAV can: it holds the
original tile. With hints on, each UAV runs the UGV's own traversability estimator
(:func:`estimate_traversability`, same camera) on its capture and sends, per cell it owns
(:meth:`TileGrid.cell_owners`: the cells whose centre lies in its tile), one bit: τ < τ_min
or not. The bits are run-length coded (Elias gamma; a mask of rivers and houses is a few
long runs: 72-211 bits a tile on average per group of the 1500 px held-out maps, in the
footprint sweep's DeiT-SC + hints runs (its runs.csv, not a results file), against 1,406
raw) and travel in
the packet's coded side information (:mod:`pathsc.link`), so they cost channel uses like the
kept-token indices and are lost with them.

The UGV then plans on τ̂ corrected by the hints (:func:`apply_hints`): a cell the UAV read as
blocked is blocked whatever the reconstruction looks like, and a cell it read as open is at
least τ_min (the dearest open ground: the bit says "passable", not how well). Cells of tiles
that did not arrive keep no hint. Texture and cost still come from the reconstruction: the
hint carries the planner's hard constraint, the tokens its costs.

Each UAV reads its hint on its camera footprint, its tile and a margin around it
(:class:`HintReading`: the grey-level cues need context beyond a tile's edge), over the
cells it owns and the cells its margin reaches (:func:`cell_aligned_capture`), its edge
replicated where a cell reaches beyond what it saw. Its tokens still cover its tile alone.
The estimator's contrast normalisation and context then see less than on the whole map,
so a hint may differ from the original map's reading at a few cells (measured in
``tests/test_hints.py`` and :class:`HintReading`).

A hint of the kind ``traversability`` (τ-direct, :data:`HINT_KINDS`) carries more than the
verdict: per owned cell, blocked or the UAV's τ on open ground quantised to
:data:`TAU_LEVELS` levels over [τ_min, 1] (:func:`quantise_tau`), run-length coded with each
run's symbol (:func:`encode_levels`). The UGV then plans on the UAVs' τ where it arrived
(:func:`apply_hints`: the level's centre), not on its reading of the reconstruction: the
on-board estimate from uncompressed pixels, sent instead of (or beside) the image.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from pathsc.tiling import TileGrid, extent
from pathsc.traversability.cells import grid_shape
from pathsc.traversability.estimator import (
    DEFAULT_ESTIMATOR,
    EstimatorParams,
    estimate_traversability,
)

# Per cell of a hint map (int8): a verdict, or (a traversability hint) the τ level
# HINT_TAU0 + k of open ground
HINT_UNKNOWN, HINT_OPEN, HINT_BLOCKED, HINT_TAU0 = -1, 0, 1, 2
# What a UAV's hint says per cell: "obstacles", one bit (τ < τ_min or not); "traversability"
# (τ-direct), blocked or its τ level
HINT_KINDS = ("obstacles", "traversability")
# Open ground's τ in [τ_min, 1] as this many levels: a step of (1 - τ_min) / 8, 0.11 at the
# default τ_min 0.1, finer than the truth's class table grades ground (0.3, 0.8, 1.0). On
# three development maps (rural, urban, mixed 1001/2001/3001) 16 levels cost 1.19-1.27x the
# bits of 8. The runs are coded by hand rather than by JPEG XL lossless (imagecodecs), which
# took 17-33 % fewer bits there: its decoder has no bound on the size a forged header
# declares, and the UGV decodes what any UAV sends.
TAU_LEVELS = 8
_SYMBOL_BITS = 4  # a traversability hint's symbols: blocked, and the 8 levels


class HintError(ValueError):
    """An obstacle hint's bits do not describe the cells they claim to."""


def owned_cells(grid: TileGrid, uav_id: int, cell_shape: tuple[int, int]) -> tuple[slice, slice]:
    """The rows and columns of the map's traversability cells that UAV ``uav_id`` owns (the
    cells whose centre lies in its tile: a rectangle, since ownership is row x column)."""
    owners = grid.cell_owners(*cell_shape)
    rows = np.flatnonzero((owners == uav_id).any(axis=1))
    cols = np.flatnonzero((owners == uav_id).any(axis=0))
    if not len(rows) or not len(cols):
        raise HintError(f"UAV {uav_id} owns no cell of a {cell_shape[0]}x{cell_shape[1]} grid")
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


@dataclass(frozen=True)
class HintReading:
    """How each UAV reads its obstacle hint: with the UGV's camera (``sensor``), obstacle
    threshold (``tau_min``) and cells (``cell_px``), on a camera footprint that reaches
    ``margin_px`` beyond its tile on every side (clipped to the map).

    Why a margin: the grey-level cues read each cell in the context of up to 7 cells around
    it (:mod:`pathsc.traversability.grey_cues`), and a UAV that sees only its tile reads the
    cells near its edges without it. On the held-out real greyscale maps (not a results
    file; measured with ``estimate_traversability`` on the original as the reference) the
    hints read 96 of 1,064 obstacle cells as open on the tile alone, 7 with a 40 px margin;
    on 30 synthetic greyscale maps 260 of 15,418 and 11. Survey flights fly with
    overlapping footprints anyway; 40 px widens a 187 px tile of a 750 px map to 267 px
    (neighbours overlap by 30 %) and a 375 px tile of a 1500 px map to 455 px (18 %). The
    tokens still cover the tile alone: only the hint reads the margin."""

    sensor: str
    tau_min: float
    cell_px: int
    margin_px: int = 40
    estimator: str = DEFAULT_ESTIMATOR
    kind: str = "obstacles"  # HINT_KINDS

    def __post_init__(self) -> None:
        if self.kind not in HINT_KINDS:
            raise HintError(f"unknown hint kind {self.kind!r}: expected one of {HINT_KINDS}")


def cell_aligned_capture(
    capture: np.ndarray, grid: TileGrid, uav_id: int, cell_px: int, margin_px: int = 0
) -> tuple[np.ndarray, tuple[slice, slice]]:
    """UAV ``uav_id``'s capture (its footprint, :meth:`TileGrid.footprint`) over whole
    cells: the cells it owns widened by the cells its margin reaches into (clipped to the
    map's grid), its edge rows and columns repeated where a cell reaches beyond what it saw
    (it has no other pixels); and the rows and columns of its own cells among that image's
    cells."""
    footprint = grid.footprint(uav_id, margin_px)
    sees = extent(footprint)
    if capture.shape[:2] != sees:
        raise HintError(
            f"capture of {capture.shape[:2]} px, UAV {uav_id} sees {sees} "
            f"(its tile and a {margin_px} px margin)"
        )
    shape = grid_shape((grid.height, grid.width), cell_px)
    owned = owned_cells(grid, uav_id, shape)
    reach = -(-margin_px // cell_px)  # context cells on each side
    cut, pads, inner = [], [], []
    for axis in (0, 1):
        first = max(0, owned[axis].start - reach)
        last = min(shape[axis], owned[axis].stop + reach)
        start = first * cell_px - footprint[axis].start  # < 0: reaches out before
        stop = last * cell_px - footprint[axis].start  # > capture: reaches out after
        size = capture.shape[axis]
        cut.append(slice(max(start, 0), min(stop, size)))
        pads.append((max(-start, 0), max(stop - size, 0)))
        inner.append(slice(owned[axis].start - first, owned[axis].stop - first))
    (top, bottom), (left, right) = pads
    seen = np.ascontiguousarray(capture[cut[0], cut[1]])
    region = cv2.copyMakeBorder(seen, top, bottom, left, right, cv2.BORDER_REPLICATE)
    return region, (inner[0], inner[1])


def tile_traversability(
    capture: np.ndarray,
    grid: TileGrid,
    uav_id: int,
    reading: HintReading,
    params: EstimatorParams | None = None,
) -> np.ndarray:
    """(rows, cols) τ over the cells UAV ``uav_id`` owns, read by the estimator on its capture
    (its footprint), its contrast normalised over regions of the ground size the UGV's are on
    the whole map (:func:`tile_params`)."""
    region, inner = cell_aligned_capture(capture, grid, uav_id, reading.cell_px, reading.margin_px)
    params = tile_params(params or EstimatorParams(), grid, region.shape)
    tau = estimate_traversability(
        region, reading.cell_px, params, reading.sensor, reading.estimator
    )
    return tau[inner]


def tile_obstacles(
    capture: np.ndarray,
    grid: TileGrid,
    uav_id: int,
    reading: HintReading,
    params: EstimatorParams | None = None,
) -> np.ndarray:
    """(rows, cols) bool over the cells UAV ``uav_id`` owns: τ < τ_min on its capture
    (:func:`tile_traversability`)."""
    return tile_traversability(capture, grid, uav_id, reading, params) < reading.tau_min


def tile_hint(capture: np.ndarray, grid: TileGrid, uav_id: int, reading: HintReading) -> bytes:
    """The bytes of UAV ``uav_id``'s hint of ``reading.kind`` on its capture."""
    tau = tile_traversability(capture, grid, uav_id, reading)
    if reading.kind == "obstacles":
        return encode_hint(tau < reading.tau_min)
    return encode_levels(quantise_tau(tau, reading.tau_min) - HINT_BLOCKED)


def quantise_tau(tau: np.ndarray, tau_min: float) -> np.ndarray:
    """int8 hint codes of τ: HINT_BLOCKED below τ_min, else HINT_TAU0 + its level among
    :data:`TAU_LEVELS` equal steps of [τ_min, 1]."""
    tau = np.asarray(tau, np.float64)
    level = np.clip(np.floor((tau - tau_min) / (1.0 - tau_min) * TAU_LEVELS), 0, TAU_LEVELS - 1)
    return np.where(tau < tau_min, HINT_BLOCKED, HINT_TAU0 + level).astype(np.int8)


def level_tau(codes: np.ndarray, tau_min: float) -> np.ndarray:
    """The τ a level code stands for: the centre of its step (:func:`quantise_tau`)."""
    step = (1.0 - tau_min) / TAU_LEVELS
    return (tau_min + (np.asarray(codes, np.float64) - HINT_TAU0 + 0.5) * step).astype(np.float32)


def tile_params(
    params: EstimatorParams, grid: TileGrid, tile_shape: tuple[int, ...]
) -> EstimatorParams:
    """``params`` for a tile of ``grid``'s map: CLAHE divides its image into a fixed number
    of regions, so on a tile the same number would normalise contrast over regions 1/n the
    size of the whole map's, and read texture differently everywhere, not only at the
    edges. Scaled to the tile, the regions cover the same ground (measured on the held-out
    real maps: 3 of 53 and 0 of 598 obstacles missed against 15 and 8 unscaled)."""
    share = np.sqrt(tile_shape[0] * tile_shape[1] / (grid.height * grid.width))
    return replace(params, clahe_tiles=max(1, round(params.clahe_tiles * share)))


def _gamma(n: int) -> str:
    """Elias gamma code of n >= 1: ⌊log2 n⌋ zeros, then n in binary."""
    binary = bin(n)[2:]
    return "0" * (len(binary) - 1) + binary


def encode_hint(mask: np.ndarray) -> bytes:
    """A bool mask (row-major) as bytes: the first cell's bit, then each run's length in
    Elias gamma, zero-padded to whole bytes."""
    flat = np.asarray(mask, bool).ravel()
    if not flat.size:
        raise HintError("an empty mask has no hint")
    edges = np.flatnonzero(np.diff(flat.astype(np.int8))) + 1
    runs = np.diff(np.concatenate([[0], edges, [flat.size]]))
    bits = ("1" if flat[0] else "0") + "".join(_gamma(int(r)) for r in runs)
    return np.packbits(np.frombuffer(bits.encode(), np.uint8) - ord("0")).tobytes()


def _unpacked(data: bytes, shape: tuple[int, int]) -> tuple[np.ndarray, int]:
    """A hint's bits and the number of cells it must describe; :class:`HintError` for no
    cells or no bytes."""
    size = int(shape[0]) * int(shape[1])
    if size <= 0:
        raise HintError(f"no cells in a {shape} hint")
    if not data:
        raise HintError("empty hint")
    return np.unpackbits(np.frombuffer(data, np.uint8)), size


def _run_at(bits: np.ndarray, at: int, filled: int, size: int) -> tuple[int, int]:
    """The Elias gamma run length at bit ``at`` and the bit after it, for a hint that has
    ``filled`` of its ``size`` cells; :class:`HintError` when the bits end inside it or the
    run overruns the cells."""
    zeros = 0
    while at < len(bits) and bits[at] == 0:
        zeros, at = zeros + 1, at + 1
    if at + zeros >= len(bits):
        raise HintError(f"hint ends inside a run length after {filled} of {size} cells")
    run = int("".join(map(str, bits[at : at + zeros + 1])), 2)
    if filled + run > size:
        raise HintError(f"hint runs over its {size} cells ({filled} + {run})")
    return run, at + zeros + 1


def _check_padding(bits: np.ndarray, at: int, size: int) -> None:
    if bits[at:].any() or len(bits) - at >= 8:
        raise HintError(f"hint carries {len(bits) - at} bits after its {size} cells")


def decode_hint(data: bytes, shape: tuple[int, int]) -> np.ndarray:
    """:func:`encode_hint` inverted for a mask of ``shape``; :class:`HintError` when the bits
    run out, overrun the cells, or leave non-zero padding."""
    bits, size = _unpacked(data, shape)
    value, at, filled = bool(bits[0]), 1, 0
    out = np.zeros(size, bool)
    while filled < size:
        run, at = _run_at(bits, at, filled, size)
        out[filled : filled + run] = value
        filled, value = filled + run, not value
    _check_padding(bits, at, size)
    return out.reshape(shape)


def encode_levels(symbols: np.ndarray) -> bytes:
    """Symbols 0..15 (row-major) as bytes: per run of equal symbols, the symbol in 4 bits
    (``_SYMBOL_BITS``) and the run's length in Elias gamma, zero-padded to whole bytes. A
    traversability hint's symbols are its codes less HINT_BLOCKED (0: blocked, 1 + k: level
    k)."""
    flat = np.asarray(symbols).ravel()
    if not flat.size:
        raise HintError("an empty mask has no hint")
    if flat.min() < 0 or flat.max() >= 1 << _SYMBOL_BITS:
        raise HintError(f"symbols {flat.min()}..{flat.max()} outside 0..{(1 << _SYMBOL_BITS) - 1}")
    edges = np.flatnonzero(np.diff(flat.astype(np.int16))) + 1
    starts = np.concatenate([[0], edges])
    runs = np.diff(np.concatenate([starts, [flat.size]]))
    bits = "".join(
        format(int(flat[at]), f"0{_SYMBOL_BITS}b") + _gamma(int(run))
        for at, run in zip(starts, runs, strict=True)
    )
    return np.packbits(np.frombuffer(bits.encode(), np.uint8) - ord("0")).tobytes()


def decode_levels(data: bytes, shape: tuple[int, int], symbols: int) -> np.ndarray:
    """:func:`encode_levels` inverted for ``shape`` cells of symbols below ``symbols``;
    :class:`HintError` when the bits run out, overrun the cells, name a symbol out of range
    or leave non-zero padding."""
    bits, size = _unpacked(data, shape)
    out = np.zeros(size, np.int8)
    at = filled = 0
    weights = 1 << np.arange(_SYMBOL_BITS - 1, -1, -1)
    while filled < size:
        if at + _SYMBOL_BITS > len(bits):
            raise HintError(f"hint ends inside a symbol after {filled} of {size} cells")
        symbol = int(bits[at : at + _SYMBOL_BITS] @ weights)
        at += _SYMBOL_BITS
        if symbol >= symbols:
            raise HintError(f"hint symbol {symbol} at cell {filled}, expected below {symbols}")
        run, at = _run_at(bits, at, filled, size)
        out[filled : filled + run] = symbol
        filled += run
    _check_padding(bits, at, size)
    return out.reshape(shape)


def split_hints(data: bytes, lengths: list[int]) -> dict[int, bytes]:
    """UAV -> hint from hints concatenated in UAV order with their lengths (0: none), as a
    received map carries them; :class:`HintError` when the lengths do not add up."""
    if sum(lengths) != len(data):
        raise HintError(f"hint lengths add up to {sum(lengths)} bytes, {len(data)} received")
    out, at = {}, 0
    for uav_id, length in enumerate(lengths):
        if length:
            out[uav_id] = bytes(data[at : at + length])
        at += length
    return out


def hint_map(
    hints: dict[int, bytes], grid: TileGrid, cell_shape: tuple[int, int], kind: str = "obstacles"
) -> tuple[np.ndarray, list[tuple[int, str]]]:
    """The (rows, cols) int8 hint map of the UAVs' decoded hints of ``kind`` (HINT_UNKNOWN
    where none arrived) and the (UAV, reason) of each hint that did not decode, left
    unknown."""
    if kind not in HINT_KINDS:
        raise HintError(f"unknown hint kind {kind!r}: expected one of {HINT_KINDS}")
    out = np.full(cell_shape, HINT_UNKNOWN, np.int8)
    dropped: list[tuple[int, str]] = []
    for uav_id, data in sorted(hints.items()):
        try:
            cells = owned_cells(grid, uav_id, cell_shape)
            if kind == "obstacles":
                out[cells] = np.where(decode_hint(data, extent(cells)), HINT_BLOCKED, HINT_OPEN)
            else:
                symbols = decode_levels(data, extent(cells), 1 + TAU_LEVELS)
                out[cells] = symbols + HINT_BLOCKED
        except HintError as error:
            dropped.append((uav_id, str(error)))
    return out, dropped


def apply_hints(
    tau: np.ndarray, hints: np.ndarray, tau_min: float, blocked_tau: float | None = None
) -> np.ndarray:
    """τ̂ with the hints' verdicts: cells hinted blocked at ``blocked_tau`` (default the
    estimator's floor) unless read lower, cells hinted open at least τ_min, cells given a τ
    level at that level's τ (:func:`level_tau`), the rest as read."""
    if np.shape(hints) != np.shape(tau):
        raise HintError(f"hint map {np.shape(hints)} for a τ̂ of {np.shape(tau)}")
    floor = EstimatorParams().tau_floor if blocked_tau is None else blocked_tau
    tau = np.asarray(tau)
    verdicts = np.where(
        hints == HINT_BLOCKED,
        np.minimum(tau, floor),
        np.where(hints == HINT_OPEN, np.maximum(tau, tau_min), tau),
    )
    return np.where(hints >= HINT_TAU0, level_tau(hints, tau_min), verdicts).astype(tau.dtype)
