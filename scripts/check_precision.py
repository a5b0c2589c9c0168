#!/usr/bin/env python3
"""Judge the decoder's reduced precision by the task, and time it, on this machine.

Decodes the same received packets of development maps in float32 and in bfloat16 (and times
torch's dynamic int8 layers), then compares the truth weight error of the planned routes, the
estimator's obstacle recall and the PSNR against float32's
(pathsc.codecs.precision.ACCEPTANCE). Writes the JSON, with the machine and commit, that
pathsc/codecs/precision.py names.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import _bootstrap  # noqa: F401  (re-execs with the project venv)

from pathsc_apps.cli import in_range, make_parser
from pathsc_apps.experiments.timing import machine_facts

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    parser = make_parser("scripts/check_precision.py", __doc__)
    parser.add_argument(
        "--maps", type=in_range(int, 1, 100), default=12, help="development maps (presets in turn)"
    )
    parser.add_argument(
        "--threads", type=in_range(int, 1, 256), default=2, help="torch CPU threads"
    )
    parser.add_argument(
        "--json",
        type=Path,
        default=ROOT / "docs" / "results" / "precision.json",
        help="where to write the result",
    )
    args = parser.parse_args()

    import torch

    from pathsc.codecs.precision import resolve_precision
    from pathsc_apps.experiments.precision_check import check
    from pathsc_apps.experiments.provenance import provenance

    torch.set_num_threads(args.threads)
    result = check(maps=args.maps, progress=lambda line: print(line, flush=True))
    chosen, reason = resolve_precision("auto")
    result = {
        "machine": machine_facts(),
        "threads": args.threads,
        "auto_precision": chosen,
        "auto_reason": reason,
        **result,
        **provenance(),
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1) + "\n")
    for precision, verdict in result["verdicts"].items():
        print(f"{precision}: {'accepted' if verdict['accepted'] else 'rejected'} {verdict}")
    print(f"decode ms (median): {result['decode_ms_median']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
