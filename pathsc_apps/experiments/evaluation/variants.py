"""Every variant the evaluation can run, each declared once.

A variant is a transmission (which transceiver, over which link, with or without the UAVs'
obstacle hints) and a UGV (which planner stages, which allocation options), run one of four
ways (:class:`Run`). The sweep, the summary, the report, the figures, the CLI's help and the
tests read this registry; adding or reordering a variant touches this file alone. The
registry's order is the order variants run in and appear in.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType


class Run(enum.Enum):
    """How a variant's transmissions and plans are run on one map and condition."""

    CLOSED_LOOP = "closed_loop"  # Path-SC's MC-LBC loop over the sweep's epochs, per pair
    SENT_ONCE = "sent_once"  # one received map, every pair planned on it
    EVERY_EPOCH = "every_epoch"  # a fixed-ratio codec sent at each of the loop's epochs
    ABLATION = "ablation"  # the loop's last epoch re-sent at another δ of the same mean


class Role(enum.Enum):
    PAPER = "paper"  # the paper's method or one of its baselines
    OURS = "ours"  # this project's extension of Path-SC
    CONTROL = "control"  # a baseline given what an extension is given
    ABLATION = "ablation"  # the allocator's ablations
    BOUND = "bound"  # an upper bound, not a baseline
    BUDGET = "budget"  # runs only in the equal-budget sweep


def _frozen(options: Mapping[str, float | bool] | None = None) -> Mapping[str, float | bool]:
    return MappingProxyType(dict(options or {}))


@dataclass(frozen=True)
class Variant:
    """One evaluation variant.

    ``planner``: :class:`~pathsc.planner.PlannerConfig` options (the stages it adds);
    ``allocation``: :class:`~pathsc.allocation.AllocationParams` options; ``hints``: its
    UAVs send obstacle hints; ``controls``: the variants that run beside it as its controls;
    ``link``: "ldpc" (the coded link) or "capacity_bound" (an ideal code at capacity);
    ``hint_kind``: what a hinted variant's hints say per cell
    (:data:`~pathsc.traversability.hints.HINT_KINDS`);
    ``budget_label``: its label in the equal-budget sweep, where it is fitted to the budget."""

    name: str
    label: str
    codec: str
    run: Run
    role: Role
    planner: Mapping[str, float | bool] = field(default_factory=_frozen)
    allocation: Mapping[str, float | bool] = field(default_factory=_frozen)
    hints: bool = False
    hint_kind: str = "obstacles"
    controls: tuple[str, ...] = ()
    link: str = "ldpc"
    short: str = ""  # the name a sentence uses (the label without its settings)
    budget_label: str = ""

    @property
    def is_extension(self) -> bool:
        return self.role is Role.OURS

    @property
    def is_control(self) -> bool:
        return self.role is Role.CONTROL

    @property
    def takes_goals(self) -> bool:
        """The development goals apply to Path-SC itself and to its extensions."""
        return self.codec == "path_sc" and self.role in (Role.PAPER, Role.OURS)


# The route-first allocation of the budgeted extensions: the tiles the route crosses at
# δ_max within ROUTE_BUDGET, about the mean δ the plain loop spends on the development maps
# (the research log's route-first entry), so δ moves onto the route's tiles without sending
# more.
ROUTE_DELTA = 1.0
ROUTE_BUDGET = 0.45
_ROUTE_FIRST = _frozen({"route_delta": ROUTE_DELTA, "budget": ROUTE_BUDGET})
_EXPECTED = _frozen({"obstacle_risk": True})
_FUSED = _frozen({"fuse_epochs": True})
_FUSED_EXPECTED = _frozen({"fuse_epochs": True, "obstacle_risk": True})
FUSED_CONTROL = "deit_sc_fused"
HINTS_CONTROL = "deit_sc_hints"

REGISTRY: tuple[Variant, ...] = (
    Variant("path_sc", "Path-SC (MC-LBC)", "path_sc", Run.CLOSED_LOOP, Role.PAPER, short="Path-SC"),
    Variant(
        "path_sc_expected",
        "Path-SC, expected cost (ours)",
        "path_sc",
        Run.CLOSED_LOOP,
        Role.OURS,
        planner=_EXPECTED,
        controls=(FUSED_CONTROL,),
    ),
    Variant(
        "path_sc_fused",
        "Path-SC, fused epochs (ours)",
        "path_sc",
        Run.CLOSED_LOOP,
        Role.OURS,
        planner=_FUSED,
        controls=(FUSED_CONTROL,),
    ),
    Variant(
        "path_sc_fused_expected",
        "Path-SC, fused, expected cost (ours)",
        "path_sc",
        Run.CLOSED_LOOP,
        Role.OURS,
        planner=_FUSED_EXPECTED,
        controls=(FUSED_CONTROL,),
    ),
    Variant(
        "path_sc_expected_route",
        "Path-SC, expected cost, route first within δ̄ 0.45 (ours)",
        "path_sc",
        Run.CLOSED_LOOP,
        Role.OURS,
        planner=_EXPECTED,
        allocation=_ROUTE_FIRST,
        controls=(FUSED_CONTROL,),
    ),
    Variant(
        "path_sc_hints",
        "Path-SC, the UAVs' obstacle hints (ours)",
        "path_sc",
        Run.CLOSED_LOOP,
        Role.OURS,
        hints=True,
        controls=(FUSED_CONTROL, HINTS_CONTROL),
        budget_label="Path-SC + hints (ours)",  # the hints inside the budget
    ),
    Variant(
        "path_sc_fused_hints",
        "Path-SC, fused epochs, obstacle hints (ours)",
        "path_sc",
        Run.CLOSED_LOOP,
        Role.OURS,
        planner=_FUSED,
        hints=True,
        controls=(FUSED_CONTROL, HINTS_CONTROL),
    ),
    Variant("deit_sc", "DeiT-SC", "deit_sc", Run.SENT_ONCE, Role.PAPER, short="DeiT-SC"),
    Variant(
        FUSED_CONTROL,
        "DeiT-SC, sent every epoch, fused (control)",
        "deit_sc",
        Run.EVERY_EPOCH,
        Role.CONTROL,
        planner=_FUSED,
    ),
    Variant(
        HINTS_CONTROL,
        "DeiT-SC, with the UAVs' obstacle hints (control)",
        "deit_sc",
        Run.SENT_ONCE,
        Role.CONTROL,
        hints=True,
    ),
    Variant("mae_sc", "MAE-SC", "mae_sc", Run.SENT_ONCE, Role.PAPER, short="MAE-SC"),
    Variant(
        "jpeg",
        "JPEG q30 (LDPC + QAM)",
        "jpeg",
        Run.SENT_ONCE,
        Role.PAPER,
        short="JPEG",
        budget_label="JPEG (LDPC + QAM)",  # fitted to the budget, not q30
    ),
    Variant(
        "jpeg_capacity_bound",
        "JPEG q30 at capacity (upper bound)",
        "jpeg",
        Run.SENT_ONCE,
        Role.BOUND,
        link="capacity_bound",
    ),
    Variant("avif", "AVIF (LDPC + QAM)", "avif", Run.SENT_ONCE, Role.BUDGET, short="AVIF"),
    Variant("jxl", "JPEG XL (LDPC + QAM)", "jxl", Run.SENT_ONCE, Role.BUDGET, short="JPEG XL"),
    # On-board perception beside the image: each UAV's obstacle hint after its AVIF bytes, in
    # the same coded payload and the same budget
    Variant(
        "avif_hints",
        "AVIF + the UAVs' obstacle hints (LDPC + QAM)",
        "avif",
        Run.SENT_ONCE,
        Role.BUDGET,
        hints=True,
        short="AVIF with hints",
    ),
    # On-board perception alone: each UAV's obstacle hint and no image, at its own cost
    Variant(
        "hints_only",
        "The UAVs' obstacle hints alone (LDPC + QAM)",
        "hints",
        Run.SENT_ONCE,
        Role.BUDGET,
        hints=True,
        short="hints alone",
    ),
    # On-board perception alone, graded: each UAV's τ per cell (blocked or one of 16 levels)
    # and no image; the UGV plans on the UAVs' τ
    Variant(
        "tau_direct",
        "τ-direct: the UAVs' τ per cell (LDPC + QAM)",
        "hints",
        Run.SENT_ONCE,
        Role.BUDGET,
        hints=True,
        hint_kind="traversability",
        short="τ-direct",
    ),
    Variant("path_sc_uniform", "Path-SC, uniform δ", "path_sc", Run.ABLATION, Role.ABLATION),
    Variant("path_sc_path_only", "Path-SC, path-only δ", "path_sc", Run.ABLATION, Role.ABLATION),
    Variant("path_sc_oracle", "Path-SC, oracle δ", "path_sc", Run.ABLATION, Role.ABLATION),
)
# The paper's three semantic codecs: every summary compares on the units all three ran.
SEMANTIC = ("path_sc", "deit_sc", "mae_sc")
# The codecs of the equal-budget sweep, each fitted to the budget.
BUDGET_CODECS = (
    "path_sc",
    "path_sc_hints",
    "deit_sc",
    "mae_sc",
    "jpeg",
    "avif",
    "jxl",
    "avif_hints",
    "hints_only",
    "tau_direct",
)


class UnknownVariantError(ValueError):
    """A name that is no variant of the registry (or not of the kind asked for)."""


def variant(name: str) -> Variant:
    for declared in REGISTRY:
        if declared.name == name:
            return declared
    raise UnknownVariantError(f"unknown variant {name!r}; choose from {list(names())}")


def names(*runs: Run, roles: tuple[Role, ...] = ()) -> tuple[str, ...]:
    """The registry's names, in its order, of the variants run any of these ways (all if
    none) and of any of ``roles`` (all if none). Read at each call, so that a variant added
    to :data:`REGISTRY` is everywhere at once."""
    return tuple(
        v.name for v in REGISTRY if (not runs or v.run in runs) and (not roles or v.role in roles)
    )


def extensions() -> tuple[str, ...]:
    return names(roles=(Role.OURS,))


def controls() -> tuple[str, ...]:
    return names(roles=(Role.CONTROL,))


def ablations() -> tuple[str, ...]:
    return names(Run.ABLATION)


def closed_loops() -> tuple[str, ...]:
    return names(Run.CLOSED_LOOP)


def main() -> tuple[str, ...]:
    """The sweep's main variants: everything but the ablations and the budget-only codecs."""
    return tuple(
        v.name for v in REGISTRY if v.run is not Run.ABLATION and v.role is not Role.BUDGET
    )


def labels() -> dict[str, str]:
    return {v.name: v.label for v in REGISTRY}


def budget_labels() -> dict[str, str]:
    return {v.name: v.budget_label or v.label for v in REGISTRY}


def check_registry(registry: tuple[Variant, ...]) -> None:
    """Refuses a registry whose names repeat or whose controls are not in it."""
    seen = [v.name for v in registry]
    if repeated := sorted({n for n in seen if seen.count(n) > 1}):
        raise ValueError(f"variants {repeated} are declared twice")
    for v in registry:
        if missing := [c for c in v.controls if c not in seen]:
            raise ValueError(f"variant {v.name!r} names controls {missing} the registry lacks")


check_registry(REGISTRY)


def main_variants(wanted: tuple[str, ...], digital: bool = True) -> tuple[str, ...]:
    """A sweep's main variants with only the extensions ``wanted``, in the registry's order:
    the paper's codecs (the coded JPEG and its capacity bound only with ``digital``), the
    extensions asked for and their controls. None wanted: the paper's comparison alone."""
    if unknown := sorted(set(wanted) - set(extensions())):
        raise UnknownVariantError(f"unknown extensions {unknown}; choose from {list(extensions())}")
    chosen = set(SEMANTIC) | set(wanted)
    chosen |= {c for e in wanted for c in variant(e).controls}
    if digital:
        chosen |= {"jpeg", "jpeg_capacity_bound"}
    return tuple(v for v in main() if v in chosen)


def extensions_help() -> str:
    """The CLI's help for choosing extensions, from the registry."""
    listed = ", ".join(
        f"{v.name}" + (f" (with {', '.join(v.controls)})" if v.controls else "")
        for v in REGISTRY
        if v.is_extension
    )
    return (
        f"only these extensions of Path-SC: {listed}; none: the paper's comparison alone; "
        "default: all of them"
    )


def main_order() -> tuple[str, ...]:
    """The main variants as tables and figures list them: the paper's reference first,
    then the registry's order."""
    return ("deit_sc", *(name for name in main() if name != "deit_sc"))
