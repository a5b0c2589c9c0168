"""The evaluation (paper Section VI): variants, maps, one map's runs, the sweep, its summary
and its report, one module each.

- :mod:`.variants`: the registry, every variant declared once;
- :mod:`.maps`: the maps a sweep can run on;
- :mod:`.runs`: one map's runs (:class:`~.runs.MapEvaluation`);
- :mod:`.sweep`: what a sweep runs, its cache and its process pool;
- :mod:`.summary`: the statistics and claims the results page states;
- :mod:`.report`: runs.csv, summary.json, the figures and the page.
"""
