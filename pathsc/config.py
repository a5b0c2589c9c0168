"""The system's configuration: every parameter of a Path-SC system, defined once.

:class:`SystemConfig` holds each parameter with its default, range or choices, help text, the
nodes that declare it and whether it may change at run time. Everything else is generated from
it: the ROS nodes declare their parameters from it (with ranges in the descriptors), the
launcher and the demo build their flags from it, the composition passes it to every node, and
the direct pipeline (:mod:`pathsc.pipeline`) reads the same object. Where an algorithm's own
dataclass already holds a default (``CostModel.kappa``, ``ChannelConfig.snr_db``, ...), the
setting refers to it instead of repeating the number.

ROS-free (only data and checks), so the algorithms and the applications share it.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pathsc.allocation.frontier import FRONTIER_RULES
from pathsc.allocation.mclbc import AllocationParams
from pathsc.channels import MODELS, ChannelConfig
from pathsc.codecs.base import CODECS, JPEG_QUALITY
from pathsc.codecs.precision import PRECISIONS
from pathsc.digital.mcs import LinkAdaptation
from pathsc.epochs import EpochWindow
from pathsc.link import DIGITAL_LINKS, Uplink
from pathsc.maps.base import MIN_MAP_SIDE
from pathsc.maps.synthetic import PRESETS
from pathsc.planner import PlannerConfig
from pathsc.planning import CostModel
from pathsc.scene_change import RefreshPolicy
from pathsc.traversability import DEFAULT_ESTIMATOR, ESTIMATORS, SENSORS
from pathsc.traversability.hints import HINT_KINDS, HintReading

NODE_KINDS = ("uav", "channel", "decoder", "planner")
ALL_NODES = NODE_KINDS
PACINGS = ("event", "rate")
MAP_SOURCES = ("synthetic", "topic")  # or the path of an image file


class ConfigError(ValueError):
    """A parameter value outside its range or choices."""


@dataclass(frozen=True)
class Setting:
    """What the configuration knows of one parameter, besides its default."""

    name: str
    default: Any
    type: Callable[[Any], Any]
    help: str
    nodes: tuple[str, ...]
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None
    runtime: bool = False  # may change while the node runs (a ROS parameter set)
    flag: str | None = None  # the command-line flag; None: not a flag

    def check(self, value: Any) -> str | None:
        """The error text for a bad value, or None."""
        values = value if isinstance(value, (list, tuple)) else [value]
        if self.choices is not None and value not in self.choices:
            return f"must be one of {', '.join(self.choices)}"
        low, high = self.low, self.high
        if low is not None and high is not None and any(not low <= v <= high for v in values):
            return f"must be in [{low:g}, {high:g}]"
        return None


def setting(
    default: Any,
    help: str,
    *,
    nodes: tuple[str, ...] = (),
    low: float | None = None,
    high: float | None = None,
    choices: tuple[str, ...] | None = None,
    runtime: bool = False,
    flag: str | bool = True,
) -> Any:
    """A field of :class:`SystemConfig` (or of an application's options) with what the
    configuration knows of it; ``flag=True`` derives ``--name-with-dashes``, ``False`` makes
    no flag, a string names the flag."""
    metadata = dict(
        help=help, nodes=nodes, low=low, high=high, choices=choices, runtime=runtime, flag=flag
    )
    return field(default=default, metadata=metadata)


@dataclass(frozen=True)
class SystemConfig:
    # -- shared ------------------------------------------------------------------------
    grid_n: int = setting(4, "tiles per map side (n² UAVs)", nodes=ALL_NODES, low=1, high=16)
    map_size: int = setting(
        1500,
        "map side in pixels",
        nodes=("uav", "decoder", "planner"),
        low=MIN_MAP_SIDE,
        high=10000,
    )
    seed: int = setting(
        0,
        "seed of the run: channel noise, MAE-SC masks, sampler and start/goal",
        nodes=ALL_NODES,
        low=0,
        high=2**31 - 1,
    )
    namespace: str = setting(
        "",
        "ROS namespace of the whole system, e.g. fleet_a: every node and topic lives under "
        "it, so systems share a domain without cross-talk (default: the root)",
    )
    starvation_s: float = setting(
        10.0,
        "a node that receives nothing for this long reports ERROR on /diagnostics",
        nodes=ALL_NODES,
        low=0.1,
        high=3600.0,
    )
    epoch_look_ahead: int = setting(
        EpochWindow.look_ahead,
        "epochs a node believes on either side of its running epoch (pathsc.epochs)",
        nodes=("uav", "decoder", "planner"),
        low=1,
        high=1000,
    )
    # -- UAV ---------------------------------------------------------------------------
    uav_id: int = setting(0, "this UAV's index k", nodes=("uav",), low=0, high=255, flag=False)
    codec: str = setting("path_sc", "transceiver of every UAV", nodes=("uav",), choices=CODECS)
    delta: float = setting(0.5, "δ_k of epoch 0 (a uniform start)", nodes=("uav",), low=0, high=1)
    map_source: str = setting(
        "synthetic",
        "'synthetic', 'topic' (tiles from /uav_<k>/image) or an image file path",
        nodes=("uav",),
    )
    map_seed: int = setting(0, "seed of the synthetic map", nodes=("uav",), low=0, high=2**31 - 1)
    map_preset: str = setting(
        "rural", "synthetic map preset", nodes=("uav",), choices=tuple(PRESETS)
    )
    sensor: str = setting(
        "rgb",
        "the UAVs' camera: 'rgb' or 'grey' (one band; the planner then reads grey-level "
        "land-cover cues instead of colour)",
        nodes=("uav", "planner"),
        choices=SENSORS,
    )
    estimator: str = setting(
        DEFAULT_ESTIMATOR,
        "how τ is read from an image, by the planner and by the UAVs' hints: 'learned' (the "
        "land-cover model's classes through the ground truth's class table) or 'handmade' "
        "(the paper's texture estimator with colour or grey-level cues)",
        nodes=("uav", "planner"),
        choices=ESTIMATORS,
    )
    obstacle_hints: bool = setting(
        False,
        "obstacle hints (our extension): each UAV also sends its own reading of which cells "
        "of its tile are obstacles (τ < tau_min), run-length coded in the side information; "
        "the planner plans with them wherever they arrive",
        nodes=("uav",),
    )
    hint_kind: str = setting(
        HintReading.kind,
        "obstacle hints: what each cell's hint says, 'obstacles' (one bit: τ < tau_min or "
        "not) or 'traversability' (τ-direct: blocked or the UAV's τ in 8 levels, which the "
        "planner plans on in place of its own reading)",
        nodes=("uav", "planner"),
        choices=HINT_KINDS,
    )
    hint_margin_px: int = setting(
        HintReading.margin_px,
        "obstacle hints: pixels a UAV's camera footprint reaches beyond its tile on every "
        "side (overlapping footprints; the hint reads them, the tokens do not); a UAV fed "
        "tiles on a topic sees its tile alone and needs 0",
        nodes=("uav",),
        low=0,
        high=10_000,
    )
    pacing: str = setting(
        "event",
        "epoch pacing: 'event' (next epoch when the δ command arrives) or 'rate'",
        nodes=("uav",),
        choices=PACINGS,
    )
    rate_hz: float = setting(
        1.0, "epochs per second with --pacing rate", nodes=("uav",), low=0.01, high=100.0
    )
    epoch_timeout_s: float = setting(
        5.0,
        "event pacing: next epoch after this long without a command",
        nodes=("uav",),
        low=0.1,
        high=600.0,
    )
    join_timeout_s: float = setting(
        1.0,
        "event pacing: wait this long for a latched command before starting at epoch 0",
        nodes=("uav",),
        low=0.0,
        high=600.0,
    )
    refresh_delta: float = setting(
        RefreshPolicy.refresh_delta,
        "δ a UAV sends a tile at when its scene changed since its last capture (our "
        "extension, pathsc.scene_change); 0: always the commanded δ_k",
        nodes=("uav",),
        low=0.0,
        high=1.0,
    )
    change_threshold: float = setting(
        RefreshPolicy.threshold,
        "grey levels a 5x5 block's mean must move for the scene to count as changed",
        nodes=("uav",),
        low=0.1,
        high=255.0,
    )
    jpeg_quality: int = setting(
        JPEG_QUALITY,
        "quality (1-100) of the digital baselines, JPEG and AVIF, at full resolution",
        nodes=("uav",),
        low=1,
        high=100,
    )
    # -- channel -----------------------------------------------------------------------
    channel_model: str = setting(
        ChannelConfig.model, "channel model", nodes=("channel",), choices=MODELS, flag="--channel"
    )
    runtime_changes: bool = setting(
        False,
        "let ROS parameter sets change snr_db and erasure_probability while the channel runs "
        "(off: read-only, so no participant on the domain can change the link)",
        nodes=("channel",),
        flag="--allow-runtime-changes",
    )
    snr_db: float = setting(
        ChannelConfig.snr_db,
        "SNR per complex symbol, dB",
        nodes=("channel",),
        low=-30.0,
        high=60.0,
        runtime=True,
    )
    erasure_probability: float = setting(
        ChannelConfig.erasure_probability,
        "probability that a packet is erased",
        nodes=("channel",),
        low=0.0,
        high=1.0,
        runtime=True,
    )
    bandwidth_hz: float = setting(
        ChannelConfig.bandwidth_hz, "uplink bandwidth, Hz", nodes=("channel",), low=1e3, high=1e10
    )
    digital_link: str = setting(
        Uplink.digital,
        "how digital bits cross the link: 5G NR LDPC + QAM (ldpc), or an ideal code at "
        "capacity (capacity_bound, an upper bound)",
        nodes=("channel",),
        choices=DIGITAL_LINKS,
    )
    target_loss: float = setting(
        LinkAdaptation.target_loss,
        "link adaptation: the largest packet-loss probability an MCS may have",
        nodes=("channel",),
        low=1e-6,
        high=0.999,
    )
    batch_window_s: float = setting(
        0.005,
        "channel: how long a packet waits for the others of its epoch before they cross "
        "together, their side information decoded in shared calls (all n² in: at once); "
        "0: each packet crosses as it arrives",
        nodes=("channel",),
        low=0.0,
        high=5.0,
    )
    # -- UGV decoder -------------------------------------------------------------------
    decoder_precision: str = setting(
        "auto",
        "the semantic decoder's arithmetic: 'auto' (bfloat16 where the CPU has AVX-512 BF16 "
        "or AMX, else float32), 'float32', 'bfloat16' or 'int8' (dynamic int8 linear layers)",
        nodes=("decoder",),
        choices=PRECISIONS,
    )
    timeout_s: float = setting(
        2.0,
        "decoder: publish an incomplete map this long after its first tile",
        nodes=("decoder",),
        low=0.01,
        high=600.0,
    )
    # -- UGV planner -------------------------------------------------------------------
    cell_px: int = setting(
        PlannerConfig.cell_px,
        "grid cell r in pixels",
        nodes=("uav", "planner"),
        low=1,
        high=100,
    )
    kappa: float = setting(CostModel.kappa, "κ of eq. 1", nodes=("planner",), low=1e-6, high=1e6)
    tau_min: float = setting(
        CostModel.tau_min,
        "τ below this is non-traversable",
        nodes=("uav", "planner"),
        low=1e-6,
        high=1,
    )
    unknown_tau: float = setting(
        PlannerConfig.unknown_tau,
        "τ assumed on tiles that did not arrive",
        nodes=("planner",),
        low=1e-3,
        high=1.0,
    )
    start: tuple[int, int] = setting(
        (-1, -1), "start cell ROW,COL; -1,-1: a seeded choice", nodes=("planner",)
    )
    goal: tuple[int, int] = setting(
        (-1, -1), "goal cell ROW,COL; -1,-1: a seeded choice", nodes=("planner",)
    )
    n_paths: int = setting(
        AllocationParams.n_paths, "Monte Carlo paths", nodes=("planner",), low=1, high=100000
    )
    delta_min: float = setting(
        AllocationParams.delta_min,
        "lowest δ_k: the planner's allocation, and the UAVs' clamp of commands",
        nodes=("uav", "planner"),
        low=0.0,
        high=1.0,
    )
    delta_max: float = setting(
        AllocationParams.delta_max,
        "highest δ_k: the planner's allocation, and the UAVs' clamp of commands",
        nodes=("uav", "planner"),
        low=0.0,
        high=1.0,
    )
    frontier_rule: str = setting(
        AllocationParams.frontier_rule,
        "MC-LBC frontier F_t: 'noise' (changes the link does not explain) or 'paper'",
        nodes=("planner",),
        choices=FRONTIER_RULES,
    )
    obstacle_risk: bool = setting(
        PlannerConfig.obstacle_risk,
        "expected-cost planning (our extension): price each cell by the learned chance that "
        "the received map hid an obstacle there (pathsc/planner/hidden_obstacles.json)",
        nodes=("planner",),
    )
    fuse_epochs: bool = setting(
        PlannerConfig.fuse_epochs,
        "fused planning (our extension): plan on τ̂ fused over the epochs received, each "
        "weighted by its tiles' calibrated σ_τ², scene changes restarting the cells they touch",
        nodes=("planner",),
    )
    budget: float = setting(
        -1.0, "target mean δ_k; negative: no budget", nodes=("planner",), low=-1.0, high=1.0
    )
    route_delta: float = setting(
        -1.0,
        "route-first δ (our extension): the least δ_k of the tiles the planned route crosses; "
        "negative: off (the paper's eq. 19 alone)",
        nodes=("planner",),
        low=-1.0,
        high=1.0,
    )
    metres_per_pixel: float = setting(
        0.25, "ground resolution, m/px", nodes=("uav", "planner"), low=1e-4, high=100.0
    )

    def __post_init__(self) -> None:
        for name in ("start", "goal"):
            try:
                object.__setattr__(self, name, parse_cell(getattr(self, name)))
            except (TypeError, ValueError) as error:
                raise ConfigError(f"{name}: {error}") from error
        for item in settings():
            value = getattr(self, item.name)
            if (problem := item.check(value)) is not None:
                raise ConfigError(f"{item.name}={value!r}: {problem}")
        if (problem := namespace_problem(self.namespace)) is not None:
            raise ConfigError(f"namespace {self.namespace!r}: {problem}")
        if self.uav_id >= self.grid_n**2:
            raise ConfigError(f"uav_id {self.uav_id} outside a {self.grid_n}x{self.grid_n} grid")
        if self.delta_min > self.delta_max:
            raise ConfigError(f"delta_min {self.delta_min} above delta_max {self.delta_max}")
        if self.codec == "hints" and not self.obstacle_hints:
            raise ConfigError(
                "codec 'hints' sends the UAVs' obstacle hints alone: set obstacle_hints"
            )
        if self.obstacle_hints and self.map_source == "topic" and self.hint_margin_px:
            raise ConfigError(
                "a UAV fed tiles on a topic sees its tile alone: obstacle hints with a "
                f"{self.hint_margin_px} px footprint margin need a held map (or hint_margin_px 0)"
            )
        if self.map_source not in MAP_SOURCES and not Path(self.map_source).is_file():
            raise ConfigError(
                f"map_source {self.map_source!r}: no such image file (or use one of "
                f"{', '.join(MAP_SOURCES)})"
            )

    @property
    def uavs(self) -> int:
        return self.grid_n**2

    def replace(self, **changes: Any) -> SystemConfig:
        return dataclasses.replace(self, **changes)

    # -- what each part of the system reads --------------------------------------------

    def node_parameters(self, kind: str, **identity: Any) -> dict[str, Any]:
        """The parameter values of one node kind (``uav_id=k`` for a UAV)."""
        config = self.replace(**identity) if identity else self
        return {s.name: getattr(config, s.name) for s in settings(kind)}

    def channel_config(self) -> ChannelConfig:
        return ChannelConfig(
            self.channel_model, self.snr_db, self.bandwidth_hz, self.erasure_probability
        )

    def uplink(self) -> Uplink:
        return Uplink(
            self.channel_config(), self.digital_link, self.seed, LinkAdaptation(self.target_loss)
        )

    def refresh_policy(self) -> RefreshPolicy:
        return RefreshPolicy(self.refresh_delta, self.change_threshold)

    def hint_reading(self) -> HintReading | None:
        """How the UAVs read their obstacle hints; None when they send none."""
        if not self.obstacle_hints:
            return None
        return HintReading(
            self.sensor,
            self.tau_min,
            self.cell_px,
            self.hint_margin_px,
            self.estimator,
            self.hint_kind,
        )

    def planner_config(self, adaptive: bool = True) -> PlannerConfig:
        return PlannerConfig(
            cell_px=self.cell_px,
            cost=CostModel(kappa=self.kappa, tau_min=self.tau_min),
            unknown_tau=self.unknown_tau,
            allocation=AllocationParams(
                n_paths=self.n_paths,
                delta_min=self.delta_min,
                delta_max=self.delta_max,
                budget=None if self.budget < 0 else self.budget,
                route_delta=None if self.route_delta < 0 else self.route_delta,
                frontier_rule=self.frontier_rule,
            ),
            adaptive=adaptive,
            start=_cell(self.start),
            goal=_cell(self.goal),
            endpoint_seed=self.seed,
            seed=self.seed,
            obstacle_risk=self.obstacle_risk,
            fuse_epochs=self.fuse_epochs,
            sensor=self.sensor,
            estimator=self.estimator,
        )


_NAME_TOKEN = re.compile(r"[A-Za-z](?:_?[A-Za-z0-9])*_?")


def namespace_problem(namespace: str) -> str | None:
    """Why ``namespace`` is not a usable ROS namespace for a system, or None (``""``, ``/``,
    ``fleet_a`` and ``/site/fleet_a`` are)."""
    stripped = namespace.strip("/")
    for token in stripped.split("/") if stripped else []:
        if not _NAME_TOKEN.fullmatch(token):
            return (
                f"{token!r} is not a ROS name token (letters, digits and single underscores, "
                "starting with a letter)"
            )
    return None


def _cell(value: tuple[int, int]) -> tuple[int, int] | None:
    return None if value[0] < 0 else (int(value[0]), int(value[1]))


def parse_cell(value: Any) -> tuple[int, int]:
    """``ROW,COL`` text or a sequence of two integers."""
    parts = value.split(",") if isinstance(value, str) else list(value)
    if len(parts) != 2:
        raise ValueError(f"expected ROW,COL, got {value!r}")
    return int(parts[0]), int(parts[1])


_TYPES: dict[str, Callable[[Any], Any]] = {
    "int": int,
    "int | None": int,
    "float": float,
    "str": str,
    "bool": bool,
    "tuple[int, int]": parse_cell,
}


def describe(options: type) -> tuple[Setting, ...]:
    """The settings of a dataclass whose fields are made with :func:`setting`.

    :class:`SystemConfig` is the one for the system; applications describe their own options
    (the launcher's, for instance) the same way, so their flags are generated alike.
    """
    return tuple(_describe(f) for f in dataclasses.fields(options))


def _describe(item: dataclasses.Field[Any]) -> Setting:
    meta = item.metadata
    default = item.default
    flag = meta["flag"]
    if flag is True:
        flag = "--" + item.name.replace("_", "-")
    kind = _TYPES[str(item.type)]
    return Setting(
        name=item.name,
        default=default,
        type=kind,
        help=meta["help"],
        nodes=meta["nodes"],
        low=meta["low"],
        high=meta["high"],
        choices=meta["choices"],
        runtime=meta["runtime"],
        flag=flag or None,
    )


_SETTINGS = describe(SystemConfig)


def settings(node: str | None = None) -> Iterator[Setting]:
    """Every setting, or those one node kind declares, in declaration order."""
    if node is not None and node not in NODE_KINDS:
        raise ConfigError(f"unknown node kind {node!r}; choose from {NODE_KINDS}")
    return (s for s in _SETTINGS if node is None or node in s.nodes)
