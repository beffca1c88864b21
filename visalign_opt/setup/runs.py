"""Runs: one scenario aligned with one recipe, a sweep's unit of work, the comparison.

:func:`run_scenario` builds a set-up, aligns it (:func:`align_setup`, the one place that turns
a set-up into :func:`~visalign_opt.loop.align`'s arguments) and returns the result and its
metrics (:mod:`visalign_opt.metrics`); :func:`sweep_task` is the picklable unit of work of a
Monte-Carlo sweep; :func:`compare_controllers` runs every recipe on every scenario.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from .._validate import flag, in_range, integer
from ..exceptions import ParameterError
from ..loop import AlignmentResult, Tolerance, align
from ..metrics import metrics
from .build import Setup, build_setup
from .recipes import CONTROLLERS, ControllerRecipe, recipe
from .scenario import STANDARD_SCENARIOS, Scenario, _scenario
from .tuning import TUNING


def run_scenario(scenario: Scenario, controller: str | ControllerRecipe, *,
                 tolerance: Tolerance | None = None,
                 max_cycles: int = 5, keep_images: bool = False,
                 final_hold: float | None = None, record: str | os.PathLike[str] | None = None
                 ) -> tuple[AlignmentResult, dict[str, Any]]:
    """Align one scenario with one controller; return the result and its metrics.

    ``tolerance`` and ``final_hold`` [s] default to ``TUNING``'s; ``record``: a new folder to
    write the run to (see :func:`~visalign_opt.loop.align`; it keeps the images).

    Raises:
        ParameterError: a bad scenario, controller name or loop argument (see
            :func:`~visalign_opt.loop.align`), checked before the run.
    """
    _scenario(scenario)
    recipe(controller)
    if tolerance is not None and not isinstance(tolerance, Tolerance):
        raise ParameterError(f"tolerance must be a Tolerance, got {type(tolerance).__name__}",
                             name="tolerance")
    max_cycles = integer(max_cycles, "max_cycles", minimum=1, maximum=1000)
    if final_hold is not None:
        final_hold = in_range(final_hold, "final_hold", 0.0, 60.0)
    setup = build_setup(scenario, controller)
    result = align_setup(setup, tolerance=tolerance, max_cycles=max_cycles,
                         keep_images=flag(keep_images, "keep_images") or record is not None,
                         final_hold=final_hold, record=record)
    return result, metrics(result, setup)


def align_setup(setup: Setup, *, tolerance: Tolerance | None = None, max_cycles: int = 5,
                keep_images: bool = False, final_hold: float | None = None,
                **options: Any) -> AlignmentResult:
    """Align one :class:`~visalign_opt.scenarios.Setup` with :func:`run_scenario`'s loop settings.

    The one place that turns a set-up into :func:`~visalign_opt.loop.align`'s arguments
    (``TUNING``'s tolerance, hold and coarse settling): :func:`run_scenario` and the
    operator station (:mod:`visalign_opt.station`, which passes observed wrappers of the
    set-up's plant and controller) run the same alignment. ``options`` go to ``align``
    (e.g. ``on_look``).
    """
    if not isinstance(setup, Setup):
        raise ParameterError(f"setup must be a Setup, got {type(setup).__name__}", name="setup")
    return align(setup.plant, setup.scene, setup.controller, setup.plan,
                 estimator=setup.estimator, fit=setup.fit,
                 tolerance=TUNING.tolerance if tolerance is None else tolerance,
                 max_cycles=max_cycles, keep_images=keep_images,
                 final_hold=TUNING.final_hold if final_hold is None else final_hold,
                 coarse_fraction=TUNING.coarse_fraction, **options)


def sweep_task(item: tuple[dict[str, Any], str | ControllerRecipe]) -> dict[str, Any]:
    """One Monte-Carlo task (picklable): ``(scenario.to_dict(), controller)`` → metrics row.

    ``controller``: a recipe's name, or a recipe; the row names it.

    Raises:
        ParameterError: ``item`` is not a (scenario dict, controller) pair of valid values.
    """
    if not isinstance(item, tuple | list) or len(item) != 2:
        raise ParameterError(f"a sweep item must be (scenario dict, controller), got {item!r}",
                             name="item")
    scenario_dict, controller = item
    scenario = Scenario.from_dict(scenario_dict)
    _, m = run_scenario(scenario, controller)
    return {"scenario": scenario.name, "controller": recipe(controller).name, **m}


def compare_controllers(*, fast: bool = False, plots: str | Path | None = None,
                        scenarios: tuple[Scenario, ...] = STANDARD_SCENARIOS,
                        controllers: tuple[str | ControllerRecipe, ...] = tuple(CONTROLLERS)
                        ) -> dict[str, Any]:
    """Every recipe on every scenario, on identical hardware.

    Args:
        fast: the first two scenarios only (a smoke run).
        plots: folder for the misalignment, internal-force and joint figures, or None.
        scenarios: the worlds (default :data:`~visalign_opt.scenarios.STANDARD_SCENARIOS`;
            a family's variants: :data:`visalign_opt.worlds.FAMILIES`).
        controllers: the recipes (names or :class:`~visalign_opt.scenarios.ControllerRecipe`;
            default all of :data:`~visalign_opt.scenarios.CONTROLLERS`).

    Returns:
        JSON-ready dict: ``rows`` (one metrics row per scenario and controller),
        ``controllers`` (their descriptions), ``scenarios``, ``fast``.
    """
    for scenario in scenarios:
        _scenario(scenario)
    recipes = [recipe(c) for c in controllers]
    scenarios = scenarios[:2] if fast else scenarios
    rows: list[dict] = []
    runs: dict[str, dict] = {}
    for scenario in scenarios:
        runs[scenario.name] = {}
        for chosen in recipes:
            try:
                result, m = run_scenario(scenario, chosen)
            except ParameterError as err:  # a recipe that cannot run here (two drives left)
                rows.append({"scenario": scenario.name, "controller": chosen.name,
                             "error": str(err)})
                continue
            rows.append({"scenario": scenario.name, "controller": chosen.name, **m})
            runs[scenario.name][chosen.name] = result
    if plots:
        from ..reporting.figures import plot_internal_force, plot_joints, plot_misalignment

        out = Path(plots)
        for sname, by_ctrl in runs.items():
            slug = sname.replace(" ", "_")
            plot_misalignment(by_ctrl, out / f"{slug}_misalignment.png")
            plot_internal_force(by_ctrl, out / f"{slug}_internal_force.png")
            for cname, res in by_ctrl.items():
                plot_joints(res, out / f"{slug}_{cname}_joints.png", title=f"{sname}: {cname}")
    # the one-line description of each controller (str of a recipe)
    return {"rows": rows, "controllers": {c.name: str(c) for c in recipes},
            "scenarios": [s.to_dict() for s in scenarios], "fast": fast}


__all__ = ["align_setup", "compare_controllers", "run_scenario", "sweep_task"]
