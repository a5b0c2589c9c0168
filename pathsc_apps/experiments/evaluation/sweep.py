"""A sweep: what it runs (:class:`SweepConfig`), the key that names each finished run, and
the run of the whole sweep on Dask (:func:`run_sweep`).

The unit of work is one run identity (:mod:`~.run_ids`); each is run once on a Dask worker
(:mod:`~.engine`), on a local cluster or an existing one, and stored under ``out/cache`` by
a key of its identity, the settings that shape it, the models' files and the code that makes
a run (:mod:`~.store`), so that an interrupted sweep resumes, a cluster's workers share what
each finished, and a changed model or algorithm never reuses old results.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from pathsc.channels import ChannelConfig
from pathsc.codecs.base import JPEG_QUALITY
from pathsc.traversability import DEFAULT_ESTIMATOR, ESTIMATORS
from pathsc_apps.experiments.evaluation import variants as registry
from pathsc_apps.experiments.evaluation.engine import (
    ATTEMPTS,
    Finished,
    Job,
    Skipped,
    client_for,
    run_jobs,
)
from pathsc_apps.experiments.evaluation.maps import MapSpec
from pathsc_apps.experiments.evaluation.run_ids import RunId, map_slots, unique_runs
from pathsc_apps.experiments.evaluation.store import RunStore
from pathsc_apps.experiments.evaluation.variants import BUDGET_CODECS, Run

# The default grid (channel, SNR dB), sized so that the development maps fit 90 minutes on
# two workers with the paper's variants: the main variants on every condition; the
# ablations, the coded JPEG q30 (1.2 Mbit of LDPC decoding per map) and the equal-budget
# sweep only where the page's claims are tested.
CONDITIONS = (
    ("awgn", 0.0),
    ("awgn", 6.0),
    ("awgn", 12.0),
    ("awgn", 18.0),
    ("rayleigh_block", 12.0),
)
ABLATION_CONDITIONS = (("awgn", 12.0), ("rayleigh_block", 12.0))
# The locked test set's main part runs the planner extensions and their controls where the
# pages report them (Table I's 12 dB AWGN, with the map groups and the goals, and 12 dB
# block Rayleigh) and the paper's variants at every condition (Figs. 4 and 5): the
# extensions and controls at the three other SNRs would add 7,800 of the part's 18,200 runs
# (scripts/evaluate.py --test-set main --parts), read by no table or claim. Fixed before
# the test set first ran.
TEST_EXTENSION_CONDITIONS = ABLATION_CONDITIONS
JPEG_CONDITIONS = (("awgn", 12.0),)
BUDGET_CONDITIONS = (("awgn", 12.0),)
# Complex channel uses per route of the equal-budget sweep (one-shot), between a third and
# a half of DeiT-SC's 57.6 k.
BUDGETS = (30_000,)
# The rate-task grid (scripts/evaluate.py --rate-task): each budget codec at every budget,
# one-shot (a route's budget) at every condition, steady state (an epoch's) at two.
RATE_TASK_ONE_SHOT = (
    ("awgn", 0.0),
    ("awgn", 6.0),
    ("awgn", 12.0),
    ("awgn", 18.0),
    ("rayleigh_block", 6.0),
    ("rayleigh_block", 12.0),
)
RATE_TASK_STEADY = (("awgn", 12.0), ("rayleigh_block", 12.0))
RATE_TASK_BUDGETS = (10_000, 20_000, 30_000, 60_000, 120_000)


def condition_name(condition: tuple[str, float]) -> str:
    """``awgn/12``: a condition as the CLI names it."""
    return f"{condition[0]}/{float(condition[1]):g}"


def parse_condition(text: str) -> tuple[str, float]:
    """``CHANNEL/SNR`` (``awgn/12``, ``rayleigh_block/6``) -> (channel, SNR dB)."""
    channel, _, snr = text.partition("/")
    try:
        return channel, float(snr)
    except ValueError as error:
        raise ValueError(f"condition {text!r}: expected CHANNEL/SNR, as awgn/12") from error


@dataclass(frozen=True)
class SweepConfig:
    """What a sweep runs: the main variants at every (channel, SNR) of ``conditions``, the
    ablations, the coded JPEG q30 and the budgets only at their own conditions (a subset)."""

    maps: tuple[MapSpec, ...]
    conditions: tuple[tuple[str, float], ...] = CONDITIONS
    codecs: tuple[str, ...] = field(default_factory=registry.main)
    ablation_conditions: tuple[tuple[str, float], ...] = ABLATION_CONDITIONS
    jpeg_conditions: tuple[tuple[str, float], ...] = JPEG_CONDITIONS
    # Where the planner extensions and fused planning's control run; None: every condition.
    extension_conditions: tuple[tuple[str, float], ...] | None = None
    ablations: bool = True
    pairs: int = 4
    epochs: int = 3
    budgets: tuple[int, ...] = BUDGETS
    budget_conditions: tuple[tuple[str, float], ...] = BUDGET_CONDITIONS
    # Where the budgets also run in the steady state (a budget per epoch)
    steady_budget_conditions: tuple[tuple[str, float], ...] = ()
    budget_codecs: tuple[str, ...] = BUDGET_CODECS
    jpeg_quality: int = JPEG_QUALITY
    seed: int = 0
    # Which MC-LBC sampler stream the closed loops draw from: 0 is the default seeds; another
    # K replicates every Path-SC loop under other Monte Carlo walks, with the same maps,
    # pairs and channel draws, to tell the allocator's own randomness from the maps'.
    sampler_stream: int = 0
    # How τ is read (the UGV's planning, the paper's reference p*, the UAVs' hints)
    estimator: str = DEFAULT_ESTIMATOR
    workers: int = 2

    def runs_at(self, variant: str, link: ChannelConfig) -> bool:
        """Whether a main variant or an ablation runs on ``link``."""
        condition = (link.model, float(link.snr_db))
        if variant == "jpeg":
            return condition in self.jpeg_conditions
        declared = registry.variant(variant)
        if declared.run is Run.ABLATION:
            return self.ablations and condition in self.ablation_conditions
        if declared.is_extension or declared.is_control:
            return self.extension_conditions is None or condition in self.extension_conditions
        return True

    def __post_init__(self) -> None:
        for name in (
            "ablation_conditions",
            "jpeg_conditions",
            "budget_conditions",
            "steady_budget_conditions",
            "extension_conditions",
        ):
            extra = set(getattr(self, name) or ()) - set(self.conditions)
            if extra:
                raise ValueError(f"{name} {sorted(extra)} are not among the conditions")
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"unknown estimator {self.estimator!r}: expected one of {ESTIMATORS}")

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
            "steady_budget_conditions": [list(c) for c in self.steady_budget_conditions],
            "codecs": list(self.codecs),
            "budget_codecs": list(self.budget_codecs),
            "ablations": self.ablations,
            "jpeg_quality": self.jpeg_quality,
            "sampler_stream": self.sampler_stream,
            "estimator": self.estimator,
        }

    def at(self, condition: tuple[str, float]) -> SweepConfig:
        """This sweep's runs at one of its conditions alone: a part of it whose runs have the
        same keys as in the whole (:meth:`run_key`), so that the parts fill one store and
        the whole sweep then finds every run there."""
        condition = (condition[0], float(condition[1]))
        known = [(c, float(s)) for c, s in self.conditions]
        if condition not in known:
            raise ValueError(
                f"{condition_name(condition)} is not among the sweep's conditions "
                f"({', '.join(condition_name(c) for c in known)})"
            )

        def kept(conditions):
            return tuple(c for c in conditions if (c[0], float(c[1])) == condition)

        return replace(
            self,
            conditions=kept(self.conditions),
            ablation_conditions=kept(self.ablation_conditions),
            jpeg_conditions=kept(self.jpeg_conditions),
            extension_conditions=None
            if self.extension_conditions is None
            else kept(self.extension_conditions),
            budget_conditions=kept(self.budget_conditions),
            steady_budget_conditions=kept(self.steady_budget_conditions),
        )

    def run_count(self) -> int:
        """How many runs the sweep holds (each run identity once)."""
        return sum(len(unique_runs(map_slots(self, spec))) for spec in self.maps)

    def run_key(self, spec: MapSpec, run: RunId) -> str:
        """Names a finished run in the store: its identity and map, the settings that shape
        it (seed, pairs, epochs, JPEG quality, sampler stream, and whether a plain loop
        replays its ablations), the models' files and the code that makes a run, so that a
        retrained checkpoint, a new σ² table or a changed algorithm (a sampler that draws
        its walks differently) never reuses old results. Other settings of the sweep (its
        other maps, conditions or variants, its workers) leave a run's key alone."""
        ablations = (
            self.runs_at(registry.ablations()[0], run.link) if registry.ablations() else False
        )
        payload = json.dumps(
            {
                "run": run.as_dict(),
                "map": asdict(spec),
                "seed": self.seed,
                "pairs": self.pairs,
                "epochs": self.epochs,
                "jpeg_quality": self.jpeg_quality,
                "sampler_stream": self.sampler_stream,
                "estimator": self.estimator,
                "ablations": ablations,
                "models": model_fingerprint(),
                "code": code_fingerprint(),
            },
            sort_keys=True,
        )
        return hashlib.sha256(payload.encode()).hexdigest()[:24]


def rate_task_config(maps: tuple[MapSpec, ...], pairs: int = 2, **options) -> SweepConfig:
    """The rate-task grid alone: every budget codec at every budget of
    :data:`RATE_TASK_BUDGETS`, one-shot at :data:`RATE_TASK_ONE_SHOT`, steady state at
    :data:`RATE_TASK_STEADY`; no main variants, ablations or JPEG q30."""
    conditions = tuple(dict.fromkeys((*RATE_TASK_ONE_SHOT, *RATE_TASK_STEADY)))
    return SweepConfig(
        maps=maps,
        conditions=conditions,
        codecs=(),
        ablation_conditions=(),
        jpeg_conditions=(),
        ablations=False,
        pairs=pairs,
        budgets=RATE_TASK_BUDGETS,
        budget_conditions=RATE_TASK_ONE_SHOT,
        steady_budget_conditions=RATE_TASK_STEADY,
        **options,
    )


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
    and the sweep's modules that make a run's rows (not those that read them, the summary,
    outputs, figures and page, nor those that carry them, the engine and the store). Any
    edit there, a comment included, starts the cache afresh: safer than judging which edits
    change results."""
    import pathsc

    here = Path(__file__).parent
    sweep = [
        here / name for name in ("maps.py", "run_ids.py", "runs.py", "sweep.py", "variants.py")
    ]
    return _files_digest([*sorted(Path(pathsc.__file__).parent.rglob("*.py")), *sweep])


def _files_digest(paths: list[Path]) -> str:
    """The first 16 hex digits of a SHA-256 over each existing file's name and bytes."""
    digest = hashlib.sha256()
    for path in paths:
        if path.exists():
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def run_sweep(
    config: SweepConfig, out: Path, progress: bool = True, scheduler: str | None = None
) -> list[dict]:
    """Every run of the sweep not yet in the store ``out/cache``, on Dask: a local cluster
    of ``config.workers`` processes, or the scheduler at ``scheduler``. The bar shows runs
    done, running and failed, and the time left. Writes ``skipped.json`` (maps that could not
    be evaluated, and why), ``failed.json`` (runs that failed every attempt: identity and
    error; their maps are left out of the rows) and ``timing.json``. Returns the rows of
    every complete map, in the sweep's order, wherever each run ran."""
    from tqdm import tqdm

    started = time.monotonic()
    store = RunStore(out / "cache")
    slots = {spec.label: map_slots(config, spec) for spec in config.maps}
    jobs: dict[RunId, Job] = {}
    for spec in config.maps:
        for slot in slots[spec.label]:
            if slot.run not in jobs:
                jobs[slot.run] = Job(slot.run, spec, config.run_key(spec, slot.run))
    results: dict[RunId, list[dict]] = {}
    for run, job in jobs.items():
        rows = store.get(job.key)
        if rows is not None:
            results[run] = rows
    # Real and user images first: their tiles are the slowest to code (large JPEG and AVIF
    # payloads), and a slow map started last leaves a worker idle at the end. Within that,
    # map by map, so a worker's kept set-up of a map serves its next runs.
    todo = sorted((j for r, j in jobs.items() if r not in results), key=lambda j: j.spec.synthetic)
    skipped: dict[str, str] = {}
    failed: dict[RunId, str] = {}
    bar = tqdm(
        total=len(jobs),
        initial=len(results),
        desc="runs",
        unit="run",
        disable=None if progress else True,  # None: tqdm draws on a terminal only
    )
    if todo:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        with client_for(scheduler, config.workers, bar.write) as client:

            def done(job: Job, outcome: Finished | Skipped | BaseException) -> None:
                if isinstance(outcome, Finished):
                    results[job.run] = outcome.rows
                elif isinstance(outcome, Skipped):
                    if job.spec.label not in skipped:
                        bar.write(f"map {job.spec.label} skipped: {outcome.reason}")
                    skipped[job.spec.label] = outcome.reason
                else:
                    failed[job.run] = f"{type(outcome).__name__}: {outcome}"
                    bar.write(f"run failed {ATTEMPTS} times: {job.run}: {failed[job.run]}")
                bar.set_postfix(running=store.running(), failed=len(failed), refresh=False)
                bar.update(1)

            run_jobs(client, todo, config, store, fingerprints(), done)
    bar.close()
    incomplete = {run.map for run in failed} | set(skipped)
    (out / "skipped.json").write_text(json.dumps(skipped, indent=1))
    (out / "failed.json").write_text(
        json.dumps(
            [{"run": run.as_dict(), "error": error} for run, error in failed.items()], indent=1
        )
    )
    timing = {
        "runs_computed": len(todo) - len(failed),
        "runs_cached": len(jobs) - len(todo),
        "runs_failed": len(failed),
        "maps_left_out": sorted(incomplete),
        "wall_s": time.monotonic() - started,
        "workers": config.workers if scheduler is None else None,
        "scheduler": scheduler or "local",
    }
    (out / "timing.json").write_text(json.dumps(timing, indent=1))
    return [
        row
        for spec in config.maps
        if spec.label not in incomplete
        for slot in slots[spec.label]
        for row in slot.rows(results[slot.run])
    ]


def fingerprints() -> dict[str, str]:
    """The code and models a worker must run to serve this client (checked per run)."""
    return {"code": code_fingerprint(), "models": model_fingerprint()}
