"""Where a result came from: the commit it was made at, and whether the tree was clean.

A results file that the pages quote must be rebuildable from the repository, so it records
the commit and refuses to be written from a tree with uncommitted changes to code (anything
tracked outside ``docs/``; the results and pages a command writes live there).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# Paths whose changes do not change what a command computes: the pages and results it writes.
WRITTEN_PATHS = ("docs/",)


class DirtyTreeError(RuntimeError):
    """Uncommitted changes to code: a result made now could not be rebuilt from a commit."""


def _git(*args: str, root: Path) -> str:
    try:
        return subprocess.run(
            ["git", *args], cwd=root, capture_output=True, text=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError) as error:
        raise DirtyTreeError(f"cannot read the git state of {root}: {error}") from error


def code_changes(root: Path = ROOT) -> list[str]:
    """Tracked or untracked files outside WRITTEN_PATHS that differ from the commit."""
    lines = _git("status", "--porcelain", "--untracked-files=normal", root=root).splitlines()
    changed = [line[3:].split(" -> ")[-1] for line in lines if line.strip()]
    return [path for path in changed if not path.startswith(WRITTEN_PATHS)]


def provenance(root: Path = ROOT) -> dict:
    """``commit`` and ``clean_tree`` (no code changes) of the working tree at ``root``;
    commit None and clean_tree False where git cannot tell (not a checkout)."""
    try:
        commit = _git("rev-parse", "HEAD", root=root).strip()
        return {"commit": commit, "clean_tree": not code_changes(root)}
    except DirtyTreeError:
        return {"commit": None, "clean_tree": False}


def require_clean_tree(what: str, root: Path = ROOT) -> dict:
    """The provenance of a result about to be written, refusing a tree with code changes."""
    if changed := code_changes(root):
        shown = ", ".join(changed[:5]) + (
            f" and {len(changed) - 5} more" if len(changed) > 5 else ""
        )
        raise DirtyTreeError(
            f"refusing to write {what} from a tree with uncommitted changes to code ({shown}): "
            "commit them first"
        )
    return provenance(root)
