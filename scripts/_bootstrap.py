"""Imported first by the Python entry points: run them with the project's venv.

Run as ``scripts/NAME.py`` with any Python, they set the project up on first use and re-exec
themselves with ``.venv/bin/python``, so the README's commands work without activating it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VENV = ROOT / ".venv"


def _in_venv() -> bool:
    return Path(sys.prefix).resolve() == VENV.resolve()


if not _in_venv():
    if not (VENV / ".pathsc-stamps" / "msgs").exists():
        subprocess.run([str(ROOT / "scripts" / "setup")], check=True, stdout=sys.stderr)
    python = VENV / "bin" / "python"
    os.execv(str(python), [str(python), *sys.argv])

sys.path.insert(0, str(ROOT))
