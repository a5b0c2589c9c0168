#!/usr/bin/env python3
"""Plan the shortest path on a traversability grid.

    scripts/plan.py --tau TAU.npy --start R,C --goal R,C [--kappa K] [--tau-min T] --json

prints ``{"path": [[r, c], ...], "weight": W}`` (vertex grid coordinates, start and goal
included; W is the path weight of eq. 1). Exit status 2 on bad input, with the reason.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)
import numpy as np

from pathsc.config import settings
from pathsc.planning import CostModel, shortest_path
from pathsc_apps.cli import add_settings, cell, make_parser


def main() -> int:
    parser = make_parser("scripts/plan.py", __doc__)
    parser.add_argument("--tau", type=Path, required=True, help="2-D .npy of τ in (0, 1]")
    parser.add_argument("--start", type=cell, required=True, help="start vertex ROW,COL")
    parser.add_argument("--goal", type=cell, required=True, help="goal vertex ROW,COL")
    add_settings(parser, (s for s in settings("planner") if s.name in ("kappa", "tau_min")))
    parser.add_argument("--json", action="store_true", help="print JSON (the only output form)")
    args = parser.parse_args()
    try:
        tau = np.load(args.tau, allow_pickle=False)
        costs = CostModel(kappa=args.kappa, tau_min=args.tau_min).vertex_costs(tau)
        path = shortest_path(costs, args.start, args.goal)
    except (OSError, ValueError) as error:
        print(f"plan.py: {error}", file=sys.stderr)
        return 2
    print(json.dumps({"path": path.as_list(), "weight": path.weight}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
