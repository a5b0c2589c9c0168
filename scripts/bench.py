#!/usr/bin/env python3
"""Benchmarks, JSON out: ``scripts/bench.py SUITE --json OUT``.

Suites: planning, allocation, codec, system. Medians of repeated runs in one process on
one core; these machines are shared and noisy, so compare ratios measured in one run.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc_apps.experiments import benchmarks


def _system() -> dict:
    from pathsc_apps.system.bench_system import system

    return system()


SUITES = {
    "planning": benchmarks.planning,
    "allocation": benchmarks.allocation,
    "codec": benchmarks.codec,
    "system": _system,
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("suite", choices=sorted(SUITES))
    parser.add_argument("--json", type=Path, help="write the result here (default: stdout)")
    args = parser.parse_args()
    result = {"suite": args.suite, **SUITES[args.suite]()}
    text = json.dumps(result, indent=2)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
