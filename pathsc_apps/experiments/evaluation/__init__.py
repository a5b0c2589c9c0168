"""The evaluation (paper Section VI), one concern per module.

- :mod:`.variants`: the registry, every variant declared once;
- :mod:`.maps`: the maps a sweep can run on;
- :mod:`.run_ids`: a sweep's unit of work, one run identity, and a map's order of runs;
- :mod:`.runs`: one map's runs (:class:`~.runs.MapEvaluation`);
- :mod:`.sweep`: what a sweep runs, the key of each run, and the sweep itself;
- :mod:`.engine`: Dask, a local cluster or a lab's scheduler, and the workers' side;
- :mod:`.store`: finished runs on a folder every worker can read;
- :mod:`.summary`: the statistics and claims the results page states;
- :mod:`.outputs`: what a sweep writes into its folder (runs.csv, summary.json, tables);
- :mod:`.figures`: the figures, drawn from the summary;
- :mod:`.page`: the results page, formatted from the summary.
"""
