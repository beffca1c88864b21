"""Building a set-up: a world and a recipe made into plant, scene, controller and planner.

:func:`build_setup` turns a :class:`~visalign_opt.scenarios.Scenario` and a recipe into a
:class:`Setup`; the same scenario with a different recipe runs on identical simulated
hardware. :func:`commission` measures a machine's stage size with a known rotation, and
``Scenario.commissioned`` makes the set-up position by it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np

from ..exceptions import ParameterError
from ..loop.commissioning import calibrate_stage_size, scaled_stage
from ..params import PlantParams
from ..pose import Pose2D
from ..stage import Stage, paper_stage
from .recipes import BACKENDS, ON_C, ControllerRecipe, _period, make_plan, recipe
from .scenario import Scenario, _scenario
from .tuning import TUNING


@dataclass
class Setup:
    """Everything one alignment run needs."""

    stage: Stage
    plant: Any
    scene: Any
    controller: Any
    plan: Any
    params: PlantParams
    estimator: Callable[[np.ndarray], Pose2D] | None = None
    fit: str = "rigid"


def plant_params(scenario: Scenario, controller: str | ControllerRecipe
                 ) -> tuple[PlantParams, PlantParams]:
    """(nominal, true) plant parameters; a recipe's unpowered axes are unpowered on both."""
    _scenario(scenario)
    nominal = PlantParams(powered=recipe(controller).powered).with_payload(scenario.payload_mass)
    true = replace(nominal.with_friction(scenario.friction_scale),
                   limb_stiffness=nominal.limb_stiffness * scenario.stiffness_scale,
                   platform_mass=nominal.platform_mass * scenario.platform_mass_scale,
                   platform_inertia=nominal.platform_inertia * scenario.platform_mass_scale,
                   carriage_mass=nominal.carriage_mass * scenario.carriage_mass_scale,
                   backlash=scenario.backlash)
    return nominal, scenario.friction.apply(true)


def scene_cameras(scenario: Scenario) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """(datasheet, true) cameras of a world: one per mark pair, centred on its home position.

    The datasheet cameras have the default 10 µm pitch; the true ones that pitch times the
    world's ``camera_scale``.
    """
    from ..vision import Camera, MarkSpec

    pitch = MarkSpec.paper().pixel_pitch
    datasheet = tuple(Camera(position=(float(m[0]), float(m[1])), pixel_pitch=pitch)
                      for m in _scenario(scenario).marks)
    return datasheet, tuple(c.moved(pixel_pitch=pitch * scenario.camera_scale)
                            for c in datasheet)


def build_setup(scenario: Scenario, controller: str | ControllerRecipe, *,
                dt: float | None = None) -> Setup:
    """Plant, scene, controller and planner for one scenario and controller (name or recipe).

    Raises:
        ParameterError: not a :class:`~visalign_opt.scenarios.Scenario`, an unknown
            controller, or ``dt`` not in (0, 10 ms].
    """
    from ..sim.delay import CommandDelay
    from ..sim.disturbance import ProcessForce
    from ..sim.plant import StagePlant
    from ..sim.scene import Scene

    _scenario(scenario)
    chosen = recipe(controller)
    dt = TUNING.dt if dt is None else _period(dt)
    drawing = paper_stage()
    # the model the controller positions by: this machine's calibration, or the drawing's
    calibrated = scenario.commissioned and not chosen.datasheet_model
    stage = (scaled_stage(drawing, commission(scenario, backend=chosen.backend)) if calibrated
             else drawing)
    nominal, true = plant_params(scenario, controller)
    true_stage = drawing.perturbed(axis_offsets=[scenario.base_offset_u, 0.0, 0.0, 0.0],
                                   h_scale=scenario.h_scale)
    rng = np.random.default_rng(scenario.seed)
    plant: Any = StagePlant(stage, true, true_stage=true_stage, rng=rng)
    if any(scenario.process_force):
        plant = ProcessForce(plant, scenario.process_force,
                             frequency=scenario.process_ripple_hz, start=scenario.process_start)
    plant = CommandDelay(plant, TUNING.delay)
    datasheet, true_cameras = scene_cameras(scenario)
    scene = Scene(stage, cameras=datasheet if chosen.nominal_cameras else true_cameras,
                  true_cameras=true_cameras, marks=scenario.marks,
                  panel_offset=scenario.misalignment,
                  noise_sigma=5.0 * scenario.camera_noise_scale, rng=rng)
    _warm_up_detector(scene)
    estimator = ((lambda enc: stage.forward_3axis(enc[:3])) if chosen.three_axis_estimate
                 else None)
    plan = make_plan(chosen, nominal if scenario.plan_to_force_limits else None)
    _warm_up_planner(plan, stage)
    return Setup(stage, plant, scene,
                 chosen.controller(stage, nominal, dt, scenario.qp_preload), plan,
                 nominal, estimator,
                 "paper" if chosen.paper_misalignment else "rigid")


def commission(scenario: Scenario, *, backend: str = "python") -> float:
    """The stage size a known rotation measures on ``scenario``'s machine, over the drawing's.

    The commissioning runs on its own copy of the machine (same stage, drives, friction and
    cameras; the marks of a panel at home; no process force; camera noise of its own seed)
    with the 4-axis QP servo, by :func:`~visalign_opt.loop.commissioning.calibrate_stage_size`
    with its defaults (±20 mrad, six looks at each end). ``backend``: the servo's step in
    Python (``"python"``, ``qp4``) or compiled to C (``"c"``, ``qp4-c``), the one a machine
    whose recipes run on the C step has. Cached per scenario and backend.

    Raises:
        ParameterError: ``backend`` neither ``"python"`` nor ``"c"``.
        CalibrationError: the marks were lost during the commissioning.
    """
    if backend not in BACKENDS:
        raise ParameterError(f"backend must be one of {BACKENDS}, got {backend!r}",
                             name="backend", value=backend)
    return _commission(_scenario(scenario), backend)


@lru_cache(maxsize=256)
def _commission(scenario: Scenario, backend: str) -> float:
    plate = replace(scenario, dx=0.0, dy=0.0, dphi=0.0, process_force=(0.0, 0.0, 0.0),
                    commissioned=False, seed=(scenario.seed + 1) % (2**31))
    setup = build_setup(plate, "qp4" if backend == "python" else "qp4" + ON_C)
    result = calibrate_stage_size(setup.plant, setup.scene, setup.controller, setup.plan)
    return result.h_scale


_WARMED_UP: set[Any] = set()


def _warm_up_detector(scene: Any) -> None:
    """Run the detector once per process and mark spec.

    This way compile time is not counted as vision time.
    """
    from ..vision import detect_marks, render_marks

    for spec in scene.specs:  # what the detectors look for
        if spec in _WARMED_UP:
            continue
        # a frame of its own (not scene.capture): the scene's noise generator stays untouched,
        # so a run's camera noise does not depend on what ran before it in the process
        image, _ = render_marks(spec, circle=(320.0, 240.0), cross=(340.0, 230.0),
                                noise_sigma=5.0, rng=0)
        detect_marks(image, spec)
        _WARMED_UP.add(spec)


def _warm_up_planner(plan: Callable[[Stage, Pose2D, Pose2D], Any], stage: Stage) -> None:
    """Plan one short move with ``plan`` for ``stage``, as a machine does when it starts.

    The minimum-time planner is built per stage size and force model (a commissioned
    machine has its own) on its first plan: on 8 commissioned machines that plan took
    16 ms, the later ones 6 ms. Warmed here, the build is set-up time, as it is on a machine
    that starts before its first panel, and not the first move's planning time. Planning is
    history-free (every plan starts cold), so the moves planned after it are the same.
    """
    plan(stage, Pose2D(), Pose2D(1e-6, 0.0, 0.0))


__all__ = ["Setup", "build_setup", "commission", "plant_params", "scene_cameras"]
