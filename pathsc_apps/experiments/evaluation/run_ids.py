"""What a sweep's unit of work is: one run identity (:class:`RunId`), and the order in which
a map's identities give its rows (:func:`map_slots`).

A run identity names one map, condition, variant, budget and regime, and one start/goal
pair where the run has its own transmission per pair (a closed loop). A codec sent once is
one transmission that every pair is planned on, so its identity has no pair: splitting it
would send the same map once per pair. A codec sent once also spends a budget alike in both
regimes, so where both regimes run at a condition, the steady state's rows are the
one-shot run's, relabelled (a :class:`Slot` with ``relabel``), not a second run.

Every random draw of a run is keyed by its identity (:mod:`pathsc.seeds`), so its rows do
not depend on which process or machine ran it, nor on what ran there before.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

from pathsc.channels import ChannelConfig
from pathsc_apps.experiments.evaluation import variants as registry
from pathsc_apps.experiments.evaluation.variants import Run

if TYPE_CHECKING:
    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig

ONE_SHOT, STEADY_STATE = "one_shot", "steady_state"


@dataclass(frozen=True)
class RunId:
    """One unit of a sweep's work (module docstring)."""

    map: str  # MapSpec.label
    channel: str
    snr_db: float
    variant: str
    pair: int | None = None  # None: a codec sent once, planned for every pair
    budget: int | None = None  # complex channel uses; None: a main variant's run
    regime: str | None = None  # a budget run's: one_shot or steady_state

    @property
    def link(self) -> ChannelConfig:
        return ChannelConfig(self.channel, self.snr_db)

    def as_dict(self) -> dict:
        return asdict(self)

    def __str__(self) -> str:
        parts = [self.map, f"{self.channel}/{self.snr_db:g}dB", self.variant]
        if self.pair is not None:
            parts.append(f"pair {self.pair}")
        if self.budget is not None:
            parts.append(f"{self.budget} uses {self.regime}")
        return ", ".join(parts)


@dataclass(frozen=True)
class Slot:
    """A place in a map's rows: the rows of ``run``, their ``regime`` replaced by
    ``relabel`` where it is set (a codec sent once, its one-shot run read as the steady
    state's)."""

    run: RunId
    relabel: str | None = None

    def rows(self, rows: list[dict]) -> list[dict]:
        if self.relabel is None:
            return rows
        return [{**row, "regime": self.relabel} for row in rows]


def map_slots(config: SweepConfig, spec: MapSpec) -> list[Slot]:
    """Every slot of one map, in the order of its rows: per condition, the main variants
    (fused controls and codecs sent once in the codecs' order, then the closed loops per
    pair), then the budgets, one-shot before the steady state."""
    slots: list[Slot] = []
    for channel, snr in config.conditions:
        link = ChannelConfig(channel, float(snr))
        at = dict(map=spec.label, channel=channel, snr_db=float(snr))
        for variant in config.codecs:
            run = registry.variant(variant).run
            if run in (Run.EVERY_EPOCH, Run.SENT_ONCE) and config.runs_at(variant, link):
                slots.append(Slot(RunId(**at, variant=variant)))
        for variant in registry.closed_loops():
            if variant in config.codecs and config.runs_at(variant, link):
                slots += [
                    Slot(RunId(**at, variant=variant, pair=pair)) for pair in range(config.pairs)
                ]
        slots += _budget_slots(config, at, (channel, float(snr)))
    return slots


def _budget_slots(config: SweepConfig, at: dict, condition: tuple[str, float]) -> list[Slot]:
    """The budget slots of one condition. A closed loop (Path-SC's, with or without hints) is
    one run per pair and regime; a
    codec sent once runs once per budget, its one-shot run serving the steady state too
    where both regimes run."""

    def runs(budget: int, regime: str, codecs: tuple[str, ...]) -> list[Slot]:
        slots = []
        for variant in codecs:
            each = dict(at, variant=variant, budget=budget, regime=regime)
            if registry.variant(variant).run is Run.CLOSED_LOOP:
                slots += [Slot(RunId(**each, pair=pair)) for pair in range(config.pairs)]
            else:
                slots.append(Slot(RunId(**each)))
        return slots

    slots: list[Slot] = []
    one_shot = condition in config.budget_conditions
    if one_shot:
        for budget in config.budgets:
            slots += runs(budget, ONE_SHOT, config.budget_codecs)
    if condition in config.steady_budget_conditions:
        for budget in config.budgets:
            if not one_shot:
                slots += runs(budget, STEADY_STATE, config.budget_codecs)
                continue
            loops = tuple(
                v for v in config.budget_codecs if registry.variant(v).run is Run.CLOSED_LOOP
            )
            sent_once = tuple(v for v in config.budget_codecs if v not in loops)
            slots += [
                Slot(slot.run, relabel=STEADY_STATE) for slot in runs(budget, ONE_SHOT, sent_once)
            ]
            slots += runs(budget, STEADY_STATE, loops)
    return slots


def unique_runs(slots: list[Slot]) -> list[RunId]:
    """The runs the slots need, each once, in the order they are first needed."""
    return list(dict.fromkeys(slot.run for slot in slots))
