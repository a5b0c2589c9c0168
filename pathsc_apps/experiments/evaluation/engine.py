"""The sweep's engine: Dask distributed, on a local cluster of worker processes or on an
existing cluster's scheduler.

One Dask task is one run identity (:mod:`~.run_ids`), named by its run key, so two clients
of one scheduler that ask for the same run share one task. A worker process keeps its
models and its last maps' set-up (:func:`_evaluation`) from run to run, and reads and
writes the store of finished runs (:mod:`~.store`) itself, so that a run finished anywhere
is never run again. A run that raises is retried; one that fails :data:`ATTEMPTS` times (an
exception, or a worker that died under it) is reported with its identity and error, and
the sweep finishes the rest.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pathsc_apps.experiments.evaluation.run_ids import RunId
from pathsc_apps.experiments.evaluation.store import RunStore

if TYPE_CHECKING:
    from distributed import Client

    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig

# A run is tried this many times: a first attempt and two retries.
ATTEMPTS = 3
CONNECT_TIMEOUT_S = 10
# How long a worker waits on another worker's live claim of the same run before giving up.
CLAIM_WAIT_S = 3600.0
WAIT_POLL_S = 0.5
# A worker process keeps the set-up of this many maps (the original's τ, the pairs and
# their reference routes, the first epoch's transmissions); runs are sent map by map.
MAPS_KEPT = 4
# Dask's settings for the sweep's workers, local or started by scripts/dask_worker.py, each
# measured on this machine's two cores (a run is seconds of numpy and torch in one thread):
# - Dask's nanny sets MALLOC_TRIM_THRESHOLD_ for its workers, and glibc then stops raising
#   its mmap threshold: every large array is mapped and unmapped afresh, and a run took 1.5
#   times as long as in a plain process (4.9 s against 3.25 s). Unset, it takes 3.3 s.
# - The statistical profiler samples the worker's stacks every 10 ms, and the event loop
#   ticks every 20 ms: with two busy workers on two cores, a map's runs took 42-44 s against
#   37-38 s in a plain process pool; without the profiler, with a 1 s tick and a 5 s system
#   monitor, 38-41 s. The dashboard keeps its task stream and progress; its profile is empty.
DASK_CONFIG = {
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
}


class SchedulerError(Exception):
    """A Dask scheduler that cannot be reached."""


class WorkerCodeError(Exception):
    """A worker that runs other code or models than the client that sent it the run."""


@dataclass(frozen=True)
class Job:
    """A run the client sends: its identity, its map and its store key."""

    run: RunId
    spec: MapSpec
    key: str


@dataclass(frozen=True)
class Finished:
    rows: list[dict]
    computed: bool  # False: read from the store (another worker or client ran it)


@dataclass(frozen=True)
class Skipped:
    """A run whose map cannot be evaluated (no connected start and goal): not an error."""

    reason: str


@contextlib.contextmanager
def client_for(scheduler: str | None, workers: int, say: Callable[[str], None]) -> Iterator[Client]:
    """A client of the scheduler at ``scheduler``, or of a local cluster of ``workers``
    single-threaded processes on loopback (closed on exit)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is None:
        with dask.config.set(DASK_CONFIG):
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",
                silence_logs=logging.ERROR,
            )
        with cluster, Client(cluster) as client:
            link = cluster.dashboard_link
            say(f"local Dask cluster: {workers} worker processes, dashboard {link}")
            yield client
        return
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as error:
        raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler}: {error}") from error
    with client:
        info = client.scheduler_info()
        served = "dashboard" in info.get("services", {})
        dashboard = f"dashboard {client.dashboard_link}" if served else "no dashboard"
        say(f"Dask scheduler {scheduler}: {len(info.get('workers', {}))} workers, {dashboard}")
        yield client


def run_jobs(
    client: Client,
    jobs: list[Job],
    config: SweepConfig,
    store: RunStore,
    fingerprints: dict[str, str],
    on_done: Callable[[Job, Finished | Skipped | BaseException], None],
) -> None:
    """Every job on the client's cluster; ``on_done`` is called in the client as each one
    finishes, with its outcome or, after :data:`ATTEMPTS` tries, the error that ended it."""
    from distributed import as_completed

    # Each map's runs go to one worker by preference, so that its set-up and first epoch are
    # made once, not once per worker; an idle worker still steals what it can, and a dead
    # one's runs go elsewhere (loose restrictions).
    workers = sorted(client.scheduler_info()["workers"])
    maps = {label: i for i, label in enumerate(dict.fromkeys(job.run.map for job in jobs))}
    futures = {
        client.submit(
            execute_run,
            job,
            config,
            str(store.root),
            fingerprints,
            key=f"pathsc-run-{job.key}",
            retries=ATTEMPTS - 1,
            workers=[workers[maps[job.run.map] % len(workers)]] if workers else None,
            allow_other_workers=True,
        ): job
        for job in jobs
    }
    for future in as_completed(futures):
        job = futures[future]
        if future.status == "error":
            on_done(job, future.exception())
        else:
            outcome = future.result()
            if isinstance(outcome, Finished) and not store.path(job.key).exists():
                # A worker whose store folder the client cannot see (not a shared one)
                store.put(job.key, job.run.as_dict(), outcome.rows)
            on_done(job, outcome)
        future.release()


def execute_run(
    job: Job, config: SweepConfig, store_root: str, fingerprints: dict[str, str]
) -> Finished | Skipped:
    """One run, in a worker: read from the store if it has finished anywhere, otherwise
    computed under its claim and stored."""
    from pathsc_apps.experiments.evaluation.sweep import fingerprints as own

    mine = own()
    if mine != fingerprints:
        raise WorkerCodeError(f"this worker runs {mine}, the client {fingerprints}")
    store = RunStore(store_root)
    deadline = time.monotonic() + CLAIM_WAIT_S
    while time.monotonic() < deadline:
        rows = store.get(job.key)
        if rows is not None:
            return Finished(rows, computed=False)
        with store.claimed(job.key) as claimed:
            if claimed:
                rows = store.get(job.key)  # finished between the look and the claim
                if rows is not None:
                    return Finished(rows, computed=False)
                return _compute(job, config, store)
        time.sleep(WAIT_POLL_S)
    raise TimeoutError(f"run {job.run}: another worker has held it for {CLAIM_WAIT_S:.0f} s")


def _compute(job: Job, config: SweepConfig, store: RunStore) -> Finished | Skipped:
    started = time.monotonic()
    try:
        rows = _evaluation(job.spec, config).run(job.run)
    except ValueError as error:  # e.g. no connected start/goal pair on the map
        return Skipped(str(error))
    store.put(job.key, job.run.as_dict(), rows)
    store.log_computed(job.key, job.run.as_dict(), time.monotonic() - started)
    return Finished(rows, computed=True)


@functools.lru_cache(maxsize=MAPS_KEPT)
def _evaluation(spec: MapSpec, config: SweepConfig):
    import torch

    from pathsc_apps.experiments.evaluation.runs import MapEvaluation

    torch.set_num_threads(1)
    return MapEvaluation(spec, config)
