"""The variant registry: a variant declared there alone reaches the sweep, the summary, the
page and the CLI; a malformed registry is refused."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pathsc.codecs.base import CHECKPOINT_DIR
from pathsc_apps.experiments.evaluation import variants as registry
from pathsc_apps.experiments.evaluation.variants import Role, Run, Variant

ROOT = Path(__file__).resolve().parents[1]
TOY = Variant(
    "path_sc_toy",
    "Path-SC, a toy fused loop (ours)",
    "path_sc",
    Run.CLOSED_LOOP,
    Role.OURS,
    planner={"fuse_epochs": True},
    controls=("deit_sc_fused",),
)


def test_the_registry_declares_the_shipped_variants_in_their_order():
    assert registry.extensions() == (
        "path_sc_expected",
        "path_sc_fused",
        "path_sc_fused_expected",
        "path_sc_expected_route",
        "path_sc_hints",
        "path_sc_fused_hints",
    )
    assert registry.controls() == ("deit_sc_fused", "deit_sc_hints")
    assert registry.ablations() == ("path_sc_uniform", "path_sc_path_only", "path_sc_oracle")
    assert registry.closed_loops() == ("path_sc", *registry.extensions())
    # The main variants leave out the ablations and the budget-only schemes
    budget_only = {"avif", "avif_hints", "hints_only", "tau_direct"}
    assert not budget_only & set(registry.main()) and "path_sc_oracle" not in registry.main()
    assert budget_only <= set(registry.BUDGET_CODECS)
    hinted = {v.name for v in registry.REGISTRY if v.hints}
    assert hinted == {
        "path_sc_hints",
        "path_sc_fused_hints",
        "deit_sc_hints",
        "avif_hints",
        "hints_only",
        "tau_direct",
    }
    kinds = {v.name: v.hint_kind for v in registry.REGISTRY if v.hints}
    assert {n for n, k in kinds.items() if k == "traversability"} == {"tau_direct"}
    assert registry.variant("jpeg_capacity_bound").link == "capacity_bound"
    assert registry.variant("deit_sc_fused").run is Run.EVERY_EPOCH


def test_a_malformed_registry_is_refused_with_the_names_at_fault():
    twice = (*registry.REGISTRY, dataclasses.replace(TOY, name="deit_sc"))
    with pytest.raises(ValueError, match=r"variants \['deit_sc'\] are declared twice"):
        registry.check_registry(twice)
    orphan = (*registry.REGISTRY, dataclasses.replace(TOY, controls=("nobody",)))
    with pytest.raises(ValueError, match=r"'path_sc_toy' names controls \['nobody'\]"):
        registry.check_registry(orphan)
    with pytest.raises(registry.UnknownVariantError, match="unknown variant 'path_sc_toy'"):
        registry.variant("path_sc_toy")


def test_the_cli_help_lists_the_registry(monkeypatch):
    help_text = registry.extensions_help()
    for name in registry.extensions():
        assert name in help_text
    monkeypatch.setattr(registry, "REGISTRY", (*registry.REGISTRY, TOY))
    assert "path_sc_toy (with deit_sc_fused)" in registry.extensions_help()
    shown = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "evaluate.py"), "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "path_sc_fused_hints" in re.sub(r"\s+", " ", shown)


@pytest.mark.skipif(not (CHECKPOINT_DIR / "path_sc.pt").exists(), reason="no checkpoints")
def test_a_toy_variant_added_to_the_registry_alone_runs_and_is_reported(monkeypatch):
    from pathsc_apps.experiments.evaluation.maps import MapSpec
    from pathsc_apps.experiments.evaluation.page import results_page
    from pathsc_apps.experiments.evaluation.runs import evaluate_map
    from pathsc_apps.experiments.evaluation.summary import summarise
    from pathsc_apps.experiments.evaluation.sweep import SweepConfig

    monkeypatch.setattr(registry, "REGISTRY", (*registry.REGISTRY, TOY))
    codecs = registry.main_variants(("path_sc_toy",), digital=False)
    assert codecs == ("path_sc", "deit_sc", "deit_sc_fused", "mae_sc", "path_sc_toy")
    config = SweepConfig(
        maps=(MapSpec("rural", 1000),),
        conditions=(("awgn", 12.0),),
        codecs=codecs,
        ablation_conditions=(),
        jpeg_conditions=(),
        budget_conditions=(),
        ablations=False,
        pairs=1,
        epochs=2,
        workers=1,
    )
    # In this process, where the toy is registered (a sweep's workers read the registry's
    # source, which the toy is not in)
    rows = evaluate_map(config.maps[0], config)
    toy = [r for r in rows if r["codec"] == "path_sc_toy"]
    assert len(toy) == 1
    plain = next(r for r in rows if r["codec"] == "path_sc")
    # Its own loop: the same epoch-0 transmission, another planner (fused)
    assert toy[0]["channel_uses"] > 0 and toy[0]["pair"] == plain["pair"] == 0
    summary = summarise(rows)
    assert "path_sc_toy/awgn/12" in summary["by_condition"]
    blocks = summary["by_map_group_awgn_12db"]["synthetic"]["variants"]
    assert set(blocks["path_sc_toy"]) == set(blocks["path_sc"])
    assert isinstance(blocks["path_sc_toy"]["goal_met"], bool)
    page = results_page(summary, ROOT / "docs" / "results_discussion.md")
    assert "Path-SC, a toy fused loop (ours)" in page
