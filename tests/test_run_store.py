"""The store of finished runs: atomic results, a clear error for a broken one, and claims
that keep two workers off one run but never strand it."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import pytest

from pathsc_apps.experiments.evaluation import store as store_module
from pathsc_apps.experiments.evaluation.store import CLAIM_STALE_S, RunStore, StoreError

ROWS = [{"map": "rural-1000", "codec": "deit_sc", "weight_error": 12.5}]


def test_a_stored_run_reads_back_and_leaves_no_partial_file(tmp_path):
    store = RunStore(tmp_path)
    assert store.get("abc") is None
    store.put("abc", {"map": "rural-1000"}, ROWS)
    assert store.get("abc") == ROWS
    assert [p.name for p in store.results.iterdir()] == ["abc.json"]
    assert json.loads(store.path("abc").read_text())["identity"] == {"map": "rural-1000"}


def test_a_broken_stored_run_is_an_error_that_names_the_file(tmp_path):
    store = RunStore(tmp_path)
    store.path("abc").write_text('{"rows": [')
    with pytest.raises(StoreError, match=r"abc\.json: not a stored run") as caught:
        store.get("abc")
    assert isinstance(caught.value.__cause__, json.JSONDecodeError)
    store.path("abc").write_text('{"identity": {}}')
    with pytest.raises(StoreError, match="not a stored run"):
        store.get("abc")


def test_a_held_claim_keeps_a_second_taker_off_until_released(tmp_path):
    store = RunStore(tmp_path)
    with store.claimed("abc") as first:
        assert first is True
        with store.claimed("abc") as second:
            assert second is False
    with store.claimed("abc") as again:  # released: free again
        assert again is True
    assert list(store.claims.iterdir()) == []


def _write_claim(store: RunStore, key: str, host: str, pid: int) -> None:
    (store.claims / f"{key}.claim").write_text(json.dumps({"host": host, "pid": pid}))


def test_a_claim_whose_process_has_died_on_this_host_is_taken_over(tmp_path):
    store = RunStore(tmp_path)
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    _write_claim(store, "dead", socket.gethostname(), gone.pid)
    _write_claim(store, "alive", socket.gethostname(), os.getpid())  # the control
    with store.claimed("dead") as taken, store.claimed("alive") as kept_off:
        assert (taken, kept_off) == (True, False)


def test_another_hosts_claim_is_taken_over_only_once_it_goes_unrefreshed(tmp_path):
    store = RunStore(tmp_path)
    _write_claim(store, "abc", "another-host", 1)
    with store.claimed("abc") as fresh:
        assert fresh is False
    old = time.time() - CLAIM_STALE_S - 5
    os.utime(store.claims / "abc.claim", (old, old))
    with store.claimed("abc") as stale:
        assert stale is True


def test_a_held_claim_is_refreshed_while_its_run_lasts(tmp_path, monkeypatch):
    monkeypatch.setattr(store_module, "CLAIM_REFRESH_S", 0.05)
    store = RunStore(tmp_path)
    with store.claimed("abc"):
        path = store.claims / "abc.claim"
        old = time.time() - CLAIM_STALE_S - 5
        os.utime(path, (old, old))
        time.sleep(0.3)
        assert time.time() - path.stat().st_mtime < 1.0


def test_each_computed_run_is_logged_with_where_it_ran(tmp_path):
    store = RunStore(tmp_path)
    assert store.computed() == []
    store.log_computed("abc", {"map": "rural-1000"}, 1.23456)
    store.log_computed("def", {"map": "urban-2000"}, 2.0)
    lines = store.computed()
    assert [line["key"] for line in lines] == ["abc", "def"]
    assert lines[0]["pid"] == os.getpid() and lines[0]["seconds"] == 1.235


def test_a_worker_that_runs_other_code_refuses_the_run_and_says_both(tmp_path):
    from pathsc_apps.experiments.evaluation.engine import Job, WorkerCodeError, execute_run
    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.run_ids import RunId
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig, fingerprints

    spec = MapSpec("rural", 1000)
    job = Job(RunId(spec.label, "awgn", 12.0, "deit_sc"), spec, "abc")
    client = {"code": "0123456789abcdef", "models": fingerprints()["models"]}
    with pytest.raises(WorkerCodeError, match=r"the client \{'code': '0123456789abcdef'") as caught:
        execute_run(job, SweepConfig(maps=(spec,)), str(tmp_path), client)
    assert f"this worker runs {fingerprints()}" in str(caught.value)
    assert RunStore(tmp_path).computed() == []


def test_the_runs_being_computed_are_the_claims_held(tmp_path):
    store = RunStore(tmp_path)
    assert store.running() == 0
    with store.claimed("abc"), store.claimed("def"):
        assert store.running() == 2
    assert store.running() == 0
