"""Simulated worlds and the controller recipes that run on them.

A :class:`Scenario` says what the world is like (misalignment, geometry and friction errors,
backlash, camera noise); a :class:`ControllerRecipe` (one of :data:`CONTROLLERS`) says which
axes are powered, which controller runs them, how moves are planned and how the pose is
estimated; :func:`build_setup` turns the two into a plant, a scene, a controller and a
planner; :func:`run_scenario` aligns and returns the metrics (:mod:`visalign_opt.metrics`).
The same scenario with a different recipe runs on identical simulated hardware. The loop's
tuned constants are one documented object, :data:`TUNING`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ._validate import as_array, finite, in_range, integer, positive
from ._validate import seed as _seed
from .exceptions import InputError, ParameterError
from .loop import AlignmentResult, Tolerance, align
from .loop.commissioning import calibrate_stage_size, scaled_stage
from .params import PlantParams
from .pose import Pose2D
from .stage import Stage, paper_stage

#: the paper's Fig. 14 rotation: h(cos φ + sin φ − 1)/2 = −617.6 µm at h = 0.15 m
FIG14_PHI = math.asin((1.0 - 2.0 * 617.6e-6 / 0.15) / math.sqrt(2.0)) - math.pi / 4.0

def _vector(value: Any, name: str, size: int) -> tuple[float, ...]:
    """A finite vector of ``size`` floats, as a tuple; a :class:`ParameterError` otherwise."""
    try:
        return tuple(float(v) for v in as_array(value, name, (size,)))
    except InputError as err:
        raise ParameterError(str(err), name=name) from None


@dataclass(frozen=True)
class LoopTuning:
    """The look-and-move loop's tuned constants, in one place.

    Attributes:
        tolerance: the loop's tolerance, 1 µm and 5 µrad on the measured misalignment, with
            a guard band of 2 µrad on the rotation (``uncertainty_phi``: the vision's rotation
            noise is about 1.5 µrad for marks 120 mm apart), so that the *true* rotation left
            is inside 5 µrad: on 200 random worlds it raised the share whose true residual
            after the hold is in tolerance from 95 % to 99.5 % for one more small correction
            move in 18 % of the worlds (such a move now settles without hunting).
        final_hold: post-alignment hold [s]: every controller is held this long after
            alignment, so that internal forces are compared at the same moment (the QP
            controller runs its relief then).
        dt: control period of every controller [s]: 0.25 ms, the period the servo design
            chose (:mod:`visalign_opt.control.servo.design`).
        delay: computation delay of the simulated drives [periods]: each command acts one
            period after the encoders it was computed from, as on a real drive
            (:class:`~visalign_opt.sim.CommandDelay`); the controllers are designed for it.
        coarse_fraction: a move counts settled within this fraction of its length (never
            tighter than the controller's own settle tolerance; see
            :func:`~visalign_opt.loop.align`): 0.1 µm per mm, so that the designed loop
            settles every move to its own tolerance and the first move lands.
        qp_settle_max: a move whose measured error has not stayed within its settle
            tolerance this long after the reference ends is measured as it is [s].
        qp_rest_window: encoders still for this long count as at rest [s].
        fast_limits: kinematic limits of our planned moves (velocity [m/s], acceleration
            [m/s²], jerk [m/s³]): the drives' real capability (≈ 14 m/s² in y with X passive,
            28 m/s² with four axes; DESIGN §7) less a margin.
        force_limits: kinematic limits of moves planned to the drives' force limits
            (``Scenario.plan_to_force_limits``): far enough above the capability that the
            motor forces bind.
        backlash_preload: internal-force preload the QP controllers hold on a stage known to
            have backlash [N] (it takes up the play).
        paper_quintic: rise time of the paper's quintic references [s].
    """

    tolerance: Tolerance = Tolerance(xy=1e-6, phi=5e-6, uncertainty_phi=2e-6)
    final_hold: float = 1.2
    dt: float = 2.5e-4
    delay: int = 1
    coarse_fraction: float = 1e-4
    qp_settle_max: float = 0.1
    qp_rest_window: float = 0.005
    fast_limits: tuple[float, float, float] = (0.05, 8.0, 2000.0)
    force_limits: tuple[float, float, float] = (0.1, 50.0, 1e4)
    backlash_preload: float = 30.0
    paper_quintic: float = 0.6

    def __post_init__(self) -> None:
        if not isinstance(self.tolerance, Tolerance):
            raise ParameterError(f"tolerance must be a Tolerance, got {self.tolerance!r}",
                                 name="tolerance")
        object.__setattr__(self, "final_hold", in_range(self.final_hold, "final_hold", 0.0, 60.0))
        if isinstance(self.delay, bool) or self.delay not in (0, 1):
            raise ParameterError(f"delay must be 0 or 1 periods, got {self.delay!r}",
                                 name="delay")
        for name in ("dt", "coarse_fraction", "qp_settle_max", "qp_rest_window", "paper_quintic"):
            object.__setattr__(self, name, positive(getattr(self, name), name))
        object.__setattr__(self, "backlash_preload",
                           positive(self.backlash_preload, "backlash_preload", allow_zero=True))
        for name in ("fast_limits", "force_limits"):
            object.__setattr__(self, name, tuple(positive(v, name)
                                                 for v in _vector(getattr(self, name), name, 3)))

    @property
    def qp_options(self) -> dict[str, Any]:
        """The QP controller's loop keywords (delay, settle_max, rest_window)."""
        return {"delay": self.delay, "settle_max": self.qp_settle_max,
                "rest_window": self.qp_rest_window}


#: the tuning every experiment, the CLI and the demo use
TUNING = LoopTuning()


@dataclass(frozen=True)
class Scenario:
    """One simulated world.

    Attributes:
        name: label in reports.
        dx, dy, dphi: the initial misalignment (the correction the stage must make)
            [m, m, rad]; default the paper's Fig. 14 start.
        base_offset_u: true base-point error of limb U along its axis [m].
        h_scale: true stage size relative to nominal (1.003 = +0.3 %).
        friction_scale: true friction relative to the controller's nominal value.
        stiffness_scale: true limb stiffness relative to nominal.
        platform_mass_scale: true platform mass and inertia relative to nominal.
        carriage_mass_scale: true carriage mass relative to nominal.
        backlash: true backlash per limb [m].
        camera_noise_scale: camera noise relative to the default σ.
        marks_offset: where the marks' midpoint lies relative to the platform's rotation
            centre (x, y) [m]: the mark pairs sit at ``DEFAULT_MARKS + marks_offset`` and the
            cameras are centred on them.
        camera_scale: true object-side pixel pitch of the cameras relative to the datasheet
            value (1.0059: every offset the lenses show is 0.59 % smaller). Recipes that
            calibrate their cameras measure with the true pitch; the paper's recipe
            (``nominal_cameras``) with the datasheet one.
        payload_mass: a known payload on the platform [kg] (the controllers' model carries it
            too; the inertia grows in proportion, :meth:`PlantParams.with_payload`).
        process_force: an external wrench on the platform the controllers do not know
            (F_x [N], F_y [N], M_z [N m]) (:class:`~visalign_opt.sim.ProcessForce`).
        process_ripple_hz: 0 for a step of ``process_force``, else its ripple frequency [Hz].
        process_start: plant time the process force starts [s].
        plan_to_force_limits: plan minimum-time moves to the drives' force limits (through
            the nominal model of the powered axes; kinematic limits ``TUNING.force_limits``
            far above them) instead of to ``TUNING.fast_limits``.
        qp_preload: internal-force preload the QP controllers hold [N]; a stage known to
            have backlash is run with one (it takes up the play).
        seed: seed of the scenario's randomness (camera noise).
        commissioned: the machine was commissioned: the stage size every controller
            positions by is the one a known rotation measured on this machine
            (:func:`commission`, :func:`~visalign_opt.loop.commissioning.calibrate_stage_size`)
            instead of the drawing's.
    """

    name: str = "nominal"
    dx: float = 750e-6
    dy: float = 25e-6
    dphi: float = FIG14_PHI
    base_offset_u: float = 0.0
    h_scale: float = 1.0
    friction_scale: float = 1.0
    stiffness_scale: float = 1.0
    platform_mass_scale: float = 1.0
    carriage_mass_scale: float = 1.0
    backlash: float = 0.0
    camera_noise_scale: float = 1.0
    marks_offset: tuple[float, float] = (0.0, 0.0)
    camera_scale: float = 1.0
    payload_mass: float = 0.0
    process_force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    process_ripple_hz: float = 0.0
    process_start: float = 0.0
    plan_to_force_limits: bool = False
    qp_preload: float = 0.0
    seed: int = 0
    commissioned: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ParameterError(f"name must be a string, got {self.name!r}", name="name")
        for name in ("dx", "dy", "dphi", "base_offset_u", "qp_preload"):
            object.__setattr__(self, name, finite(getattr(self, name), name))
        for name, size in (("marks_offset", 2), ("process_force", 3)):
            object.__setattr__(self, name, _vector(getattr(self, name), name, size))
        object.__setattr__(self, "process_start", finite(self.process_start, "process_start"))
        for name in ("plan_to_force_limits", "commissioned"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{name} must be a bool, got {getattr(self, name)!r}",
                                     name=name)
        for name in ("h_scale", "friction_scale", "stiffness_scale", "platform_mass_scale",
                     "carriage_mass_scale", "camera_scale"):
            object.__setattr__(self, name, positive(getattr(self, name), name))
        for name in ("backlash", "camera_noise_scale", "payload_mass", "process_ripple_hz"):
            object.__setattr__(self, name, positive(getattr(self, name), name, allow_zero=True))
        seed = _seed(self.seed, "seed")
        if seed is None:  # a scenario's noise is always seeded
            raise ParameterError("seed must be an integer >= 0, got None", name="seed")
        object.__setattr__(self, "seed", seed)

    @classmethod
    def from_dict(cls, data: Any) -> Scenario:
        """The scenario of :meth:`to_dict`'s output; a :class:`ParameterError` for bad data."""
        if not isinstance(data, dict):
            raise ParameterError(f"a scenario must be a dict, got {type(data).__name__}",
                                 name="scenario")
        unknown = sorted(set(data) - set(cls.__dataclass_fields__), key=str)
        if unknown:
            raise ParameterError(f"unknown scenario fields {unknown}", name="scenario")
        return cls(**data)

    @property
    def misalignment(self) -> Pose2D:
        """The initial correction as a pose."""
        return Pose2D(self.dx, self.dy, self.dphi)

    @property
    def marks(self) -> np.ndarray:
        """Home positions of the mark pairs in the stage frame [m], shape (2, 2)."""
        from .sim.scene import DEFAULT_MARKS

        return np.asarray(DEFAULT_MARKS, dtype=float) + np.asarray(self.marks_offset)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)


STANDARD_SCENARIOS: tuple[Scenario, ...] = (
    Scenario("nominal"),
    Scenario("geometry", base_offset_u=50e-6, h_scale=1.003),
    Scenario("friction x2", friction_scale=2.0),
    Scenario("backlash 2 um", backlash=2e-6, qp_preload=TUNING.backlash_preload),
    Scenario("camera noise x2", camera_noise_scale=2.0),
)


def _default_half_fov() -> tuple[float, float]:
    """Half field of view (x, y) of the default camera [m] (640 × 480 px at 10 µm: 3.2, 2.4 mm)."""
    from .vision.camera import Camera

    cam = Camera()
    return 0.5 * cam.shape[1] * cam.pixel_pitch, 0.5 * cam.shape[0] * cam.pixel_pitch


#: half field of view of the default cameras [m]
HALF_FOV = _default_half_fov()
#: how far inside the field of view a whole mark must stay [m]: ring radius 1 mm + 0.2 mm
FOV_MARGIN = 1.2e-3


def marks_in_view(scenario: Scenario, marks: Any = None) -> bool:
    """Whether every mark stays whole in its camera's view at the start and when aligned.

    Pre-alignment puts the marks into the cameras' fields of view (the paper, §2.1); a world
    whose panel marks lie so far out that the ring, once aligned onto them, would be cut by
    the image border is not one the visual alignment is asked to solve.

    Args:
        scenario: the world.
        marks: home positions of the mark pairs [m], shape (N, 2); default the scenario's.
    """
    _scenario(scenario)
    home = scenario.marks if marks is None else as_array(marks, "marks", (None, 2))
    panel = scenario.misalignment.apply(home)
    off = np.abs(panel - home)
    return bool(np.all(off[:, 0] <= HALF_FOV[0] - FOV_MARGIN)
                and np.all(off[:, 1] <= HALF_FOV[1] - FOV_MARGIN))


def random_scenarios(n: int, seed: int = 0, *, perturbed: bool = False) -> list[Scenario]:
    """``n`` random worlds: misalignment ±1 mm, ±0.5°; geometry errors; friction spread.

    Worlds that put a mark out of the cameras' view are redrawn (see :func:`marks_in_view`).
    With ``perturbed`` each world's plant also differs from the controller's model: limb
    stiffness and friction ×0.5–2 (log-uniform), platform and carriage masses ×0.7–1.3 — the
    same worlds otherwise (the extra draws come from their own generator).

    Raises:
        ParameterError: ``n`` not an integer >= 0, or ``seed`` not an integer >= 0.
    """
    n = integer(n, "n", minimum=0)
    base = _seed(seed, "seed")
    rng = np.random.default_rng(base)
    plant_rng = np.random.default_rng(None if base is None else [base, 1])
    out: list[Scenario] = []
    while len(out) < n:
        i = len(out)
        candidate = Scenario(
            name=f"mc{i:05d}",
            dx=float(rng.uniform(-1e-3, 1e-3)), dy=float(rng.uniform(-1e-3, 1e-3)),
            dphi=float(rng.uniform(-math.radians(0.5), math.radians(0.5))),
            base_offset_u=float(rng.normal(0.0, 20e-6)),
            h_scale=float(1.0 + rng.normal(0.0, 1e-3)),
            friction_scale=float(rng.uniform(0.8, 1.25)),
            seed=int(rng.integers(2**31)))
        if marks_in_view(candidate):
            if perturbed:
                candidate = replace(
                    candidate, name=f"mp{i:05d}",
                    friction_scale=float(2.0 ** plant_rng.uniform(-1.0, 1.0)),
                    stiffness_scale=float(2.0 ** plant_rng.uniform(-1.0, 1.0)),
                    platform_mass_scale=float(plant_rng.uniform(0.7, 1.3)),
                    carriage_mass_scale=float(plant_rng.uniform(0.7, 1.3)))
            out.append(candidate)
    return out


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

    def __post_init__(self) -> None:
        from .stage.geometry import JOINT_NAMES

        unpowered = (("X",) if self.axes == 3 else ()) if self.unpowered is None \
            else tuple(self.unpowered)
        if len(unpowered) != 4 - self.axes or not set(unpowered) <= set(JOINT_NAMES):
            raise ParameterError(f"a {self.axes}-axis recipe needs {4 - self.axes} unpowered "
                                 f"axes of {JOINT_NAMES}, got {unpowered!r}", name="unpowered")
        object.__setattr__(self, "unpowered", unpowered)

    @property
    def powered(self) -> tuple[bool, bool, bool, bool]:
        """Which of U, V, W, X have a working drive."""
        from .stage.geometry import JOINT_NAMES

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
    from .control.controllers import RedundantQPController

    failed = [i for i, powered in enumerate(params.powered) if not powered]
    return RedundantQPController(stage, params, dt, relief=False, failed=failed,
                                 preload=0.0 if failed else preload,
                                 **{**TUNING.qp_options, **overrides})


def _pid4(stage: Stage, params: PlantParams, dt: float, preload: float) -> Any:
    from .control.controllers import FourAxisPID

    return FourAxisPID(stage, params, dt)


def _pid3(stage: Stage, params: PlantParams, dt: float, preload: float) -> Any:
    from .control.controllers import ThreeAxisPID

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
                     three_axis_estimate=True, paper_misalignment=True, nominal_cameras=True),
)}


def recipe(name: str | ControllerRecipe) -> ControllerRecipe:
    """The recipe called ``name`` (a recipe as it is); a :class:`ParameterError` otherwise."""
    if isinstance(name, ControllerRecipe):
        return name
    try:
        return CONTROLLERS[name]
    except (KeyError, TypeError):
        raise ParameterError(f"controller must be one of {sorted(CONTROLLERS)}, got {name!r}",
                             name="controller", value=name) from None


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
    return nominal, true


@lru_cache(maxsize=8)
def _planner(dynamics: PlantParams | None = None) -> Any:
    """The minimum-time planner, built once per process (and per force model).

    Without ``dynamics`` it plans with kinematic limits only (``TUNING.fast_limits``): their
    8 m/s² is below what the drives can give with three axes as well as four (≈ 12.6 and
    26.9 m/s² in y), so the 3- and 4-axis stages get the same plan and differ in how they
    track it. With ``dynamics`` (the nominal model of the powered axes) the plan goes to the
    drives' force limits (kinematic limits ``TUNING.force_limits``), so that a 4-axis stage
    may move faster than a 3-axis one.
    """
    from .control.trajectory import KinematicLimits, TrajectoryPlanner

    v, a, j = TUNING.fast_limits if dynamics is None else TUNING.force_limits
    return TrajectoryPlanner(paper_stage(), KinematicLimits(velocity=v, acceleration=a, jerk=j),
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
    from .control.trajectory import quintic_trajectory

    if recipe(name).paper_quintic:
        rise = TUNING.paper_quintic
        return lambda stage, p0, p1: quintic_trajectory(stage, p0, p1, duration=rise)
    if dynamics is not None and not isinstance(dynamics, PlantParams):
        raise ParameterError(f"dynamics must be PlantParams or None, got "
                             f"{type(dynamics).__name__}", name="dynamics")
    planner = _planner(dynamics)
    return lambda stage, p0, p1: planner.plan(p0, p1)


def scene_cameras(scenario: Scenario) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """(datasheet, true) cameras of a world: one per mark pair, centred on its home position.

    The datasheet cameras have the default 10 µm pitch; the true ones that pitch times the
    world's ``camera_scale``.
    """
    from .vision import Camera, MarkSpec

    pitch = MarkSpec.paper().pixel_pitch
    datasheet = tuple(Camera(position=(float(m[0]), float(m[1])), pixel_pitch=pitch)
                      for m in _scenario(scenario).marks)
    return datasheet, tuple(c.moved(pixel_pitch=pitch * scenario.camera_scale)
                            for c in datasheet)


def build_setup(scenario: Scenario, controller: str | ControllerRecipe, *,
                dt: float | None = None) -> Setup:
    """Plant, scene, controller and planner for one scenario and controller (name or recipe).

    Raises:
        ParameterError: not a :class:`Scenario`, an unknown controller, or ``dt`` not in
            (0, 10 ms].
    """
    from .sim.delay import CommandDelay
    from .sim.disturbance import ProcessForce
    from .sim.plant import StagePlant
    from .sim.scene import Scene

    _scenario(scenario)
    chosen = recipe(controller)
    dt = TUNING.dt if dt is None else _period(dt)
    drawing = paper_stage()
    # the model every controller positions by: the drawing's, or this machine's calibration
    stage = scaled_stage(drawing, commission(scenario)) if scenario.commissioned else drawing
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
    return Setup(stage, plant, scene,
                 chosen.controller(stage, nominal, dt, scenario.qp_preload),
                 make_plan(chosen, nominal if scenario.plan_to_force_limits else None),
                 nominal, estimator,
                 "paper" if chosen.paper_misalignment else "rigid")


def commission(scenario: Scenario) -> float:
    """The stage size a known rotation measures on ``scenario``'s machine, over the drawing's.

    The commissioning runs on its own copy of the machine (same stage, drives, friction and
    cameras; the marks of a panel at home; no process force; camera noise of its own seed)
    with the 4-axis QP servo, by :func:`~visalign_opt.loop.commissioning.calibrate_stage_size`
    with its defaults (±20 mrad, six looks at each end). Cached per scenario.

    Raises:
        CalibrationError: the marks were lost during the commissioning.
    """
    return _commission(_scenario(scenario))


@lru_cache(maxsize=256)
def _commission(scenario: Scenario) -> float:
    plate = replace(scenario, dx=0.0, dy=0.0, dphi=0.0, process_force=(0.0, 0.0, 0.0),
                    commissioned=False, seed=(scenario.seed + 1) % (2**31))
    setup = build_setup(plate, "qp4")
    result = calibrate_stage_size(setup.plant, setup.scene, setup.controller, setup.plan)
    return result.h_scale


def _scenario(scenario: Any) -> Scenario:
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"scenario must be a Scenario, got {type(scenario).__name__}",
                             name="scenario")
    return scenario


def _stage_params(stage: Any, params: Any) -> None:
    if not isinstance(stage, Stage):
        raise ParameterError(f"stage must be a Stage, got {type(stage).__name__}", name="stage")
    if not isinstance(params, PlantParams):
        raise ParameterError(f"params must be PlantParams, got {type(params).__name__}",
                             name="params")


def _period(dt: Any) -> float:
    """A control period in (0, 10 ms] [s] (the plant's ``MAX_DT``)."""
    return in_range(dt, "dt", 0.0, 10e-3, lo_open=True)


_WARMED_UP: set[Any] = set()


def _warm_up_detector(scene: Any) -> None:
    """Run the detector once per process and mark spec.

    This way compile time is not counted as vision time.
    """
    from .vision import detect_marks, render_marks

    for spec in scene.specs:  # what the detectors look for
        if spec in _WARMED_UP:
            continue
        # a frame of its own (not scene.capture): the scene's noise generator stays untouched,
        # so a run's camera noise does not depend on what ran before it in the process
        image, _ = render_marks(spec, circle=(320.0, 240.0), cross=(340.0, 230.0),
                                noise_sigma=5.0, rng=0)
        detect_marks(image, spec)
        _WARMED_UP.add(spec)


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
    from .metrics import metrics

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
                         keep_images=keep_images or record is not None, final_hold=final_hold,
                         record=record)
    return result, metrics(result, setup)


def align_setup(setup: Setup, *, tolerance: Tolerance | None = None, max_cycles: int = 5,
                keep_images: bool = False, final_hold: float | None = None,
                **options: Any) -> AlignmentResult:
    """Align one :class:`Setup` with the loop settings of :func:`run_scenario`.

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


def compare_controllers(*, fast: bool = False, plots: str | Path | None = None,
                        scenarios: tuple[Scenario, ...] = STANDARD_SCENARIOS,
                        controllers: tuple[str | ControllerRecipe, ...] = tuple(CONTROLLERS)
                        ) -> dict[str, Any]:
    """Every recipe on every scenario, on identical hardware.

    Args:
        fast: the first two scenarios only (a smoke run).
        plots: folder for the misalignment, internal-force and joint figures, or None.
        scenarios: the worlds (default :data:`STANDARD_SCENARIOS`; a family's variants:
            :data:`visalign_opt.worlds.FAMILIES`).
        controllers: the recipes (names or :class:`ControllerRecipe`; default all of
            :data:`CONTROLLERS`).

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
        from .reporting.figures import plot_internal_force, plot_joints, plot_misalignment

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


__all__ = ["CONTROLLERS", "FIG14_PHI",
           "STANDARD_SCENARIOS", "TUNING", "ControllerRecipe", "LoopTuning", "Scenario", "Setup",
           "align_setup", "build_setup", "commission", "compare_controllers",
           "make_controller", "make_plan", "marks_in_view", "plant_params", "random_scenarios",
           "recipe", "run_scenario", "scene_cameras"]
