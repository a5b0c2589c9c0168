"""Every result rebuilt by committed code: the manifest, the generated benchmarks page, the
provenance a results file records, and the goals table of the evaluation page."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from pathsc_apps.experiments.manifest import (
    ManifestError,
    benchmarks_page,
    check_manifest,
)
from pathsc_apps.experiments.provenance import DirtyTreeError, provenance, require_clean_tree

ROOT = Path(__file__).resolve().parents[1]


def test_every_results_and_bench_json_is_listed_with_a_committed_command():
    check_manifest()
    page = (ROOT / "docs" / "benchmarks.md").read_text()
    assert page == benchmarks_page(), "docs/benchmarks.md is stale: run scripts/results_manifest.py"


def _copy(tmp_path: Path) -> Path:
    root = tmp_path / "repo"
    for folder in ("docs/results", "docs/bench"):
        shutil.copytree(ROOT / folder, root / folder)
    (root / "scripts").mkdir()
    for script in ("evaluate.py", "bench.py", "compare_sweeps.py", "compare_streams.py"):
        shutil.copy(ROOT / "scripts" / script, root / "scripts" / script)
    shutil.copy(ROOT / "scripts" / "fit_hidden_obstacles.py", root / "scripts")
    return root


def test_an_unlisted_file_a_missing_file_and_a_bad_command_are_each_named(tmp_path):
    root = _copy(tmp_path)
    manifest = root / "docs" / "results" / "MANIFEST.json"
    check_manifest(root, manifest)  # the control: the copy is complete
    (root / "docs" / "bench" / "extra.json").write_text("{}")
    document = json.loads(manifest.read_text())
    document["files"][0]["command"] = "out/build.py --here"
    gone = document["files"][1]["file"]
    (root / gone).unlink()
    manifest.write_text(json.dumps(document))
    with pytest.raises(ManifestError) as error:
        check_manifest(root, manifest)
    message = str(error.value)
    assert "docs/bench/extra.json: not in the manifest" in message
    assert f"{gone}: listed, but no such file" in message
    assert "its command 'out/build.py' is no script of scripts/" in message


def _git(root: Path, *args: str) -> None:
    subprocess.run(["git", *args], cwd=root, check=True, capture_output=True)


def test_a_results_file_records_its_commit_and_refuses_a_tree_with_code_changes(tmp_path):
    root = tmp_path / "tree"
    (root / "pathsc").mkdir(parents=True)
    (root / "docs").mkdir()
    (root / "pathsc" / "a.py").write_text("x = 1\n")
    _git(root, "init", "-q")
    _git(root, "add", ".")
    _git(root, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")
    clean = require_clean_tree("the page", root)
    assert clean["clean_tree"] and len(clean["commit"]) == 40
    (root / "docs" / "results.md").write_text("written by the command\n")
    assert require_clean_tree("the page", root) == clean  # what commands write is no code
    (root / "pathsc" / "a.py").write_text("x = 2\n")
    with pytest.raises(DirtyTreeError, match=r"refusing to write the page .*\(pathsc/a\.py\)"):
        require_clean_tree("the page", root)
    assert provenance(root) == {"commit": clean["commit"], "clean_tree": False}
    assert provenance(tmp_path / "nowhere") == {"commit": None, "clean_tree": False}


def test_the_evaluation_pages_goal_table_is_the_summarys_constants():
    from pathsc_apps.experiments.evaluation.summary import (
        GROUP_CHANNEL_USE_GOAL,
        GROUP_CROSSING_GOAL,
        GROUP_RATIO_GOALS,
    )

    page = (ROOT / "docs" / "evaluation.md").read_text()
    groups = ("synthetic", "synthetic_grey", "real", "real_grey")
    ratios = " | ".join(f"{GROUP_RATIO_GOALS[g]:.2f}" for g in groups)
    assert f"| mean and median weight error, ratio to DeiT-SC's, at most | {ratios} |" in page
    uses = " | ".join([f"{GROUP_CHANNEL_USE_GOAL:.2f}"] * 4)
    assert f"| channel uses, ratio to DeiT-SC's, at most | {uses} |" in page
    crossing = " | ".join([f"{GROUP_CROSSING_GOAL:.0%}".replace("%", " %")] * 4)
    assert f"at most | {crossing} |" in page
