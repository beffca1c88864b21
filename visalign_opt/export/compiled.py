"""The loop on C: :class:`CompiledController` runs the exported step through ctypes.

It implements the :class:`~visalign_opt.loop.protocols.Controller` protocol of the
controller it is made from: a :class:`~visalign_opt.control.RedundantQPController`, or a
joint-PID baseline (:class:`~visalign_opt.control.ThreeAxisPID`,
:class:`~visalign_opt.control.FourAxisPID`). The step's sources
(:func:`~visalign_opt.export.writer.step_sources`) are the same for every set-up: they are
compiled once into a cache folder named by their hash (``$XDG_CACHE_HOME/visalign_opt/cstep``,
by default under ``~/.cache``) and loaded once per process; the set-up's numbers
(:func:`~visalign_opt.export.config.controller_params`) are handed to ``va_init`` as a
``va_params`` struct (:class:`~visalign_opt.export.params.Params`, filled through ctypes), so
every machine model, delay, period and drive count runs on the one build. Every ``step`` is
one call of ``va_step``.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .._validate import as_array, flag, instant, output_path, positive, real
from ..control.controllers.relief import Phase
from ..control.reference import HoldReference, Reference, as_reference
from ..control.trajectory import Trajectory
from ..control.trajectory.laws import JerkLaw, QuinticLaw
from ..exceptions import ControlError, InputError, ParameterError, StrokeError, VisalignError
from .build import LIBRARY, build
from .config import Exportable, controller_params, dither_machine
from .params import Params, params_struct
from .vectors import LAW_JERK, LAW_QUINTIC
from .writer import step_sources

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


def compiled_library(files: dict[str, str] | None = None, cache: Path | None = None) -> Path:
    """The shared library of the step's sources (``files``: name → text), built on first use.

    ``files`` defaults to :func:`~visalign_opt.export.writer.step_sources`: the same for
    every set-up, so one build serves them all (the numbers come at ``va_init``).

    Raises:
        CompilerNotFound: no C compiler (only when it is not built yet).
        BuildError: the compiler refused the code.
    """
    files = step_sources() if files is None else files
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


@functools.lru_cache(maxsize=8)
def load_library(library: Path) -> ctypes.CDLL:
    """The built step at ``library``, loaded (once per process) with its signatures.

    Raises:
        VisalignError: a library whose ``va_params`` is not :class:`Params` (built from
            other sources than this package's).
    """
    lib = ctypes.CDLL(str(library))
    ctx, d4, i = ctypes.c_void_p, _DOUBLE_P, ctypes.c_int
    lib.va_ctx_size.restype = ctypes.c_ulong
    lib.va_params_size.restype = ctypes.c_ulong
    if lib.va_params_size() != ctypes.sizeof(Params):
        raise VisalignError(f"{library} has a va_params of {lib.va_params_size()} bytes, this "
                            f"package's has {ctypes.sizeof(Params)}: rebuild the step")
    lib.va_init.argtypes = [ctx, ctypes.POINTER(Params)]
    lib.va_init.restype = i
    lib.va_reset_hold.argtypes = [ctx, ctypes.c_double, d4, d4, ctypes.c_double, i]
    lib.va_reset_line.argtypes = [ctx, ctypes.c_double, d4, ctypes.POINTER(_Line),
                                  ctypes.c_double, i]
    lib.va_step.argtypes = [ctx, ctypes.c_double, d4, d4]
    lib.va_finished_at.argtypes = [ctx, ctypes.c_double]
    lib.va_phase.argtypes = [ctx]
    lib.va_fault.argtypes = [ctx]
    lib.va_dither_enabled.argtypes = [ctx]
    lib.va_last_allocation.argtypes = [ctx, ctypes.POINTER(i), ctypes.POINTER(i), d4]
    return lib


def init(lib: ctypes.CDLL, ctx: ctypes.c_void_p, params: Params) -> None:
    """``va_init(ctx, params)`` of the loaded step ``lib``.

    Raises:
        ParameterError: ``params`` not a :class:`Params`, or one the step refuses (a delay,
            dither period, period, stage size or flag out of its range).
    """
    if not isinstance(params, Params):
        raise ParameterError(f"params must be a va_params struct (Params), got "
                             f"{type(params).__name__}", name="params")
    code = lib.va_init(ctx, ctypes.byref(params))
    if code != 0:
        raise ParameterError(f"the C step refused the set-up's numbers (va_init code {code}): "
                             f"delay {params.delay}, dither period {params.dither_period}, "
                             f"dt {params.dt}, h {params.paper_h}", name="params")


class CompiledController:
    """A controller's step compiled to C, behind the same protocol.

    Args:
        controller: the set-up to run: a :class:`RedundantQPController` (four drives or
            three) or a :class:`ThreeAxisPID` / :class:`FourAxisPID`, on the paper stage;
            its state is not used, only its numbers, read by
            :func:`~visalign_opt.export.config.controller_params` and handed to the step.
        cache: the folder for the compiled step (default :func:`cache_root`); the step is
            built there on first use, once for every set-up.

    ``last_allocation`` is None (the C step reports its allocation by
    :attr:`allocation_found` and :attr:`allocation_limited`; a joint PID has none: False,
    False); ``raise_on_fault`` as on the
    Python controller; ``library`` is the path of the shared library it runs on (the same
    for every set-up).

    Raises:
        ParameterError: a controller the C step does not cover, or numbers the step refuses.
        InputError: a ``cache`` that cannot be written.
        CompilerNotFound: no C compiler to build the step (when it is not built yet).
    """

    #: raise :class:`ControlError` on a fault instead of commanding the safe stop
    raise_on_fault: bool = False

    def __init__(self, controller: Exportable, *,
                 cache: str | os.PathLike[str] | None = None) -> None:
        values = controller_params(controller)
        folder = None if cache is None else output_path(cache, "cache", kind="dir")
        self.library = compiled_library(None, folder)
        self._lib = load_library(self.library)
        self._buffer = ctypes.create_string_buffer(int(self._lib.va_ctx_size()))  # the va_ctx
        self._ctx = ctypes.cast(self._buffer, ctypes.c_void_p)
        init(self._lib, self._ctx, params_struct(values))
        self.stage = controller.stage
        self.params = controller.params
        self.dt = controller.dt
        self.settle_tolerance = controller.settle_tolerance
        # the budget depends on whether the dither runs (the step says: it is off in a hold
        # with relief where it would move the platform); both budgets, from Python
        relief = dither_machine(controller)
        enabled = relief.enabled
        try:
            relief.enabled = True
            on = float(controller.settle_budget)
            relief.enabled = False
            off = float(controller.settle_budget)
        finally:
            relief.enabled = enabled
        self._budgets = {True: on, False: off}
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
        return self._budgets[bool(self._lib.va_dither_enabled(self._ctx))]

    @property
    def usable_stroke(self) -> float:
        """The joint stroke the controller can reach, ±[m] (the QP's: less its braking margin)."""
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
        """Move over, settled, dither decayed and the encoders at rest (``t`` [s] finite).

        A joint PID's move also counts finished once its settle budget has run out.
        """
        if type(t) is not float or not math.isfinite(t):
            t = instant(t, "t")
        return bool(self._lib.va_finished_at(self._ctx, t))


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


__all__ = ["FAULT_MESSAGES", "CompiledController", "cache_root", "compiled_library", "init",
           "load_library"]
