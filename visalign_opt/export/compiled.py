"""The loop on C: :class:`CompiledController` runs the exported step through ctypes.

It implements the :class:`~visalign_opt.loop.protocols.Controller` protocol of the
:class:`~visalign_opt.control.RedundantQPController` it is made from: the set-up is exported
(:func:`~visalign_opt.export.writer.render`), compiled once into a cache folder named by the
hash of the generated sources (``$XDG_CACHE_HOME/visalign_opt/cstep``, by default under
``~/.cache``) and loaded; every ``step`` is one call of ``va_step``.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .._validate import as_array, flag, instant, output_path, positive, real
from ..control.controllers.redundant_qp import RedundantQPController
from ..control.controllers.relief import Phase
from ..control.reference import HoldReference, Reference, as_reference
from ..control.trajectory import Trajectory
from ..control.trajectory.laws import JerkLaw, QuinticLaw
from ..exceptions import ControlError, InputError, ParameterError, StrokeError
from .build import LIBRARY, build
from .vectors import LAW_JERK, LAW_QUINTIC
from .writer import render

_PHASES = {0: Phase.IDLE, 1: Phase.MOVE, 2: Phase.SETTLE, 3: Phase.RELIEF, 4: Phase.DONE}
#: what each VA_FAULT_* code means (visalign_step.h)
FAULT_MESSAGES = {
    16: "non-finite encoder readings {enc}",
    17: "non-finite time t = {t}",
    18: "encoders read {enc} m, beyond the stroke and its end stops",
    19: "encoder readings {enc} are inconsistent: the closure residual is far beyond what the "
        "limbs' compliance and calibration allow (a slipped or broken encoder?)",
    20: "encoder readings {enc} imply no real platform rotation",
}
_ERROR_STROKE, _ERROR_ARGUMENT = 34, 33
_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


class _Line(ctypes.Structure):
    """``va_line`` of visalign_step.h."""

    _fields_ = [("start", ctypes.c_double * 3), ("goal", ctypes.c_double * 3),
                ("q0", ctypes.c_double * 4), ("q1", ctypes.c_double * 4),
                ("law", ctypes.c_int), ("duration", ctypes.c_double),
                ("n_segments", ctypes.c_int), ("nodes", _DOUBLE_P), ("jerk", _DOUBLE_P)]


def cache_root() -> Path:
    """Where compiled steps are kept: ``$XDG_CACHE_HOME/visalign_opt/cstep`` (or ~/.cache)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "visalign_opt" / "cstep"


def compiled_library(files: dict[str, str], cache: Path | None = None) -> Path:
    """The shared library of an export (``files``: name → text), built on first use.

    Raises:
        CompilerNotFound: no C compiler (only when it is not built yet).
        BuildError: the compiler refused the code.
    """
    digest = hashlib.sha256()
    for name in sorted(files):
        digest.update(name.encode() + b"\0" + files[name].encode() + b"\0")
    folder = (cache_root() if cache is None else Path(cache)) / digest.hexdigest()[:20]
    library = folder / LIBRARY
    if library.exists():
        return library
    folder.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".build-", dir=folder.parent))
    try:
        for name, text in files.items():
            (work / name).write_text(text)
        build(work, harness=False)
        try:
            work.rename(folder)  # atomic: a concurrent build of the same sources may win
        except OSError:
            if not library.exists():
                raise
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return library


def _load(library: Path) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(library))
    ctx, d4, i = ctypes.c_void_p, _DOUBLE_P, ctypes.c_int
    lib.va_ctx_size.restype = ctypes.c_ulong
    lib.va_init.argtypes = [ctx]
    lib.va_reset_hold.argtypes = [ctx, ctypes.c_double, d4, d4, ctypes.c_double, i]
    lib.va_reset_line.argtypes = [ctx, ctypes.c_double, d4, ctypes.POINTER(_Line),
                                  ctypes.c_double, i]
    lib.va_step.argtypes = [ctx, ctypes.c_double, d4, d4]
    lib.va_finished.argtypes = [ctx]
    lib.va_phase.argtypes = [ctx]
    lib.va_fault.argtypes = [ctx]
    lib.va_last_allocation.argtypes = [ctx, ctypes.POINTER(i), ctypes.POINTER(i), d4]
    return lib


class CompiledController:
    """A :class:`RedundantQPController`'s step compiled to C, behind the same protocol.

    Args:
        controller: the set-up to compile (on the paper stage, four drives or three; its
            state is not used, only its numbers).
        cache: the folder for compiled steps (default :func:`cache_root`).

    ``last_allocation`` is None (the C step reports its allocation by
    :attr:`allocation_found` and :attr:`allocation_limited`); ``raise_on_fault`` as on the
    Python controller.

    Raises:
        ParameterError: a controller the C step does not cover.
        InputError: a ``cache`` that cannot be written.
        CompilerNotFound: no C compiler to build the step (on first use of a set-up).
    """

    #: raise :class:`ControlError` on a fault instead of commanding the safe stop
    raise_on_fault: bool = False

    def __init__(self, controller: RedundantQPController, *,
                 cache: str | os.PathLike[str] | None = None) -> None:
        files = render(controller)
        folder = None if cache is None else output_path(cache, "cache", kind="dir")
        self._lib = _load(compiled_library(files, folder))
        self._buffer = ctypes.create_string_buffer(int(self._lib.va_ctx_size()))  # the va_ctx
        self._ctx = ctypes.cast(self._buffer, ctypes.c_void_p)
        self._lib.va_init(self._ctx)
        self.stage = controller.stage
        self.params = controller.params
        self.dt = controller.dt
        self.settle_tolerance = controller.settle_tolerance
        # the budget depends on whether the dither runs: with a failed drive it is off after
        # a reset with relief (the Python controller's relief.enabled); both, from Python
        self._failed_dither = controller._pose_mean is not None
        relief = controller._relief
        enabled = relief.enabled
        try:
            relief.enabled = True
            on = float(controller.settle_budget)
            relief.enabled = False
            off = float(controller.settle_budget)
        finally:
            relief.enabled = enabled
        self._budgets = {True: on, False: off}
        self._dither_on = enabled
        self._default_relief = bool(controller.relief)
        self._usable_stroke = float(controller.usable_stroke)
        self.reference: Reference | None = None
        self.fault: str | None = None
        self.last_allocation = None
        # the step's argument and result buffers, and their addresses (made once)
        self._enc, self._u = np.zeros(4), np.zeros(4)
        self._enc_p = self._enc.ctypes.data_as(_DOUBLE_P)
        self._u_p = self._u.ctypes.data_as(_DOUBLE_P)
        self._step = self._lib.va_step

    @property
    def settle_budget(self) -> float:
        """Longest time from the reference's end until :meth:`finished` can be True [s]."""
        return self._budgets[self._dither_on]

    @property
    def usable_stroke(self) -> float:
        """±(stroke − the allocator's braking margin) [m]."""
        return self._usable_stroke

    @property
    def phase(self) -> Phase:
        """Where the controller is: idle, move, settle, relief or done."""
        return _PHASES[int(self._lib.va_phase(self._ctx))]

    @property
    def allocation_found(self) -> bool:
        """The last step's forces were a verified QP solution (False: the safe command)."""
        return self._allocation()[0]

    @property
    def allocation_limited(self) -> bool:
        """A force bound or stroke row was active in the last step."""
        return self._allocation()[1]

    @property
    def internal_command(self) -> float:
        """The last step's internal-force target [N]."""
        return self._allocation()[2]

    def _allocation(self) -> tuple[bool, bool, float]:
        found, limited, target = ctypes.c_int(), ctypes.c_int(), ctypes.c_double()
        self._lib.va_last_allocation(self._ctx, ctypes.byref(found), ctypes.byref(limited),
                                     ctypes.byref(target))
        return bool(found.value), bool(limited.value), float(target.value)

    def reset(self, reference: Reference, encoders: object, t: float = 0.0, *,
              settle_tolerance: float | None = None, relief: bool | None = None) -> None:
        """Start following ``reference`` from ``encoders`` [m] at ``t`` [s] (as the Python one).

        Raises:
            StrokeError: a reference that ends beyond :attr:`usable_stroke`.
            ParameterError: a reference the C step cannot sample (see
                :func:`~visalign_opt.export.vectors.reference_record`), a bad tolerance.
        """
        as_reference(reference)
        enc = np.ascontiguousarray(as_array(encoders, "encoders", (4,)), dtype=float)
        t = instant(t, "t")
        tol = -1.0 if settle_tolerance is None else positive(settle_tolerance,
                                                             "settle_tolerance",
                                                             allow_zero=True)
        rel = -1 if relief is None else int(flag(relief, "relief"))
        end = reference.sample(float(reference.duration))
        self.stage.check_stroke(end.q, limit=self.usable_stroke)
        enc_p = enc.ctypes.data_as(_DOUBLE_P)
        if isinstance(reference, HoldReference):
            pose = np.array(end.pose.as_array(), dtype=float)
            code = self._lib.va_reset_hold(self._ctx, t, enc_p, pose.ctypes.data_as(_DOUBLE_P),
                                           tol, rel)
        else:
            line, keep = _line(reference)
            code = self._lib.va_reset_line(self._ctx, t, enc_p, ctypes.byref(line), tol, rel)
            del keep
        if code == _ERROR_STROKE:
            raise StrokeError(f"the reference ends beyond the ±{self.usable_stroke * 1e3:g} mm "
                              "usable stroke", q=end.q, limit=self.usable_stroke)
        if code != 0:
            raise ParameterError(f"the C step refused the reset (code {code}): readings "
                                 f"{enc} or the reference are not usable", name="reference")
        self.reference = reference
        self.fault = None
        if self._failed_dither:  # the failed-drive dither is off in a hold with relief
            self._dither_on = not (self._default_relief if relief is None else bool(relief))

    def step(self, t: float, encoders: object) -> np.ndarray:
        """Motor forces [N], shape (4,), for the readings ``encoders`` [m] at ``t`` [s]."""
        if self.reference is None:
            raise InputError("call reset(reference, encoders) before step()", name="reference")
        if type(encoders) is np.ndarray and encoders.shape == (4,) \
                and encoders.dtype == np.float64:
            np.copyto(self._enc, encoders)  # cheaper than a ctypes view of the caller's array
        else:
            self._enc[:] = as_array(encoders, "encoders", (4,), finite=False)
        t = t if type(t) is float else real(t, "t")
        code = self._step(self._ctx, t, self._enc_p, self._u_p)
        if code >= 16 and self.fault is None:
            self.fault = FAULT_MESSAGES[code].format(enc=self._enc.copy(), t=t)
            if self.raise_on_fault:
                raise ControlError(f"controller fault: {self.fault}; the safe stop is zero "
                                   "motor force")
        return self._u.copy()

    def finished(self, t: float) -> bool:
        """Move over, settled, dither decayed and the encoders at rest (``t`` [s] finite)."""
        if type(t) is not float or not math.isfinite(t):
            instant(t, "t")
        return bool(self._lib.va_finished(self._ctx))


def _line(reference: Reference) -> tuple[_Line, tuple[np.ndarray, ...]]:
    """The ``va_line`` of a trajectory, and the arrays it points into (keep them alive)."""
    if not isinstance(reference, Trajectory):
        raise ParameterError(f"the C step follows holds and straight-line trajectories, not "
                             f"{type(reference).__name__}", name="reference")
    law = reference.law
    line = _Line()
    line.start[:] = reference.start.as_array()
    line.goal[:] = reference.goal.as_array()
    line.q0[:] = np.asarray(reference.q0, dtype=float)
    line.q1[:] = np.asarray(reference.q1, dtype=float)
    line.duration = float(law.duration)
    if isinstance(law, QuinticLaw):
        line.law, line.n_segments = LAW_QUINTIC, 0
        return line, ()
    if isinstance(law, JerkLaw):
        nodes = np.ascontiguousarray(law.nodes, dtype=float)
        jerk = np.ascontiguousarray(law.jerk, dtype=float)
        line.law, line.n_segments = LAW_JERK, int(jerk.size)
        line.nodes = nodes.ctypes.data_as(_DOUBLE_P)
        line.jerk = jerk.ctypes.data_as(_DOUBLE_P)
        return line, (nodes, jerk)
    raise ParameterError(f"the C step has the quintic and piecewise-jerk time laws, not "
                         f"{type(law).__name__}", name="reference")


__all__ = ["FAULT_MESSAGES", "CompiledController", "cache_root", "compiled_library"]
