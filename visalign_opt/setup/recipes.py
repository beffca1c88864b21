"""Controller recipes: which axes are powered, which controller runs them, how moves are planned.

A :class:`ControllerRecipe` (one of :data:`CONTROLLERS`, found by :func:`recipe`) names the
powered axes, the controller, the planner and the pose estimate; :func:`make_controller` and
:func:`make_plan` build a recipe's controller and move planner for a nominal model.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

from .._validate import finite, in_range
from ..exceptions import ParameterError
from ..params import PlantParams
from ..pose import Pose2D
from ..stage import Stage, paper_stage
from .tuning import TUNING


@dataclass(frozen=True)
class ControllerRecipe:
    """How one controller runs the stage: powered axes, controller, planner, estimator.

    Attributes:
        name: the key in :data:`CONTROLLERS` (``"qp4"`` …), used in reports and JSON.
        description: one line for reports.
        axes: 3 (X unpowered, the paper's configuration) or 4.
        controller: ``controller(stage, nominal_params, dt, preload) -> Controller``; the
            QP recipes also take keyword overrides of ``TUNING.qp_options``.
        paper_quintic: plan every move as the paper's quintic (rise time
            ``TUNING.paper_quintic``) instead of the minimum-time planner.
        three_axis_estimate: estimate the pose from U, V, W alone (``Stage.forward_3axis``,
            what a 3-axis joint controller positions by) instead of the FK of all four.
        paper_misalignment: turn mark centres into a correction by the paper's eqs. 1-5
            (the marks' midpoint; ``align(fit="paper")``) instead of the exact rigid fit
            about the platform's rotation centre.
        nominal_cameras: convert pixels with the cameras' datasheet pitch instead of their
            calibrated one (the two differ by the world's ``camera_scale``).
        unpowered: the axes without a working drive (back-driven: friction and inertia
            remain), by name; default X for a 3-axis recipe, none for a 4-axis one.
        datasheet_model: position by the drawing's stage even on a commissioned machine (the
            paper's recipe, as the paper did); every other recipe gets the calibration.
    """

    name: str
    description: str
    axes: int
    controller: Callable[..., Any]
    paper_quintic: bool = False
    three_axis_estimate: bool = False
    paper_misalignment: bool = False
    nominal_cameras: bool = False
    unpowered: tuple[str, ...] | None = None
    datasheet_model: bool = False

    def __post_init__(self) -> None:
        from ..stage.geometry import JOINT_NAMES

        unpowered = (("X",) if self.axes == 3 else ()) if self.unpowered is None \
            else tuple(self.unpowered)
        if len(unpowered) != 4 - self.axes or not set(unpowered) <= set(JOINT_NAMES):
            raise ParameterError(f"a {self.axes}-axis recipe needs {4 - self.axes} unpowered "
                                 f"axes of {JOINT_NAMES}, got {unpowered!r}", name="unpowered")
        object.__setattr__(self, "unpowered", unpowered)

    @property
    def backend(self) -> str:
        """Where the controller's step runs: ``"c"`` (a ``<name>-c`` recipe) or ``"python"``."""
        return "c" if isinstance(self.controller, OnC) else "python"

    @property
    def powered(self) -> tuple[bool, bool, bool, bool]:
        """Which of U, V, W, X have a working drive."""
        from ..stage.geometry import JOINT_NAMES

        assert self.unpowered is not None  # a tuple after __post_init__
        u, v, w, x = (name not in self.unpowered for name in JOINT_NAMES)
        return (u, v, w, x)

    def __str__(self) -> str:
        return self.description


def _qp(stage: Stage, params: PlantParams, dt: float, preload: float,
        **overrides: Any) -> Any:
    """The QP controller on the axes ``params`` powers; the others are its failed ones.

    With all four it holds ``preload``; without a null space there is no internal force to
    hold. The relief runs once, in the hold after alignment (see align).
    """
    from ..control.controllers import RedundantQPController

    failed = [i for i, powered in enumerate(params.powered) if not powered]
    return RedundantQPController(stage, params, dt, relief=False, failed=failed,
                                 preload=0.0 if failed else preload,
                                 **{**TUNING.qp_options, **overrides})


def _pid4(stage: Stage, params: PlantParams, dt: float, preload: float) -> Any:
    from ..control.controllers import FourAxisPID

    return FourAxisPID(stage, params, dt)


def _pid3(stage: Stage, params: PlantParams, dt: float, preload: float) -> Any:
    from ..control.controllers import ThreeAxisPID

    return ThreeAxisPID(stage, params, dt)


#: the controllers compared throughout, by name
CONTROLLERS: dict[str, ControllerRecipe] = {r.name: r for r in (
    ControllerRecipe("qp4", "RedundantQPController, 4 axes, minimum-time plan", 4, _qp),
    ControllerRecipe("qp3", "RedundantQPController with X failed (3 axes), minimum-time plan",
                     3, _qp, unpowered=("X",)),
    ControllerRecipe("pid4", "FourAxisPID: four independent joint PIDs, minimum-time plan", 4,
                     _pid4),
    ControllerRecipe("pid3", "ThreeAxisPID: the paper's recipe, X unpowered, quintic 0.6 s, "
                     "midpoint misalignment, datasheet cameras", 3, _pid3, paper_quintic=True,
                     three_axis_estimate=True, paper_misalignment=True, nominal_cameras=True,
                     datasheet_model=True),
)}


#: what a recipe's name ends in when its controller step runs compiled to C
ON_C = "-c"
#: the controller factories whose controllers have a C step: the QP, the joint PIDs
_ON_C_FACTORIES = (_qp, _pid4, _pid3)
#: the two ways a recipe's controller step can run (:attr:`ControllerRecipe.backend`)
BACKENDS = ("python", "c")


class OnC:
    """A recipe's controller factory whose controller runs its step in C (picklable).

    Args:
        factory: the recipe's ``controller(stage, params, dt, preload, **options)``.
    """

    def __init__(self, factory: Any) -> None:
        self.factory = factory

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """The recipe's controller, compiled (a ``CompiledController``: built on first use).

        Raises:
            ParameterError: a controller the C step does not cover.
        """
        from ..export.compiled import CompiledController  # (ctypes and the build: on use)

        return CompiledController(self.factory(*args, **kwargs))


def compiled_recipe(name: str | ControllerRecipe) -> ControllerRecipe:
    """The recipe ``name`` with its controller step compiled to C (``<name>-c``).

    Raises:
        ParameterError: an unknown recipe, or one whose controller has no C step (only the
            QP controller and the joint PIDs have one).
    """
    chosen = recipe(name)
    if isinstance(chosen.controller, OnC):
        return chosen
    factory = getattr(chosen.controller, "func", chosen.controller)  # a partial's function
    if factory not in _ON_C_FACTORIES:
        raise ParameterError(f"recipe {chosen.name!r} has no C step: only the QP recipes "
                             "(qp4, qp3 and their failed-drive variants) and the joint PIDs "
                             "(pid4, pid3)", name="controller", value=chosen.name)
    return replace(chosen, name=f"{chosen.name}{ON_C}",
                   description=f"{chosen.description}; the step compiled to C",
                   controller=OnC(chosen.controller))


def recipe(name: str | ControllerRecipe) -> ControllerRecipe:
    """The recipe called ``name`` (a recipe as it is); a :class:`ParameterError` otherwise.

    ``<name>-c`` is a recipe with its controller step compiled to C
    (:func:`visalign_opt.export.recipes.compiled_recipe`: ``qp4-c``, ``qp3-c``, ``pid4-c``,
    ``pid3-c``).
    """
    if isinstance(name, ControllerRecipe):
        return name
    if isinstance(name, str) and name.endswith(ON_C) and name[:-len(ON_C)] in CONTROLLERS:
        return compiled_recipe(name[:-len(ON_C)])
    try:
        return CONTROLLERS[name]
    except (KeyError, TypeError):
        raise ParameterError(f"controller must be one of {sorted(CONTROLLERS)} (with "
                             f"{ON_C!r}: its step in C), got {name!r}",
                             name="controller", value=name) from None


@lru_cache(maxsize=8)
def _planner(dynamics: PlantParams | None = None,
             size: tuple[float, float] | None = None) -> Any:
    """The minimum-time planner for the paper stage of ``size`` (h, stroke) [m].

    Default the drawing's. Built once per process, stage size and force model, on its first
    plan (which took 16 ms against 6 ms for later ones on 8 commissioned machines):
    every set-up on the drawing's model shares one, a commissioned machine adds its own
    (:func:`~.build.build_setup` warms it).

    Without ``dynamics`` it plans with kinematic limits only (``TUNING.fast_limits``): their
    8 m/s² is below what the drives can give with three axes as well as four (≈ 12.6 and
    26.9 m/s² in y), so the 3- and 4-axis stages get the same plan and differ in how they
    track it. With ``dynamics`` (the nominal model of the powered axes) the plan goes to the
    drives' force limits (kinematic limits ``TUNING.force_limits``), so that a 4-axis stage
    may move faster than a 3-axis one.
    """
    from ..control.trajectory import KinematicLimits, TrajectoryPlanner

    v, a, j = TUNING.fast_limits if dynamics is None else TUNING.force_limits
    stage = paper_stage() if size is None else paper_stage(*size)
    return TrajectoryPlanner(stage, KinematicLimits(velocity=v, acceleration=a, jerk=j),
                             dynamics=dynamics)


def make_controller(name: str, stage: Stage, params: PlantParams, dt: float, *,
                    preload: float = 0.0, **qp_options: Any) -> Any:
    """The controller of recipe ``name`` (see :data:`CONTROLLERS`) for the nominal model.

    ``qp_options`` override ``TUNING.qp_options`` for the QP controllers (``qp4``, ``qp3``).

    Raises:
        ParameterError: an unknown recipe, a ``stage`` that is not a Stage, ``params`` not
            PlantParams, ``dt`` not in (0, 10 ms], or a non-finite ``preload``.
    """
    chosen = recipe(name)
    _stage_params(stage, params)
    dt = _period(dt)
    preload = finite(preload, "preload")
    if not qp_options:
        return chosen.controller(stage, params, dt, preload)
    if name not in ("qp4", "qp3"):
        raise ParameterError(f"QP options apply to qp4 and qp3 only, not {name!r}",
                             name="qp_options")
    return chosen.controller(stage, params, dt, preload, **qp_options)


def make_plan(name: str | ControllerRecipe, dynamics: PlantParams | None = None
              ) -> Callable[[Stage, Pose2D, Pose2D], Any]:
    """How each move of recipe ``name`` is planned: the paper's quintic or minimum time.

    ``dynamics``: plan minimum-time moves to the force limits of this nominal model (see
    :func:`_planner`); the paper's quintic ignores it.
    """
    from ..control.trajectory import quintic_trajectory

    if recipe(name).paper_quintic:
        rise = TUNING.paper_quintic
        return lambda stage, p0, p1: quintic_trajectory(stage, p0, p1, duration=rise)
    if dynamics is not None and not isinstance(dynamics, PlantParams):
        raise ParameterError(f"dynamics must be PlantParams or None, got "
                             f"{type(dynamics).__name__}", name="dynamics")
    from ..control.trajectory.trajectory import require_paper

    # planned with the stage the loop positions by (a commissioned machine's calibration):
    # its joint targets are the loop's
    return lambda stage, p0, p1: _planner(dynamics, (require_paper(stage),
                                                     stage.stroke)).plan(p0, p1)


def _stage_params(stage: Any, params: Any) -> None:
    if not isinstance(stage, Stage):
        raise ParameterError(f"stage must be a Stage, got {type(stage).__name__}", name="stage")
    if not isinstance(params, PlantParams):
        raise ParameterError(f"params must be PlantParams, got {type(params).__name__}",
                             name="params")


def _period(dt: Any) -> float:
    """A control period in (0, 10 ms] [s] (the plant's ``MAX_DT``)."""
    return in_range(dt, "dt", 0.0, 10e-3, lo_open=True)


__all__ = ["BACKENDS", "CONTROLLERS", "ON_C", "ControllerRecipe", "OnC", "compiled_recipe",
           "make_controller", "make_plan", "recipe"]
