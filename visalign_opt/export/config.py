"""The numbers of one controller set-up, read from the Python objects; the step's structure.

:func:`controller_params` collects every number the C step needs from a
:class:`~visalign_opt.control.RedundantQPController` (its stage coefficients, servo design,
allocator weights, rows and limits, relief options and the module constants the step reads)
or from a joint-PID baseline, :class:`~visalign_opt.control.ThreeAxisPID` or
:class:`~visalign_opt.control.FourAxisPID` (its joint servo design and masses, dither, rest
detector, settle judgement, encoder checks), as the values of
:data:`~visalign_opt.export.params.FIELDS` (``va_params``; ``kind`` says which, the other
kind's members are zero); nothing is retyped: a change in the Python controller changes them.
:func:`structural_header` writes ``visalign_config.h``: the compile-time constants that shape
the code (the servo law's state and coefficient layouts, the IK columns, the dither buffer's
size, the kinds' codes), the same for every set-up.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..control.allocation import _kernels as alloc_kernels
from ..control.allocation import _safe_kernel as safe
from ..control.allocation.active_set import ActiveSetBackend
from ..control.allocation.problem import BIG
from ..control.controllers import redundant_qp
from ..control.controllers.joint_pid import FourAxisPID, ThreeAxisPID
from ..control.controllers.redundant_qp import RedundantQPController
from ..control.controllers.relief import InternalForceRelief
from ..control.servo import law
from ..exceptions import ParameterError
from ..stage import _kernels as stage_kernels
from .params import KIND_JOINT_PID, KIND_QP, MAX_DITHER_PERIOD, blank_params, check_params

#: the controllers the C step runs
Exportable = RedundantQPController | ThreeAxisPID | FourAxisPID


def controller_params(controller: Exportable) -> dict[str, Any]:
    """Every number of ``controller``'s step: ``va_params`` field name → value (checked).

    Raises:
        ParameterError: not a :class:`RedundantQPController`, :class:`ThreeAxisPID` or
            :class:`FourAxisPID`, or a stage without the paper's closed-form geometry.
    """
    if not isinstance(controller, Exportable):
        raise ParameterError(f"export_controller needs a RedundantQPController, ThreeAxisPID "
                             f"or FourAxisPID, got {type(controller).__name__}",
                             name="controller")
    if controller.stage.paper_h is None:
        raise ParameterError("the C step has the paper stage's closed-form kinematics only; "
                             "this stage has another geometry", name="controller")
    out = blank_params()
    if isinstance(controller, RedundantQPController):
        _controller(out, controller)
        _relief_numbers(out, controller._relief)
        _allocator(out, controller)
    else:
        _joint_pid(out, controller)
    return check_params(out)


def dither_machine(controller: Exportable) -> InternalForceRelief:
    """The controller's dither phase machine (whose ``enabled`` its settle budget reads)."""
    if isinstance(controller, RedundantQPController):
        return controller._relief
    return controller._stiction


def _controller(out: dict[str, Any], ctrl: RedundantQPController) -> None:
    """The step's own numbers: period, delay, servo, task kernel, phases, fault checks."""
    cfg = ctrl._cfg
    rq = redundant_qp
    mean = ctrl._pose_mean
    out.update(
        kind=KIND_QP, dt=ctrl.dt, delay=int(ctrl.delay), paper_h=float(ctrl.stage.paper_h or 0.0),
        ik_coef=ctrl._coef, null0=ctrl._null0, closure_mode=ctrl._closure_mode,
        failed=bool(ctrl.allocator.failed), pose_mean=mean is not None,
        dither_period=int(mean._buf.shape[0]) if mean is not None else 1,
        dither_wrench=ctrl._dither_wrench, servo_coef=ctrl._servo_coef,
        force_scale=ctrl._force_scale)
    for name in ("DT", "ALPHA", "MP", "IP", "MC", "FC", "FV", "VEPS", "FS", "VS"):
        out[f"task_{name.lower()}"] = float(cfg[getattr(rq, f"CFG_{name}")])
    out.update(
        phi_arm=ctrl._phi_arm, settle_tolerance=ctrl.settle_tolerance,
        settle_max=ctrl.settle_max, rest_window=ctrl._rest_window, rest_tol=ctrl._rest_tol,
        bleed=ctrl._bleed, learn_periods=int(ctrl._learn_periods),
        integral_learn_error=rq.INTEGRAL_LEARN_ERROR, steady_force_min=rq.STEADY_FORCE_MIN,
        move_force_max=rq.MOVE_FORCE_MAX, relief_deadband=rq.RELIEF_DEADBAND,
        trim_error=rq.TRIM_ERROR, trims=int(ctrl.trims), trim_learn_error=rq.TRIM_LEARN_ERROR,
        trim_settle_spread=rq.TRIM_SETTLE_SPREAD, trim_spread_periods=ctrl._settle_peak.n,
        integral=bool(ctrl.integral), relief=bool(ctrl.relief), preload=ctrl.preload,
        reading_limit=ctrl._reading_limit, closure_limit=ctrl.closure_limit,
        usable_stroke=ctrl.usable_stroke)


def _joint_pid(out: dict[str, Any], ctrl: ThreeAxisPID | FourAxisPID) -> None:
    """A joint PID's numbers: period, delay, joint servos, dither, settle, rest, fault checks."""
    n = len(ctrl.axes)
    if tuple(ctrl.axes) != tuple(range(n)):
        raise ParameterError(f"the C step runs joint PIDs on the first joints (U, V, W[, X]), "
                             f"not on {ctrl.axes}", name="controller")
    coef, mass = np.zeros((4, law.N_COEF)), np.zeros(4)
    coef[:n], mass[:n] = ctrl._coef, ctrl._mass
    limit = ctrl.params.force_limit  # [N], the clip of every drive's command
    out.update(
        kind=KIND_JOINT_PID, dt=ctrl.dt, delay=int(ctrl.delay),
        paper_h=float(ctrl.stage.paper_h or 0.0), ik_coef=ctrl.stage.ik_coefficients,
        closure_mode=ctrl._closure_mode, joint_axes=n, joint_coef=coef, joint_mass=mass,
        integral=bool(ctrl.integral), pose_mean=True,
        dither_period=int(ctrl._errors._buf.shape[0]), settle_tolerance=ctrl.settle_tolerance,
        settle_max=ctrl.settle_max, rest_window=ctrl._rest.window, rest_tol=ctrl._rest._tol,
        reading_limit=ctrl._reading_limit, closure_limit=ctrl.closure_limit,
        usable_stroke=ctrl.usable_stroke, force_lo=np.full(4, -limit),
        force_hi=np.full(4, limit))
    _relief_numbers(out, ctrl._stiction)
    out["relief_enabled"] = bool(ctrl.dither)  # a move's; the hold after alignment has none


def _relief_numbers(out: dict[str, Any], relief: Any) -> None:
    """The dither's phase machine (:class:`~visalign_opt.control.controllers.relief`)."""
    opts = relief.options
    out.update(
        relief_enabled=bool(relief.enabled), relief_continuous=bool(relief.continuous),
        relief_slip_force=relief.slip_force, relief_amplitude_n=relief.amplitude,
        relief_floor_n=relief.floor, relief_frequency=relief.frequency,
        relief_window=opts.window, relief_settle_decay=opts.settle_decay,
        relief_relief_decay=opts.relief_decay, relief_trim_decay=opts.trim_decay,
        relief_relief_frequency=opts.relief_frequency,
        relief_relief_amplitude=opts.relief_amplitude)


def _allocator(out: dict[str, Any], ctrl: RedundantQPController) -> None:
    """The allocation QP: weights, rows, limits, tolerances, solver guards."""
    alloc = ctrl.allocator
    k = alloc_kernels
    cfg = alloc._cfg
    for name in ("RHO", "EPS", "PLATFORM_MASS", "PLATFORM_INERTIA", "ROOM", "BRAKE", "RATE",
                 "DT", "VLIM"):
        out[f"alloc_{name.lower()}"] = float(cfg[getattr(k, f"CFG_{name}")])
    for name in ("VERIFY_ATOL", "VERIFY_RTOL", "ACTIVE_TOL", "H_TOL", "G_TOL", "ABSENT"):
        out[name.lower()] = float(getattr(k, name))
    backend = alloc._backend
    tol = backend._tol if isinstance(backend, ActiveSetBackend) else ActiveSetBackend(4, 4)._tol
    out.update(big=float(BIG), safe_tol=safe.SAFE_TOL,
               safe_tracking_weight=safe.SAFE_TRACKING_WEIGHT, gi_tol=float(tol),
               force_lo=alloc._live.bl[:4], force_hi=alloc._live.bu[:4],
               carriage_mass=alloc._mass_c)


def layout_constants() -> dict[str, int]:
    """The structural constants: servo state and coefficient layouts, IK columns, kinds."""
    out = {}
    for name in ("ST_POS", "ST_VEL", "ST_INT", "ST_CMD", "ST_F1", "ST_F2", "N_STATE",
                 "COEF_KP", "COEF_KD", "COEF_KI", "COEF_L_POS", "COEF_L_VEL", "COEF_DT",
                 "COEF_DELAY", "COEF_B0", "COEF_B1", "COEF_B2", "COEF_A1", "COEF_A2",
                 "COEF_I_LIMIT", "COEF_I_DEADBAND", "N_COEF"):
        out[name] = int(getattr(law, name))
    for name in ("AX", "AY", "ALPHA", "BETA", "K"):
        out[f"IK_{name}"] = int(getattr(stage_kernels, f"COEF_{name}"))
    out["MAX_DITHER_PERIOD"] = MAX_DITHER_PERIOD
    out["KIND_QP"], out["KIND_JOINT_PID"] = KIND_QP, KIND_JOINT_PID
    return out


def structural_header() -> str:
    """``visalign_config.h``: the compile-time constants, the same for every set-up."""
    lines = ["/* visalign_config.h -- written by visalign_opt.export; do not edit. */",
             "/* The step's structure: the servo law's state and coefficient layouts, the IK",
             "   coefficients' columns, the dither buffer's size.  Every number of a set-up is",
             "   in va_params (visalign_step.h), handed over at va_init. */",
             "#ifndef VISALIGN_CONFIG_H", "#define VISALIGN_CONFIG_H", ""]
    for name, value in layout_constants().items():
        lines.append(f"#define VA_{name} {value}")
    lines += ["", "#endif", ""]
    return "\n".join(lines)


__all__ = ["Exportable", "controller_params", "dither_machine", "layout_constants",
           "structural_header"]
