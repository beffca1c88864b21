"""The set-up layer's rooms; import their names from :mod:`visalign_opt.scenarios`.

Bottom to top (each module imports only those before it):

* :mod:`.tuning` — the loop's tuned constants (:class:`~.tuning.LoopTuning`, ``TUNING``);
* :mod:`.scenario` — the simulated worlds (:class:`~.scenario.Scenario`, the standard ones,
  random draws, whether the marks are in view);
* :mod:`.recipes` — the controller recipes and how each builds its controller and planner;
* :mod:`.build` — a set-up built from a world and a recipe, and commissioning;
* :mod:`.runs` — single runs, a sweep's unit of work and the comparison of recipes.

:mod:`visalign_opt.metrics` sits between :mod:`.build` and :mod:`.runs` (a run returns its
metrics; the metrics read a set-up), so this package's ``__init__`` imports nothing: loading
one room does not load the rooms above it.
"""
