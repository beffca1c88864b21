"""Simulated worlds and the controller recipes that run on them.

A :class:`Scenario` says what the world is like (misalignment, geometry and friction errors,
backlash, camera noise); a :class:`ControllerRecipe` (one of :data:`CONTROLLERS`) says which
axes are powered, which controller runs them, how moves are planned and how the pose is
estimated; :func:`build_setup` turns the two into a plant, a scene, a controller and a
planner; :func:`run_scenario` aligns and returns the metrics (:mod:`visalign_opt.metrics`).
The same scenario with a different recipe runs on identical simulated hardware. The loop's
tuned constants are one documented object, :data:`TUNING`.

This module is the set-up layer's public face; the code lives in one module per concept,
under :mod:`visalign_opt.setup`:

* :mod:`~visalign_opt.setup.tuning` — :class:`LoopTuning`, :data:`TUNING`;
* :mod:`~visalign_opt.setup.scenario` — :class:`Scenario`, :data:`STANDARD_SCENARIOS`,
  :func:`random_scenarios`, :func:`marks_in_view`, :data:`FIG14_PHI`;
* :mod:`~visalign_opt.setup.recipes` — :class:`ControllerRecipe`, :data:`CONTROLLERS`,
  :func:`recipe`, :func:`make_controller`, :func:`make_plan`;
* :mod:`~visalign_opt.setup.build` — :class:`Setup`, :func:`build_setup`,
  :func:`plant_params`, :func:`scene_cameras`, :func:`commission`;
* :mod:`~visalign_opt.setup.runs` — :func:`run_scenario`, :func:`align_setup`,
  :func:`sweep_task`, :func:`compare_controllers`.

:mod:`visalign_opt.metrics` sits below the runs and above the set-up it reads.
"""

from __future__ import annotations

from .setup.build import Setup, build_setup, commission, plant_params, scene_cameras
from .setup.recipes import CONTROLLERS, ControllerRecipe, make_controller, make_plan, recipe
from .setup.runs import align_setup, compare_controllers, run_scenario, sweep_task
from .setup.scenario import FIG14_PHI, STANDARD_SCENARIOS, Scenario, marks_in_view, random_scenarios
from .setup.scenario import FOV_MARGIN as FOV_MARGIN
from .setup.scenario import HALF_FOV as HALF_FOV
from .setup.tuning import TUNING, LoopTuning

__all__ = ["CONTROLLERS", "FIG14_PHI",
           "STANDARD_SCENARIOS", "TUNING", "ControllerRecipe", "LoopTuning", "Scenario", "Setup",
           "align_setup", "build_setup", "commission", "compare_controllers",
           "make_controller", "make_plan", "marks_in_view", "plant_params", "random_scenarios",
           "recipe", "run_scenario", "scene_cameras", "sweep_task"]
