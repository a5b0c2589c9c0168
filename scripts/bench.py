#!/usr/bin/env python3
"""Benchmarks, JSON out: ``scripts/bench.py SUITE --json OUT``.

Suites: planning, allocation, codec, ugv, system, link, soak, multihost. Medians of repeated
runs in one process (on one core unless a suite says otherwise); these machines are noisy:
compare ratios of one run. ``soak --seconds 600`` leaves the ROS system running and records
it per minute; ``multihost`` splits it over two network namespaces (root).
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc_apps.cli import in_range, make_parser
from pathsc_apps.experiments.timing import machine_facts

# suite -> (module, function); imported only when run, so that --help stays fast.
SUITES = {
    "planning": ("pathsc_apps.experiments.benchmarks", "planning"),
    "allocation": ("pathsc_apps.experiments.benchmarks", "allocation"),
    "codec": ("pathsc_apps.experiments.benchmarks", "codec"),
    "ugv": ("pathsc_apps.experiments.benchmarks", "ugv"),
    "system": ("pathsc_apps.system.bench_system", "system"),
    "link": ("pathsc_apps.experiments.link_bench", "link"),
    "soak": ("pathsc_apps.system.soak", "soak"),
    "multihost": ("pathsc_apps.system.multihost", "multihost"),
}


def main() -> int:
    parser = make_parser("scripts/bench.py", __doc__)
    parser.add_argument("suite", choices=sorted(SUITES), help="which benchmark")
    parser.add_argument("--json", type=Path, help="write the result here (default: stdout)")
    parser.add_argument(
        "--seconds",
        type=in_range(float, 1.0, 86400.0),
        default=600.0,
        help="soak: how long the system runs",
    )
    args = parser.parse_args()
    if args.seconds <= 0:
        parser.error(f"--seconds must be positive, not {args.seconds:g}")
    module, function = SUITES[args.suite]
    options = {"seconds": args.seconds} if args.suite == "soak" else {}
    result = {
        "suite": args.suite,
        "machine": machine_facts(),
        **getattr(importlib.import_module(module), function)(**options),
    }
    text = json.dumps(result, indent=2)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
