"""The recipes on the C step: the same set-up, its controller step compiled.

:func:`compiled_recipe` turns a QP recipe (``qp4``, ``qp3``, or one of its variants with
other failed drives) or a joint-PID recipe (``pid4``, ``pid3``) into one whose controller is
the :class:`CompiledController` of the Python controller the recipe builds, named
``<name>-c``; everything else (axes, planner, estimator, cameras) is the recipe's.
``visalign align --backend c`` and ``monte_carlo.py --controllers qp4-c`` run on it. The
step is built once (about 1 s with gcc -O2) into the cache folder and serves every set-up:
each machine's numbers (a commissioned model, a failed drive) are handed to it at
``va_init``, so a Monte Carlo of commissioned worlds pays no build per world.
"""

from __future__ import annotations

import time
from typing import Any

from ..exceptions import ParameterError
from ..setup.recipes import BACKENDS, ON_C, ControllerRecipe, OnC, compiled_recipe, recipe

#: what a recipe's name ends in on the C step
SUFFIX = ON_C


def sweep_task_on(item: tuple[dict[str, Any], str]) -> dict[str, Any]:
    """:func:`~visalign_opt.scenarios.sweep_task` that also takes ``<name>-c`` (picklable).

    ``item``: ``(scenario.to_dict(), controller name)``; a name ending in ``-c`` runs the
    recipe before it on the C step (:func:`compiled_recipe`). Returns the metrics row, with
    the run's wall time in its worker, in two parts [s]: ``commission_s``, the machine's
    commissioning (:func:`~visalign_opt.scenarios.commission`: a QP run on the recipe's
    backend, Python or the C step, cached per world and backend in a process, so 0 when this
    process commissioned the world on that backend already or the world is not commissioned)
    and ``task_s``, the rest (set-up, alignment, hold): what the controllers' costs are
    compared by.
    """
    from ..setup.build import commission
    from ..setup.runs import sweep_task
    from ..setup.scenario import Scenario

    t0 = time.perf_counter()
    if isinstance(item, tuple | list) and len(item) == 2 and isinstance(item[0], dict):
        scenario = Scenario.from_dict(item[0])
        if scenario.commissioned:
            commission(scenario, backend=recipe(item[1]).backend)
    t1 = time.perf_counter()
    row = sweep_task(item)  # (a name ending in -c is the recipe on C: setup.recipes.recipe)
    row["commission_s"] = t1 - t0
    row["task_s"] = time.perf_counter() - t1
    return row


def with_backend(names: list[str], backend: str) -> list[str | ControllerRecipe]:
    """The recipes ``names`` on ``backend`` (``"python"``: as they are; ``"c"``: compiled).

    Raises:
        ParameterError: an unknown backend, or a recipe without a C step on ``"c"``.
    """
    if backend not in BACKENDS:
        raise ParameterError(f"backend must be one of {BACKENDS}, got {backend!r}",
                             name="backend", value=backend)
    if backend == "python":
        return list(names)
    return [compiled_recipe(n) for n in names]


__all__ = ["BACKENDS", "SUFFIX", "OnC", "compiled_recipe", "sweep_task_on", "with_backend"]
