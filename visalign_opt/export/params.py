"""The C step's runtime parameter block ``va_params``: one field list, three renderings.

:data:`FIELDS` is the one list of the numbers a controller set-up hands to the C step at
``va_init`` (stage coefficients, servo design, task kernel, allocator weights, rows and limits,
relief options, tolerances and the controller's module constants; for the joint PIDs their
servo coefficients and masses), each with its C type, shape and unit; ``kind`` says which
controller the block is for, and the members the other kind reads are zero
(:func:`blank_params`). From it come

* the C declaration of ``va_params`` (:func:`struct_declaration`, written into
  ``visalign_step.h``),
* the ctypes twin :class:`Params` through which Python fills the struct (built from the same
  list, never retyped), checked by :func:`params_struct`,
* the set-up's filled initializer ``va_default_params`` (:func:`params_source`, the file
  ``visalign_params.c`` of an export), so an embedded folder carries its numbers.

The values of one set-up are read from the Python objects by
:func:`~visalign_opt.export.config.controller_params`. The compile-time constants that shape
the code (state and coefficient layouts, buffer sizes) are not here but in
``visalign_config.h`` (:func:`~visalign_opt.export.config.structural_header`): they are the
same for every set-up, so one build serves every machine model, delay, period and drive count.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import as_array, flag, integer, real
from ..control.controllers.redundant_qp import MAX_TRIMS
from ..control.servo import law
from ..exceptions import InputError, ParameterError

#: the longest failed-drive dither period the context has room for [control periods]
MAX_DITHER_PERIOD = 256
#: columns of the IK coefficients (a_x, a_y, alpha, beta, k)
N_IK = 5
#: ``kind``: the redundant QP controller, or the joint PIDs (``VA_KIND_*`` in visalign_config.h)
KIND_QP, KIND_JOINT_PID = 0, 1


@dataclass(frozen=True)
class Field:
    """One member of ``va_params``.

    Attributes:
        name: the C member's (and the ctypes field's) name.
        kind: ``"double"``, ``"int"`` (an integer in ``[lo, hi]``) or ``"flag"`` (0 or 1,
            a bool on the Python side); both of the last two are a C ``int``.
        shape: the array shape, ``()`` for a scalar.
        doc: the unit and meaning, written beside the C member.
        lo: smallest value of an ``"int"``.
        hi: largest value of an ``"int"`` (None: no bound).
    """

    name: str
    kind: str
    shape: tuple[int, ...]
    doc: str
    lo: int = 0
    hi: int | None = None


def _d(name: str, doc: str, shape: tuple[int, ...] = ()) -> Field:
    return Field(name, "double", shape, doc)


def _flag(name: str, doc: str) -> Field:
    return Field(name, "flag", (), doc)


def _int(name: str, doc: str, lo: int = 0, hi: int | None = None) -> Field:
    return Field(name, "int", (), doc, lo, hi)


#: the members of ``va_params``, in order, grouped by where their numbers come from
FIELDS: tuple[Field, ...] = (
    # which controller (the members the other kind reads are zero)
    _int("kind", "the controller: VA_KIND_QP (redundant QP) or VA_KIND_JOINT_PID", 0,
         KIND_JOINT_PID),
    # the period, the delay, the stage
    _d("dt", "control period [s]"),
    _int("delay", "computation delay of the drive [periods]", 0, 1),
    _d("paper_h", "side of the paper stage's squares [m]"),
    _d("ik_coef", "IK coefficients per joint: a_x, a_y, alpha, beta [-], k [m]", (4, N_IK)),
    _d("null0", "internal mode at home (unit vector) [-]", (4,)),
    _d("closure_mode", "closure check mode: n'q is the closure residual [-]", (4,)),
    # the failed drive
    _flag("failed", "a drive has failed (its force bounds are [0, 0])"),
    _flag("pose_mean", "the settle judges the pose (a joint PID: the joint errors) averaged "
          "over one dither period"),
    _int("dither_period", "the failed-drive dither's period [control periods]", 1,
         MAX_DITHER_PERIOD),
    _d("dither_wrench", "wrench per newton of failed-drive dither [N/N, N/N, N m/N]", (3,)),
    # the servo and the task kernel
    _d("servo_coef", "servo law coefficients per task axis (servo/law.py layout)",
       (3, law.N_COEF)),
    _d("force_scale", "integral acceleration to force per task axis [kg, kg, kg m^2]", (3,)),
    _d("task_dt", "task kernel: velocity filter period [s]"),
    _d("task_alpha", "task kernel: velocity filter gain [-]"),
    _d("task_mp", "task kernel: platform mass [kg]"),
    _d("task_ip", "task kernel: platform inertia [kg m^2]"),
    _d("task_mc", "task kernel: carriage mass [kg]"),
    _d("task_fc", "task kernel: Coulomb friction feed-forward [N]"),
    _d("task_fv", "task kernel: viscous friction feed-forward [N s/m]"),
    _d("task_veps", "task kernel: friction smoothing velocity [m/s]"),
    _d("task_fs", "task kernel: static friction feed-forward [N]"),
    _d("task_vs", "task kernel: Stribeck velocity [m/s]"),
    # the joint PIDs (kind VA_KIND_JOINT_PID)
    _int("joint_axes", "joint PID: the servos run on the first joint_axes joints (U, V, W, X)",
         0, 4),
    _d("joint_coef", "joint PID: servo law coefficients per joint (servo/law.py layout)",
       (4, law.N_COEF)),
    _d("joint_mass", "joint PID: nominal mass per joint, u = m a [kg]", (4,)),
    # phases, settle, rest, the integrator's management
    _d("phi_arm", "rotation error to corner displacement [m/rad]"),
    _d("settle_tolerance", "finest settle tolerance [m]"),
    _d("settle_max", "longest settle phase [s]"),
    _d("rest_window", "encoders still this long: at rest [s]"),
    _d("rest_tol", "rest anchor tolerance [m]"),
    _d("bleed", "integral bleed factor per period [-]"),
    _int("learn_periods", "periods after the move before the integral may learn"),
    _d("integral_learn_error", "the integral learns beyond this settle error [m]"),
    _d("steady_force_min", "a learned force this large is kept [N]"),
    _d("move_force_max", "a learned force below this lasts for its move [N]"),
    _d("relief_deadband", "the relief proper holds only within this error [m]"),
    _d("trim_error", "a trim after the relief proper beyond this pose error [m]"),
    _int("trims", "most trims after a relief proper", hi=MAX_TRIMS),
    _d("trim_learn_error", "a trim's decay learns beyond this error [m]"),
    _d("trim_settle_spread", "a trim only if the settle held its error within this [m]"),
    _int("trim_spread_periods", "block of the settle's recent peak error [periods]", 1),
    _flag("integral", "the servo integrates"),
    _flag("relief", "moves end with the relief proper by default"),
    _d("preload", "internal-force setpoint [N]"),
    # fault checks and the stroke
    _d("reading_limit", "largest plausible |encoder| [m]"),
    _d("closure_limit", "largest plausible |n'q| [m]"),
    _d("usable_stroke", "a reference may end within +-this [m]"),
    # the dither's phase machine (controllers/relief.py)
    _flag("relief_enabled", "the dither runs"),
    _flag("relief_continuous", "the decay starts at the dither's next zero crossing"),
    _d("relief_slip_force", "F_slip [N]"),
    _d("relief_amplitude_n", "dither amplitude [N]"),
    _d("relief_floor_n", "dither amplitude at the decay's end [N]"),
    _d("relief_frequency", "dither frequency [Hz]"),
    _d("relief_window", "settled this long before the decay [s]"),
    _d("relief_settle_decay", "decay after a move [s]"),
    _d("relief_relief_decay", "decay of the relief proper [s]"),
    _d("relief_trim_decay", "decay after a trim's settle [s]"),
    _d("relief_relief_frequency", "frequency of the relief proper [Hz]"),
    _d("relief_relief_amplitude", "amplitude of the relief proper [x F_slip]"),
    # the allocation QP (allocation/_kernels.py cfg)
    _d("alloc_rho", "internal-force weight rho [-]"),
    _d("alloc_eps", "smoothness weight eps (force change) [-]"),
    _d("alloc_platform_mass", "platform mass [kg]"),
    _d("alloc_platform_inertia", "platform inertia [kg m^2]"),
    _d("alloc_room", "stroke - margin: where the stroke rows stop a joint [m]"),
    _d("alloc_brake", "deceleration of the braking-distance bound [m/s^2]"),
    _d("alloc_rate", "control-barrier rate over the period, gamma / dt [1/s]"),
    _d("alloc_dt", "the allocator's period: the stroke rows' look-ahead [s]"),
    _d("alloc_vlim", "joint-speed limit [m/s] (inf: none)"),
    _d("force_lo", "lower force bounds [N]", (4,)),
    _d("force_hi", "upper force bounds [N]", (4,)),
    _d("carriage_mass", "carriage masses [kg]", (4,)),
    # the solver's tolerances and guards
    _d("verify_atol", "verification: absolute tolerance [N]"),
    _d("verify_rtol", "verification: relative tolerance [-]"),
    _d("active_tol", "a bound within this is active [N]"),
    _d("h_tol", "H is rewritten where it moved beyond this [-]"),
    _d("g_tol", "G is rewritten where it moved beyond this [-]"),
    _d("absent", "a bound beyond this is absent [N]"),
    _d("big", "an absent bound [N]"),
    _d("safe_tol", "safe command: solve tolerance [N]"),
    _d("safe_tracking_weight", "safe command: weight of the wrench tracking [-]"),
    _d("gi_tol", "active set: constraint tolerance [N]"),
)

_BY_NAME = {f.name: f for f in FIELDS}


def _ctype(f: Field) -> Any:
    base: Any = ctypes.c_double if f.kind == "double" else ctypes.c_int
    for n in reversed(f.shape):
        base = base * n
    return base


class Params(ctypes.Structure):
    """``va_params`` of visalign_step.h, as ctypes (made from :data:`FIELDS`)."""

    _fields_ = [(f.name, _ctype(f)) for f in FIELDS]


def _value(f: Field, value: object) -> Any:
    """``value`` checked for the field ``f``: a float, int, bool or float array."""
    name = f"params[{f.name!r}]"
    if f.kind == "flag":
        return flag(value, name)
    if f.kind == "int":
        return integer(value, name, minimum=f.lo, maximum=f.hi)
    if f.shape == ():
        x = real(value, name)
        if math.isnan(x):
            raise ParameterError(f"{name} must be a number, got NaN", name=f.name, value=value)
        return x
    try:
        return as_array(value, name, f.shape)
    except InputError as err:
        raise ParameterError(str(err), name=f.name, value=value) from err


def blank_params() -> dict[str, Any]:
    """Every field at zero (an ``"int"`` at its smallest value): what a kind does not read."""
    return {f.name: (np.zeros(f.shape) if f.shape else 0.0 if f.kind == "double"
                     else False if f.kind == "flag" else f.lo) for f in FIELDS}


def check_params(values: Mapping[str, object]) -> dict[str, Any]:
    """``values`` (field name → value) checked against :data:`FIELDS`; every field once.

    Raises:
        ParameterError: not a mapping, a missing or unknown field, a value of the wrong
            type (a float for an int, a string, a bool for a number), shape or range, NaN
            (only ``alloc_vlim`` may be infinite: no velocity limit).
    """
    if not isinstance(values, Mapping):
        raise ParameterError(f"params must be a mapping of field name to value, got "
                             f"{type(values).__name__}", name="params")
    missing = [f.name for f in FIELDS if f.name not in values]
    unknown = [k for k in values if k not in _BY_NAME]
    if missing or unknown:
        raise ParameterError(f"params: missing fields {missing}, unknown fields {unknown}",
                             name="params")
    out = {f.name: _value(f, values[f.name]) for f in FIELDS}
    infinite = [k for k, v in out.items() if k != "alloc_vlim"
                and not np.all(np.isfinite(np.asarray(v, dtype=float)))]
    if infinite:
        raise ParameterError(f"params: fields {infinite} must be finite", name="params")
    return out


def params_struct(values: Mapping[str, object]) -> Params:
    """The filled :class:`Params` of ``values`` (see :func:`check_params`)."""
    checked = check_params(values)
    out = Params()
    for f in FIELDS:
        v = checked[f.name]
        if f.shape == ():
            setattr(out, f.name, int(v) if f.kind != "double" else float(v))
        else:
            ctypes.memmove(getattr(out, f.name), np.ascontiguousarray(v, dtype=float).ctypes.data,
                           ctypes.sizeof(_ctype(f)))
    return out


def _c_type(f: Field) -> str:
    return "double" if f.kind == "double" else "int"


def struct_declaration() -> str:
    """The C declaration of ``va_params`` (a typedef struct), every member with its unit."""
    lines = ["typedef struct {"]
    for f in FIELDS:
        dims = "".join(f"[{n}]" for n in f.shape)
        lines.append(f"    {_c_type(f)} {f.name}{dims}; /* {f.doc} */")
    lines.append("} va_params;")
    return "\n".join(lines)


def _literal(value: float | int | bool) -> str:
    """A C literal that reads back as the same double (or int)."""
    if isinstance(value, bool | np.bool_):
        return "1" if value else "0"
    if isinstance(value, int | np.integer):
        return str(int(value))
    x = float(value)
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "-HUGE_VAL"
    text = repr(x)
    return text if ("e" in text or "." in text) else text + ".0"


def _initializer(value: Any) -> str:
    if np.ndim(value) == 0:
        return _literal(value)
    return "{" + ", ".join(_initializer(v) for v in value) + "}"


def params_source(values: Mapping[str, object], title: str) -> str:
    """``visalign_params.c``: ``const va_params va_default_params`` filled with ``values``.

    ``title``: one line on the set-up, written as a comment.

    Raises:
        ParameterError: ``values`` that :func:`check_params` refuses.
    """
    checked = check_params(values)
    title = " ".join(title.split()).replace("*/", "* /")  # one line, inside the comment
    lines = ["/* visalign_params.c -- written by visalign_opt.export; do not edit. */",
             f"/* {title} */",
             "/* The set-up's numbers, handed to the step by va_init(&ctx, &va_default_params). */",
             "#include <math.h>", "", '#include "visalign_step.h"', "",
             "const va_params va_default_params = {"]
    for f in FIELDS:
        v = checked[f.name]
        if len(f.shape) == 2:  # a matrix: one row a line
            rows = ",\n        ".join(_initializer(row) for row in v.tolist())
            lines.append(f"    /* {f.doc} */\n    .{f.name} = {{\n        {rows}}},")
        else:
            lines.append(f"    .{f.name} = {_initializer(v.tolist() if f.shape else v)}, "
                         f"/* {f.doc} */")
    lines += ["};", ""]
    return "\n".join(lines)


__all__ = ["FIELDS", "KIND_JOINT_PID", "KIND_QP", "MAX_DITHER_PERIOD", "Field", "Params",
           "blank_params", "check_params", "params_source", "params_struct",
           "struct_declaration"]
