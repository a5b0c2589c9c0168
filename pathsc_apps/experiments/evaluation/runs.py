"""One map's runs (Section VI): its reference paths on the original and every variant's
received maps, plans and metrics.

Per map: the reference path p* on the ORIGINAL map's graph G for each start/goal pair; then
for every channel, SNR and variant the received map, its graph Ĝ, p̂* and the metrics of
:mod:`pathsc.metrics`, all weights on G. How each variant runs is declared in the registry
(:mod:`~pathsc_apps.experiments.evaluation.variants`):

- closed loops (Path-SC and our extensions) run MC-LBC over ``epochs`` epochs (epoch 0 at a
  uniform δ, the same transmission for every pair) and report the last epoch; the
  ablations re-send that epoch's map at the same mean δ: ``uniform``, ``path_only`` (the
  tiles the previous epoch's p̂* crosses first) and ``oracle`` (the same with p* of the
  original map);
- codecs sent once (DeiT-SC, MAE-SC, the paper's JPEG q30 over the coded LDPC link at link
  adaptation's MCS, and the same bytes over an ideal code at capacity, an upper bound) are
  planned for every pair on that one received map;
- fused planning's control sends DeiT-SC at each of the loop's epochs and plans on the
  fused map.

Equal-budget sweep (complex channel uses per route, the one-shot regime): at every channel,
SNR and budget, each codec fitted to the budget (:mod:`pathsc.budget`): Path-SC by its
allocator's mean δ at an equal share of the budget per epoch of its loop (with hints: the
tokens get what the mean tile's hint leaves), MAE-SC by its keep ratio, DeiT-SC only where
its full cost fits, JPEG, AVIF and JPEG XL by resolution and quality at the MCS
(:class:`pathsc.codecs.image.TileBudget`), the hints alone and τ-direct where their own cost
fits. Rows carry ``budget``; the main variants' rows have ``budget`` None.

Metrics: the paper's (``weight_error`` and the rest of :mod:`pathsc.metrics`, on G, the UGV's
estimator run on the original) and, on labelled maps, the truth metric: the route on τ*
from the land-cover labels against the best route on τ* (``truth_weight_error``, and
``truth_crossings``, its entries into true obstacles), beside the pair's no-link floor
(``floor_truth_*``: p*, the estimator's route on the original, scored the same way).

Costs, in two regimes: one-shot, ``channel_uses`` and ``data_kb`` charge every packet of
every epoch whose reception the route used (the closed loop's epochs, the fused epochs;
``epochs_charged`` counts them); steady state, ``channel_uses_per_epoch`` and
``data_kb_per_epoch`` are what one epoch of the scheme costs when it sends every epoch.
Airtime = one epoch's uses / bandwidth.

Timings (Table I, one epoch): UGV computation = traversability + graph + Dijkstra (+
allocation for Path-SC); end-to-end = the median tile encode (the UAVs encode in
parallel) + the airtime of all 16 packets on the one shared uplink + the UGV decoding all 16
tiles (one batch); total = end-to-end + UGV computation.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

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
from pathsc.codecs.base import IMAGE_CODECS, NO_MCS, Packet, Transceiver
from pathsc.codecs.image import ImageTransceiver, TileBudget
from pathsc.digital.mcs import LinkAdaptation
from pathsc.link import Uplink
from pathsc.metrics import blocked_read_open, compare_paths, crossed_cells
from pathsc.pipeline import SentMap, send_map
from pathsc.planner import PlannerConfig, PlanResult, UgvPlanner
from pathsc.planning import CostModel, choose_endpoints, shortest_path
from pathsc.seeds import derive_seed
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability
from pathsc.traversability.hints import HintReading, tile_hint
from pathsc.traversability.labels import (
    BLOCKED_BY_BUILDING,
    BLOCKED_BY_WATER,
    BLOCKED_BY_WOODLAND,
    blocking_cover,
    label_traversability,
)
from pathsc_apps.experiments.evaluation import variants as registry
from pathsc_apps.experiments.evaluation.maps import MapSpec
from pathsc_apps.experiments.evaluation.run_ids import ONE_SHOT, RunId, map_slots
from pathsc_apps.experiments.evaluation.variants import Run

if TYPE_CHECKING:
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig


@dataclass
class _Codecs:
    """The transceivers of one sweep's settings, each loaded once per process
    (:func:`_transceiver`) however many maps and runs the process evaluates."""

    jpeg_quality: int
    seed: int

    def get(self, variant: str):
        return _transceiver(registry.variant(variant).codec, self.jpeg_quality, self.seed)


@functools.cache
def _transceiver(name: str, jpeg_quality: int, seed: int) -> Transceiver:
    """A codec's transceiver, loaded once per process: every draw it makes is keyed by the
    capture it encodes (:mod:`pathsc.seeds`), so one instance serves every run."""
    from pathsc.codecs import load_transceiver

    return load_transceiver(name, jpeg_quality=jpeg_quality, seed=seed)


class MapEvaluation:
    """One map of the sweep: its original graph, start/goal pairs and reference paths p*,
    and every run on it (see the module docstring)."""

    def __init__(self, spec: MapSpec, config: SweepConfig) -> None:
        self.spec, self.config = spec, config
        self.image, labels = spec.load_with_labels()
        self.grid = TileGrid(self.image.shape[0], self.image.shape[1], 4)
        self.cost_model = model = CostModel()
        self.tau = estimate_traversability(
            self.image, 10, sensor=spec.sensor, estimator=config.estimator
        )
        traversable = model.traversable(self.tau)
        self.costs, self.blocked = model.vertex_costs(self.tau), ~traversable
        # What blocks each cell on the ground, where labels exist (crossing anatomy)
        self.cover = None if labels is None else blocking_cover(labels, 10)
        # The ground truth τ* where labels exist: the truth metric's costs and obstacles
        self.truth = None if labels is None else GroundTruth(label_traversability(labels, 10))
        label = spec.label
        self.pairs = [
            _endpoints(traversable, self.truth, derive_seed(config.seed, label, "pair", i))
            for i in range(config.pairs)
        ]
        # p*: the route the UGV's own estimator plans on the original, the paper's reference
        # and, scored on τ*, the no-link floor of the truth metric
        self.references = [shortest_path(self.costs, s, g).vertices for s, g in self.pairs]
        self.floors = [
            None if self.truth is None else self.truth.score(s, g, p)
            for (s, g), p in zip(self.pairs, self.references, strict=True)
        ]
        # How a hinted variant's UAVs read their obstacle hints (the default footprint margin)
        self.hint_reading = HintReading(
            spec.sensor, model.tau_min, PlannerConfig.cell_px, estimator=config.estimator
        )
        self.codecs = _Codecs(config.jpeg_quality, config.seed)
        self.adaptation = LinkAdaptation()
        # Path-SC's epoch 0 (a uniform δ, before any route is known) is the same
        # transmission for every pair: sent once per link and δ, planned per pair.
        self._first_epoch: dict[tuple, SentMap] = {}
        self._hint_bits: dict[str, int] = {}  # mean_hint_bits, per hint kind

    def rows(self) -> list[dict]:
        """Every run of the map: all conditions, codecs, pairs, ablations and budgets, in
        the order of :func:`~.run_ids.map_slots`."""
        done: dict[RunId, list[dict]] = {}
        rows: list[dict] = []
        for slot in map_slots(self.config, self.spec):
            if slot.run not in done:
                done[slot.run] = self.run(slot.run)
            rows += slot.rows(done[slot.run])
        return rows

    def run(self, run: RunId) -> list[dict]:
        """The rows of one run identity (one unit of a sweep's work)."""
        if run.map != self.spec.label:
            raise ValueError(f"run {run} is not of map {self.spec.label}")
        link = run.link
        context = dict(
            map=self.spec.label,
            kind=self.spec.kind,
            group=self.spec.group,
            channel=run.channel,
            snr_db=run.snr_db,
            budget=run.budget,
            regime=run.regime,  # a budget row's: one_shot or steady_state
        )
        if run.budget is not None:
            assert run.regime is not None
            return self.budget_rows(context, link, run.budget, run.regime, run.variant, run.pair)
        declared = registry.variant(run.variant)
        if declared.run is Run.EVERY_EPOCH:
            return self.fused_control_rows(context, run.variant, link)
        if declared.run is Run.SENT_ONCE:
            return self.sent_once_rows(context, run.variant, link)
        if declared.run is Run.CLOSED_LOOP and run.pair is not None:
            return self.path_sc_rows(context, run.pair, link, variant=run.variant)
        raise ValueError(f"run {run}: a {declared.run.value} variant is not run this way")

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
        declared = registry.variant(variant)
        # A variant's own budget (its allocation options) replaces the free loop's None.
        allocation = AllocationParams(**{"budget": mean_delta, **declared.allocation})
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
            estimator=self.config.estimator,
            **declared.planner,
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
        declared = registry.variant(variant)
        seed = channel_seed(self.config.seed, self.spec.label, link)
        uplink = Uplink(link, declared.link, seed, self.adaptation)
        key = (self.config.seed, self.spec.label)  # MAE-SC's masks: map, epoch and UAV
        return send_map(
            codec,
            self.grid,
            self.image,
            delta,
            uplink,
            epoch,
            key,
            hints=replace(self.hint_reading, kind=declared.hint_kind) if declared.hints else None,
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
        return sent, self.plan(sent, registry.variant(variant).codec, link, planner)

    def row(
        self,
        context: dict,
        variant: str,
        pair: int,
        run: tuple[SentMap, PlanResult],
        delta: np.ndarray | None = None,
        charged: list[SentMap] | None = None,
    ) -> dict:
        """One run's row. ``charged``: every epoch's transmission whose reception the route
        used (the closed loop's epochs, the fused epochs); the run's own alone by default."""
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
        row.update(_charge(charged or [sent]))
        row.update(self.truth_fields(pair, plan))
        # The hidden-obstacle model's chance that the route crosses an obstacle (expected-cost
        # planners only): what the chance-constrained variant bounds, beside what happened
        modelled = {"modelled_crossing_chance": plan.crossing_chance}
        # What the UAVs' obstacle hints cost and how many failed to decode (0 without hints)
        hints = {
            "hint_bits": sum(8 * len(p.obstacle_hint) for p in sent.packets),
            "hint_drops": sent.hint_drops,
        }
        return {**row, **self.crossing_anatomy(sent, plan), **modelled, **hints}

    def truth_fields(self, pair: int, plan: PlanResult) -> dict:
        """The truth metric (the route on τ*, against the best route on τ*) and the no-link
        floor of the pair; None on maps without labels."""
        if self.truth is None:
            return dict.fromkeys(TRUTH_FIELDS)
        start, goal = self.pairs[pair]
        score = self.truth.score(start, goal, plan.path.vertices)
        floor = self.floors[pair]
        assert floor is not None
        return {
            "truth_weight_error": score.weight_error,
            "truth_relative_weight_error": score.relative_weight_error,
            "truth_crossings": score.non_traversable_traversals,
            "truth_obstacle_cells": score.non_traversable_vertices,
            "floor_truth_weight_error": floor.weight_error,
            "floor_truth_crossings": floor.non_traversable_traversals,
        }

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
            "crossed_woodland": None,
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
            row["crossed_woodland"] = int(np.sum(cover == BLOCKED_BY_WOODLAND))
        return row

    def sent_once_rows(
        self, context: dict, variant: str, link: ChannelConfig, codec: Transceiver | None = None
    ) -> list[dict]:
        """A codec that does not adapt to the route: one received map, every pair planned on
        it."""
        sent = self.send(variant, np.ones(self.grid.count), 0, link, codec)
        if codec is not None:
            fields = _operating_point_fields(codec, self.grid.split(self.image), sent.captured)
            context = {**context, **fields}
        rows = []
        for pair in range(self.config.pairs):
            plan = self.plan(sent, registry.variant(variant).codec, link, self.planner(pair, False))
            rows.append(self.row(context, variant, pair, (sent, plan)))
        return rows

    def fused_control_rows(self, context: dict, variant: str, link: ChannelConfig) -> list[dict]:
        """A fixed-ratio codec sent at each of the loop's epochs (epoch 0 is the sent-once
        variant's transmission), every pair planned on the fused map of the last epoch."""
        codec = registry.variant(variant).codec
        sends = [
            self.send(codec, np.ones(self.grid.count), epoch, link)
            for epoch in range(self.config.epochs)
        ]
        rows = []
        for pair in range(self.config.pairs):
            planner = self.planner(pair, False, variant=variant)
            plans = [self.plan(sent, codec, link, planner) for sent in sends]
            rows.append(self.row(context, variant, pair, (sends[-1], plans[-1]), charged=sends))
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
        the same mean. ``variant`` is one run as a closed loop."""
        epochs = self.config.epochs
        planner = self.planner(pair, True, mean_delta=mean_delta, link=link, variant=variant)
        first = 0.5 if mean_delta is None else mean_delta
        delta = np.full(self.grid.count, first)
        known = None  # p̂* the UGV had when it chose the δ of the last epoch
        # What the UAVs send: Path-SC's packets, with obstacle hints for a hinted variant
        sent_as = variant if registry.variant(variant).hints else "path_sc"
        loop: list[SentMap] = []  # every epoch's transmission: the route used them all
        for epoch in range(epochs):
            if epoch == 0:
                key = (link, first, sent_as)
                if key not in self._first_epoch:
                    self._first_epoch[key] = self.send(sent_as, delta, 0, link)
                sent = self._first_epoch[key]
                run = (sent, self.plan(sent, "path_sc", link, planner))
            else:
                run = self.send_and_plan(sent_as, delta, epoch, link, planner)
            loop.append(run[0])
            if epoch == epochs - 2:
                known = run[1].path.vertices
            delta_used, delta = delta, run[1].delta_next
        rows = [self.row(context, variant, pair, run, delta_used, charged=loop)]
        plain_loop = variant == "path_sc" and mean_delta is None
        if not plain_loop or not self.config.runs_at(registry.ablations()[0], link):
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
            # An ablation replaces the loop's last epoch: charged the loop's others and itself
            charged = [*loop[:-1], replay[0]]
            rows.append(self.row(context, variant, pair, replay, ablation, charged=charged))
        return rows

    def budget_rows(
        self,
        context: dict,
        link: ChannelConfig,
        budget: int,
        regime: str,
        variant: str,
        pair: int | None = None,
    ) -> list[dict]:
        """A budget codec fitted to ``budget`` (module docstring); Path-SC's loop for one
        ``pair``. One-shot, the budget is a route's: a codec sent once spends it on one map,
        Path-SC's loop an equal share on each of its epochs. Steady state, it is an epoch's,
        and every scheme spends it each epoch. No rows where nothing fits the budget."""
        per_tile = tile_budget(budget, self.grid.count)
        loop_share = self.config.epochs if regime == ONE_SHOT else 1
        declared = registry.variant(variant)
        if declared.codec == "hints":  # no image to fit: it costs what its hints cost
            fitted = self.sent_once_rows(context, variant, link)
            return [r for r in fitted if r["channel_uses"] <= budget]
        if declared.codec in IMAGE_CODECS:
            scheme = self.adaptation.choose(link.snr_db, link.model)
            codec = ImageTransceiver(declared.codec, budget=TileBudget(per_tile, scheme))
            return self.sent_once_rows(context, variant, link, codec)
        semantic = self.codecs.get(variant)
        config = semantic.config
        header = header_scheme(self.adaptation, link.snr_db, link.model, config.tokens)
        loop = declared.run is Run.CLOSED_LOOP
        if loop:
            per_tile = tile_budget(budget // loop_share, self.grid.count)
        # A hinted loop's hints ride in each epoch's side information: the tokens get what
        # the mean tile's hint leaves (δ is a mean over the tiles too)
        hint_bits = self.mean_hint_bits(declared.hint_kind) if declared.hints else 0
        kept = kept_for_budget(per_tile, config.tokens, config.symbol_dim, header, hint_bits)
        ratio = kept / config.tokens
        if variant == "deit_sc" and kept == config.tokens:
            return self.sent_once_rows(context, variant, link)
        if variant == "mae_sc" and kept > 0:
            return self.sent_once_rows(context, variant, link, semantic.with_mae_keep(ratio))
        if loop and ratio >= AllocationParams.delta_min:
            if pair is None:
                raise ValueError(f"a budgeted {variant} loop runs per pair")
            return self.path_sc_rows(context, pair, link, min(ratio, 1.0), variant=variant)
        return []

    def mean_hint_bits(self, kind: str) -> int:
        """The bits of the mean UAV's hint of ``kind`` on this map, rounded up: each UAV
        reads its hint on its footprint, as :func:`send_map` has it do."""
        if kind not in self._hint_bits:
            reading = replace(self.hint_reading, kind=kind)
            bits = []
            for uav_id in range(self.grid.count):
                footprint = self.image[self.grid.footprint(uav_id, reading.margin_px)]
                bits.append(8 * len(tile_hint(footprint, self.grid, uav_id, reading)))
            self._hint_bits[kind] = -(-sum(bits) // len(bits))
        return self._hint_bits[kind]


TRUTH_FIELDS = (
    "truth_weight_error",
    "truth_relative_weight_error",
    "truth_crossings",
    "truth_obstacle_cells",
    "floor_truth_weight_error",
    "floor_truth_crossings",
)


class GroundTruth:
    """τ* of a labelled map (:mod:`pathsc.traversability.labels`), its costs under the
    planner's cost model, its obstacles, and the best route on it per start and goal."""

    def __init__(self, tau: np.ndarray) -> None:
        model = CostModel()
        self.tau = tau
        self.costs = model.vertex_costs(tau)
        self.obstacles = ~model.traversable(tau)
        self._best: dict[tuple, np.ndarray] = {}

    def score(self, start: tuple[int, int], goal: tuple[int, int], route: np.ndarray):
        """``route`` on τ* against the best route on τ* between the same endpoints."""
        if (start, goal) not in self._best:
            self._best[(start, goal)] = shortest_path(self.costs, start, goal).vertices
        return compare_paths(self.costs, self.obstacles, self._best[(start, goal)], route)


def _endpoints(
    traversable: np.ndarray, truth: GroundTruth | None, seed: int
) -> tuple[tuple[int, int], tuple[int, int]]:
    """A start and goal on cells open on the ground where labels exist (a vehicle starts and
    stops where it can stand), on the UGV's estimate of the original where they do not.
    The ground, not the estimate, decides where labels exist, so sweeps that differ in
    their estimator share their (map, pair) units and compare paired."""
    return choose_endpoints(traversable if truth is None else ~truth.obstacles, seed=seed)


def _charge(sends: list[SentMap]) -> dict:
    """What a route is charged: every channel use and bit of every epoch whose reception it
    used (the one-shot regime), beside the last epoch's, what it costs per epoch when the
    scheme sends every epoch (the steady state)."""
    last = sends[-1].assembled
    return {
        "channel_uses": int(sum(s.assembled.channel_uses for s in sends)),
        "data_kb": sum(s.assembled.data_bits for s in sends) / 1e3,
        "epochs_charged": len(sends),
        "channel_uses_per_epoch": int(last.channel_uses),
        "data_kb_per_epoch": last.data_bits / 1e3,
    }


def channel_seed(base: int, map_label: str, link: ChannelConfig) -> int:
    """The uplink seed of one map under one channel and SNR (the uplink keys each packet's
    draws further by epoch and UAV): every map draws its own noise and fades (with one seed
    for all, the 16 UAVs' fades would repeat on every map). The codec, pair and budget are
    left out on purpose: every codec on a map and condition meets the same fades (common
    random numbers), so that a paired comparison compares codecs, not channel luck."""
    return derive_seed(base, map_label, "channel", link.model, float(link.snr_db))


def evaluate_map(spec: MapSpec, config: SweepConfig) -> list[dict]:
    """Every run of one map, in this process (the oracle of the Dask sweep's tests)."""
    import torch

    torch.set_num_threads(1)
    return MapEvaluation(spec, config).rows()


def _median_mcs(sent: SentMap) -> int | None:
    """The median MCS index of the map's digital parts (None: nothing sent digitally)."""
    indices = [p.mcs for p in sent.packets if p.mcs != NO_MCS]
    return int(np.median(indices)) if indices else None


def _operating_point_fields(
    codec: Transceiver, tiles: list[np.ndarray], captured: tuple[Packet, ...]
) -> dict:
    """What a budgeted image transmitter chose per tile (each with the room its UAV's hint
    took, as it was sent): median scale and quality, and how many tiles nothing fitted."""
    if not isinstance(codec, ImageTransceiver) or codec.budget is None:
        return {}
    points = [
        codec.reserving(len(packet.obstacle_hint)).choose(tile)
        for tile, packet in zip(tiles, captured, strict=True)
    ]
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
