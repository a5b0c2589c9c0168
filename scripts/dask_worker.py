#!/usr/bin/env python3
"""A Dask worker for the sweeps (``scripts/evaluate.py --scheduler ADDRESS``): ``dask worker``
with the project's settings, one thread per worker process (torch and the MC-LBC sampler
each use one core) and glibc's mmap threshold left alone (Dask's default trim setting made
a run 1.5 times slower; see DASK_CONFIG in pathsc_apps/experiments/evaluation/engine.py).

Every argument goes to ``dask worker`` (``scripts/dask_worker.py --help`` lists them):
the scheduler's address or --scheduler-file, --nworkers N, --host, --no-dashboard. Run it
from a checkout of the same commit as the client, set up by scripts/setup: a worker that
runs other code or models refuses the client's runs.
"""

from __future__ import annotations

import sys

import _bootstrap  # noqa: F401  (re-execs with the project venv)


def main() -> int:
    import dask
    from distributed.cli.dask_worker import main as dask_worker

    from pathsc_apps.experiments.evaluation.engine import DASK_CONFIG

    args = sys.argv[1:]
    if not any(arg.startswith("--nthreads") for arg in args):
        args = ["--nthreads", "1", *args]
    with dask.config.set(DASK_CONFIG):
        dask_worker.main(args=args, prog_name="scripts/dask_worker.py")
    return 0


if __name__ == "__main__":
    sys.exit(main())
