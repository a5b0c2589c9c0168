"""The layers: algorithms import nothing ROS, nodes import their library, applications all.

The contracts live in ``pyproject.toml`` (``[tool.importlinter]``); ``lint-imports`` checks
them on the real tree, and the same contracts must reject a tree built to break each one.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
PACKAGES = (
    "pathsc",
    "pathsc_ros",
    "uav_encoder_node",
    "channel_sim_node",
    "ugv_decoder_node",
    "ugv_planner_node",
    "pathsc_apps",
)


def _lint(root: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache", "--config", str(root / "pyproject.toml")],
        cwd=root,
        env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_the_real_tree_keeps_every_contract() -> None:
    result = _lint(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "2 kept, 0 broken" in result.stdout


def _tree(tmp_path: Path, modules: dict[str, str]) -> Path:
    """Empty packages with the project's contracts, plus the given modules."""
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    for package in PACKAGES:
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    for name, source in modules.items():
        (tmp_path / f"{name.replace('.', '/')}.py").write_text(source)
    return tmp_path


@pytest.mark.parametrize(
    ("module", "source", "broken"),
    [
        ("pathsc.bad", "import rclpy\n", "algorithms import nothing ROS"),
        ("pathsc.bad", "import pathsc_ros\n", "applications above nodes"),
        ("pathsc_ros.bad", "import ugv_planner_node\n", "applications above nodes"),
        ("ugv_decoder_node.bad", "import channel_sim_node\n", "applications above nodes"),
        ("uav_encoder_node.bad", "import pathsc_apps\n", "applications above nodes"),
    ],
)
def test_the_contracts_reject_a_tree_that_breaks_them(
    tmp_path: Path, module: str, source: str, broken: str
) -> None:
    result = _lint(_tree(tmp_path, {module: source}))
    assert result.returncode == 1, result.stdout
    assert "1 kept, 1 broken" in result.stdout
    assert f"{broken}" in result.stdout.split("Broken contracts")[-1]


def test_applications_may_import_everything(tmp_path: Path) -> None:
    """The control case: the allowed directions keep every contract."""
    allowed = {
        "pathsc_apps.ok": "import pathsc, pathsc_ros, uav_encoder_node, rclpy\n",
        "ugv_planner_node.ok": "import pathsc, pathsc_ros, rclpy\n",
        "pathsc_ros.ok": "import pathsc, rclpy\n",
    }
    result = _lint(_tree(tmp_path, allowed))
    assert result.returncode == 0, result.stdout
