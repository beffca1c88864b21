"""Bad inputs generated from the public API's own signatures (the fuzz's second half).

The hand-made cases of :mod:`fuzz` name each bad value; these are derived: every public
constructor, function and method of the entry list below is read with
:func:`inspect.signature`, every parameter gets a valid value (the signature's default, or
one from :class:`Pool` by its annotation), and then, one parameter at a time with the others
kept valid, the values of the *kinds* that parameter's type calls for:

- ``wrong type``: None (where the annotation does not allow it), a dict, a string, bytes, a
  complex number, a bare ``object()``, a bool where a number is expected, an object of
  another library class (a Stage where a PlantParams is expected, ...);
- ``wrong shape``: an array with an axis too many or an entry too few, a ragged list;
- ``empty``: an array or sequence with no entries;
- ``non-finite``: NaN, +inf, -inf (where the parameter is a number or an array);
- ``out of range``: negative, zero, ±1e300, a name that is none of the choices;
- ``valid unusual``: numpy scalars, 0-d arrays and object-dtype arrays of plain numbers,
  and the empty point and pose arrays of :data:`EMPTY_OK` (numpy's convention: empty in,
  empty out); these must be *accepted*.

A wrong type, a wrong shape and a non-finite value must be refused with a library error;
an out-of-range value or an empty array may be refused or give a valid, finite result; a
valid unusual value must give a valid, finite result.

Not entries: the exception classes, enums and protocols, and the records the library
*returns* (results, samples, recorded runs, designs; see :data:`RESULT_TYPES`), whose
constructors take what the library built; their methods are entries where they take
arguments.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import inspect
import math
import numbers
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

#: the public modules whose ``__all__`` is enumerated
PUBLIC_MODULES = (
    "visalign_opt", "visalign_opt.stage", "visalign_opt.control",
    "visalign_opt.control.allocation", "visalign_opt.control.controllers",
    "visalign_opt.control.servo", "visalign_opt.control.trajectory", "visalign_opt.vision",
    "visalign_opt.loop", "visalign_opt.loop.commissioning", "visalign_opt.sim",
    "visalign_opt.reporting", "visalign_opt.metrics", "visalign_opt.stick_slip",
    "visalign_opt.worlds", "visalign_opt.scenarios", "visalign_opt.station",
)

#: classes the library returns (their constructors are not entry points)
RESULT_TYPES = frozenset({
    "AlignmentResult", "Cycle", "Traces", "RunSummary", "TrackResult", "ForwardResult",
    "MisalignmentFit", "AllocationProblem", "AllocationResult", "Constraint", "Objective",
    "TrajectorySample", "TrajectoryArrays", "Trajectory", "AxisDesign", "SampledModel",
    "ServoDesign", "PlantState", "Capture", "SourceCapture", "Frame", "RenderTruth",
    "CameraCalibration", "StopReport", "StickSlip", "StageSizeCalibration", "LookReplay",
    "ReplayReport", "RecordedLook", "RecordedRun", "Setup", "Family", "ControllerRecipe",
    "BackendError", "Run", "MarkDetection",
})

#: abstract bases, numba kernels and thread-starting calls: not called by the fuzz (why)
NOT_CALLED = {
    "ControllerBase": "abstract base of the controllers (fuzzed through them)",
    "DetectionMethod": "abstract base of the detection methods",
    "QPBackend": "protocol",
    "servo_step": "compiled kernel of the controllers' hot loop (arguments checked by them)",
    "servo_applied": "compiled kernel of the controllers' hot loop",
    "servo_step_py": "pure-Python twin of the kernel, for tests",
    "compare_controllers": "runs the full comparison (minutes); its parts are entries",
    "Station": "starts worker threads; fuzzed through RunRequest and the station tests",
    "machine_info": "takes no arguments",
}

#: (entry, parameter) pairs where an empty array is a valid input (empty in, empty out)
EMPTY_OK = frozenset({
    ("Pose2D.apply", "points"), ("Stage.inverse", "pose"), ("Camera.to_stage", "px"),
    ("Camera.to_pixel", "points_m"), ("Stage.stroke_excess", "q"),
})
#: (entry, parameter) pairs not fuzzed (why)
NOT_FUZZED = {
    ("JointTolerance", "xy"): "derived from joint (the argument is overwritten)",
    ("JointTolerance", "phi"): "derived from joint (the argument is overwritten)",
}
#: 1-D arrays whose length is free (one entry fewer is still valid)
FREE_LENGTH = frozenset({("summary_us", "samples_s"), ("Trajectory.sample_many", "t"),
                         ("stick_slip", "t"), ("stick_slip", "reference"),
                         ("stick_slip", "encoder"), ("initial_state", "y")})
#: arrays of any shape (broadcast elementwise): an extra axis is valid too
ANY_SHAPE = frozenset({("nominal_friction", "v")})
#: numbers that may also be given as a pair (a list or an array of two)
PAIR_OK = frozenset({("render_marks", "gradient"), ("illumination", "gradient")})
#: the per-period path, whose documented refusal of a bad value is a failure result
#: (``found`` False, the safe command) rather than an exception
LENIENT = frozenset({"RedundantAllocator.allocate_fast"})
#: a controller's step given a non-finite time or reading: a fault, whose safe stop (zero
#: force) is the valid result (see the hand-made controller cases)
_STEPS = ("FourAxisPID.step", "ThreeAxisPID.step", "RedundantQPController.step",
          "AbortableController.step")
#: (entry, parameter) pairs where NaN or inf is a meaningful value
NONFINITE_OK = frozenset({*((s, p) for s in _STEPS for p in ("t", "encoders")),
    ("design_axis", "accel_capacity"), ("calibrate_camera", "pixels"), ("Pacer", "speed"),
    ("write_json", "results"), ("min_time_1d", "velocity"), ("min_time_1d", "acceleration"),
    ("min_time_1d", "jerk"),
})


@dataclasses.dataclass
class Entry:
    """One public callable with a way to build it and its valid arguments.

    Attributes:
        name: ``Class.method``, ``Class`` (the constructor) or ``function``.
        target: returns the callable (a fresh instance's bound method for a method).
        valid: returns valid values for parameters without a default (and overrides).
        skip: parameters not fuzzed (a callback, a path fuzzed by hand elsewhere).
    """

    name: str
    target: Callable[[], Callable[..., Any]]
    valid: Callable[[], dict[str, Any]] = dict
    skip: tuple[str, ...] = ()


# -- valid values by type -------------------------------------------------------------------------
class Pool:
    """Valid objects by class name, built on first use (stateful ones anew for each call)."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self._cache: dict[str, Any] = {}

    def get(self, name: str) -> Any:
        """A valid object of the library class ``name`` (KeyError: none known)."""
        if name in _STATEFUL:
            return _MAKERS[name](self)
        if name not in self._cache:
            self._cache[name] = _MAKERS[name](self)
        return self._cache[name]

    def other(self, name: str) -> Any:
        """A valid object of another library class than ``name`` (its wrong-type twin)."""
        twin = {"Stage": "PlantParams", "PlantParams": "Stage", "Pose2D": "KinematicLimits",
                "KinematicLimits": "PlantParams", "HoldReference": "Pose2D",
                "MarkSpec": "Camera", "Camera": "MarkSpec"}.get(name, "Stage")
        return self.get(twin)


def _make_stage(pool: Pool) -> Any:
    from visalign_opt import paper_stage
    return paper_stage()


def _make_setup(pool: Pool) -> Any:
    from visalign_opt.scenarios import Scenario, build_setup
    return build_setup(Scenario(), "pid4")


def _result(pool: Pool) -> Any:
    if "_result" not in pool._cache:
        from visalign_opt.scenarios import Scenario, run_scenario
        pool._cache["_result"] = run_scenario(Scenario(), "pid4", final_hold=0.0,
                                              keep_images=True)[0]
    return pool._cache["_result"]


def _plan(stage: Any, p0: Any, p1: Any) -> Any:
    from visalign_opt.control.trajectory import quintic_trajectory
    return quintic_trajectory(stage, p0, p1, 0.05)


def _imports() -> dict[str, Any]:
    """The library names the makers below use, by name."""
    from visalign_opt import Pose2D
    from visalign_opt.control.controllers import FourAxisPID, ReliefOptions, ThreeAxisPID
    from visalign_opt.control.reference import HoldReference
    from visalign_opt.control.servo import DEFAULT_TUNING, joint_axis_plant
    from visalign_opt.control.trajectory import KinematicLimits, quintic_trajectory
    from visalign_opt.loop import Tolerance
    from visalign_opt.params import PlantParams
    from visalign_opt.sim import StagePlant
    from visalign_opt.vision import Camera, MarkSpec

    return {"Pose2D": Pose2D, "FourAxisPID": FourAxisPID, "ReliefOptions": ReliefOptions,
            "ThreeAxisPID": ThreeAxisPID, "HoldReference": HoldReference,
            "DEFAULT_TUNING": DEFAULT_TUNING, "joint_axis_plant": joint_axis_plant,
            "KinematicLimits": KinematicLimits, "quintic_trajectory": quintic_trajectory,
            "Tolerance": Tolerance, "PlantParams": PlantParams, "StagePlant": StagePlant,
            "Camera": Camera, "MarkSpec": MarkSpec}


_MAKERS: dict[str, Callable[[Pool], Any]] = {}
_STATEFUL = frozenset({"StagePlant", "FourAxisPID", "Setup", "Scene"})


def _init_makers() -> None:
    if _MAKERS:
        return
    m = _imports()
    _MAKERS.update({
        "Stage": _make_stage,
        "PlantParams": lambda p: m["PlantParams"](),
        "Pose2D": lambda p: m["Pose2D"](1e-4, -5e-5, 2e-4),
        "KinematicLimits": lambda p: m["KinematicLimits"](),
        "HoldReference": lambda p: m["HoldReference"](p.get("Stage"), m["Pose2D"]()),
        "Trajectory": lambda p: m["quintic_trajectory"](p.get("Stage"), m["Pose2D"](),
                                                        m["Pose2D"](1e-5, 0.0, 0.0), 0.05),
        "ServoTuning": lambda p: m["DEFAULT_TUNING"],
        "AxisPlant": lambda p: m["joint_axis_plant"](p.get("Stage")),
        "ReliefOptions": lambda p: m["ReliefOptions"](),
        "MarkSpec": lambda p: m["MarkSpec"].paper(),
        "Camera": lambda p: m["Camera"](),
        "Tolerance": lambda p: m["Tolerance"](),
        "StagePlant": lambda p: m["StagePlant"](),
        "FourAxisPID": lambda p: m["FourAxisPID"](p.get("Stage"), m["PlantParams"](), 1e-3),
        "ThreeAxisPID": lambda p: m["ThreeAxisPID"](p.get("Stage"), m["PlantParams"](), 1e-3),
        "Setup": _make_setup,
        "Scene": lambda p: _make_setup(p).scene,
        "AlignmentResult": _result,
    })


#: annotation words → the pool's class for a parameter whose default is None
_ANNOTATED = ("PlantParams", "Pose2D", "ServoTuning", "ReliefOptions", "Tolerance",
              "KinematicLimits", "MarkSpec", "Stage")


# -- the bad values -------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Bad:
    """One generated value: its kind, a short label, the value and what must happen.

    ``expect``: ``"error"`` (must raise a library error), ``"any"`` (a library error or a
    valid finite result) or ``"valid"`` (a valid finite result).
    """

    kind: str
    label: str
    value: Any
    expect: str


WRONG, SHAPE, EMPTY, NONFINITE, RANGE, UNUSUAL = ("wrong type", "wrong shape", "empty",
                                                   "non-finite", "out of range",
                                                   "valid unusual")
KINDS = (WRONG, SHAPE, EMPTY, NONFINITE, RANGE, UNUSUAL)


def _is_numbers(v: Any) -> bool:
    """A (nested) list/tuple or numeric array of plain real numbers (not bools)."""
    if isinstance(v, np.ndarray):
        return v.dtype.kind in "iuf" and v.ndim >= 1
    if isinstance(v, list | tuple) and v:
        return all(_is_numbers(x) if isinstance(x, list | tuple) else
                   isinstance(x, numbers.Real) and not isinstance(x, bool) for x in v)
    return False


def _is_library(v: Any) -> bool:
    return type(v).__module__.startswith("visalign_opt") and not isinstance(v, enum.Enum)


def slot_kind(value: Any, annotation: str) -> str | None:
    """The kind of a parameter from its valid value (and annotation), None: not fuzzed."""
    if isinstance(value, bool):
        return "flag"
    if isinstance(value, numbers.Integral):
        return "int"
    if isinstance(value, numbers.Real):
        return "real"
    if isinstance(value, str):
        return "path" if "PathLike" in annotation or "Path" in annotation else "text"
    if isinstance(value, Path):
        return "path"
    if _is_numbers(value):
        return "array"
    if isinstance(value, np.random.Generator):
        return "rng"
    if _is_library(value):
        return "object"
    if isinstance(value, list | tuple) and value and all(_is_library(v) for v in value):
        return "objects"
    if isinstance(value, dict):
        return "mapping"
    if callable(value):
        return "callable"
    return None


def bad_values(kind: str, valid: Any, *, optional: bool, pool: Pool,
               empty_ok: bool = False, nonfinite_ok: bool = False,
               free_length: bool = False, any_shape: bool = False) -> list[Bad]:
    """The generated values for one parameter of ``kind`` whose valid value is ``valid``."""
    out: list[Bad] = []
    if not optional:
        out.append(Bad(WRONG, "None", None, "error"))
    lib = pool.other(type(valid).__name__ if kind == "object" else "")
    common = [*([] if kind == "mapping" else [Bad(WRONG, "dict", {"a": 1}, "error")]),
              Bad(WRONG, "bytes", b"x", "error"),
              Bad(WRONG, "object()", object(), "error"),
              Bad(WRONG, type(lib).__name__, lib, "error")]
    if kind not in ("text", "path"):
        common.append(Bad(WRONG, "str", "a", "error"))
    out += common
    nf = "any" if nonfinite_ok else "error"
    if kind == "real":
        out += [Bad(WRONG, "True", True, "error"), Bad(WRONG, "complex", 1j, "error"),
                Bad(WRONG, "list", [valid], "error"),
                Bad(WRONG, "array(2)", np.array([valid, valid], float), "error"),
                Bad(NONFINITE, "nan", math.nan, nf), Bad(NONFINITE, "inf", math.inf, nf),
                Bad(NONFINITE, "-inf", -math.inf, nf),
                Bad(RANGE, "-1", -1.0, "any"), Bad(RANGE, "0", 0.0, "any"),
                Bad(RANGE, "1e300", 1e300, "any"), Bad(RANGE, "-1e300", -1e300, "any"),
                Bad(RANGE, "10**400", 10**400, "any")]
        if math.isfinite(valid):
            out += [Bad(UNUSUAL, "np.float64", np.float64(valid), "valid"),
                    Bad(UNUSUAL, "0-d array", np.array(float(valid)), "valid")]
    elif kind == "int":
        out += [Bad(WRONG, "True", True, "error"), Bad(WRONG, "1.5", 1.5, "error"),
                Bad(WRONG, "float", float(valid), "error"), Bad(WRONG, "'3'", "3", "error"),
                Bad(WRONG, "complex", 1j, "error"), Bad(NONFINITE, "nan", math.nan, "error"),
                Bad(NONFINITE, "inf", math.inf, "error"), Bad(RANGE, "-1", -1, "any"),
                Bad(RANGE, "0", 0, "any"), Bad(RANGE, "10**30", 10**30, "any"),
                Bad(UNUSUAL, "np.int64", np.int64(valid), "valid")]
    elif kind == "flag":
        out += [Bad(WRONG, "'yes'", "yes", "error"), Bad(WRONG, "1.5", 1.5, "error"),
                Bad(WRONG, "list", [True], "error"),
                Bad(UNUSUAL, "np.bool_", np.bool_(valid), "valid")]
    elif kind == "text":
        out += [Bad(WRONG, "5", 5, "error"), Bad(WRONG, "list", [valid], "error"),
                Bad(RANGE, "'no-such'", "no-such", "any"), Bad(RANGE, "''", "", "any")]
    elif kind == "path":
        out += [Bad(WRONG, "5", 5, "error"), Bad(WRONG, "list", [str(valid)], "error"),
                Bad(RANGE, "''", "", "any")]
    elif kind == "array":
        out += _bad_arrays(valid, empty_ok=empty_ok, nonfinite_ok=nonfinite_ok,
                           free_length=free_length, any_shape=any_shape)
    elif kind == "object":
        out += [Bad(WRONG, "5", 5, "error"), Bad(WRONG, "str", "x", "error")]
        if dataclasses.is_dataclass(valid):
            fields = {f.name: getattr(valid, f.name) for f in dataclasses.fields(valid)}
            # a record with a from_dict has a dict form, which a slot may document as accepted
            out.append(Bad(WRONG, "its fields as a dict", fields,
                           "any" if hasattr(type(valid), "from_dict") else "error"))
    elif kind == "objects":
        out += [Bad(WRONG, "5", 5, "error"), Bad(WRONG, "[None]", [None] * len(valid), "error"),
                Bad(WRONG, "[dict]", [{}] * len(valid), "error"), Bad(EMPTY, "[]", [], "any")]
    elif kind == "mapping":
        out += [Bad(WRONG, "list", [1], "error"), Bad(WRONG, "5", 5, "error")]
    elif kind == "callable":
        out += [Bad(WRONG, "5", 5, "error")]
    elif kind == "rng":
        out += [Bad(WRONG, "-1", -1, "error"), Bad(WRONG, "1.5", 1.5, "error"),
                Bad(UNUSUAL, "seed", 3, "valid")]
    return out


def _bad_arrays(valid: Any, *, empty_ok: bool, nonfinite_ok: bool,
                free_length: bool, any_shape: bool) -> list[Bad]:
    raw = np.asarray(valid)  # its own dtype: joint indices stay integers in the valid variants
    v = raw.astype(float)
    image = v.ndim >= 2 and v.size > 100  # an image or a trace: any size, its own dtypes
    # a pose, point or joint vector, or the columns of a point array: their length is fixed
    fixed = (not free_length and not any_shape and not image
             and (v.ndim >= 2 or v.size <= 4))
    empty = np.zeros((0, v.shape[-1]) if empty_ok and v.ndim == 1 else (0, *v.shape[1:]))
    out = [Bad(WRONG, "complex array", v + 1j, "error"),
           Bad(WRONG, "bool array", v.astype(bool), "error"),
           Bad(WRONG, "str array", v.astype(str), "error"),
           Bad(WRONG, "datetime array", v.astype("datetime64[s]"), "error"),
           Bad(WRONG, "True inside", [*v.ravel().tolist()[:-1], True] if v.ndim == 1
               else [[*r[:-1], True] for r in v.tolist()], "error"),
           Bad(SHAPE, "extra axes", v[None, None], "any" if any_shape or image else "error"),
           Bad(SHAPE, "one entry short", v[..., :-1], "error" if fixed else "any"),
           Bad(SHAPE, "ragged", [v.ravel().tolist(), [1.0]], "error"),
           Bad(EMPTY, "empty", empty, "valid" if empty_ok else "any"),
           Bad(RANGE, "x 1e300", v * 1e300 + 1e300, "any"),
           Bad(UNUSUAL, "object dtype", raw.astype(object), "any" if image else "valid"),
           Bad(UNUSUAL, "nested list", raw.tolist(), "any" if image else "valid")]
    if not nonfinite_ok:
        for label, bad in (("nan", math.nan), ("inf", math.inf), ("-inf", -math.inf)):
            w = v.copy()
            w.flat[0] = bad
            out.append(Bad(NONFINITE, f"{label} inside", w, "error"))
    return out


# -- the entry points ------------------------------------------------------------------------------
def public_names() -> dict[str, Any]:
    """Every public callable of :data:`PUBLIC_MODULES` by name (first module wins)."""
    names: dict[str, Any] = {}
    for module in PUBLIC_MODULES:
        mod = importlib.import_module(module)
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name)
            if (name in names or not callable(obj) or name.isupper()
                    or not (inspect.isclass(obj) or inspect.isroutine(obj)
                            or hasattr(obj, "py_func"))):  # type aliases (Detector, PlanFn)
                continue
            if inspect.isclass(obj) and (issubclass(obj, BaseException | enum.Enum)
                                         or getattr(obj, "_is_protocol", False)):
                continue
            names[name] = obj
    return names


def entries(pool: Pool) -> tuple[list[Entry], dict[str, str]]:
    """The entries to fuzz and the public names not called (with the reason)."""
    _init_makers()
    from visalign_opt import Pose2D
    from visalign_opt.control.reference import HoldReference

    names = public_names()
    skipped = {n: why for n, why in NOT_CALLED.items() if n in names}
    skipped |= {n: "a record the library returns" for n in names if n in RESULT_TYPES}
    out: list[Entry] = []
    V = _valid_table(pool)
    for name, obj in sorted(names.items()):
        if name in skipped:
            continue
        if inspect.isclass(obj):
            out.append(Entry(name, lambda o=obj: o, lambda n=name: V.get(n, dict)()))
        else:
            out.append(Entry(name, lambda o=obj: o, lambda n=name: V.get(n, dict)()))
    # methods: of instances built by the pool or by a factory here
    instances: dict[str, Callable[[], Any]] = {
        "Pose2D": lambda: Pose2D(1e-3, 0.0, 0.1), "Stage": lambda: pool.get("Stage"),
        "PlantParams": lambda: pool.get("PlantParams"),
        "KinematicLimits": lambda: pool.get("KinematicLimits"),
        "HoldReference": lambda: pool.get("HoldReference"),
        "Trajectory": lambda: pool.get("Trajectory"),
        "AxisPlant": lambda: pool.get("AxisPlant"), "ServoTuning": lambda: pool.get("ServoTuning"),
        "Camera": lambda: pool.get("Camera"), "MarkSpec": lambda: pool.get("MarkSpec"),
        "Tolerance": lambda: pool.get("Tolerance"), "StagePlant": lambda: pool.get("StagePlant"),
        "Scene": lambda: pool.get("Scene"),
        "FourAxisPID": lambda: _reset(pool.get("FourAxisPID"), pool),
        "ThreeAxisPID": lambda: _reset(pool.get("ThreeAxisPID"), pool),
        "RedundantQPController": lambda: _reset(names["RedundantQPController"](
            pool.get("Stage"), pool.get("PlantParams"), 1e-3), pool),
        "RedundantAllocator": lambda: names["RedundantAllocator"](pool.get("Stage")),
        "TrajectoryPlanner": lambda: names["TrajectoryPlanner"](pool.get("Stage"),
                                                                pool.get("KinematicLimits")),
        "PoseQuintic": lambda: names["PoseQuintic"](pool.get("Stage"), Pose2D(),
                                                    Pose2D(1e-5, 0, 0), 0.05),
        "MarkDetector": lambda: names["MarkDetector"](pool.get("MarkSpec")),
        "JointTolerance": lambda: names["JointTolerance"](stage=pool.get("Stage")),
        "ProcessForce": lambda: names["ProcessForce"](pool.get("StagePlant"), [1.0, 0.0, 0.0]),
        "CommandDelay": lambda: names["CommandDelay"](pool.get("StagePlant")),
        "InternalForceRelief": lambda: names["InternalForceRelief"](pool.get("ReliefOptions"),
                                                                    5.0),
        "Pacer": lambda: names["Pacer"](),
        "Brake": lambda: _started(names["Brake"](1e-3)),
        "AbortableController": lambda: names["AbortableController"](
            _reset(pool.get("FourAxisPID"), pool)),
        "Scenario": lambda: names["Scenario"](),
        "RunRequest": lambda: names["RunRequest"](),
    }
    for cls_name, make in instances.items():
        cls = names.get(cls_name)
        if cls is None:
            continue
        for meth, member in vars(cls).items():
            if meth.startswith("_") or not (inspect.isfunction(member)
                                            or isinstance(member, staticmethod | classmethod)):
                continue
            label = f"{cls_name}.{meth}"
            static = isinstance(member, staticmethod | classmethod)
            target = _method_target(cls if static else None, make, meth)
            out.append(Entry(label, target, lambda n=label: V.get(n, dict)()))
    del HoldReference
    return out, skipped


def _method_target(cls: Any, make: Callable[[], Any], meth: str) -> Callable[[], Any]:
    """The method ``meth`` of the class ``cls`` (static) or of a fresh ``make()``."""
    if cls is not None:
        return lambda: getattr(cls, meth)
    return lambda: getattr(make(), meth)


def _reset(ctrl: Any, pool: Pool) -> Any:
    import numpy as _np
    ctrl.reset(pool.get("HoldReference"), _np.zeros(4))
    return ctrl


def _started(brake: Any) -> Any:
    brake.start(np.zeros(4), 0.0)
    return brake


def _valid_table(pool: Pool) -> dict[str, Callable[[], dict[str, Any]]]:
    """Valid values for the parameters that have no default (or whose default is odd)."""
    from visalign_opt import Pose2D

    g = pool.get
    stage_params = lambda: {"stage": g("Stage"), "params": g("PlantParams")}  # noqa: E731
    ends = lambda: {"stage": g("Stage"), "p0": Pose2D(), "p1": Pose2D(1e-4, 0, 0)}  # noqa: E731
    marks = [[-0.06, 0.0], [0.06, 0.0]]
    poses = np.array([[0, 0, 0], [1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-3], [1e-4, 1e-4, -1e-3]],
                     float)
    pixels = np.array([[320, 240], [330, 240], [320, 230], [321, 239], [331, 229]], float)
    loop = lambda: {"plant": g("StagePlant"), "controller": g("FourAxisPID")}  # noqa: E731

    def setup_args() -> dict[str, Any]:
        s = g("Setup")
        return {"plant": s.plant, "scene": s.scene, "controller": s.controller, "plan": s.plan,
                "max_cycles": 1}

    def commission_args() -> dict[str, Any]:
        s = setup_args()
        return {"plant": s["plant"], "rig": s["scene"], "controller": s["controller"],
                "plan": s["plan"], "looks": 1}

    return {
        "Limb": lambda: {"base": [0.0, 0.0], "axis": [1.0, 0.0], "attach": [0.1, 0.0]},
        "Stage": lambda: {"limbs": g("Stage").limbs},
        "misalignment": lambda: {"panel_marks": marks, "mask_marks": marks},
        "misalignment_fit": lambda: {"panel_marks": marks, "mask_marks": marks},
        "misalignment_paper": lambda: {"panel_marks": marks, "mask_marks": marks},
        "grubler_mobility": lambda: {"n_links": 10, "n_joints": 12, "joint_freedoms": 12},
        "perturb_limbs": lambda: {"limbs": g("Stage").limbs, "axis_offsets": [1e-5, 0, 0, 0]},
        "task_inertia": lambda: {**stage_params(), "pose": [1e-4, 0.0, 1e-3]},
        "align": setup_args,
        "FourAxisPID": lambda: stage_params(),
        "ThreeAxisPID": lambda: stage_params(),
        "RedundantQPController": lambda: stage_params(),
        "RedundantAllocator": lambda: stage_params(),
        "HoldReference": lambda: {"stage": g("Stage"), "pose": Pose2D(1e-4, 0, 0)},
        "InternalForceRelief": lambda: {"options": g("ReliefOptions"), "slip_force": 5.0},
        "PoseQuintic": lambda: {"stage": g("Stage"), "start": Pose2D(),
                                "goal": Pose2D(1e-5, 0, 0), "duration": 0.05},
        "TrajectoryPlanner": lambda: {"stage": g("Stage"), "limits": g("KinematicLimits")},
        "allocate": lambda: {"stage": g("Stage"), "pose": Pose2D(), "wrench": [1.0, 0.0, 0.0]},
        "fastest_quintic": lambda: {**ends(), "limits": g("KinematicLimits")},
        "kinematic_bound": lambda: {**ends(), "limits": g("KinematicLimits")},
        "quintic_trajectory": lambda: {**ends(), "duration": 0.05},
        "min_time_1d": lambda: {"distance": 1e-3, "velocity": 0.05, "acceleration": 2.0,
                                "jerk": 100.0},
        "make_backend": lambda: {"name": "daqp"},
        "AxisPlant": lambda: dataclasses.asdict(g("AxisPlant")),
        "ServoTuning": lambda: dataclasses.asdict(g("ServoTuning")),
        "design_axis": lambda: {"plant": g("AxisPlant"), "dt": 1e-3},
        "design_joint_servo": lambda: {"stage": g("Stage")},
        "design_servo": lambda: {"stage": g("Stage")},
        "initial_state": lambda: {"y": np.zeros(4)},
        "joint_axis_plant": lambda: {"stage": g("Stage")},
        "task_axis_plants": lambda: {"stage": g("Stage")},
        "nominal_friction": lambda: {"v": [0.01, -0.01, 0.0, 0.0], "params": g("PlantParams")},
        "usable_force": lambda: {"params": g("PlantParams"), "stage": g("Stage"),
                                 "velocity": [0.05, 0.05, 0.05, 0.05]},
        "calibrate_camera": lambda: {"poses": poses, "pixels": pixels},
        "calibrate_cameras": lambda: {"poses": poses, "pixels_per_camera": [pixels]},
        "coverage": lambda: {"spec": g("MarkSpec"), "circle": (10.0, 10.0)},
        "overlap_case": lambda: {"spec": g("MarkSpec"), "circle": (0.0, 0.0),
                                 "cross": (10.0, 0.0)},
        "render_marks": lambda: {"spec": g("MarkSpec"), "circle": (250.0, 240.0),
                                 "cross": (420.0, 240.0), "rng": 0},
        "detect_marks": lambda: {"image": _image(pool), "spec": g("MarkSpec")},
        "MarkDetector": lambda: {"spec": g("MarkSpec")},
        "MarkDetector.detect": lambda: {"image": _image(pool)},
        "overlay": lambda: {"image": _image(pool), "detection": _detection(pool),
                            "spec": g("MarkSpec")},
        "JointTolerance": lambda: {"stage": g("Stage")},
        "track": lambda: {**loop(), "reference": g("HoldReference"), "dt": 1e-3,
                          "timeout": 0.005},
        "run_from_rest": lambda: {**loop(), "reference": g("HoldReference"), "t_end": 0.005},
        "hold_pose": lambda: {**loop(), "pose": Pose2D(), "dt": 1e-3, "duration": 0.005},
        "detect_all": lambda: {"images": [_image(pool)],
                               "detectors": [lambda im: _detection(pool)]},
        "fit_misalignment": lambda: {"cameras": g("Scene").cameras,
                                     "detections": _two_detections(pool),
                                     "pose_estimate": Pose2D()},
        "default_detectors": lambda: {"rig": g("Scene")},
        "calibrate_stage_size": commission_args,
        "scaled_stage": lambda: {"stage": g("Stage"), "h_scale": 1.001},
        "CommandDelay": lambda: {"plant": g("StagePlant")},
        "ProcessForce": lambda: {"plant": g("StagePlant"), "force": [1.0, 0.0, 0.0]},
        "Scene": lambda: {"rng": 0},
        "StagePlant": lambda: {"rng": np.random.default_rng(0)},
        "MujocoStage": lambda: {},
        "Brake": lambda: {"dt": 1e-3},
        "AbortableController": lambda: {"controller": _reset(g("FourAxisPID"), pool)},
        "safe_stop": lambda: {"plant": g("StagePlant"), "controller":
                              _abortable(pool)},
        "markdown_table": lambda: {"rows": [{"a": 1}], "columns": ["a"]},
        "summary_us": lambda: {"samples_s": [1e-6, 2e-6]},
        "time_calls": lambda: {"fn": lambda: None, "repeats": 2},
        "write_json": lambda: {"path": str(pool.tmp / "sig.json"), "results": {"a": 1}},
        "plot_frames": lambda: {"result": _result(pool), "path": str(pool.tmp / "f.png")},
        "plot_joints": lambda: {"result": _result(pool), "path": str(pool.tmp / "j.png")},
        "plot_internal_force": lambda: {"results": {"r": _result(pool)},
                                        "path": str(pool.tmp / "i.png")},
        "plot_misalignment": lambda: {"results": {"r": _result(pool)},
                                      "path": str(pool.tmp / "m.png")},
        "plot_joint_errors": lambda: {"traces": _result(pool).traces(),
                                      "path": str(pool.tmp / "e.png")},
        "plot_sweep": lambda: {"rows": [{"controller": "qp4", "success": True, "tact_s": 0.3,
                                         "dx": 1e-3, "dphi": 1e-3}],
                               "path": str(pool.tmp / "s.png")},
        "write_report": lambda: {"results": {"r": _result(pool)},
                                 "out_dir": str(pool.tmp / "report")},
        "metrics": lambda: {"result": _result(pool), "setup": g("Setup")},
        "summarise": lambda: {"rows": [{"controller": "qp4", "success": True, "tact_s": 0.3,
                                        "cycles": 1}]},
        "sweep_task": lambda: {"item": (_scenario_dict(), "pid4")},
        "stick_slip": lambda: {"t": np.arange(20) * 1e-3, "reference": np.zeros(20),
                               "encoder": np.zeros(20)},
        "family_worlds": lambda: {"family": _family(), "n_random": 1},
        "paper_measurement": lambda: {"scenario": _scenario()},
        "build_setup": lambda: {"scenario": _scenario(), "controller": "pid4"},
        "commission": lambda: {"scenario": _scenario()},
        "make_controller": lambda: {"name": "pid4", **stage_params(), "dt": 1e-3},
        "make_plan": lambda: {"name": "pid4"},
        "marks_in_view": lambda: {"scenario": _scenario()},
        "plant_params": lambda: {"scenario": _scenario(), "controller": "pid4"},
        "random_scenarios": lambda: {"n": 2},
        "recipe": lambda: {"name": "pid4"},
        "run_scenario": lambda: {"scenario": _scenario(), "controller": "pid4",
                                 "max_cycles": 1, "final_hold": 0.0},
        "align_setup": lambda: {"setup": g("Setup"), "max_cycles": 1, "final_hold": 0.0},
        "scene_cameras": lambda: {"scenario": _scenario()},
        "LoopTuning": lambda: {},
        "Scenario": lambda: {},
        "FolderFrames": lambda: {"folder": str(_frames_folder(pool))},
        "VideoFrames": lambda: {"source": str(_frames_folder(pool) / "missing.avi")},
        "frame_source": lambda: {"source": str(_frames_folder(pool))},
        "detect_frames": lambda: {"frames": [], "workers": 1},
        "read_image": lambda: {"path": str(_frames_folder(pool) / "f0.png")},
        "write_image": lambda: {"path": str(pool.tmp / "w.png"), "image": _image(pool)},
        "SourceRig": lambda: {"cameras": g("Scene").cameras, "specs": g("Scene").specs,
                              "sources": [str(_frames_folder(pool))] * 2},
        "load_run": lambda: {"path": str(_recorded(pool))},
        "replay_run": lambda: {"run": str(_recorded(pool))},
        "ObservedPlant": lambda: {"plant": g("StagePlant"), "sink": _Sink()},
        "measure_misalignment": lambda: {"rig": g("Scene"), "images": [_image(pool)] * 2,
                                         "detectors": [lambda im: _detection(pool)] * 2,
                                         "pose_estimate": Pose2D()},
        "write_run": lambda: {"result": _result(pool), "path": str(_fresh_dir(pool, "run")),
                              "rig": g("Scene")},
        "Pose2D.compose": lambda: {"other": Pose2D(1e-3, 0, 0)},
        "Pose2D.apply": lambda: {"points": [[0.0, 1.0], [2.0, 3.0]]},
        "Pose2D.from_array": lambda: {"p": [1e-4, 0.0, 1e-3]},
        "Stage.inverse": lambda: {"pose": [1e-4, 0.0, 1e-3]},
        "Stage.jacobian": lambda: {"pose": [1e-4, 0.0, 1e-3]},
        "Stage.internal_mode": lambda: {"pose": [1e-4, 0.0, 1e-3]},
        "Stage.stroke_excess": lambda: {"q": [1e-4, 0.0, 0.0, 1e-4]},
        "Stage.check_stroke": lambda: {"q": [1e-4, 0.0, 0.0, 1e-4], "limit": 2.9e-3},
        "Stage.forward": lambda: {"q": [1e-4, 0.0, 1e-4, 0.0]},
        "Stage.forward_3axis": lambda: {"q_uvw": [1e-4, 0.0, 1e-4]},
        "Stage.closure_residual": lambda: {"q": [1e-4, 0.0, 1e-4, 0.0]},
        "Stage.perturbed": lambda: {"axis_offsets": [1e-5, 0, 0, 0]},
        "PlantParams.with_friction": lambda: {"factor": 2.0},
        "PlantParams.with_payload": lambda: {"mass": 1.0},
        "Trajectory.sample": lambda: {"t": 0.01},
        "Trajectory.sample_many": lambda: {"t": [0.0, 0.01, 0.02]},
        "Trajectory.with_feedforward": lambda: {"dynamics": g("PlantParams")},
        "HoldReference.sample": lambda: {"t": 0.01},
        "PoseQuintic.sample": lambda: {"t": 0.01},
        "TrajectoryPlanner.plan": lambda: {"p0": Pose2D(), "p1": Pose2D(1e-4, 0, 0)},
        "RedundantAllocator.allocate": lambda: {"pose": Pose2D(), "wrench": [1.0, 0.0, 0.0]},
        "RedundantAllocator.build": lambda: {"pose": Pose2D(), "wrench": [1.0, 0.0, 0.0]},
        "RedundantAllocator.allocate_fast": lambda: {"phi": 0.0, "wrench": np.ones(3),
                                                     "internal_target": 0.0, "q": None,
                                                     "qd": None},
        "RedundantAllocator.reset": lambda: {"u_prev": np.zeros(4)},
        "RedundantAllocator.solve_problem": lambda: {"problem": _problem(pool)},
        **{f"{c}.reset": lambda: {"reference": g("HoldReference"), "encoders": np.zeros(4)}
           for c in ("FourAxisPID", "ThreeAxisPID", "RedundantQPController",
                     "AbortableController")},
        **{f"{c}.step": lambda: {"t": 0.001, "encoders": np.zeros(4)}
           for c in ("FourAxisPID", "ThreeAxisPID", "RedundantQPController",
                     "AbortableController", "Brake")},
        **{f"{c}.finished": lambda: {"t": 0.001}
           for c in ("FourAxisPID", "ThreeAxisPID", "RedundantQPController",
                     "AbortableController")},
        "Brake.start": lambda: {"encoders": np.zeros(4), "t": 0.0},
        "AxisPlant.sampled": lambda: {"dt": 1e-3},
        "Camera.to_stage": lambda: {"px": [[1.0, 2.0], [3.0, 4.0]]},
        "Camera.to_pixel": lambda: {"points_m": [[1e-4, 2e-4], [3e-4, 4e-4]]},
        "Camera.moved": lambda: {"position": (1e-3, 0.0)},
        "MarkSpec.scaled": lambda: {"factor": 2.0},
        "Tolerance.met": lambda: {"d": Pose2D(1e-7, 0, 0)},
        "Tolerance.contains": lambda: {"d": Pose2D(1e-7, 0, 0)},
        "JointTolerance.met": lambda: {"d": Pose2D(1e-7, 0, 0)},
        "JointTolerance.contains": lambda: {"d": Pose2D(1e-7, 0, 0)},
        "StagePlant.substeps": lambda: {"dt": 1e-3},
        "StagePlant.step": lambda: {"u": np.zeros(4)},
        "StagePlant.reset": lambda: {"pose": Pose2D()},
        "ProcessForce.wrench": lambda: {"t": 0.0},
        "ProcessForce.step": lambda: {"u": np.zeros(4)},
        "CommandDelay.step": lambda: {"u": np.zeros(4)},
        "Scene.mask_marks": lambda: {"pose": Pose2D()},
        "Scene.true_misalignment": lambda: {"pose": Pose2D()},
        "Scene.next_frame_time": lambda: {"t": 0.0},
        "Scene.capture": lambda: {"source": Pose2D()},
        "InternalForceRelief.decay_time": lambda: {"relieve": True},
        "InternalForceRelief.begin_move": lambda: {"t": 0.0},
        "InternalForceRelief.dither": lambda: {"t": 0.0},
        "InternalForceRelief.update": lambda: {"t": 0.0, "reference_over": False,
                                               "within": True, "timed_out": False,
                                               "relieve": False},
        "Pacer.advance": lambda: {"dt": 1e-3},
        "Scenario.from_dict": lambda: {"data": _scenario_dict()},
        "RunRequest.from_json": lambda: {"data": {"world": "paper"}},
    }


def _problem(pool: Pool) -> Any:
    """One step's allocation problem (as ``RedundantAllocator.build`` makes it)."""
    from visalign_opt import Pose2D
    from visalign_opt.control.allocation import RedundantAllocator
    return RedundantAllocator(pool.get("Stage")).build(Pose2D(), [1.0, 0.0, 0.0])


def _scenario() -> Any:
    from visalign_opt.scenarios import Scenario
    return Scenario()


def _scenario_dict() -> dict[str, Any]:
    return _scenario().to_dict()


def _family() -> Any:
    from visalign_opt.worlds import FAMILIES
    return FAMILIES["geometry"]


def _abortable(pool: Pool) -> Any:
    from visalign_opt.station import AbortableController
    ctrl = AbortableController(_reset(pool.get("FourAxisPID"), pool))
    ctrl.abort()
    return ctrl


def _image(pool: Pool) -> np.ndarray:
    if "_image" not in pool._cache:
        from visalign_opt.vision import render_marks
        pool._cache["_image"] = render_marks(pool.get("MarkSpec"), circle=(250.0, 240.0),
                                             cross=(420.0, 240.0), rng=0)[0]
    return pool._cache["_image"]


def _detection(pool: Pool) -> Any:
    if "_detection" not in pool._cache:
        from visalign_opt.vision import detect_marks
        pool._cache["_detection"] = detect_marks(_image(pool), pool.get("MarkSpec"))
    return pool._cache["_detection"]


def _two_detections(pool: Pool) -> tuple[Any, Any]:
    return (_detection(pool), _detection(pool))


class _Sink:
    """A telemetry sink that keeps nothing."""

    def sample(self, state: Any, q_ref: Any) -> None:
        """One state (dropped)."""

    def live(self, images: Any, t: float) -> None:
        """Live frames (dropped)."""


def _recorded(pool: Pool) -> Path:
    """A recorded run (written once from the pool's alignment result)."""
    if "_recorded" not in pool._cache:
        from visalign_opt.loop import write_run
        pool._cache["_recorded"] = write_run(_result(pool), _fresh_dir(pool, "recorded"),
                                             pool.get("Setup").scene)
    return pool._cache["_recorded"]


def _fresh_dir(pool: Pool, stem: str) -> Path:
    """A folder name not used before in this run (for calls that refuse to overwrite)."""
    n = pool._cache.get("_dirs", 0) + 1
    pool._cache["_dirs"] = n
    return pool.tmp / f"{stem}{n}"


def _frames_folder(pool: Pool) -> Path:
    folder = pool.tmp / "sig_frames"
    if not folder.exists():
        from visalign_opt.vision.imageio import write_image
        folder.mkdir()
        write_image(folder / "f0.png", _image(pool))
    return folder


# -- the cases -------------------------------------------------------------------------------------
@dataclasses.dataclass
class Generated:
    """One generated call: entry, parameter, value and the call itself."""

    entry: str
    parameter: str
    bad: Bad
    call: Callable[[], Any]
    check: Callable[[Any], str | None] | None = None


def generate(pool: Pool) -> tuple[list[Generated], dict[str, Any]]:
    """Every generated call, and a coverage report (entries, skipped names, broken ones)."""
    found, skipped = entries(pool)
    cases: list[Generated] = []
    broken: dict[str, str] = {}
    params_seen = 0
    for entry in found:
        try:
            fn = entry.target()
            sig = inspect.signature(fn)
            valid = entry.valid()
            _consume(fn(**valid))  # the baseline: the valid call itself must succeed
        except Exception as err:  # noqa: BLE001 - reported, not hidden
            broken[entry.name] = f"no valid call: {type(err).__name__}: {str(err)[:120]}"
            continue
        for pname, param in sig.parameters.items():
            if (param.kind in (param.VAR_POSITIONAL, param.VAR_KEYWORD) or pname in entry.skip
                    or (entry.name, pname) in NOT_FUZZED):
                continue
            annotation = str(param.annotation)
            value = valid.get(pname, param.default)
            optional = "None" in annotation or param.default is None
            annotated = value is None or value is inspect.Parameter.empty
            if annotated:  # only the type is known: wrong types only
                value = _annotated_value(annotation, pool)
                if value is None:
                    continue
            kind = slot_kind(value, annotation)
            if kind is None:
                continue
            params_seen += 1
            short = entry.name.split(".")[-1] if "." in entry.name else entry.name
            key = (entry.name, pname)
            values = bad_values(kind, value, optional=optional, pool=pool,
                                empty_ok=key in EMPTY_OK or (short, pname) in EMPTY_OK,
                                nonfinite_ok=key in NONFINITE_OK
                                or (short, pname) in NONFINITE_OK,
                                free_length=key in FREE_LENGTH, any_shape=key in ANY_SHAPE)
            for bad in values:
                if annotated and bad.kind != WRONG:
                    continue
                if key in PAIR_OK and bad.label in ("list", "array(2)"):
                    bad = dataclasses.replace(bad, expect="any")
                check = None
                if entry.name in LENIENT and bad.expect == "error":
                    bad, check = dataclasses.replace(bad, expect="any"), _refused_by_result
                cases.append(Generated(entry.name, pname, bad,
                                       _caller(entry, pname, bad.value), check))
    report = {"entries": len(found) - len(broken), "parameters": params_seen,
              "not_called": skipped, "broken": broken,
              "not_fuzzed": {f"{e}.{p}": why for (e, p), why in NOT_FUZZED.items()}}
    return cases, report


def _refused_by_result(result: Any) -> str | None:
    """A lenient entry's refusal: a result that says it found nothing (else the reason)."""
    return None if getattr(result, "found", True) is False else "bad input gave found=True"


def _annotated_value(annotation: str, pool: Pool) -> Any:
    """A valid value for a parameter known by its annotation only (None: not fuzzed)."""
    bare = annotation.replace(" | None", "")
    if bare in _ANNOTATED:
        return pool.get(bare)
    if bare == "float":
        return 1.0
    return None


def _caller(entry: Entry, pname: str, value: Any) -> Callable[[], Any]:
    def call() -> Any:
        fn = entry.target()
        kwargs = {**entry.valid(), pname: value}
        return _consume(fn(**kwargs))

    return call


def _consume(out: Any) -> Any:
    """Run a returned generator (``detect_frames``) so that its errors happen in the call."""
    if isinstance(out, Iterator):
        return list(out)
    return out


__all__ = ["KINDS", "Bad", "Entry", "Generated", "Pool", "bad_values", "entries", "generate",
           "public_names", "slot_kind"]
