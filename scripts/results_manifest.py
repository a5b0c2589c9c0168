#!/usr/bin/env python3
"""Check the results manifest and write the benchmarks page.

Writes docs/benchmarks.md from docs/bench/*.json. With --check, verifies instead that every
results and bench JSON under docs/ is listed in docs/results/MANIFEST.json with a command of
scripts/, and that the benchmarks page is the one the JSONs give; exit 1 with one line
naming what disagrees.
"""

from __future__ import annotations

import sys

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc_apps.cli import make_parser


def main() -> int:
    parser = make_parser("scripts/results_manifest.py", __doc__)
    parser.add_argument(
        "--check", action="store_true", help="verify the manifest and the page; write nothing"
    )
    args = parser.parse_args()
    from pathsc_apps.experiments.manifest import (
        ROOT,
        ManifestError,
        benchmarks_page,
        check_manifest,
    )

    page = ROOT / "docs" / "benchmarks.md"
    try:
        check_manifest()
        if args.check:
            if not page.exists() or page.read_text() != benchmarks_page():
                raise ManifestError(f"{page} is stale: run scripts/results_manifest.py")
        else:
            page.write_text(benchmarks_page())
    except ManifestError as error:
        print(f"results_manifest: {error}", file=sys.stderr)
        return 1
    print("manifest complete" + ("" if args.check else f"; wrote {page}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
