"""Scenarios, controller set-ups and metrics shared by the experiment scripts and the CLI.

A :class:`Scenario` says what the world is like (misalignment, geometry and friction errors,
backlash, camera noise); :func:`build_setup` turns it and a controller name into a plant, a
scene, a controller and a planner; :func:`run_scenario` aligns and returns the metrics.
The same scenario with a different controller runs on identical simulated hardware.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np

from .exceptions import ParameterError
from .loop import AlignmentResult, Tolerance, align
from .pose import Pose2D
from .params import PlantParams
from .stage import Stage, paper_stage

#: the paper's Fig. 14 rotation: h(cos φ + sin φ − 1)/2 = −617.6 µm at h = 0.15 m
FIG14_PHI = math.asin((1.0 - 2.0 * 617.6e-6 / 0.15) / math.sqrt(2.0)) - math.pi / 4.0

CONTROLLERS: dict[str, str] = {
    "qp4": "RedundantQPController, 4 axes, minimum-time plan",
    "qp3": "RedundantQPController with X failed (3 axes), minimum-time plan",
    "pid4": "FourAxisPID: four independent joint PIDs, minimum-time plan",
    "pid3": "ThreeAxisPID: the paper's recipe, X unpowered, quintic 0.6 s",
}

#: the loop's tolerance: 1 µm and 5 µrad on the measured misalignment. A guard band
#: (``uncertainty_*``) of the vision's rotation noise (about 1.5 µrad for marks 120 mm apart)
#: was tried on 203 worlds: it did not raise the share whose true residual is inside the
#: tolerance (97 %), because corrections of one encoder count (1.3 µrad) then hunt in stiction
LOOP_TOLERANCE = Tolerance(xy=1e-6, phi=5e-6)

#: post-alignment hold [s]: every controller is held this long after alignment, so that
#: internal forces are compared at the same moment (the QP controller runs its relief then)
FINAL_HOLD = 1.2

#: the QP controller's tuning in the look-and-move loop: a 60 Hz task bandwidth lands a
#: 1 mm move within the tolerance in one move more often than not; encoders still for 10 ms
#: count as at rest, and a move that has not reached its settle tolerance 35 ms after the
#: reference ends is measured as it is (chosen on 40 random worlds, checked on 60 others:
#: tact median 0.24 s, 80 % of worlds ≤ 0.35 s, against 0.25 s and 65 % with 20 ms / 60 ms).
#: Margin: at 1 ms sampling 60 Hz is at the task loop's linear stability limit (≈ 60.4 Hz on
#: the frictionless plant, error ×0.9975 per ms; 70 Hz diverges), and part of its one-move
#: landings come from that barely damped oscillation working against stiction (55 Hz: more
#: damping, fewer one-move landings); see ``experiments/loop_margin_benchmark.py``.
QP_LOOP_OPTIONS: dict[str, Any] = {"bandwidth": 60.0, "settle_max": 0.035, "rest_window": 0.01}

#: kinematic limits for our planned moves [m/s, m/s², m/s³]: the drives' real capability
#: (≈ 14 m/s² in y with X passive, 28 m/s² with four axes; DESIGN §7) less a margin
FAST_LIMITS = (0.05, 8.0, 2000.0)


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
        backlash: true backlash per limb [m].
        camera_noise_scale: camera noise relative to the default σ.
        qp_preload: internal-force preload the QP controllers hold [N]; a stage known to
            have backlash is run with one (it takes up the play).
        seed: seed of the scenario's randomness (camera noise).
    """

    name: str = "nominal"
    dx: float = 750e-6
    dy: float = 25e-6
    dphi: float = FIG14_PHI
    base_offset_u: float = 0.0
    h_scale: float = 1.0
    friction_scale: float = 1.0
    backlash: float = 0.0
    camera_noise_scale: float = 1.0
    qp_preload: float = 0.0
    seed: int = 0

    @property
    def misalignment(self) -> Pose2D:
        """The initial correction as a pose."""
        return Pose2D(self.dx, self.dy, self.dphi)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)


#: preload [N] the QP controllers hold on a stage with backlash
BACKLASH_PRELOAD = 30.0

STANDARD_SCENARIOS: tuple[Scenario, ...] = (
    Scenario("nominal"),
    Scenario("geometry", base_offset_u=50e-6, h_scale=1.003),
    Scenario("friction x2", friction_scale=2.0),
    Scenario("backlash 2 um", backlash=2e-6, qp_preload=BACKLASH_PRELOAD),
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
        marks: home positions of the mark pairs [m], shape (N, 2); default the scene's.
    """
    if marks is None:
        from .sim.scene import DEFAULT_MARKS as marks
    home = np.array(marks)
    panel = scenario.misalignment.apply(home)
    off = np.abs(panel - home)
    return bool(np.all(off[:, 0] <= HALF_FOV[0] - FOV_MARGIN)
                and np.all(off[:, 1] <= HALF_FOV[1] - FOV_MARGIN))


def random_scenarios(n: int, seed: int = 0) -> list[Scenario]:
    """``n`` random worlds: misalignment ±1 mm, ±0.5°; geometry errors; friction spread.

    Worlds that put a mark out of the cameras' view are redrawn (see :func:`marks_in_view`).
    """
    rng = np.random.default_rng(seed)
    out: list[Scenario] = []
    while len(out) < int(n):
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
            out.append(candidate)
    return out


@dataclass
class Setup:
    """Everything one alignment run needs."""

    stage: Stage
    plant: Any
    scene: Any
    controller: Any
    plan: Any
    params: PlantParams
    estimator: Any = None


def plant_params(scenario: Scenario, controller: str) -> tuple[PlantParams, PlantParams]:
    """(nominal, true) plant parameters; 3-axis controllers leave X unpowered on both."""
    three_axis = controller in ("pid3", "qp3")
    powered = (True, True, True, not three_axis)
    nominal = PlantParams(powered=powered)
    true = replace(nominal, friction_coulomb=nominal.friction_coulomb * scenario.friction_scale,
                   friction_static=nominal.friction_static * scenario.friction_scale,
                   friction_viscous=nominal.friction_viscous * scenario.friction_scale,
                   backlash=scenario.backlash)
    return nominal, true


@lru_cache(maxsize=1)
def _planner() -> Any:
    """The minimum-time planner, built once per process.

    It plans with kinematic limits only (:data:`FAST_LIMITS`): their 8 m/s² is below what the
    drives can give with three axes as well as four (≈ 12.6 and 26.9 m/s² in y), so the 3- and
    4-axis stages get the same plan here and differ in how they track it. The force-aware
    3- vs 4-axis minimum times are compared in ``experiments/trajectory_benchmark.py``.
    """
    from .control.trajectory import KinematicLimits, TrajectoryPlanner

    v, a, j = FAST_LIMITS
    return TrajectoryPlanner(paper_stage(), KinematicLimits(velocity=v, acceleration=a, jerk=j))


def make_controller(name: str, stage: Stage, params: PlantParams, dt: float, *,
                    preload: float = 0.0, **qp_options: Any) -> Any:
    """The controller called ``name`` (see :data:`CONTROLLERS`) for the nominal model.

    ``qp_options`` override :data:`QP_LOOP_OPTIONS` for the QP controllers.
    """
    from .control import controllers as c

    options = {**QP_LOOP_OPTIONS, **qp_options}
    if name == "qp4":  # the relief runs once, in the hold after alignment (see align)
        return c.RedundantQPController(stage, params, dt, relief=False, preload=preload,
                                       **options)
    if name == "qp3":
        return c.RedundantQPController(stage, params, dt, failed=("X",), **options)
    if name == "pid4":
        return c.FourAxisPID(stage, params, dt)
    if name == "pid3":
        return c.ThreeAxisPID(stage, params, dt)
    raise ParameterError(f"controller must be one of {sorted(CONTROLLERS)}, got {name!r}",
                         name="controller", value=name)


def make_plan(name: str) -> Any:
    """How each move is planned: the paper's quintic for ``pid3``, minimum time otherwise."""
    from .control.trajectory import quintic_trajectory

    if name == "pid3":
        return lambda stage, p0, p1: quintic_trajectory(stage, p0, p1, duration=0.6)
    planner = _planner()
    return lambda stage, p0, p1: planner.plan(p0, p1)


def build_setup(scenario: Scenario, controller: str, *, dt: float = 1e-3) -> Setup:
    """Plant, scene, controller and planner for one scenario and controller name."""
    from .sim.plant import StagePlant
    from .sim.scene import Scene

    if controller not in CONTROLLERS:
        raise ParameterError(f"controller must be one of {sorted(CONTROLLERS)}, got "
                             f"{controller!r}", name="controller", value=controller)
    stage = paper_stage()
    nominal, true = plant_params(scenario, controller)
    true_stage = stage.perturbed(axis_offsets=[scenario.base_offset_u, 0.0, 0.0, 0.0],
                                 h_scale=scenario.h_scale)
    rng = np.random.default_rng(scenario.seed)
    plant = StagePlant(stage, true, true_stage=true_stage, rng=rng)
    scene = Scene(stage, panel_offset=scenario.misalignment,
                  noise_sigma=5.0 * scenario.camera_noise_scale, rng=rng)
    _warm_up_detector(scene)
    estimator = (lambda enc: stage.forward_3axis(enc[:3])) if controller == "pid3" else None
    return Setup(stage, plant, scene,
                 make_controller(controller, stage, nominal, dt, preload=scenario.qp_preload),
                 make_plan(controller), nominal, estimator)


_WARMED_UP: set[Any] = set()


def _warm_up_detector(scene: Any) -> None:
    """Run the detector once per process and mark spec.

    This way compile time is not counted as vision time.
    """
    if scene.spec in _WARMED_UP:
        return
    from .vision import detect_marks, render_marks

    # a frame of its own (not scene.capture): the scene's noise generator stays untouched,
    # so a run's camera noise does not depend on what ran before it in the process
    image, _ = render_marks(scene.spec, circle=(320.0, 240.0), cross=(340.0, 230.0),
                            noise_sigma=5.0, rng=0)
    detect_marks(image, scene.spec)
    _WARMED_UP.add(scene.spec)


def run_scenario(scenario: Scenario, controller: str, *, tolerance: Tolerance | None = None,
                 max_cycles: int = 5, keep_images: bool = False,
                 final_hold: float = FINAL_HOLD) -> tuple[AlignmentResult, dict[str, Any]]:
    """Align one scenario with one controller; return the result and its metrics."""
    setup = build_setup(scenario, controller)
    result = align(setup.plant, setup.scene, setup.controller, setup.plan,
                   estimator=setup.estimator,
                   tolerance=LOOP_TOLERANCE if tolerance is None else tolerance,
                   max_cycles=max_cycles, keep_images=keep_images, final_hold=final_hold)
    return result, metrics(result, setup)


def metrics(result: AlignmentResult, setup: Setup) -> dict[str, Any]:
    """The comparison metrics of one run (SI units, with µm/µrad copies for reports)."""
    traces = result.traces()
    final = result.final_true
    out: dict[str, Any] = {
        "success": bool(result.success), "reason": result.reason, "cycles": result.n_moves,
        "true_within_tolerance": bool(result.success and result.tolerance.contains(final)),
        "tact_s": result.tact["total"], **{f"tact_{k}_s": v for k, v in result.tact.items()
                                           if k != "total"},
        "residual_x_um": final.x * 1e6, "residual_y_um": final.y * 1e6,
        "residual_phi_urad": final.phi * 1e6,
        "residual_xy_um": math.hypot(final.x, final.y) * 1e6,
    }
    if traces is not None and traces.t.size:
        f_int = traces.internal_force
        out.update(
            peak_internal_N=float(np.max(np.abs(f_int))),
            rms_internal_N=float(np.sqrt(np.mean(f_int**2))),
            final_internal_N=float(f_int[-1]),
            peak_motor_N=float(np.max(np.abs(traces.u))),
            stroke_margin_um=float((setup.stage.stroke - np.max(np.abs(traces.encoders))) * 1e6),
        )
        qp_times = traces.qp_time[np.isfinite(traces.qp_time)]
        if qp_times.size:
            out["qp_median_us"] = float(np.median(qp_times) * 1e6)
    if result.hold is not None and result.hold.t.size:
        f_hold = result.hold.internal_force
        out["hold_final_internal_N"] = float(f_hold[-1])
        out["hold_peak_internal_N"] = float(np.max(np.abs(f_hold)))
        drift = result.hold.pose[-1] - result.hold.pose[0]
        out["hold_drift_um"] = float(math.hypot(drift[0], drift[1]) * 1e6)
    return out


def sweep_task(item: tuple[dict[str, Any], str]) -> dict[str, Any]:
    """One Monte-Carlo task (picklable): ``(scenario.to_dict(), controller)`` → metrics row."""
    scenario_dict, controller = item
    scenario = Scenario(**scenario_dict)
    _, m = run_scenario(scenario, controller)
    return {"scenario": scenario.name, "controller": controller, **m}


def _p90_abs(values: list[Any]) -> float:
    """90th percentile of |v| over the values that exist (NaN if none)."""
    present = [abs(v) for v in values if v is not None]
    return float(np.percentile(present, 90)) if present else float("nan")


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per-controller summary of Monte-Carlo rows.

    Per controller: success rate, tact-time percentiles of the successful runs, and the 90th
    percentile of |nᵀf| after the post-alignment hold (aligned runs only).
    """
    out = []
    for name in CONTROLLERS:
        mine = [r for r in rows if r.get("controller") == name]
        if not mine:
            continue
        ok = [r for r in mine if r["success"]]
        tact = np.array([r["tact_s"] for r in ok]) if ok else np.array([np.nan])
        out.append({
            "controller": name, "runs": len(mine), "success_rate": len(ok) / len(mine),
            "true_success_rate": sum(bool(r.get("true_within_tolerance")) for r in mine)
            / len(mine),
            "tact_p50_s": float(np.percentile(tact, 50)),
            "tact_p90_s": float(np.percentile(tact, 90)),
            "tact_p99_s": float(np.percentile(tact, 99)),
            "moves_mean": float(np.mean([r["cycles"] for r in mine])),
            "hold_internal_abs_p90_N": _p90_abs([r.get("hold_final_internal_N") for r in mine]),
        })
    return out
