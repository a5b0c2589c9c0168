"""The paper's evaluation (Section VI; Figs. 4-6, Table I) as a resumable, parallel sweep.

Per map: the reference path p* on the ORIGINAL map's graph G for each start/goal pair; then
for every channel, SNR and codec the received map, its graph Ĝ, p̂* and the metrics of
:mod:`pathsc.metrics`, all weights on G.

Variants: ``path_sc`` runs the MC-LBC loop closed over ``epochs`` epochs (epoch 0 at a uniform
δ) and reports the last epoch; the ablations re-send that epoch's map at the same mean δ:
``uniform``, ``path_only`` (the tiles the previous epoch's p̂* crosses first) and
``oracle`` (the same with p* of the original map); ``deit_sc``, ``mae_sc`` and ``jpeg`` (the
paper's JPEG at quality 30 over the coded LDPC link at link adaptation's MCS) are sent once
per map and every pair is planned on that received map; ``jpeg_capacity_bound`` sends the
same bytes over an ideal code at capacity (an upper bound, not a baseline). Our planner
extensions run Path-SC's same closed loop (``EXTENSIONS``): ``path_sc_risk``,
``path_sc_expected``, ``path_sc_fused`` (τ̂ fused over the epochs received) and
``path_sc_fused_route`` (the same, with the route's tiles sent at δ_max: route first) and
``path_sc_fused_expected`` (expected cost on the fused τ̂, p pooled over the epochs) and
``path_sc_chance`` (expected cost, the route's chance of crossing a hidden obstacle bounded)
and ``path_sc_expected_route`` (expected cost, the route's tiles sent first within the plain
loop's mean δ: route first under a budget) and ``path_sc_fused_expected_route`` (the same on
the fused τ̂, p pooled over the epochs) and ``path_sc_hints`` (the plain planner on τ̂ with the
UAVs' obstacle hints, :mod:`pathsc.traversability.hints`) and ``path_sc_hints_route`` (the
same, route first within the budget) and ``path_sc_fused_hints`` (fused planning with them);
``deit_sc_fused`` is fusion's control, DeiT-SC sent at every epoch and planned on the fused map;
``deit_sc_hints`` the hints' control, DeiT-SC sent once with them.

Equal-budget sweep (``budgets``, complex channel uses per map): at every channel, SNR and
budget, each codec fitted to the budget (:mod:`pathsc.budget`): Path-SC by its allocator's
mean δ, MAE-SC by its keep ratio, DeiT-SC only where its full cost fits, JPEG and AVIF by
resolution and quality at the MCS (:class:`pathsc.codecs.image.TileBudget`). Rows carry
``budget``; the main variants' rows have ``budget`` None.

Costs: ``channel_uses`` = complex uses of every packet of the map; airtime = uses /
bandwidth. Timings (Table I): UGV computation = traversability + graph + Dijkstra
(+ allocation for Path-SC); end-to-end = the median tile encode (the UAVs encode in
parallel) + the airtime of all 16 packets on the one shared uplink + the UGV decoding all 16
tiles (one batch); total = end-to-end + UGV computation.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from pathsc.allocation import (
    AllocationParams,
    LinkState,
    oracle_delta,
    path_only_delta,
    uniform_delta,
)
from pathsc.budget import header_scheme, kept_for_budget, tile_budget
from pathsc.channels import ChannelConfig
from pathsc.codecs.base import JPEG_QUALITY, NO_MCS, Transceiver
from pathsc.codecs.image import ImageTransceiver, TileBudget
from pathsc.digital.mcs import LinkAdaptation
from pathsc.link import Uplink
from pathsc.maps.base import panchromatic
from pathsc.metrics import blocked_read_open, compare_paths, crossed_cells
from pathsc.pipeline import SentMap, send_map
from pathsc.planning import CostModel, choose_endpoints, shortest_path
from pathsc.seeds import derive_seed
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability
from pathsc.traversability.hints import HintReading
from pathsc.traversability.labels import (
    BLOCKED_BY_BUILDING,
    BLOCKED_BY_WATER,
    blocking_cover,
)
from pathsc.ugv import PlannerConfig, PlanResult, UgvPlanner
from pathsc_apps.experiments.evaluation_summary import EXTENSION_VARIANTS, SEMANTIC
from pathsc_apps.experiments.map_sets import EVALUATION_SEEDS, evaluation_real_maps

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff")

CHANNELS = ("awgn", "rayleigh_block")
# The default grid (channel, SNR dB), chosen so that 104 maps x 4 pairs fit 90 minutes on two
# workers with the paper's variants (67 min on 2026-12-18, main_variants(()); the planner
# extensions and the fused control lengthen it): the main variants on every condition; the
# ablations, the coded JPEG q30 (1.2 Mbit of LDPC decoding per map) and the equal-budget sweep
# only where the page's claims are tested.
CONDITIONS = (
    ("awgn", 0.0),
    ("awgn", 6.0),
    ("awgn", 12.0),
    ("awgn", 18.0),
    ("rayleigh_block", 12.0),
)
ABLATION_CONDITIONS = (("awgn", 12.0), ("rayleigh_block", 12.0))
JPEG_CONDITIONS = (("awgn", 12.0),)
BUDGET_CONDITIONS = (("awgn", 12.0),)
# codec and link; EXTENSION_VARIANTS: Path-SC's UGV with our extensions; deit_sc_fused:
# fused planning's control (DeiT-SC sent every epoch)
VARIANTS = (
    "path_sc",
    *EXTENSION_VARIANTS,
    "deit_sc",
    "deit_sc_fused",
    "deit_sc_hints",
    "mae_sc",
    "jpeg",
    "jpeg_capacity_bound",
)
ABLATIONS = ("path_sc_uniform", "path_sc_path_only", "path_sc_oracle")
VARIANT_CODEC = {
    "path_sc": "path_sc",
    "deit_sc": "deit_sc",
    "mae_sc": "mae_sc",
    "jpeg": "jpeg",
    "jpeg_capacity_bound": "jpeg",
    "avif": "avif",
    **{v: "path_sc" for v in EXTENSION_VARIANTS},
    "deit_sc_fused": "deit_sc",
    "deit_sc_hints": "deit_sc",
    **{a: "path_sc" for a in ABLATIONS},
}
# z of the risk-aware Path-SC variant (our extension): its UGV plans, and MC-LBC samples, on
# τ̂ − z·σ_τ (pathsc.ugv); the same transmissions' epoch 0 as Path-SC's.
RISK_Z = 1.0
# The chance-constrained variant's bound on its route's modelled chance of crossing a hidden
# obstacle: of 0.02 (issue #15's goal), 0.005 and 0.001, the one with the fewest crossings on
# 36 calibration maps (README, "Chance-constrained planning"), where the model's route
# chances added up to half the crossings observed.
CROSSING_CHANCE = 0.005
# Path-SC's closed loop with our planner extensions (PlannerConfig options, pathsc.ugv): the
# same loop, sampler seeds and epoch-0 transmission as path_sc, so they compare paired.
EXTENSIONS: dict[str, dict[str, float | bool]] = dict(
    zip(
        EXTENSION_VARIANTS,
        (
            {"risk_z": RISK_Z},
            {"obstacle_risk": True},
            {"fuse_epochs": True},
            {"fuse_epochs": True},
            {"fuse_epochs": True, "obstacle_risk": True},
            {"obstacle_risk": True, "crossing_chance": CROSSING_CHANCE},
            {"obstacle_risk": True},
            {"fuse_epochs": True, "obstacle_risk": True},
            {},  # path_sc_hints: the plain planner, on τ̂ corrected by the UAVs' hints
            {},  # path_sc_hints_route: the same, the route's tiles first within the budget
            {"fuse_epochs": True},  # path_sc_fused_hints: fused planning with the hints
        ),
        strict=True,
    )
)
CLOSED_LOOP = ("path_sc", *EXTENSIONS)  # run by path_sc_rows, not sent once per map
# Fused planning's control: a fixed-ratio codec sent at every epoch of the loop (fresh channel
# draws, the same δ) and planned on the fused map, to tell what fusing gives a codec whose
# reconstruction does not change between epochs from what Path-SC's changing δ_k give.
FUSED_CONTROLS = {"deit_sc_fused": "deit_sc"}
# The variants whose UAVs send obstacle hints (pathsc.traversability.hints): Path-SC's plain
# loop with them, the same with the route first within the budget or on the fused map, and
# their control, DeiT-SC sent once with them (it comes with any of them).
HINTED = ("path_sc_hints", "path_sc_hints_route", "path_sc_fused_hints", "deit_sc_hints")
HINT_CONTROLS = ("deit_sc_hints",)
# A variant's allocation options (AllocationParams): the fused route-first variant sends the
# tiles its route crosses at δ_max, on top of eq. (19)'s spend; the budgeted one (expected
# cost, route first) does so within ROUTE_BUDGET, the mean δ the plain loop spends (0.4495 on
# the 104 held-out maps, docs/results/map_groups_refit_awgn12.json), so it moves δ towards
# the route's tiles without sending more.
ROUTE_DELTA = 1.0
ROUTE_BUDGET = 0.45
ALLOCATION_OPTIONS: dict[str, dict[str, float]] = {
    "path_sc_fused_route": {"route_delta": ROUTE_DELTA},
    "path_sc_expected_route": {"route_delta": ROUTE_DELTA, "budget": ROUTE_BUDGET},
    "path_sc_fused_expected_route": {"route_delta": ROUTE_DELTA, "budget": ROUTE_BUDGET},
    "path_sc_hints_route": {"route_delta": ROUTE_DELTA, "budget": ROUTE_BUDGET},
}
PLANNER_OPTIONS = {**EXTENSIONS, **{v: {"fuse_epochs": True} for v in FUSED_CONTROLS}}
# Complex channel uses per map of the equal-budget sweep: about Path-SC's own cost at δ 0.5
# (≈ 27 k) and DeiT-SC's (57.6 k).
BUDGETS = (30_000,)
BUDGET_CODECS = ("path_sc", "deit_sc", "mae_sc", "jpeg", "avif")


def main_variants(extensions: tuple[str, ...], digital: bool = True) -> tuple[str, ...]:
    """A sweep's main variants with only these planner extensions, in ``VARIANTS``' order:
    the paper's codecs (the coded JPEG and its capacity bound only with ``digital``), the
    extensions asked for and, with any of them, fused planning's control. No extensions: the
    paper's comparison alone, the variants of the 2026-12-14 sweep."""
    if unknown := sorted(set(extensions) - set(EXTENSION_VARIANTS)):
        raise ValueError(
            f"unknown planner extensions {unknown}; choose from {list(EXTENSION_VARIANTS)}"
        )
    chosen = set(extensions) | ({*FUSED_CONTROLS} if extensions else set())
    if set(extensions) & set(HINTED):
        chosen |= set(HINT_CONTROLS)
    if digital:
        chosen |= {"jpeg", "jpeg_capacity_bound"}
    return tuple(v for v in VARIANTS if v in chosen or v in SEMANTIC)


@dataclass(frozen=True)
class MapSpec:
    """A map of the sweep: synthetic (kind rural/urban/mixed, seed), real (a NEON image's
    name), file (an image file's path) or landcover (a window ``name`` of the LandCover.ai
    checkout at ``path``); seen by an RGB or a one-band (``sensor="grey"``) camera. A grey
    map's reference τ and every UGV's estimator read the grey-level cues."""

    kind: str
    seed: int = 0
    name: str = ""
    path: str = ""
    sensor: str = "rgb"

    @property
    def label(self) -> str:
        base = f"file-{Path(self.path).stem}" if self.kind == "file" else None
        base = base or f"{self.kind}-{self.name or self.seed}"
        return base if self.sensor == "rgb" else f"{base}-{self.sensor}"

    @property
    def group(self) -> str:
        """The population the map's figures are reported in: synthetic or real imagery
        (a file or LandCover.ai window is real), in colour or grey."""
        imagery = "synthetic" if self.synthetic else "real"
        return imagery if self.sensor == "rgb" else f"{imagery}_{self.sensor}"

    def in_grey(self) -> MapSpec:
        return dataclasses.replace(self, sensor="grey")

    @property
    def synthetic(self) -> bool:
        return self.kind not in ("real", "file", "landcover")

    def load(self) -> np.ndarray:
        return self.load_with_labels()[0]

    def load_with_labels(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The image as the camera sees it, and the land-cover labels of a synthetic map
        (None for real imagery: the project reads no labels for it)."""
        image, labels = self._load_colour()
        return (image if self.sensor == "rgb" else panchromatic(image)), labels

    def _load_colour(self) -> tuple[np.ndarray, np.ndarray | None]:
        if self.kind == "real":
            from pathsc.maps.real import real_map

            return real_map(self.name, size=1500).image, None
        if self.kind == "file":
            from pathsc.maps.files import load_image_map

            return load_image_map(self.path, size=1500).image, None
        if self.kind == "landcover":
            from pathsc.maps.files import landcover_ai_maps

            for aerial in landcover_ai_maps(self.path):
                if aerial.name == self.name:
                    return aerial.image, None
            raise ValueError(f"no window {self.name!r} in the LandCover.ai checkout {self.path}")
        from pathsc.maps import generate_map

        aerial = generate_map(1500, seed=self.seed, preset=self.kind)
        return aerial.image, aerial.labels


@dataclass(frozen=True)
class SweepConfig:
    """What a sweep runs: the main variants at every (channel, SNR) of ``conditions``, the
    ablations, the coded JPEG q30 and the budgets only at their own conditions (a subset)."""

    maps: tuple[MapSpec, ...]
    conditions: tuple[tuple[str, float], ...] = CONDITIONS
    codecs: tuple[str, ...] = VARIANTS
    ablation_conditions: tuple[tuple[str, float], ...] = ABLATION_CONDITIONS
    jpeg_conditions: tuple[tuple[str, float], ...] = JPEG_CONDITIONS
    # Where the planner extensions and fused planning's control run; None: every condition.
    extension_conditions: tuple[tuple[str, float], ...] | None = None
    ablations: bool = True
    pairs: int = 4
    epochs: int = 3
    budgets: tuple[int, ...] = BUDGETS
    budget_conditions: tuple[tuple[str, float], ...] = BUDGET_CONDITIONS
    budget_codecs: tuple[str, ...] = BUDGET_CODECS
    jpeg_quality: int = JPEG_QUALITY
    seed: int = 0
    # Which MC-LBC sampler stream the closed loops draw from: 0 is the default seeds; another
    # K replicates every Path-SC loop under other Monte Carlo walks, with the same maps,
    # pairs and channel draws, to tell the allocator's own randomness from the maps'.
    sampler_stream: int = 0
    workers: int = 2

    def runs_at(self, variant: str, link: ChannelConfig) -> bool:
        """Whether a main variant or an ablation runs on ``link``."""
        condition = (link.model, float(link.snr_db))
        if variant == "jpeg":
            return condition in self.jpeg_conditions
        if variant in ABLATIONS:
            return self.ablations and condition in self.ablation_conditions
        if variant in EXTENSIONS or variant in FUSED_CONTROLS or variant in HINT_CONTROLS:
            return self.extension_conditions is None or condition in self.extension_conditions
        return True

    def __post_init__(self) -> None:
        for name in (
            "ablation_conditions",
            "jpeg_conditions",
            "budget_conditions",
            "extension_conditions",
        ):
            extra = set(getattr(self, name) or ()) - set(self.conditions)
            if extra:
                raise ValueError(f"{name} {sorted(extra)} are not among the conditions")

    def describe(self) -> dict:
        """The sweep's design, as the results page states it."""
        kinds: dict[str, int] = {}
        for spec in self.maps:
            kinds[spec.kind] = kinds.get(spec.kind, 0) + 1
        return {
            "maps": len(self.maps),
            "maps_by_kind": kinds,
            "map_labels": [spec.label for spec in self.maps],
            "pairs": self.pairs,
            "epochs": self.epochs,
            "conditions": [list(c) for c in self.conditions],
            "ablation_conditions": [list(c) for c in self.ablation_conditions],
            "jpeg_conditions": [list(c) for c in self.jpeg_conditions],
            "extension_conditions": None
            if self.extension_conditions is None
            else [list(c) for c in self.extension_conditions],
            "budgets": list(self.budgets),
            "budget_conditions": [list(c) for c in self.budget_conditions],
            "codecs": list(self.codecs),
            "budget_codecs": list(self.budget_codecs),
            "ablations": self.ablations,
            "jpeg_quality": self.jpeg_quality,
            "sampler_stream": self.sampler_stream,
        }

    def task_key(self, spec: MapSpec) -> str:
        """Names a map's cached runs: the sweep's settings, the models' files and the code
        that makes a run, so that a retrained checkpoint, a new σ² table or a changed
        algorithm (a sampler that draws its walks differently) never reuses old results."""
        payload = json.dumps(
            {
                **asdict(self),
                "maps": [asdict(spec)],
                "workers": 0,
                "models": model_fingerprint(),
                "code": code_fingerprint(),
            },
            sort_keys=True,
        )
        return hashlib.sha256(payload.encode()).hexdigest()[:16]


@functools.cache
def model_fingerprint() -> str:
    """SHA-256 of the shipped checkpoints and of every fitted table and model the algorithms
    read (the σ² table, the frontier's noise levels, the MCS thresholds, the grey cues, the
    hidden-obstacle model: every JSON file of ``pathsc``)."""
    import pathsc
    from pathsc.codecs.base import CHECKPOINT_DIR

    tables = sorted(Path(pathsc.__file__).parent.rglob("*.json"))
    return _files_digest([*sorted(CHECKPOINT_DIR.glob("*.pt")), *tables])


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 of the sources a run executes: the algorithms (every module of ``pathsc``)
    and this module. Any edit there, a comment included, starts the cache afresh: safer
    than judging which edits change results."""
    import pathsc

    return _files_digest([*sorted(Path(pathsc.__file__).parent.rglob("*.py")), Path(__file__)])


def _files_digest(paths: list[Path]) -> str:
    """The first 16 hex digits of a SHA-256 over each existing file's name and bytes."""
    digest = hashlib.sha256()
    for path in paths:
        if path.exists():
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def default_maps() -> tuple[MapSpec, ...]:
    """The held-out maps (:mod:`pathsc_apps.experiments.map_sets`): 100 synthetic ones,
    48 rural, 32 urban and 20 mixed, and every real image training did not use."""
    return (
        *(MapSpec(kind, seed) for kind, seeds in EVALUATION_SEEDS.items() for seed in seeds),
        *(MapSpec("real", name=name) for name in evaluation_real_maps()),
    )


def quick_maps() -> tuple[MapSpec, ...]:
    return (
        MapSpec("rural", EVALUATION_SEEDS["rural"][0]),
        MapSpec("urban", EVALUATION_SEEDS["urban"][0]),
    )


def user_maps(folder: Path | None = None, landcover: Path | None = None) -> tuple[MapSpec, ...]:
    """Evaluation maps from the command line: every image file in ``folder`` and every
    window of a LandCover.ai checkout."""
    specs: list[MapSpec] = []
    if folder is not None:
        images = sorted(p for p in Path(folder).iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not images:
            raise ValueError(f"no image files ({', '.join(IMAGE_SUFFIXES)}) in {folder}")
        specs += [MapSpec("file", path=str(p)) for p in images]
    if landcover is not None:
        from pathsc.maps.files import landcover_ai_maps

        specs += [
            MapSpec("landcover", name=m.name, path=str(landcover))
            for m in landcover_ai_maps(landcover)
        ]
    return tuple(specs)


@dataclass
class _Codecs:
    """Transceivers loaded once per worker."""

    jpeg_quality: int
    seed: int
    cache: dict = field(default_factory=dict)

    def get(self, variant: str):
        from pathsc.codecs import load_transceiver

        name = VARIANT_CODEC[variant]
        if name not in self.cache:
            self.cache[name] = load_transceiver(
                name, jpeg_quality=self.jpeg_quality, seed=self.seed
            )
        return self.cache[name]


class MapEvaluation:
    """One map of the sweep: its original graph, start/goal pairs and reference paths p*,
    and every run on it (see the module docstring)."""

    def __init__(self, spec: MapSpec, config: SweepConfig) -> None:
        self.spec, self.config = spec, config
        self.image, labels = spec.load_with_labels()
        self.grid = TileGrid(self.image.shape[0], self.image.shape[1], 4)
        self.cost_model = model = CostModel()
        self.tau = estimate_traversability(self.image, 10, sensor=spec.sensor)
        traversable = model.traversable(self.tau)
        self.costs, self.blocked = model.vertex_costs(self.tau), ~traversable
        # What blocks each cell on the ground, where labels exist (crossing anatomy)
        self.cover = None if labels is None else blocking_cover(labels, 10)
        label = spec.label
        self.pairs = [
            choose_endpoints(traversable, seed=derive_seed(config.seed, label, "pair", i))
            for i in range(config.pairs)
        ]
        self.references = [shortest_path(self.costs, s, g).vertices for s, g in self.pairs]
        # How a hinted variant's UAVs read their obstacle hints (the default footprint margin)
        self.hint_reading = HintReading(spec.sensor, model.tau_min, PlannerConfig.cell_px)
        self.codecs = _Codecs(config.jpeg_quality, config.seed)
        self.adaptation = LinkAdaptation()
        # Path-SC's epoch 0 (a uniform δ, before any route is known) is the same
        # transmission for every pair: sent once per link and δ, planned per pair.
        self._first_epoch: dict[tuple, SentMap] = {}

    def rows(self) -> list[dict]:
        """Every run of the map: all conditions, codecs, pairs, ablations and budgets."""
        rows: list[dict] = []
        for channel, snr in self.config.conditions:
            link = ChannelConfig(channel, float(snr))
            context = dict(
                map=self.spec.label,
                kind=self.spec.kind,
                group=self.spec.group,
                channel=channel,
                snr_db=float(snr),
                budget=None,
            )
            for variant in self.config.codecs:
                if not self.config.runs_at(variant, link):
                    continue
                if variant in FUSED_CONTROLS:
                    rows += self.fused_control_rows(context, variant, link)
                elif variant not in CLOSED_LOOP:
                    rows += self.fixed_ratio_rows(context, variant, link)
            for variant in CLOSED_LOOP:
                if variant in self.config.codecs and self.config.runs_at(variant, link):
                    for pair in range(self.config.pairs):
                        rows += self.path_sc_rows(context, pair, link, variant=variant)
            if (channel, float(snr)) in self.config.budget_conditions:
                for budget in self.config.budgets:
                    rows += self.budget_rows({**context, "budget": budget}, link, budget)
        return rows

    def planner(
        self,
        pair: int,
        adaptive: bool,
        mean_delta: float | None = None,
        link: ChannelConfig | None = None,
        variant: str = "path_sc",
    ) -> UgvPlanner:
        """The UGV of one pair; an adaptive one's MC-LBC sampler is seeded by the run
        (map, pair, channel, SNR, mean δ and, past 0, the sweep's sampler stream), not by a
        stream shared with other runs."""
        start, goal = self.pairs[pair]
        # A variant's own budget (ALLOCATION_OPTIONS) replaces the free loop's None.
        allocation = AllocationParams(
            **{"budget": mean_delta, **ALLOCATION_OPTIONS.get(variant, {})}
        )
        identity = (None, None) if link is None else (link.model, float(link.snr_db))
        stream = () if self.config.sampler_stream == 0 else ("stream", self.config.sampler_stream)
        seed = derive_seed(
            self.config.seed,
            self.spec.label,
            "sampler",
            pair,
            *identity,
            "free" if mean_delta is None else float(mean_delta),
            *stream,
        )
        config = PlannerConfig(
            start=start,
            goal=goal,
            adaptive=adaptive,
            seed=seed,
            allocation=allocation,
            sensor=self.spec.sensor,
            **PLANNER_OPTIONS.get(variant, {}),
        )
        return UgvPlanner(self.grid, config)

    def send(
        self,
        variant: str,
        delta: np.ndarray,
        epoch: int,
        link: ChannelConfig,
        codec: Transceiver | None = None,
    ) -> SentMap:
        codec = codec or self.codecs.get(variant)
        digital = "capacity_bound" if variant == "jpeg_capacity_bound" else "ldpc"
        seed = channel_seed(self.config.seed, self.spec.label, link)
        uplink = Uplink(link, digital, seed, self.adaptation)
        key = (self.config.seed, self.spec.label)  # MAE-SC's masks: map, epoch and UAV
        return send_map(
            codec,
            self.grid,
            self.image,
            delta,
            uplink,
            epoch,
            key,
            hints=self.hint_reading if variant in HINTED else None,
        )

    def plan(
        self, sent: SentMap, codec: str, link: ChannelConfig, planner: UgvPlanner
    ) -> PlanResult:
        assembled = sent.assembled
        return planner.plan(
            sent.assembled.epoch,
            assembled.image,
            assembled.received,
            assembled.delta,
            LinkState(codec, link.snr_db, link.model),
            sent.hints,
        )

    def send_and_plan(
        self,
        variant: str,
        delta: np.ndarray,
        epoch: int,
        link: ChannelConfig,
        planner: UgvPlanner,
    ) -> tuple[SentMap, PlanResult]:
        sent = self.send(variant, delta, epoch, link)
        return sent, self.plan(sent, VARIANT_CODEC[variant], link, planner)

    def row(
        self,
        context: dict,
        variant: str,
        pair: int,
        run: tuple[SentMap, PlanResult],
        delta: np.ndarray | None = None,
    ) -> dict:
        sent, plan = run
        row = _row(
            context,
            variant,
            pair,
            sent,
            plan,
            self.costs,
            self.blocked,
            self.references[pair],
            delta,
        )
        # The hidden-obstacle model's chance that the route crosses an obstacle (expected-cost
        # planners only): what the chance-constrained variant bounds, beside what happened
        modelled = {"modelled_crossing_chance": plan.crossing_chance}
        # What the UAVs' obstacle hints cost and how many failed to decode (0 without hints)
        hints = {
            "hint_bits": sum(8 * len(p.obstacle_hint) for p in sent.packets),
            "hint_drops": sent.hint_drops,
        }
        return {**row, **self.crossing_anatomy(sent, plan), **modelled, **hints}

    def crossing_anatomy(self, sent: SentMap, plan: PlanResult) -> dict:
        """What the planning map lost and what the route ran into.

        ``blocked_read_open``: the share of G's obstacles the planning τ̂ reads as
        traversable; ``..._route_tiles``: the same within the tiles the planned route
        crosses (those an adaptive codec sends best). For a route that crosses an obstacle:
        the lowest δ its crossed cells' tiles were sent at in this epoch (None if one was
        lost), the highest τ on G among those cells (near τ_min: a marginal obstacle) and,
        on synthetic maps, how many were water and how many buildings."""
        path = plan.path.vertices
        crossed = crossed_cells(self.blocked, path)
        read_open = self.cost_model.traversable(plan.tau)
        owners = self.grid.cell_owners(*self.tau.shape)
        route_tiles = self.grid.crossed_by(path, *self.tau.shape)[owners]
        row: dict = {
            "blocked_read_open": blocked_read_open(self.blocked, read_open),
            "blocked_read_open_route_tiles": blocked_read_open(
                self.blocked & route_tiles, read_open
            ),
            "crossed_tile_delta_min": None,
            "crossed_tau_original_max": None,
            "crossed_water": None,
            "crossed_building": None,
        }
        if not len(crossed):
            return row
        sent_delta = sent.assembled.delta[owners[crossed[:, 0], crossed[:, 1]]]
        if np.all(np.isfinite(sent_delta)):
            row["crossed_tile_delta_min"] = float(sent_delta.min())
        row["crossed_tau_original_max"] = float(self.tau[crossed[:, 0], crossed[:, 1]].max())
        if self.cover is not None:
            cover = self.cover[crossed[:, 0], crossed[:, 1]]
            row["crossed_water"] = int(np.sum(cover == BLOCKED_BY_WATER))
            row["crossed_building"] = int(np.sum(cover == BLOCKED_BY_BUILDING))
        return row

    def sent_once_rows(
        self, context: dict, variant: str, link: ChannelConfig, codec: Transceiver | None = None
    ) -> list[dict]:
        """A codec that does not adapt to the route: one received map, every pair planned on
        it."""
        sent = self.send(variant, np.ones(self.grid.count), 0, link, codec)
        if codec is not None:
            context = {**context, **_operating_point_fields(codec, self.grid.split(self.image))}
        rows = []
        for pair in range(self.config.pairs):
            plan = self.plan(sent, VARIANT_CODEC[variant], link, self.planner(pair, False))
            rows.append(self.row(context, variant, pair, (sent, plan)))
        return rows

    def fixed_ratio_rows(self, context: dict, variant: str, link: ChannelConfig) -> list[dict]:
        """DeiT-SC (δ = 1), MAE-SC (its own ratio) and JPEG (quality 30), sent once."""
        return self.sent_once_rows(context, variant, link)

    def fused_control_rows(self, context: dict, variant: str, link: ChannelConfig) -> list[dict]:
        """A fixed-ratio codec sent at each of the loop's epochs (epoch 0 is the sent-once
        variant's transmission), every pair planned on the fused map of the last epoch."""
        codec = FUSED_CONTROLS[variant]
        sends = [
            self.send(codec, np.ones(self.grid.count), epoch, link)
            for epoch in range(self.config.epochs)
        ]
        rows = []
        for pair in range(self.config.pairs):
            planner = self.planner(pair, False, variant=variant)
            plans = [self.plan(sent, codec, link, planner) for sent in sends]
            rows.append(self.row(context, variant, pair, (sends[-1], plans[-1])))
        return rows

    def path_sc_rows(
        self,
        context: dict,
        pair: int,
        link: ChannelConfig,
        mean_delta: float | None = None,
        variant: str = "path_sc",
    ) -> list[dict]:
        """The closed MC-LBC loop over ``epochs`` epochs, its last epoch, and (for plain
        ``path_sc`` without a budget) the ablations re-sending that epoch's map at other δ of
        the same mean. ``variant`` is path_sc or one of EXTENSIONS."""
        epochs = self.config.epochs
        planner = self.planner(pair, True, mean_delta=mean_delta, link=link, variant=variant)
        first = 0.5 if mean_delta is None else mean_delta
        delta = np.full(self.grid.count, first)
        known = None  # p̂* the UGV had when it chose the δ of the last epoch
        # What the UAVs send: Path-SC's packets, with obstacle hints for a hinted variant
        sent_as = variant if variant in HINTED else "path_sc"
        for epoch in range(epochs):
            if epoch == 0:
                key = (link, first, sent_as)
                if key not in self._first_epoch:
                    self._first_epoch[key] = self.send(sent_as, delta, 0, link)
                sent = self._first_epoch[key]
                run = (sent, self.plan(sent, "path_sc", link, planner))
            else:
                run = self.send_and_plan(sent_as, delta, epoch, link, planner)
            if epoch == epochs - 2:
                known = run[1].path.vertices
            delta_used, delta = delta, run[1].delta_next
        rows = [self.row(context, variant, pair, run, delta_used)]
        plain_loop = variant == "path_sc" and mean_delta is None
        if not plain_loop or not self.config.runs_at(ABLATIONS[0], link):
            return rows
        known = run[1].path.vertices if known is None else known
        mean = float(np.mean(delta_used))  # every ablation spends what MC-LBC spent
        shape = self.tau.shape
        ablations = {
            "path_sc_uniform": uniform_delta(16, mean),
            "path_sc_path_only": path_only_delta(self.grid, known, shape, mean=mean),
            "path_sc_oracle": oracle_delta(self.grid, self.references[pair], shape, mean=mean),
        }
        for variant, ablation in ablations.items():
            replay = self.send_and_plan(
                variant, ablation, epochs - 1, link, self.planner(pair, False)
            )
            rows.append(self.row(context, variant, pair, replay, ablation))
        return rows

    def budget_rows(self, context: dict, link: ChannelConfig, budget: int) -> list[dict]:
        """Every budget codec fitted to ``budget`` channel uses per map (module docstring)."""
        per_tile = tile_budget(budget, self.grid.count)
        rows: list[dict] = []
        for variant in self.config.budget_codecs:
            if variant in ("jpeg", "avif"):
                scheme = self.adaptation.choose(link.snr_db, link.model)
                codec = ImageTransceiver(variant, budget=TileBudget(per_tile, scheme))
                rows += self.sent_once_rows(context, variant, link, codec)
                continue
            semantic = self.codecs.get(variant)
            config = semantic.config
            header = header_scheme(self.adaptation, link.snr_db, link.model, config.tokens)
            kept = kept_for_budget(per_tile, config.tokens, config.symbol_dim, header)
            ratio = kept / config.tokens
            if variant == "deit_sc" and kept == config.tokens:
                rows += self.sent_once_rows(context, variant, link)
            elif variant == "mae_sc" and kept > 0:
                rows += self.sent_once_rows(context, variant, link, semantic.with_mae_keep(ratio))
            elif variant == "path_sc" and ratio >= AllocationParams.delta_min:
                for pair in range(self.config.pairs):
                    rows += self.path_sc_rows(context, pair, link, min(ratio, 1.0))
        return rows


def channel_seed(base: int, map_label: str, link: ChannelConfig) -> int:
    """The uplink seed of one map under one channel and SNR (the uplink keys each packet's
    draws further by epoch and UAV): every map draws its own noise and fades (with one seed
    for all, the 16 UAVs' fades would repeat on every map). The codec, pair and budget are
    left out on purpose: every codec on a map and condition meets the same fades (common
    random numbers), so that a paired comparison compares codecs, not channel luck."""
    return derive_seed(base, map_label, "channel", link.model, float(link.snr_db))


def evaluate_map(spec: MapSpec, config: SweepConfig) -> list[dict]:
    """Every run of one map (one process-pool task)."""
    import torch

    torch.set_num_threads(1)
    return MapEvaluation(spec, config).rows()


def _median_mcs(sent: SentMap) -> int | None:
    """The median MCS index of the map's digital parts (None: nothing sent digitally)."""
    indices = [p.mcs for p in sent.packets if p.mcs != NO_MCS]
    return int(np.median(indices)) if indices else None


def _operating_point_fields(codec: Transceiver, tiles: list[np.ndarray]) -> dict:
    """What a budgeted image transmitter chose per tile: median scale and quality, and how
    many tiles nothing fitted."""
    if not isinstance(codec, ImageTransceiver) or codec.budget is None:
        return {}
    points = [codec.choose(tile) for tile in tiles]
    chosen = [p for p in points if p is not None]
    return {
        "digital_scale": float(np.median([p.scale for p in chosen])) if chosen else None,
        "digital_quality": float(np.median([p.quality for p in chosen])) if chosen else None,
        "tiles_unsent": len(points) - len(chosen),
    }


def _row(context, variant, pair_index, sent, plan, costs, blocked, reference, delta=None):
    comparison = compare_paths(costs, blocked, reference, plan.path.vertices)
    airtime_ms = sum(p.airtime_s for p in sent.packets) * 1e3
    encode_ms = float(np.median(sent.encode_ms))
    decode_ms = sent.decode_ms
    end_to_end = encode_ms + airtime_ms + decode_ms
    row = {
        **context,
        "codec": variant,
        "pair": pair_index,
        **comparison.as_dict(),
        "data_kb": sent.assembled.data_bits / 1e3,
        "channel_uses": sent.assembled.channel_uses,
        "mcs": _median_mcs(sent),
        "ugv_ms": plan.ugv_ms,
        "encode_ms": encode_ms,
        "decode_ms": decode_ms,
        "airtime_ms": airtime_ms,
        "end_to_end_ms": end_to_end,
        "total_ms": end_to_end + plan.ugv_ms,
        "mean_delta": float(np.mean(delta))
        if delta is not None
        else float(np.nanmean(sent.assembled.delta)),
        "tiles_lost": int((~sent.assembled.received).sum()),
        # |W_t| / |V| of the epoch's MC-LBC pass (1 for an offline pass), None without one
        "window_share": None
        if plan.allocation is None
        else plan.allocation.window_vertices / plan.allocation.total_vertices,
    }
    row["exact_match"] = int(row["exact_match"])
    return row


def run_sweep(config: SweepConfig, out: Path, progress: bool = True) -> list[dict]:
    """Every map in a process pool, one task per map (its channels, SNRs, pairs and
    budgets), each task's runs cached under ``out/cache`` so that an interrupted sweep
    resumes; the bar shows maps done and the ETA. Writes ``skipped.json`` (maps that could
    not be evaluated, and why) and ``timing.json`` (this call's wall time)."""
    from tqdm import tqdm

    started = time.monotonic()
    cache = out / "cache"
    cache.mkdir(parents=True, exist_ok=True)
    by_map: dict[str, list[dict]] = {}
    skipped: dict[str, str] = {}
    todo = []
    for spec in config.maps:
        path = cache / f"{spec.label}-{config.task_key(spec)}.json"
        if path.exists():
            by_map[spec.label] = json.loads(path.read_text())
        else:
            todo.append((spec, path))
    bar = tqdm(
        total=len(config.maps),
        initial=len(config.maps) - len(todo),
        desc="maps",
        unit="map",
        disable=None if progress else True,  # None: tqdm draws on a terminal only
    )
    if todo:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        with ProcessPoolExecutor(max_workers=max(1, config.workers)) as pool:
            # Real and user images first: their tiles are the slowest to code (large JPEG and
            # AVIF payloads), and a slow map started last leaves a worker idle at the end.
            ordered = sorted(todo, key=lambda item: item[0].synthetic)
            futures = {
                pool.submit(evaluate_map, spec, config): (spec, path) for spec, path in ordered
            }
            for future in as_completed(futures):
                spec, path = futures[future]
                try:
                    by_map[spec.label] = future.result()
                except ValueError as error:  # e.g. no connected start/goal pair on the map
                    bar.write(f"map {spec.label} skipped: {error}")
                    skipped[spec.label] = str(error)
                else:
                    path.write_text(json.dumps(by_map[spec.label]))
                bar.update(1)
    bar.close()
    (out / "skipped.json").write_text(json.dumps(skipped, indent=1))
    timing = {
        "maps_computed": len(todo),
        "maps_cached": len(config.maps) - len(todo),
        "wall_s": time.monotonic() - started,
        "workers": config.workers,
    }
    (out / "timing.json").write_text(json.dumps(timing, indent=1))
    # In the sweep's map order, whichever worker finished first.
    return [row for spec in config.maps for row in by_map.get(spec.label, [])]
