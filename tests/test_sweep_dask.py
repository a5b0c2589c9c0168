"""The sweep on Dask with real parts: a ``dask scheduler`` and ``scripts/dask_worker.py``
processes on loopback, the store on disk, the runs against their rows made in this process
without Dask (the oracle)."""

from __future__ import annotations

import functools
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from dask_util import ROOT, dask_cluster, without_timings

from pathsc.codecs.base import CHECKPOINT_DIR

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not (CHECKPOINT_DIR / "path_sc.pt").exists(), reason="no checkpoints"),
]

SWEEP_TIMEOUT_S = 300.0


def _config(*labels: tuple[str, int], pairs: int = 1):
    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig

    return SweepConfig(
        maps=tuple(MapSpec(kind, seed) for kind, seed in labels),
        conditions=(("awgn", 12.0),),
        codecs=("deit_sc", "path_sc"),
        ablation_conditions=(),
        jpeg_conditions=(),
        budget_conditions=(),
        ablations=False,
        pairs=pairs,
        epochs=2,
        workers=2,
    )


RURAL, URBAN = ("rural", 1000), ("urban", 2000)


@functools.cache
def _oracle(label: str) -> list[dict]:
    """A map's rows, made in this process by the map's own evaluation, without Dask."""
    import torch

    from pathsc_apps.experiments.evaluation.runs import MapEvaluation

    torch.set_num_threads(1)
    config = _config(RURAL, URBAN)
    (spec,) = [spec for spec in config.maps if spec.label == label]
    return without_timings(MapEvaluation(spec, config).rows())


@pytest.fixture(scope="module")
def oracle():
    class Rows:
        def __getitem__(self, label: str) -> list[dict]:
            return _oracle(label)

    return Rows()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with dask_cluster(tmp_path_factory.mktemp("dask")) as running:
        yield running


def _computed(out: Path) -> list[dict]:
    from pathsc_apps.experiments.evaluation.store import RunStore

    return RunStore(out / "cache").computed()


def test_the_same_runs_on_a_scheduler_with_two_workers_locally_and_without_dask(
    cluster, oracle, tmp_path, capsys
):
    from pathsc_apps.experiments.evaluation.sweep import run_sweep

    config = _config(RURAL)
    expected = oracle["rural-1000"]
    remote = run_sweep(config, tmp_path / "remote", progress=False, scheduler=cluster.address)
    assert without_timings(remote) == expected
    said = capsys.readouterr().out
    assert re.search(
        rf"Dask scheduler {cluster.address}: 2 workers, dashboard http://127\.0\.0\.1:\d+/", said
    )
    local = run_sweep(config, tmp_path / "local", progress=False)
    assert without_timings(local) == expected
    said = capsys.readouterr().out
    assert re.search(
        r"local Dask cluster: 2 worker processes, dashboard http://127\.0\.0\.1:\d+/", said
    )
    timing = json.loads((tmp_path / "remote" / "timing.json").read_text())
    assert (timing["runs_computed"], timing["runs_cached"]) == (2, 0)
    assert timing["scheduler"] == cluster.address
    # The cluster's run resumes like a local one: both runs from the store, none again
    again = run_sweep(config, tmp_path / "remote", progress=False, scheduler=cluster.address)
    assert without_timings(again) == expected
    timing = json.loads((tmp_path / "remote" / "timing.json").read_text())
    assert (timing["runs_computed"], timing["runs_cached"]) == (0, 2)
    assert len(_computed(tmp_path / "remote")) == 2


def test_two_clients_of_one_scheduler_run_each_run_once(cluster, oracle, tmp_path):
    from pathsc_apps.experiments.evaluation.sweep import run_sweep

    config = _config(RURAL)
    results: dict[int, list[dict]] = {}

    def client(i: int) -> None:
        results[i] = run_sweep(config, tmp_path, progress=False, scheduler=cluster.address)

    threads = [threading.Thread(target=client, args=(i,)) for i in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(SWEEP_TIMEOUT_S)
    assert without_timings(results[0]) == without_timings(results[1]) == oracle["rural-1000"]
    keys = [line["key"] for line in _computed(tmp_path)]
    assert len(keys) == len(set(keys)) == 2  # deit_sc's run and path_sc's: each once


def test_a_worker_killed_mid_sweep_costs_no_run(oracle, tmp_path):
    from pathsc_apps.experiments.evaluation.sweep import run_sweep

    config = _config(RURAL)
    with dask_cluster(tmp_path / "dask") as cluster:
        out = tmp_path / "out"
        result: dict[str, list[dict]] = {}
        sweep = threading.Thread(
            target=lambda: result.update(
                rows=run_sweep(config, out, progress=False, scheduler=cluster.address)
            )
        )
        sweep.start()
        claims = out / "cache" / "claims"
        deadline = time.monotonic() + SWEEP_TIMEOUT_S
        victim = None
        while victim is None and time.monotonic() < deadline:
            for claim in claims.glob("*.claim") if claims.exists() else ():
                text = claim.read_text()
                if text:
                    victim = json.loads(text)["pid"]
                    key = claim.stem
                    break
            time.sleep(0.05)
        assert victim is not None, "no run started"
        os.killpg(os.getpgid(victim), signal.SIGKILL)  # the worker and its nanny
        sweep.join(SWEEP_TIMEOUT_S)
        assert not sweep.is_alive()
    assert without_timings(result["rows"]) == oracle["rural-1000"]
    assert json.loads((out / "failed.json").read_text()) == []
    computed = _computed(out)
    # The killed run was run again elsewhere, and finished once
    assert [line["pid"] for line in computed if line["key"] == key] != [victim]
    assert len([line for line in computed if line["key"] == key]) == 1
    assert len(computed) == 2


def test_a_run_that_fails_every_attempt_is_reported_and_the_rest_finish(cluster, oracle, tmp_path):
    from distributed import Client

    from pathsc_apps.experiments.evaluation.sweep import run_sweep

    def inject_fault(map_label: str, variant: str) -> None:
        """Runs on each worker (Client.run; a local function, so sent by value): the named
        runs raise, as a bug in them would."""
        from pathsc_apps.experiments.evaluation.runs import MapEvaluation

        real = MapEvaluation.run

        def faulty(self, run):
            if run.map == map_label and run.variant == variant:
                raise RuntimeError(f"injected fault in {variant}")
            return real(self, run)

        faulty.real = real  # type: ignore[attr-defined]
        MapEvaluation.run = faulty  # type: ignore[method-assign]

    def remove_fault() -> None:
        from pathsc_apps.experiments.evaluation.runs import MapEvaluation

        MapEvaluation.run = MapEvaluation.run.real  # type: ignore[attr-defined, method-assign]

    config = _config(RURAL, URBAN)
    out = tmp_path / "out"
    with Client(cluster.address) as client:
        client.run(inject_fault, "urban-2000", "deit_sc")
        rows = run_sweep(config, out, progress=False, scheduler=cluster.address)
        # The map with a failed run is left out; the other map is whole
        assert without_timings(rows) == oracle["rural-1000"]
        (failed,) = json.loads((out / "failed.json").read_text())
        assert failed["run"]["map"] == "urban-2000" and failed["run"]["variant"] == "deit_sc"
        assert failed["error"] == "RuntimeError: injected fault in deit_sc"
        timing = json.loads((out / "timing.json").read_text())
        assert (timing["runs_failed"], timing["maps_left_out"]) == (1, ["urban-2000"])
        # Every other run finished and is stored: three of four
        assert len(_computed(out)) == 3
        client.run(remove_fault)  # the module's cluster serves the other tests as it was
        # A rerun makes the failed run alone, and the sweep is whole
        rows = run_sweep(config, out, progress=False, scheduler=cluster.address)
    assert without_timings(rows) == oracle["rural-1000"] + oracle["urban-2000"]
    assert json.loads((out / "failed.json").read_text()) == []
    assert len(_computed(out)) == 4


def test_an_unreachable_scheduler_is_one_line_and_rc_2(tmp_path):
    with socket.socket() as probe:  # a loopback port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "evaluate.py"),
            "--quick",
            "--out",
            str(tmp_path),
            "--scheduler",
            address,
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        f"evaluate.py: cannot reach the Dask scheduler at {address}: Timed out trying to "
        f"connect to {address} after 10 s"
    ]
    assert not (tmp_path / "runs.csv").exists()
