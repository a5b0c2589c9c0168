"""The paper's evaluation (Section VI; Figs. 4-6, Table I) as a resumable, parallel sweep.

Per map: the reference path p* on the ORIGINAL map's graph G for each start/goal pair; then
for every channel, SNR and codec the received map, its graph Ĝ, p̂* and the metrics of
:mod:`pathsc.metrics`, all weights on G.

Variants: ``path_sc`` runs the MC-LBC loop closed over ``epochs`` epochs (epoch 0 at a uniform
δ) and reports the last epoch; the ablations re-send that epoch's map at ``uniform`` δ (the
same mean), ``path_only`` (δ_max on the tiles the previous epoch's p̂* crosses) and
``oracle`` (the same with p* of the original map); ``deit_sc``, ``mae_sc`` and ``jpeg`` (the
paper's JPEG at quality 30 over the coded LDPC link at link adaptation's MCS) are sent once
per map and every pair is planned on that received map; ``jpeg_capacity_bound`` sends the
same bytes over an ideal code at capacity (an upper bound, not a baseline).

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

import functools
import hashlib
import json
import math
import os
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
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
from pathsc.metrics import compare_paths
from pathsc.pipeline import SentMap, send_map
from pathsc.planning import CostModel, choose_endpoints, shortest_path
from pathsc.tiling import TileGrid
from pathsc.traversability import estimate_traversability
from pathsc.ugv import PlannerConfig, PlanResult, UgvPlanner

SNRS = (0, 6, 12, 18)
CHANNELS = ("awgn", "rayleigh_block")
VARIANTS = ("path_sc", "deit_sc", "mae_sc", "jpeg", "jpeg_capacity_bound")  # codec and link
ABLATIONS = ("path_sc_uniform", "path_sc_path_only", "path_sc_oracle")
VARIANT_CODEC = {
    "path_sc": "path_sc",
    "deit_sc": "deit_sc",
    "mae_sc": "mae_sc",
    "jpeg": "jpeg",
    "jpeg_capacity_bound": "jpeg",
    "avif": "avif",
    **{a: "path_sc" for a in ABLATIONS},
}
# Complex channel uses per map of the equal-budget sweep: from about MAE-SC's cost (≈ 21 k)
# through DeiT-SC's (57.6 k) and beyond.
BUDGETS = (20_000, 30_000, 45_000, 60_000, 90_000)
BUDGET_CODECS = ("path_sc", "deit_sc", "mae_sc", "jpeg", "avif")
METRICS = (
    "weight_error",
    "relative_weight_error",
    "non_traversable_traversals",
    "non_traversable_vertices",
    "exact_match",
    "mean_deviation_cells",
    "data_kb",
    "channel_uses",
    "ugv_ms",
    "encode_ms",
    "decode_ms",
    "airtime_ms",
    "end_to_end_ms",
    "total_ms",
    "mean_delta",
    "window_share",
)


@dataclass(frozen=True)
class MapSpec:
    """A map of the sweep: synthetic (kind rural/urban, seed) or real (name)."""

    kind: str
    seed: int = 0
    name: str = ""

    @property
    def label(self) -> str:
        return f"{self.kind}-{self.name or self.seed}"

    def load(self) -> np.ndarray:
        if self.kind == "real":
            from pathsc.maps.real import real_map

            return real_map(self.name, size=1500).image
        from pathsc.maps import generate_map

        return generate_map(1500, seed=self.seed, preset=self.kind).image


@dataclass(frozen=True)
class SweepConfig:
    maps: tuple[MapSpec, ...]
    snrs: tuple[float, ...] = SNRS
    channels: tuple[str, ...] = CHANNELS
    codecs: tuple[str, ...] = VARIANTS
    ablations: bool = True
    pairs: int = 2
    epochs: int = 3
    budgets: tuple[int, ...] = BUDGETS
    budget_codecs: tuple[str, ...] = BUDGET_CODECS
    jpeg_quality: int = JPEG_QUALITY
    seed: int = 0
    workers: int = 2

    def task_key(self, spec: MapSpec) -> str:
        """Names a map's cached runs: the sweep's settings and the models' files, so that a
        retrained checkpoint or a new σ² table never reuses old results."""
        payload = json.dumps(
            {
                **asdict(self),
                "maps": [asdict(spec)],
                "workers": 0,
                "models": model_fingerprint(),
            },
            sort_keys=True,
        )
        return hashlib.sha256(payload.encode()).hexdigest()[:16]


@functools.cache
def model_fingerprint() -> str:
    """SHA-256 of the shipped checkpoints, σ² table, frontier noise levels and MCS
    thresholds, as the sweep loads them."""
    from pathsc.allocation.frontier import SHIPPED_NOISE_TABLE
    from pathsc.allocation.perturbation import SHIPPED_TABLE
    from pathsc.codecs.base import CHECKPOINT_DIR
    from pathsc.digital.mcs import SHIPPED_THRESHOLDS

    digest = hashlib.sha256()
    tables = [SHIPPED_TABLE, SHIPPED_NOISE_TABLE, SHIPPED_THRESHOLDS]
    for path in [*sorted(CHECKPOINT_DIR.glob("*.pt")), *tables]:
        if path.exists():
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def default_maps() -> tuple[MapSpec, ...]:
    """Held-out maps: synthetic seeds below the training base, and the held-out real map."""
    return (
        *(MapSpec("rural", s) for s in (101, 102, 103, 104)),
        *(MapSpec("urban", s) for s in (201, 202)),
        MapSpec("real", name="yell-forest-road"),
    )


def quick_maps() -> tuple[MapSpec, ...]:
    return (MapSpec("rural", 101), MapSpec("urban", 201))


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
        self.image = spec.load()
        self.grid = TileGrid(self.image.shape[0], self.image.shape[1], 4)
        model = CostModel()
        self.tau = estimate_traversability(self.image, 10)
        traversable = model.traversable(self.tau)
        self.costs, self.blocked = model.vertex_costs(self.tau), ~traversable
        self.pairs = [
            choose_endpoints(traversable, seed=config.seed + i) for i in range(config.pairs)
        ]
        self.references = [shortest_path(self.costs, s, g).vertices for s, g in self.pairs]
        self.codecs = _Codecs(config.jpeg_quality, config.seed)
        self.adaptation = LinkAdaptation()

    def rows(self) -> list[dict]:
        """Every run of the map: all channels, SNRs, codecs, pairs, ablations and budgets."""
        rows: list[dict] = []
        for channel in self.config.channels:
            for snr in self.config.snrs:
                link = ChannelConfig(channel, float(snr))
                context = dict(
                    map=self.spec.label,
                    kind=self.spec.kind,
                    channel=channel,
                    snr_db=float(snr),
                    budget=None,
                )
                for variant in self.config.codecs:
                    if variant != "path_sc":
                        rows += self.fixed_ratio_rows(context, variant, link)
                if "path_sc" in self.config.codecs:
                    for pair in range(self.config.pairs):
                        rows += self.path_sc_rows(context, pair, link)
                for budget in self.config.budgets:
                    rows += self.budget_rows({**context, "budget": budget}, link, budget)
        return rows

    def planner(self, pair: int, adaptive: bool, mean_delta: float | None = None) -> UgvPlanner:
        start, goal = self.pairs[pair]
        allocation = AllocationParams(budget=mean_delta)
        config = PlannerConfig(
            start=start, goal=goal, adaptive=adaptive, seed=self.config.seed, allocation=allocation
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
        return send_map(codec, self.grid, self.image, delta, uplink, epoch)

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
        return _row(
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

    def path_sc_rows(
        self, context: dict, pair: int, link: ChannelConfig, mean_delta: float | None = None
    ) -> list[dict]:
        """The closed MC-LBC loop over ``epochs`` epochs, its last epoch, and (without a
        budget) the ablations re-sending that epoch's map at other δ of the same mean."""
        epochs = self.config.epochs
        planner = self.planner(pair, adaptive=True, mean_delta=mean_delta)
        delta = np.full(self.grid.count, 0.5 if mean_delta is None else mean_delta)
        known = None  # p̂* the UGV had when it chose the δ of the last epoch
        for epoch in range(epochs):
            run = self.send_and_plan("path_sc", delta, epoch, link, planner)
            if epoch == epochs - 2:
                known = run[1].path.vertices
            delta_used, delta = delta, run[1].delta_next
        rows = [self.row(context, "path_sc", pair, run, delta_used)]
        if not self.config.ablations or mean_delta is not None:
            return rows
        known = run[1].path.vertices if known is None else known
        ablations = {
            "path_sc_uniform": uniform_delta(16, float(np.mean(delta_used))),
            "path_sc_path_only": path_only_delta(self.grid, known, self.tau.shape),
            "path_sc_oracle": oracle_delta(self.grid, self.references[pair], self.tau.shape),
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
    """The uplink seed of one map under one channel and SNR: every map draws its own noise and
    fades (with one seed for all, the 16 UAVs' fades would repeat on every map), while every
    codec and budget on that map and condition meets the same channel (a paired comparison).
    """
    identity = f"{base}/{map_label}/{link.model}/{link.snr_db:g}".encode()
    return int.from_bytes(hashlib.sha256(identity).digest()[:4], "big")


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
    """All maps and channels, in a process pool: one task per (map, channel), so that the
    workers stay busy to the end; each task's runs cached under ``out/cache``."""
    from tqdm import tqdm

    cache = out / "cache"
    cache.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    todo = []
    tasks = [(s, replace(config, channels=(c,))) for s in config.maps for c in config.channels]
    for spec, task in tasks:
        path = cache / f"{spec.label}-{task.channels[0]}-{task.task_key(spec)}.json"
        if path.exists():
            rows += json.loads(path.read_text())
        else:
            todo.append((spec, task, path))
    bar = tqdm(
        total=len(tasks),
        initial=len(tasks) - len(todo),
        desc="maps x channels",
        disable=not progress,
    )
    if todo:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        with ProcessPoolExecutor(max_workers=max(1, config.workers)) as pool:
            futures = {pool.submit(evaluate_map, spec, task): path for spec, task, path in todo}
            for future in as_completed(futures):
                result = future.result()
                futures[future].write_text(json.dumps(result))
                rows += result
                bar.update(1)
    bar.close()
    return rows


def mean_ci(values: Iterable[float]) -> dict[str, float]:
    """Mean and the half-width of a 95 % confidence interval (Student t)."""
    from scipy import stats

    data = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    if data.size == 0:
        return {"mean": float("nan"), "ci95": float("nan"), "n": 0}
    if data.size == 1:
        return {"mean": float(data[0]), "ci95": 0.0, "n": 1}
    half = stats.t.ppf(0.975, data.size - 1) * data.std(ddof=1) / np.sqrt(data.size)
    return {"mean": float(data.mean()), "ci95": float(half), "n": int(data.size)}


BUDGET_METRICS = ("weight_error", "non_traversable_traversals", "channel_uses", "data_kb")


def is_budget_row(row: dict) -> bool:
    return row.get("budget") not in (None, "")


def summarise_budgets(rows: list[dict]) -> dict:
    """Per codec, channel, SNR and budget: mean and 95 % CI of the budget sweep's metrics."""
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        if is_budget_row(row):
            key = (row["codec"], row["channel"], float(row["snr_db"]), int(row["budget"]))
            groups.setdefault(key, []).append(row)
    return {
        f"{c}/{ch}/{snr:g}/{budget}": {
            m: mean_ci(float(r[m]) for r in runs) for m in BUDGET_METRICS
        }
        for (c, ch, snr, budget), runs in sorted(groups.items())
    }


def summarise(rows: list[dict]) -> dict:
    budget_rows = [r for r in rows if is_budget_row(r)]
    rows = [r for r in rows if not is_budget_row(r)]
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault((row["codec"], row["channel"], row["snr_db"]), []).append(row)
    summary = {
        f"{c}/{ch}/{snr:g}": {m: mean_ci(r[m] for r in runs) for m in METRICS}
        for (c, ch, snr), runs in sorted(groups.items())
    }
    table = {}
    for codec in sorted({r["codec"] for r in rows}):
        runs = groups.get((codec, "awgn", 12.0), [])
        if runs:
            table[codec] = {
                m: mean_ci(r[m] for r in runs)["mean"]
                for m in (
                    "data_kb",
                    "channel_uses",
                    "airtime_ms",
                    "ugv_ms",
                    "end_to_end_ms",
                    "total_ms",
                    "weight_error",
                    "non_traversable_traversals",
                )
            }
    urban = {}
    for subset in ("all", "urban"):
        for channel in {r["channel"] for r in rows}:
            for codec in sorted({r["codec"] for r in rows}):
                values = [
                    r["weight_error"]
                    for r in rows
                    if r["codec"] == codec
                    and r["channel"] == channel
                    and (subset == "all" or r["kind"] == "urban")
                ]
                if values:
                    urban[f"{subset}/{channel}/{codec}"] = mean_ci(values)
    return {
        "runs": len(rows) + len(budget_rows),
        "by_condition": summary,
        "table_i_awgn_12db": table,
        "fig6_weight_error": urban,
        "budget_sweep": summarise_budgets(budget_rows),
    }
