"""The numbers of one controller set-up, read from the Python objects, as C source text.

:func:`controller_numbers` collects every number the C step needs from a
:class:`~visalign_opt.control.RedundantQPController` (its stage coefficients, servo design,
allocator weights, rows and limits, relief options and the module constants the step reads);
:func:`config_header` and :func:`config_tables` write them as ``visalign_config.h`` (scalars
and layouts, ``#define``) and ``visalign_config.inc`` (arrays, included once by the step's
source). Nothing here is retyped: a change in the Python controller changes the export.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..control.allocation import _kernels as alloc_kernels
from ..control.allocation import _safe_kernel as safe
from ..control.allocation.active_set import ActiveSetBackend
from ..control.allocation.problem import BIG
from ..control.controllers import redundant_qp
from ..control.controllers.redundant_qp import RedundantQPController
from ..control.servo import law
from ..exceptions import ParameterError
from ..stage import _kernels as stage_kernels


@dataclass
class CNumbers:
    """A controller set-up as C constants.

    Attributes:
        scalars: ``VA_*`` name → value (float, int or bool), written as ``#define``.
        arrays: C array name → float array (1-D or 2-D), written as ``static const double``.
        notes: name → a one-line comment with the unit and where the number comes from.
    """

    scalars: dict[str, float | int | bool] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)

    def scalar(self, name: str, value: float | int | bool, note: str) -> None:
        """Add the scalar ``VA_<name>``."""
        self.scalars[f"VA_{name}"] = value
        self.notes[f"VA_{name}"] = note

    def array(self, name: str, value: object, note: str) -> None:
        """Add the array ``va_<name>``."""
        self.arrays[f"va_{name}"] = np.array(value, dtype=float)
        self.notes[f"va_{name}"] = note


def controller_numbers(controller: RedundantQPController) -> CNumbers:
    """Every number of ``controller``'s step (see the module docstring).

    Raises:
        ParameterError: not a :class:`RedundantQPController`, or a stage without the paper's
            closed-form geometry.
    """
    if not isinstance(controller, RedundantQPController):
        raise ParameterError(f"export_controller needs a RedundantQPController, got "
                             f"{type(controller).__name__}", name="controller")
    stage = controller.stage
    if stage.paper_h is None:
        raise ParameterError("the C step has the paper stage's closed-form FK only; this "
                             "stage has another geometry", name="controller")
    relief = controller._relief
    out = CNumbers()
    _layouts(out)
    _controller(out, controller)
    _relief_numbers(out, relief)
    _allocator(out, controller)
    return out


def _layouts(out: CNumbers) -> None:
    """Index layouts of the servo law's state and coefficients, and of the IK coefficients."""
    for name in ("ST_POS", "ST_VEL", "ST_INT", "ST_CMD", "ST_F1", "ST_F2", "N_STATE",
                 "COEF_KP", "COEF_KD", "COEF_KI", "COEF_L_POS", "COEF_L_VEL", "COEF_DT",
                 "COEF_DELAY", "COEF_B0", "COEF_B1", "COEF_B2", "COEF_A1", "COEF_A2",
                 "COEF_I_LIMIT", "COEF_I_DEADBAND", "N_COEF"):
        out.scalar(name, int(getattr(law, name)), f"servo law layout ({law.__name__})")
    for name in ("AX", "AY", "ALPHA", "BETA", "K"):
        out.scalar(f"IK_{name}", int(getattr(stage_kernels, f"COEF_{name}")),
                   "column of the IK coefficients")


def _controller(out: CNumbers, ctrl: RedundantQPController) -> None:
    """The step's own numbers: period, delay, servo, task kernel, phases, fault checks."""
    cfg = ctrl._cfg
    rq = redundant_qp
    out.scalar("DT", ctrl.dt, "control period [s]")
    out.scalar("DELAY", int(ctrl.delay), "computation delay of the drive [periods]")
    out.scalar("PAPER_H", float(ctrl.stage.paper_h or 0.0), "side of the paper stage's squares [m]")
    out.scalar("FAILED", int(bool(ctrl.allocator.failed)), "a drive has failed")
    mean = ctrl._pose_mean
    out.scalar("POSE_MEAN", int(mean is not None),
               "the settle judges the pose averaged over a dither period (failed drive)")
    out.scalar("DITHER_PERIOD", int(mean._buf.shape[0]) if mean is not None else 1,
               "the failed-drive dither's period [control periods]")
    out.array("dither_wrench", ctrl._dither_wrench,
              "wrench per newton of failed-drive dither [N, N, N m]")
    for name, index, unit in (("DT", rq.CFG_DT, "s"), ("ALPHA", rq.CFG_ALPHA, "-"),
                              ("MP", rq.CFG_MP, "kg"), ("IP", rq.CFG_IP, "kg m^2"),
                              ("MC", rq.CFG_MC, "kg"), ("FC", rq.CFG_FC, "N"),
                              ("FV", rq.CFG_FV, "N s/m"), ("VEPS", rq.CFG_VEPS, "m/s"),
                              ("FS", rq.CFG_FS, "N"), ("VS", rq.CFG_VS, "m/s")):
        out.scalar(f"TASK_{name}", float(cfg[index]), f"task kernel cfg [{unit}]")
    out.scalar("PHI_ARM", ctrl._phi_arm, "rotation error to corner displacement [m]")
    out.scalar("SETTLE_TOLERANCE", ctrl.settle_tolerance, "finest settle tolerance [m]")
    out.scalar("SETTLE_MAX", ctrl.settle_max, "longest settle phase [s]")
    out.scalar("REST_WINDOW", ctrl._rest_window, "encoders still this long: at rest [s]")
    out.scalar("REST_TOL", ctrl._rest_tol, "rest anchor tolerance [m]")
    out.scalar("BLEED", ctrl._bleed, "integral bleed factor per period [-]")
    out.scalar("LEARN_PERIODS", int(ctrl._learn_periods),
               "periods after the move before the integral may learn (INTEGRAL_LEARN_AFTER)")
    out.scalar("INTEGRAL_LEARN_ERROR", rq.INTEGRAL_LEARN_ERROR, "[m]")
    out.scalar("STEADY_FORCE_MIN", rq.STEADY_FORCE_MIN, "[N]")
    out.scalar("MOVE_FORCE_MAX", rq.MOVE_FORCE_MAX, "[N]")
    out.scalar("RELIEF_DEADBAND", rq.RELIEF_DEADBAND, "[m]")
    out.scalar("TRIM_ERROR", rq.TRIM_ERROR, "a trim beyond this pose error [m]")
    out.scalar("TRIMS", int(ctrl.trims), "most trims after a relief proper")
    out.scalar("TRIM_LEARN_ERROR", rq.TRIM_LEARN_ERROR, "a trim's decay learns beyond [m]")
    out.scalar("INTEGRAL", bool(ctrl.integral), "the servo integrates")
    out.scalar("RELIEF", bool(ctrl.relief), "moves end with the relief proper by default")
    out.scalar("PRELOAD", ctrl.preload, "internal-force setpoint [N]")
    out.scalar("READING_LIMIT", ctrl._reading_limit, "largest plausible |encoder| [m]")
    out.scalar("CLOSURE_LIMIT", ctrl.closure_limit, "largest plausible |n'q| [m]")
    out.scalar("USABLE_STROKE", ctrl.usable_stroke, "a reference may end within +-this [m]")
    out.array("servo_coef", ctrl._servo_coef, "servo law coefficients (3, N_COEF)")
    out.array("ik_coef", ctrl._coef, "IK coefficients (4, 5): a_x, a_y, alpha, beta, k")
    out.array("null0", ctrl._null0, "internal mode at home (4,)")
    out.array("force_scale", ctrl._force_scale, "integral acceleration to force [kg]")
    out.array("closure_mode", ctrl._closure_mode, "closure check mode (4,)")


def _relief_numbers(out: CNumbers, relief: object) -> None:
    """The dither's phase machine (:class:`~visalign_opt.control.controllers.relief`)."""
    opts = relief.options  # type: ignore[attr-defined]
    out.scalar("RELIEF_ENABLED", bool(relief.enabled), "the dither runs")  # type: ignore
    out.scalar("RELIEF_CONTINUOUS", bool(relief.continuous),  # type: ignore[attr-defined]
               "decay from the next zero crossing")
    out.scalar("RELIEF_SLIP_FORCE", relief.slip_force, "F_slip [N]")  # type: ignore
    out.scalar("RELIEF_AMPLITUDE_N", relief.amplitude, "dither amplitude [N]")  # type: ignore
    out.scalar("RELIEF_FLOOR_N", relief.floor, "amplitude at the decay's end [N]")  # type: ignore
    out.scalar("RELIEF_FREQUENCY", relief.frequency, "dither frequency [Hz]")  # type: ignore
    out.scalar("RELIEF_WINDOW", opts.window, "settled this long [s]")
    out.scalar("RELIEF_SETTLE_DECAY", opts.settle_decay, "[s]")
    out.scalar("RELIEF_RELIEF_DECAY", opts.relief_decay, "[s]")
    out.scalar("RELIEF_TRIM_DECAY", opts.trim_decay, "[s]")
    out.scalar("RELIEF_RELIEF_FREQUENCY", opts.relief_frequency, "[Hz]")
    out.scalar("RELIEF_RELIEF_AMPLITUDE", opts.relief_amplitude, "x F_slip [-]")


def _allocator(out: CNumbers, ctrl: RedundantQPController) -> None:
    """The allocation QP: weights, rows, limits, tolerances, solver guards."""
    alloc = ctrl.allocator
    k = alloc_kernels
    cfg = alloc._cfg
    for name in ("RHO", "EPS", "PLATFORM_MASS", "PLATFORM_INERTIA", "ROOM", "BRAKE", "RATE",
                 "DT", "VLIM"):
        out.scalar(f"ALLOC_{name}", float(cfg[getattr(k, f"CFG_{name}")]),
                   f"allocator cfg {name}")
    for name in ("VERIFY_ATOL", "VERIFY_RTOL", "ACTIVE_TOL", "H_TOL", "G_TOL", "ABSENT"):
        out.scalar(name, float(getattr(k, name)), f"allocation check ({k.__name__})")
    out.scalar("BIG", float(BIG), "an absent bound [N]")
    out.scalar("SAFE_TOL", safe.SAFE_TOL, "safe command solve tolerance [N]")
    out.scalar("SAFE_TRACKING_WEIGHT", safe.SAFE_TRACKING_WEIGHT, "[-]")
    backend = alloc._backend
    tol = backend._tol if isinstance(backend, ActiveSetBackend) else ActiveSetBackend(4, 4)._tol
    out.scalar("GI_TOL", float(tol), "active-set constraint tolerance [N]")
    out.array("force_lo", alloc._live.bl[:4], "lower force bounds [N]")
    out.array("force_hi", alloc._live.bu[:4], "upper force bounds [N]")
    out.array("carriage_mass", alloc._mass_c, "carriage masses [kg]")


def _literal(value: float | int | bool) -> str:
    """A C literal that reads back as the same double (or int)."""
    if isinstance(value, bool | np.bool_):
        return "1" if value else "0"
    if isinstance(value, int | np.integer):
        return str(int(value))
    x = float(value)
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "(-HUGE_VAL)"
    text = repr(x)
    return text if ("e" in text or "." in text) else text + ".0"


def config_header(numbers: CNumbers, title: str) -> str:
    """``visalign_config.h``: the scalars as ``#define`` (``title``: one line on the set-up)."""
    title = " ".join(title.split()).replace("*/", "* /")  # one line, inside the comment
    lines = ["/* visalign_config.h -- written by visalign_opt.export; do not edit. */",
             f"/* {title} */", "#ifndef VISALIGN_CONFIG_H", "#define VISALIGN_CONFIG_H", "",
             "#include <math.h>", ""]
    for name, value in numbers.scalars.items():
        lines.append(f"#define {name} {_literal(value)} /* {numbers.notes[name]} */")
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def config_tables(numbers: CNumbers) -> str:
    """``visalign_config.inc``: the arrays (included once, by ``visalign_step.c``)."""
    lines = ["/* visalign_config.inc -- written by visalign_opt.export; do not edit. */", ""]
    for name, arr in numbers.arrays.items():
        lines.append(f"/* {numbers.notes[name]} */")
        if arr.ndim == 1:
            body = ", ".join(_literal(v) for v in arr)
            lines.append(f"static const double {name}[{arr.size}] = {{{body}}};")
        else:
            rows = ",\n    ".join("{" + ", ".join(_literal(v) for v in row) + "}" for row in arr)
            lines.append(f"static const double {name}[{arr.shape[0]}][{arr.shape[1]}] = {{\n"
                         f"    {rows}}};")
    lines.append("")
    return "\n".join(lines)


__all__ = ["CNumbers", "config_header", "config_tables", "controller_numbers"]
