"""Fuzz run: bad and odd inputs across the public API and the CLI, each call's outcome counted.

Every public entry point (``control/`` included: the allocator, the controllers, the
trajectory planner and limits, and the loop functions of ``loop/align.py``) and every
command-line program (``visalign`` subcommands, ``experiments/*.py``, ``benchmarks/*.py``) is
called with wrong shapes, dtypes (bool, complex, object, strings), NaN and inf, empty arrays,
out-of-range and wrong-typed values, unwritable output paths, corrupt image files and random
frames (noise, blank, saturated, tiny, 16-bit, float, 3/4-channel, one mark only, marks cut by
the border).
Each call is put in one category:

- ``handled``: a :class:`~visalign_opt.exceptions.VisalignError` for a bad input, or a valid
  finite result for an odd but acceptable one; on the command line, exit status 2 (1 for a
  failed alignment or detection) with one line on stderr and no traceback;
- ``foreign exception``: any other exception (numpy's, Python's, a warning turned error), or
  a command line that printed a traceback, several lines or an internal error;
- ``NaN/inf output``: a result containing NaN or inf;
- ``silent pass``: a bad input accepted without an error (exit status 0 on the command line),
  or a detector saying "ok" on a frame without both marks (or with a centre far from truth);
- ``over 10 s``: any call that took longer than 10 s;
- ``valid refused``: a valid but unusual input (numpy scalars, object arrays of plain
  numbers, empty point arrays) refused with an error.

Besides the hand-made cases, :mod:`_signatures` generates cases from the public signatures
themselves (every public constructor, function and method; see its docstring): area
``signature``, counted by kind of value and by entry point in the JSON.

The target is 0 in all but the first. A controller's ``step`` given a non-finite time or
reading, or one beyond the stroke, is not a caller's error but a fault: its valid result is the
safe stop (zero force, ``fault`` set; ``ControlError`` with ``raise_on_fault``).

Run ``python benchmarks/fuzz.py [--json PATH] [--fast] [--seed N] [--part all|hand|signature]``
or, from a source checkout,
``visalign bench fuzz``; writes ``results/fuzz.json`` by default (a smoke run, ``--fast`` or
VISALIGN_FAST=1, ``results/fuzz_fast.json``). Exit status 0 when the target is met, 1 if not.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import io
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from _common import cli_main, parse_args

from visalign_opt.exceptions import VisalignError
from visalign_opt.reporting import markdown_table, write_json

DEFAULT_JSON = "results/fuzz.json"
FAST_JSON = "results/fuzz_fast.json"  # a smoke run never overwrites the evidence
ROOT = Path(__file__).resolve().parents[1]
TIME_LIMIT = 10.0  # [s] per call
HARD_LIMIT = 60.0  # [s] a Python-level call is interrupted after this long

HANDLED, FOREIGN, NONFINITE, SILENT, SLOW, REFUSED = (
    "handled", "foreign exception", "NaN/inf output", "silent pass", "over 10 s",
    "valid refused")
CATEGORIES = (HANDLED, FOREIGN, NONFINITE, SILENT, SLOW, REFUSED)
nan, inf = float("nan"), float("inf")


@dataclasses.dataclass
class Case:
    """One fuzz call.

    Attributes:
        area: where the entry point lives (``stage``, ``vision``, ``cli`` ...).
        label: what is called with what.
        call: the call; for command lines it returns ``(exit status, stdout, stderr)``.
        expect: ``"error"`` (a bad input: must raise a library error), ``"any"`` (an odd but
            acceptable input: a library error or a valid finite result), ``"valid"`` (a valid
            unusual input: a valid finite result, an error is a refusal), ``"not_ok"`` (a
            detection that must not be ``ok``), ``"cli"`` (a command line: see ``codes``).
        check: for a returned result, a reason why it is not valid (None: valid).
        codes: accepted exit statuses of a command line.
        debug: the command line was given ``--debug`` (a traceback is then expected).
        kind: for a generated case, the kind of its value (see :mod:`_signatures`).
    """

    area: str
    label: str
    call: Callable[[], Any]
    expect: str = "error"
    check: Callable[[Any], str | None] | None = None
    codes: tuple[int, ...] = (2,)
    debug: bool = False
    kind: str = ""


class _Timeout(BaseException):
    """Raised by the alarm inside a call that runs past :data:`HARD_LIMIT`."""


def _on_alarm(signum: int, frame: Any) -> None:
    raise _Timeout()


# -- result checks -------------------------------------------------------------------------------
def nonfinite(obj: Any, depth: int = 0) -> str | None:
    """Where ``obj`` holds a NaN or inf (numbers, arrays, poses, containers), else None."""
    if depth > 6:
        return None
    if isinstance(obj, bool | np.bool_ | str | bytes) or obj is None:
        return None
    if isinstance(obj, float | np.floating | complex | np.complexfloating):
        return None if np.isfinite(obj) else f"value {obj}"
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "fc" and not np.all(np.isfinite(obj)):
            return f"array {obj.shape} with NaN/inf"
        if obj.dtype.kind == "O":
            return next((r for r in (nonfinite(v, depth + 1) for v in obj.ravel()[:50]) if r),
                        None)
        return None
    if isinstance(obj, dict):
        return next((f"{k}: {r}" for k, v in obj.items() if (r := nonfinite(v, depth + 1))),
                    None)
    if isinstance(obj, list | tuple):
        return next((r for v in obj[:200] if (r := nonfinite(v, depth + 1))), None)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            r = nonfinite(getattr(obj, f.name, None), depth + 1)
            if r:
                return f"{f.name}: {r}"
    return None


def run_case(case: Case) -> tuple[str, str, float]:
    """Call ``case`` and return (category, detail, seconds)."""
    t0 = time.perf_counter()
    out: Any = None
    err: BaseException | None = None
    old = signal.signal(signal.SIGALRM, _on_alarm)
    signal.setitimer(signal.ITIMER_REAL, HARD_LIMIT)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            warnings.simplefilter("error", np.exceptions.ComplexWarning)
            out = case.call()
    except _Timeout:
        return SLOW, f"interrupted after {HARD_LIMIT:g} s", time.perf_counter() - t0
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - classifying them is the point
        err = exc
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)
    elapsed = time.perf_counter() - t0
    if elapsed > TIME_LIMIT:
        return SLOW, f"{elapsed:.1f} s", elapsed
    if case.expect == "cli":
        if err is not None:
            return FOREIGN, f"{type(err).__name__} escaped: {err}", elapsed
        return (*_classify_cli(case, *out), elapsed)
    if err is not None:
        if isinstance(err, VisalignError) and case.expect == "valid":
            return REFUSED, f"{type(err).__name__}: {_clip(err)}", elapsed
        if isinstance(err, VisalignError):
            return HANDLED, f"{type(err).__name__}", elapsed
        return FOREIGN, f"{type(err).__name__}: {_clip(err)}", elapsed
    if case.expect == "error":
        return SILENT, f"returned {_clip(out)}", elapsed
    bad = nonfinite(out)
    if bad:
        return NONFINITE, bad, elapsed
    if case.check is not None:
        reason = case.check(out)
        if reason:
            return SILENT, reason, elapsed
    return HANDLED, "result", elapsed


def _classify_cli(case: Case, code: int, out: str, err: str) -> tuple[str, str]:
    lines = [line for line in err.splitlines() if line.strip()]
    if "Traceback" in err and not case.debug:
        return FOREIGN, f"traceback on stderr (exit {code})"
    if code == 70 or any("internal error" in line for line in lines):
        return FOREIGN, f"internal error: {_clip(err)}"
    if code == 0 and 0 not in case.codes:
        return SILENT, "exit 0"
    if code not in case.codes:
        return FOREIGN, f"exit {code}, expected {case.codes}: {_clip(err)}"
    # an error is one line; a failed alignment or detection (1) reports on stdout, or in one line
    if code != 0 and not case.debug and (len(lines) > 1 or (code != 1 and not lines)):
        return FOREIGN, f"{len(lines)} lines on stderr: {_clip(err)}"
    if case.debug and "Traceback" not in err:
        return SILENT, "--debug printed no traceback"
    return HANDLED, f"exit {code}"


def _clip(obj: Any, n: int = 160) -> str:
    text = " ".join(str(obj).split())
    return text if len(text) <= n else text[: n - 3] + "..."


def _short(v: Any) -> str:
    if isinstance(v, np.ndarray):
        return f"ndarray{v.shape}:{v.dtype}"
    text = repr(v)
    return text if len(text) <= 28 else text[:25] + "..."


# -- bad values -----------------------------------------------------------------------------------
def bad_real() -> list[Any]:
    """Values that are not one finite real number."""
    return [nan, inf, -inf, "1.0", None, True, 1j, [1.0], {"a": 1}, 10**400, np.float64(nan),
            np.array([1.0, 2.0]), np.complex128(1.0), b"1", object()]


def bad_positive(allow_zero: bool = False) -> list[Any]:
    """Values that are not a finite number > 0 (>= 0 with ``allow_zero``)."""
    return bad_real() + [-1.0, -1e-300, np.float32(-2.0)] + ([] if allow_zero else [0.0, 0])


def bad_int(minimum: int | None = None, maximum: int | None = None) -> list[Any]:
    """Values that are not an integer in [minimum, maximum]."""
    out: list[Any] = [1.5, nan, "3", True, None, 2.0, [1], 1j, np.float64(3.0)]
    if minimum is not None:
        out += [minimum - 1, -10**30]
    if maximum is not None:
        out += [maximum + 1, 10**30]
    return out


def bad_seed() -> list[Any]:
    """Values that are not a seed (an integer >= 0)."""
    return [-1, -2**40, 1.5, "0", True, nan, 2**70, [1], 1j, np.float64(1.0)]


def bad_array(valid: Any, *, allow_nan: bool = False, rows: bool = False,
              empty_ok: bool = False) -> list[Any]:
    """Arrays that differ from the valid ``valid`` in dtype, shape, finiteness or type.

    An object array of plain numbers is valid (it is converted); the object array here holds
    None.

    Args:
        valid: a valid value (its shape and values are varied).
        allow_nan: NaN and inf are acceptable in this slot.
        rows: the first axis has free length (an empty array is then wrong too, unless
            ``empty_ok``: no points in, no points out).
        empty_ok: with ``rows``, an array of no rows is valid.
    """
    v = np.asarray(valid, dtype=float)
    nones = np.full(v.shape, None, dtype=object)
    out: list[Any] = [v + 1j, v.astype(bool), nones, v.astype(str), "abc", None,
                      {"x": 1}, v[None, None], np.float64(1.0), v.astype("datetime64[s]"),
                      np.array(v.tolist() + [v.tolist()], dtype=object),
                      [*v.tolist()[:-1], True] if v.ndim == 1 else [[*r[:-1], True]
                                                                  for r in v.tolist()]]
    if not (rows and v.ndim == 1):  # fewer rows would still be valid
        out.append(v[..., :-1])
    if v.ndim == 1:
        out.append([1.0, [2.0], 3.0][: v.size] if v.size >= 2 else [[1.0], 2.0])
    else:
        out.append([list(r) for r in v[:-1]] + [list(v[-1][:-1])])  # ragged rows
    if not allow_nan:
        for bad in (nan, inf, -inf):
            w = v.copy()
            w.flat[0] = bad
            out.append(w)
    if rows and not empty_ok:
        out.append(np.zeros((0, *v.shape[1:])))
    return out


def bad_paths(tmp: Path, *, kind: str = "file") -> list[Any]:
    """Output paths that cannot be written: a folder, a parent that is a file, empty, ..."""
    blocker = tmp / "a_file"
    blocker.write_text("x")
    folder = tmp / "a_folder.json"
    folder.mkdir(exist_ok=True)
    out: list[Any] = [str(blocker / "child.out"), str(blocker / "deeper" / "x.out"), "", None,
                      5, "bad\0name"]
    out += [str(folder), str(tmp) + "/"] if kind == "file" else [str(blocker)]
    return out


def slots(area: str, label: str, fn: Callable[..., Any], valid: dict[str, Any],
          bad: dict[str, list[Any]], *, optional: tuple[str, ...] = ()) -> Iterator[Case]:
    """One case per (argument, bad value): ``fn(**valid)`` with that argument replaced.

    ``optional`` names arguments for which None is a valid value (it is skipped).
    """
    for slot, values in bad.items():
        for v in values:
            if v is None and slot in optional:
                continue
            yield Case(area, f"{label}({slot}={_short(v)})",
                       lambda slot=slot, v=v: fn(**{**valid, slot: v}), "error")


# -- the API ---------------------------------------------------------------------------------------
def api_cases(tmp: Path, rng: np.random.Generator) -> Iterator[Case]:
    """Bad and odd calls of the public API outside ``control/``."""
    from visalign_opt import Pose2D, misalignment, misalignment_paper, paper_stage
    from visalign_opt.params import PlantParams
    from visalign_opt.pose import rotation, wrap_angle
    from visalign_opt.stage import Limb, Stage, grubler_mobility, misalignment_fit, task_inertia

    stage = paper_stage()
    pose = [1e-4, -2e-4, 1e-3]
    q = stage.inverse(pose)

    # pose.py
    yield from slots("pose", "Pose2D", lambda **k: Pose2D(**k), {"x": 0.0, "y": 0.0, "phi": 0.0},
                     {"x": bad_real(), "phi": bad_real()})
    yield from slots("pose", "Pose2D.from_array", lambda p: Pose2D.from_array(p), {"p": pose},
                     {"p": bad_array(pose)})
    yield from slots("pose", "Pose2D.apply", lambda p: Pose2D(1e-3, 0, 0.1).apply(p),
                     {"p": [[0.0, 1.0], [2.0, 3.0]]},
                     {"p": bad_array([[0.0, 1.0], [2.0, 3.0]], rows=True, empty_ok=True)})
    yield from slots("pose", "Pose2D.compose", lambda o: Pose2D().compose(o), {"o": Pose2D()},
                     {"o": [None, [1, 2, 3], "x", 3.0]})
    yield from slots("pose", "rotation", lambda phi: rotation(phi), {"phi": 0.1},
                     {"phi": bad_real()})
    yield from slots("pose", "wrap_angle", lambda phi: wrap_angle(phi), {"phi": 0.1},
                     {"phi": bad_real()})
    for big in (1e300, -1e300, 1e-300):
        yield Case("pose", f"Pose2D({big}).inverse()", lambda b=big: Pose2D(b, b, 0.5).inverse(),
                   "any")

    # stage/
    yield from slots("stage", "paper_stage", lambda **k: paper_stage(**k),
                     {"h": 0.15, "stroke": 3e-3},
                     {"h": bad_positive(), "stroke": bad_positive()})
    yield from slots("stage", "Stage.inverse", lambda p: stage.inverse(p), {"p": pose},
                     {"p": bad_array(pose) + bad_array([pose, pose], rows=True, empty_ok=True)})
    yield from slots("stage", "Stage.jacobian", lambda p: stage.jacobian(p), {"p": pose},
                     {"p": bad_array(pose)})
    yield from slots("stage", "Stage.internal_mode", lambda p: stage.internal_mode(p),
                     {"p": pose}, {"p": bad_array(pose)}, optional=("p",))
    yield from slots("stage", "Stage.forward", lambda **k: stage.forward(**k),
                     {"q": q, "max_inconsistency": 1e-6},
                     {"q": bad_array(q), "max_inconsistency": bad_positive(allow_zero=True)},
                     optional=("max_inconsistency",))
    yield from slots("stage", "Stage.forward_3axis", lambda q3: stage.forward_3axis(q3),
                     {"q3": q[:3]}, {"q3": bad_array(q[:3])})
    yield from slots("stage", "Stage.check_stroke", lambda qq: stage.check_stroke(qq),
                     {"qq": q}, {"qq": bad_array(q)})
    yield from slots("stage", "Stage.stroke_excess", lambda qq: stage.stroke_excess(qq),
                     {"qq": q}, {"qq": bad_array(q)})
    yield from slots("stage", "Stage.closure_residual", lambda qq: stage.closure_residual(qq),
                     {"qq": q}, {"qq": bad_array(q)})
    yield from slots("stage", "Stage.perturbed", lambda **k: stage.perturbed(**k),
                     {"axis_offsets": [1e-5, 0, 0, 0], "h_scale": 1.0},
                     {"axis_offsets": bad_array([1e-5, 0, 0, 0]), "h_scale": bad_positive()},
                     optional=("axis_offsets",))
    yield from slots("stage", "Limb", lambda **k: Limb(**k),
                     {"base": [0.0, 0.0], "axis": [1.0, 0.0], "attach": [0.1, 0.0]},
                     {"base": bad_array([0.0, 0.0]), "axis": bad_array([1.0, 0.0]) + [[2, 0]]})
    yield from slots("stage", "Stage", lambda **k: Stage(**k),
                     {"limbs": stage.limbs, "stroke": 3e-3},
                     {"limbs": [None, "abc", [1, 2, 3], stage.limbs[:2]],
                      "stroke": bad_positive()})
    yield from slots("stage", "grubler_mobility", lambda **k: grubler_mobility(**k),
                     {"n_links": 10, "n_joints": 12, "joint_freedoms": 12},
                     {"n_links": bad_int(0), "joint_freedoms": bad_int(0)})
    yield from slots("stage", "task_inertia", lambda **k: task_inertia(**k),
                     {"stage": stage, "params": PlantParams(), "pose": pose},
                     {"pose": bad_array(pose), "stage": [None, "s"], "params": [None, {}]})
    marks = [[-0.06, 0.0], [0.06, 0.0]]
    for fn_name, fn in (("misalignment", misalignment), ("misalignment_fit", misalignment_fit)):
        yield from slots("stage", fn_name, lambda fn=fn, **k: fn(**k),
                         {"panel_marks": marks, "mask_marks": marks},
                         {"panel_marks": bad_array(marks, rows=True),
                          "mask_marks": [[[0, 0]], [[0, 0], [0, 0]], [[0, 0], [0, 0], [1, 1]]]})
        yield from slots("stage", fn_name + "[center]",
                         lambda fn=fn, c=None: fn(marks, marks, center=c),
                         {"c": (0.0, 0.0)}, {"c": bad_array([0.0, 0.0])})
    yield from slots("stage", "misalignment_paper", lambda **k: misalignment_paper(**k),
                     {"panel_marks": marks, "mask_marks": marks},
                     {"panel_marks": bad_array(marks, rows=True) + [marks * 2]})
    for scale in (1e200, 1e-200):
        m = np.array(marks) * scale
        yield Case("stage", f"misalignment(marks x {scale:g})",
                   lambda m=m, s=scale: misalignment(m, m + [s, 0]), "any")
    for qq in ([1.0, 0, 0, 0], [-1.0, 1.0, -1.0, 1.0], [1e300, 0, 0, 0]):
        yield Case("stage", f"Stage.forward({qq})", lambda qq=qq: stage.forward(qq), "any")
    for p in ([1.0, 0.0, 0.0], [0.0, 0.0, 1e6], [1e300, 0.0, 0.0]):
        yield Case("stage", f"Stage.inverse({p}) (out of stroke)", lambda p=p: stage.inverse(p),
                   "any")

    # params.py
    valid_params = dataclasses.asdict(PlantParams())
    yield from slots("params", "PlantParams", lambda **k: PlantParams(**k), valid_params, {
        "platform_mass": bad_positive(), "force_limit": bad_positive(),
        "friction_coulomb": bad_positive(allow_zero=True),
        "backlash": bad_positive(allow_zero=True),
        "encoder_resolution": bad_positive(allow_zero=True),
        "powered": [(1, 1, 1, 1), (True, True), "TTTT", None, (True, True, True, "x")],
        "friction_scale": [(1, 1, 1), "1111", (1, 1, 1, nan), (1, 1, 1, 0), (1, 1, 1, 1j),
                           None, (1, 1, 1, True)]})
    yield Case("params", "PlantParams(numpy numbers)", lambda: PlantParams(
        platform_mass=np.float32(8.0), force_limit=np.int64(150), friction_scale=np.ones(4),
        powered=np.array([True, True, True, False])), "any",
        check=lambda p: None if type(p.platform_mass) is float else "not stored as float")

    for section in (sim_cases(tmp, rng), vision_api_cases(tmp, rng), loop_cases(tmp),
                    stick_slip_cases(), source_cases(tmp), record_cases(tmp),
                    reporting_cases(tmp), allocator_cases(),
                    controller_cases(), trajectory_cases(), loop_function_cases()):
        yield from _guarded(section)


def _guarded(section: Iterator[Case]) -> Iterator[Case]:
    """The cases of ``section``; if building them fails, one failing case that says so."""
    try:
        yield from section
    except Exception as err:  # noqa: BLE001 - counted, not hidden
        name = getattr(section, "__name__", "section")

        def fail(err: Exception = err) -> None:
            raise err

        yield Case(name.removesuffix("_cases"), f"{name}: building the cases", fail)


def sim_cases(tmp: Path, rng: np.random.Generator) -> Iterator[Case]:
    """The plant, the scene and the MuJoCo model builder."""
    from visalign_opt import Pose2D, paper_stage
    from visalign_opt.params import PlantParams
    from visalign_opt.sim.mujoco_model import build_mjcf
    from visalign_opt.sim.plant import StagePlant
    from visalign_opt.sim.scene import Scene

    plant = StagePlant()
    u = np.array([5.0, -5.0, 5.0, -5.0])

    def step(u: Any = u, dt: Any = 1e-3, disturbance: Any = None) -> Any:
        return plant.step(u, dt, disturbance=disturbance)

    yield from slots("sim", "StagePlant.step", step, {"u": u, "dt": 1e-3, "disturbance": None}, {
        "u": bad_array(u) + [[1, 2, 3, 4, 5]],
        "dt": bad_positive() + [1e6, 0.011, 3600.0],
        "disturbance": bad_array([1.0, 0.0, 0.0])}, optional=("disturbance",))
    yield Case("sim", "StagePlant(substep=1e-12).step", lambda: StagePlant(substep=1e-12).step(
        u, 1e-3))
    yield Case("sim", "StagePlant.step(u=1e30)", lambda: plant.step(np.full(4, 1e30)), "any")
    yield Case("sim", "StagePlant.step(dt=1e-2)", lambda: plant.step(u, 1e-2), "any")
    yield from slots("sim", "StagePlant", lambda **k: StagePlant(**k), {}, {
        "stage": ["stage", 5, None.__class__], "params": [{"platform_mass": 8}, 1, "p"],
        "substep": bad_positive(), "rng": bad_seed()}, optional=("substep",))
    yield from slots("sim", "StagePlant.reset", lambda **k: plant.reset(**k), {}, {
        "pose": [[0, 0, 0], "home", 1.0], "carriage": bad_array([0.0] * 4) + [[1.0, 0, 0, 0]],
        "velocity": bad_array([0.0] * 3)}, optional=("carriage", "velocity"))
    yield from slots("sim", "StagePlant.substeps", lambda dt: plant.substeps(dt), {"dt": 1e-3},
                     {"dt": bad_positive() + [1.0]})
    scene = Scene(paper_stage(), rng=0)
    yield from slots("sim", "Scene", lambda **k: Scene(**k), {"rng": 0}, {
        "marks": bad_array([[-0.06, 0.0], [0.06, 0.0]], rows=True) + [[[0.0, 0.0]]],
        "fps": bad_positive(), "noise_sigma": bad_positive(allow_zero=True) + [1e30],
        "rng": bad_seed(), "cameras": ["cam", 5, [None, None]],
        "panel_offset": [(0, 0, 0), "p"], "render_options": [{"colour": 1}, "x", 5],
        "illumination_jitter": bad_positive(allow_zero=True) + [1e9], "spec": ["spec", 1]})
    yield from slots("sim", "Scene.capture", lambda **k: scene.capture(**k),
                     {"source": Pose2D(), "t": None},
                     {"source": [None, (0, 0, 0), "x"], "t": bad_real()}, optional=("t",))
    yield from slots("sim", "Scene.next_frame_time", lambda t: scene.next_frame_time(t),
                     {"t": 0.0}, {"t": bad_real()})
    yield from slots("sim", "Scene.true_misalignment", lambda p: scene.true_misalignment(p),
                     {"p": Pose2D()}, {"p": [None, [0, 0, 0], "x"]})
    from visalign_opt.sim.disturbance import ProcessForce

    yield from slots("sim", "ProcessForce", lambda **k: ProcessForce(plant, **k),
                     {"force": [1.0, 0.0, 0.0]}, {
                         "force": bad_array([1.0, 0.0, 0.0]) + [None, "20 N"],
                         "frequency": bad_positive(allow_zero=True), "start": bad_real()})
    yield from slots("sim", "ProcessForce.step", lambda **k: ProcessForce(plant, [1.0, 0, 0])
                     .step(**k), {"u": u, "dt": 1e-3}, {
                         "u": bad_array(u), "dt": bad_positive(),
                         "disturbance": [np.zeros(3)]})
    yield from slots("sim", "build_mjcf", lambda **k: build_mjcf(**k), {}, {
        "timestep": bad_positive(), "params": ["p", 3]})
    yield Case("sim", "Scene.capture(marks far out of view)",
               lambda: scene.capture(Pose2D(2e-3, 2e-3, 0.0)), "any")
    yield Case("sim", "StagePlant(PlantParams(backlash=1e-3)).step",
               lambda: StagePlant(params=PlantParams(backlash=1e-3)).step(u), "any")
    for field, value in (("limb_stiffness", 1e30), ("limb_stiffness", 1e-30),
                         ("platform_mass", 1e-300), ("platform_mass", 1e300),
                         ("carriage_mass", 1e-300), ("hard_stop_stiffness", 1e300),
                         ("force_limit", 1e300), ("friction_static", 1e300),
                         ("stribeck_velocity", 1e-300), ("encoder_resolution", 1e300),
                         ("limb_damping_ratio", 1e6), ("platform_inertia", 1e-300)):
        kw = {field: value}
        if field == "friction_static":
            kw["friction_coulomb"] = 1.0
        yield Case("sim", f"StagePlant(PlantParams({field}={value:g})).step x3",
                   lambda kw=kw: _steps(StagePlant(params=PlantParams(**kw)), u, 3), "any")


def _steps(plant: Any, u: np.ndarray, n: int) -> Any:
    state = None
    for _ in range(n):
        state = plant.step(u)
    return state


def _frame(spec: Any, rng: np.random.Generator, *, dtype: Any = np.uint8, **kw: Any) -> Any:
    from visalign_opt.vision import render_marks

    return render_marks(spec, noise_sigma=kw.pop("noise_sigma", 4.0), rng=rng, dtype=dtype,
                        **kw)


def frames(rng: np.random.Generator, fast: bool) -> Iterator[tuple[str, Any, str, Any]]:
    """(label, image, expectation, truth) frames for the detectors.

    Expectation ``"not_ok"``: the frame does not hold both marks whole, so no detector may
    say ``ok`` (the ring-only ``hough`` may when the ring is there); ``"any"``: both marks are
    in view; ``"error"``: not an image the detectors accept.
    """
    from visalign_opt.vision import MarkSpec

    spec = MarkSpec.paper()
    h, w = 480, 640
    yield "blank 0", np.zeros((h, w), np.uint8), "not_ok", None
    yield "blank 255", np.full((h, w), 255, np.uint8), "not_ok", None
    yield "blank 180 uint16", np.full((h, w), 180 * 257, np.uint16), "not_ok", None
    yield "blank float", np.full((h, w), 0.7, np.float32), "not_ok", None
    yield "noise uniform", rng.integers(0, 256, (h, w)).astype(np.uint8), "not_ok", None
    yield "noise gaussian", np.clip(rng.normal(128, 40, (h, w)), 0, 255).astype(np.uint8), \
        "not_ok", None
    yield "noise float64", rng.normal(0.0, 1.0, (h, w)), "not_ok", None
    yield "noise 16-bit", rng.integers(0, 65536, (h, w)).astype(np.uint16), "not_ok", None
    yield "checkerboard", (np.indices((h, w)).sum(axis=0) % 2 * 255).astype(np.uint8), \
        "not_ok", None
    yield "gradient only", np.tile(np.linspace(0, 255, w), (h, 1)).astype(np.uint8), "not_ok", \
        None
    yield "huge float", np.full((h, w), 1e30, np.float32), "not_ok", None
    yield "negative float", -np.abs(rng.normal(0, 1, (h, w))), "not_ok", None
    for side in (1, 3, 10, 50, 150):
        yield f"tiny {side}x{side}", rng.integers(0, 256, (side, side)).astype(np.uint8), \
            "not_ok", None
    yield "1 x 640", rng.integers(0, 256, (1, w)).astype(np.uint8), "not_ok", None
    yield "480 x 1", rng.integers(0, 256, (h, 1)).astype(np.uint8), "not_ok", None
    saturated, truth = _frame(spec, rng, circle=(250.0, 240.0), cross=(420.0, 240.0),
                              background=400.0, foreground=300.0)
    yield "saturated (marks lost)", saturated, "not_ok", None
    both, truth = _frame(spec, rng, circle=(250.0, 240.0), cross=(420.0, 240.0))
    yield "3-channel", np.dstack([both] * 3), "error", None
    yield "4-channel", np.dstack([both] * 4), "error", None
    yield "bool", both > 100, "error", None
    yield "int16", both.astype(np.int16), "error", None
    yield "complex", both.astype(np.complex64), "error", None
    yield "empty", np.zeros((0, 0), np.uint8), "error", None
    yield "list", both.tolist()[:5], "error", None
    nan_img = both.astype(np.float32)
    nan_img[10, 10] = np.nan
    yield "float with NaN", nan_img, "error", None
    yield "both marks", both, "any", truth
    for dtype in (np.uint16, np.float32, np.float64):
        img, t = _frame(spec, rng, circle=(250.0, 240.0), cross=(420.0, 240.0), dtype=dtype)
        yield f"both marks {np.dtype(dtype).name}", img, "any", t
    for label, kw in (("ring only", {"circle": (320.0, 240.0)}),
                      ("cross only", {"cross": (320.0, 240.0), "cross_angle": 0.3}),
                      ("ring cut left", {"circle": (30.0, 240.0), "cross": (400.0, 240.0)}),
                      ("ring cut top", {"circle": (320.0, 20.0), "cross": (320.0, 300.0)}),
                      ("cross cut right", {"circle": (250.0, 240.0), "cross": (630.0, 240.0)}),
                      ("cross cut bottom", {"circle": (250.0, 200.0), "cross": (420.0, 470.0)}),
                      ("both cut", {"circle": (10.0, 10.0), "cross": (635.0, 475.0)}),
                      ("ring outside", {"circle": (-300.0, 240.0), "cross": (320.0, 240.0)}),
                      ("cross outside", {"circle": (320.0, 240.0), "cross": (900.0, 240.0)})):
        img, t = _frame(spec, rng, **kw)
        yield label, img, "not_ok", t
    bright = MarkSpec(polarity="bright")
    img, t = _frame(bright, rng, circle=(250.0, 240.0), cross=(420.0, 240.0))
    yield "bright marks, dark spec", img, "any", t
    img, t = _frame(spec, rng, circle=(250.0, 240.0), cross=(420.0, 240.0), noise_sigma=60.0)
    yield "both marks, noise 60", img, "any", t
    img, t = _frame(spec, rng, circle=(250.0, 240.0), cross=(420.0, 240.0), blur_sigma=25.0)
    yield "both marks, blur 25", img, "any", t
    img, t = _frame(spec, rng, circle=(250.0, 240.0), cross=(420.0, 240.0), dust=2000)
    yield "both marks, dust 2000", img, "any", t
    low, t = _frame(spec, rng, circle=(250.0, 240.0), cross=(420.0, 240.0), dtype=np.float64,
                    noise_sigma=0.0)
    yield "float, contrast 1e-30", low * 1e-30, "any", t
    yield "uint16, 2 grey levels", (low > low.mean()).astype(np.uint16), "any", t
    two, _ = _frame(spec, rng, circle=(150.0, 240.0), cross=(320.0, 240.0))
    other, _ = _frame(spec, rng, circle=(500.0, 240.0))
    yield "two rings and a cross", np.minimum(two, other), "any", None
    wide, t = _frame(spec, rng, circle=(250.0, 120.0), cross=(2000.0, 120.0), shape=(240, 4000))
    yield "wide 240 x 4000", wide, "any", t
    for k in range(2 if fast else 8):  # random poses of both marks, harsh light, dust
        c = (float(rng.uniform(110, 530)), float(rng.uniform(110, 370)))
        ang = float(rng.uniform(0, math.pi))
        d = float(rng.uniform(0, 2 * math.pi))
        p = (c[0] + 180 * math.cos(d), c[1] + 180 * math.sin(d))
        room = min(p[0], w - 1 - p[0], p[1], h - 1 - p[1])  # cross centre to the border [px]
        ca, sa = abs(math.cos(ang)), abs(math.sin(ang))
        hl, hw = 0.5 * spec.cross_length, 0.5 * spec.cross_width
        reach = max(hl * ca + hw * sa, hw * ca + hl * sa)  # half extent along x and along y
        cut = room < reach - 2.0  # clearly cut (a mark just touching it may be either)
        img, t = _frame(spec, rng, circle=c, cross=p, cross_angle=ang, gradient=(0.5, 0.2),
                        vignetting=0.2, dust=int(rng.integers(0, 30)), noise_sigma=8.0)
        yield f"random {k}", img, "not_ok" if cut else "any", t


def _detection_check(truth: Any, method: str, spec: Any) -> Callable[[Any], str | None]:
    tol = max(3.0, 0.1 * spec.ring_outer_radius)

    def check(det: Any) -> str | None:
        if not det.ok:
            return None
        for key in ("circle", "cross"):
            got, want = getattr(det, key), getattr(truth, key)
            if key == "cross" and method == "hough":
                continue
            if got is None or want is None:
                return f"ok without a {key}"
            if math.dist(got, want) > tol:
                return f"ok with the {key} {math.dist(got, want):.1f} px from the truth"
        return None

    return check


def _not_ok_check(method: str, truth: Any, spec: Any) -> Callable[[Any], str | None]:
    def check(det: Any) -> str | None:
        if not det.ok:
            return None
        if method == "hough" and truth is not None and truth.circle is not None:
            c, (h, w) = truth.circle, truth.shape
            r = spec.ring_outer_radius
            if r < c[0] < w - 1 - r and r < c[1] < h - 1 - r:  # the whole ring in view
                return None
        return f"status ok without both marks whole in view (circle {det.circle})"

    return check


def vision_api_cases(tmp: Path, rng: np.random.Generator) -> Iterator[Case]:
    """Marks, renderer, detectors, camera, calibration and image files."""
    from visalign_opt.vision import (
        METHODS,
        Camera,
        MarkDetection,
        MarkSpec,
        calibrate_camera,
        calibrate_cameras,
        coverage,
        detect_marks,
        overlap_case,
        overlay,
        read_image,
        render_marks,
    )
    from visalign_opt.vision.detect import MarkDetector
    from visalign_opt.vision.imageio import write_image
    from visalign_opt.vision.render import illumination

    spec = MarkSpec.paper()
    ms_valid = dataclasses.asdict(spec)
    yield from slots("vision", "MarkSpec", lambda **k: MarkSpec(**k), ms_valid, {
        "ring_outer_radius": bad_positive() + [1e9], "ring_width": bad_positive() + [150.0],
        "cross_length": bad_positive() + [1e9], "pixel_pitch": bad_positive(),
        "polarity": ["grey", None, 1, ["dark"]]})
    yield from slots("vision", "MarkSpec.scaled", lambda f: spec.scaled(f), {"f": 1.0},
                     {"f": bad_positive() + [1e9]})
    for small in ((2, 1, 2, 1), (5, 2, 5, 2), (10, 3, 10, 3), (8, 1, 30, 1), (40, 30, 30, 1)):
        sp = MarkSpec(*small)
        for method in METHODS:
            img, _ = render_marks(sp, circle=(40.0, 40.0), cross=(100.0, 40.0), shape=(80, 140))
            yield Case("vision", f"detect_marks(MarkSpec{small}, {method})",
                       lambda img=img, sp=sp, m=method: detect_marks(img, sp, method=m), "any")
    base = {"circle": (250.0, 240.0), "cross": (420.0, 240.0), "rng": 0}
    yield from slots("vision", "render_marks", lambda **k: render_marks(spec, **k), base, {
        "circle": bad_array([250.0, 240.0]), "cross_angle": bad_real(),
        "shape": bad_array([480, 640]) + [(0, 640), (480.5, 640), (-1, 5), (10**6, 10**6)],
        "background": bad_real() + [-1.0, 1e30], "foreground": bad_real() + [1e30],
        "noise_sigma": bad_positive(allow_zero=True) + [1e30],
        "blur_sigma": bad_positive(allow_zero=True) + [1e6],
        "gradient": bad_real() + [(1.5, 1.5), (nan, 0), (1j, 0), (0.1, 0.1, 0.1), 5.0],
        "vignetting": bad_real() + [-0.1, 1.0, 2.0], "dust": bad_int(0, 10_000),
        "dtype": [np.int16, bool, "complex64", "nonsense", None, object], "rng": bad_seed()},
                     optional=("circle", "background", "foreground"))
    yield from slots("vision", "coverage", lambda **k: coverage(**k),
                     {"spec": spec, "circle": (10.0, 10.0)},
                     {"spec": [None, "paper", {}], "circle": bad_array([10.0, 10.0])},
                     optional=("circle",))
    yield from slots("vision", "illumination", lambda **k: illumination(**k),
                     {"shape": (48, 64)}, {"shape": bad_array([48, 64]) + [(0, 4)],
                                           "gradient": [nan, (3.0, 0.0), "x"],
                                           "vignetting": bad_real() + [1.5]})
    yield from slots("vision", "overlap_case", lambda **k: overlap_case(spec, **k),
                     {"circle": (0.0, 0.0), "cross": (10.0, 0.0)},
                     {"circle": bad_array([0.0, 0.0]), "cross_angle": bad_real()},
                     optional=("circle",))
    img, truth = render_marks(spec, circle=(250.0, 240.0), cross=(420.0, 240.0), rng=0)
    yield from slots("vision", "detect_marks", lambda **k: detect_marks(**k),
                     {"image": img, "spec": spec, "method": "subpixel"}, {
                         "spec": [None.__class__, "paper", 5],
                         "method": ["best", None, 3, ["paper"]],
                         "factor": bad_int(1, 8), "n_rays": bad_int(36) + [10**9],
                         "unknown_option": [1]}, optional=("factor",))
    yield from slots("vision", "MarkDetector", lambda **k: MarkDetector(**k),
                     {"spec": spec}, {"spec": ["x", None], "method": [None, "x"],
                                      "factor": bad_int(1, 8)}, optional=("factor",))
    slow_ok = ("blank 0", "noise uniform", "both marks", "ring only", "cross only",
               "ring cut left", "cross cut bottom", "random 0", "random 3", "wide 240 x 4000")
    for label, image, expect, t in frames(rng, fast=False):
        for method in METHODS:
            if (method in ("pc", "ncc_rot") and np.size(image) > 10_000 and expect != "error"
                    and label not in slow_ok):
                continue  # ~1 s per full frame: the frames above are enough for these two
            case_expect = "error" if expect == "error" else "any"
            check = (_not_ok_check(method, t, spec) if expect == "not_ok"
                     else _detection_check(t, method, spec) if t is not None else None)
            yield Case("vision", f"detect_marks({label}, {method})",
                       lambda im=image, m=method: detect_marks(im, spec, method=m), case_expect,
                       check=check)
    yield Case("vision", "detect_marks(strict, blank)", lambda: detect_marks(
        np.zeros((480, 640), np.uint8), strict=True))
    # camera and calibration
    yield from slots("vision", "Camera", lambda **k: Camera(**k), {}, {
        "position": bad_array([0.0, 0.0]), "rotation": bad_real(),
        "pixel_pitch": bad_positive(), "shape": [(0, 5), (4.5, 4), "x", None, (1j, 2)],
        "flip_y": ["no", 1, None]})
    cam = Camera()
    yield from slots("vision", "Camera.to_stage", lambda p: cam.to_stage(p), {"p": [1.0, 2.0]},
                     {"p": bad_array([[1.0, 2.0], [3.0, 4.0]], rows=True, empty_ok=True)
                      + [[1.0, 2.0, 3.0]]})
    yield from slots("vision", "Camera.to_pixel", lambda p: cam.to_pixel(p), {"p": [0.0, 0.0]},
                     {"p": bad_array([[1.0, 2.0], [3.0, 4.0]], rows=True, empty_ok=True)})
    poses = np.array([[0, 0, 0], [1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-3], [1e-4, 1e-4, -1e-3]])
    pixels = np.array([[320, 240], [330, 240], [320, 230], [321, 239], [331, 229]], float)
    yield from slots("vision", "calibrate_camera", lambda **k: calibrate_camera(**k),
                     {"poses": poses, "pixels": pixels}, {
                         "poses": bad_array(poses, rows=True),
                         "pixels": bad_array(pixels, allow_nan=True, rows=True),
                         "shape": [(0, 1), "x"], "flip_y": ["yes", None],
                         "mark_home": bad_array([0.0, 0.0])}, optional=("mark_home",))
    yield Case("vision", "calibrate_camera(all NaN pixels)", lambda: calibrate_camera(
        poses, np.full_like(pixels, np.nan)))
    yield Case("vision", "calibrate_camera(identical poses)", lambda: calibrate_camera(
        np.zeros((5, 3)), pixels))
    yield Case("vision", "calibrate_camera(1e300 poses)", lambda: calibrate_camera(
        poses * 1e300, pixels))
    yield from slots("vision", "calibrate_cameras", lambda **k: calibrate_cameras(**k),
                     {"poses": poses, "pixels_per_camera": [pixels]},
                     {"pixels_per_camera": [[], "x", 5, None, [pixels[:2]]]})
    # detections and overlays
    det = detect_marks(img, spec)
    yield from slots("vision", "MarkDetection", lambda **k: MarkDetection(**k),
                     {"circle": (1.0, 2.0), "cross": (3.0, 4.0), "cross_angle": 0.1,
                      "status": "ok", "method": "subpixel"},
                     {"circle": [(nan, 1.0), (1.0,), "xy", (1j, 0)], "status": ["great", None],
                      "cross_angle": [nan, "a"]}, optional=("circle", "cross_angle"))
    yield from slots("vision", "overlay", lambda **k: overlay(**k),
                     {"image": img, "detection": det, "spec": spec},
                     {"image": [img.astype(bool), np.zeros((0, 0)), img.tolist(), None],
                      "detection": [None, {}, "det"], "spec": [None, "paper"]})
    # image files
    good = tmp / "good.png"
    write_image(good, img)
    corrupt = {"garbage.png": os.urandom(500), "empty.png": b"", "text.tif": b"hello\n" * 30,
               "truncated.png": good.read_bytes()[:200], "garbage.bmp": os.urandom(64),
               "header_only.png": good.read_bytes()[:33]}
    for name, data in corrupt.items():
        (tmp / name).write_bytes(data)
        yield Case("vision", f"read_image({name})", lambda n=name: read_image(tmp / n))
    (tmp / "folder.png").mkdir(exist_ok=True)
    for path in ("folder.png", "missing.png", "x.jpg", None, 5, ""):
        yield Case("vision", f"read_image({path!r})",
                   lambda p=path: read_image(tmp / p if isinstance(p, str) and p else p))
    for label, arr in (("rgba", np.dstack([img] * 4)), ("rgb", np.dstack([img] * 3)),
                       ("16-bit", img.astype(np.uint16) * 257)):
        path = tmp / f"{label}.png"
        write_image(path, arr)
        yield Case("vision", f"read_image({label}.png)", lambda p=path: read_image(p), "any")
    yield from slots("vision", "write_image", lambda **k: write_image(**k),
                     {"path": str(tmp / "w.png"), "image": img}, {
                         "path": bad_paths(tmp) + [str(tmp / "w.jpg")],
                         "image": [img.astype(np.float64), img.astype(bool), None, "img",
                                   np.zeros((0, 5), np.uint8), np.zeros((4, 4, 2), np.uint8)]})


def loop_cases(tmp: Path) -> Iterator[Case]:
    """align() and its tolerance, the scenarios, metrics and the sweep."""
    from visalign_opt.loop import Tolerance, align
    from visalign_opt.metrics import summarise
    from visalign_opt.scenarios import (
        LoopTuning,
        Scenario,
        build_setup,
        make_controller,
        marks_in_view,
        plant_params,
        random_scenarios,
        recipe,
        run_scenario,
        sweep_task,
    )
    from visalign_opt.sweep import load_results, run_sweep

    setup = build_setup(Scenario(), "pid4")
    valid = {"plant": setup.plant, "scene": setup.scene, "controller": setup.controller,
             "plan": setup.plan}
    yield from slots("loop", "align", lambda **k: align(**k), valid, {
        "max_cycles": bad_int(1, 1000) + [10**9], "dt": bad_positive(),
        "settle_timeout": bad_positive() + [1e9], "coarse_fraction": bad_positive() + [1.5],
        "final_hold": bad_positive(allow_zero=True) + [1e9],
        "tolerance": ["1um", 1e-6, (1e-6, 5e-6)], "detector": [5, "x", [print]],
        "estimator": [5, "fk"], "plan": [None, 5], "plant": [None, "plant"],
        "scene": [None, 5], "controller": [None, "qp"], "strict": ["yes", None],
        "keep_images": [1, "no"], "free_running": ["x"], "fit": ["midpoint", None, 3, ["paper"]]},
        optional=("dt",))
    from visalign_opt import paper_stage
    from visalign_opt.loop import JointTolerance

    yield from slots("loop", "JointTolerance", lambda **k: JointTolerance(**k),
                     {"joint": 4e-6, "stage": paper_stage()}, {
                         "joint": bad_positive(), "stage": [None, "stage", 1],
                         "axes": [(), (7,), ("U",), (1.5,), None]})
    yield from slots("loop", "Tolerance", lambda **k: Tolerance(**k), {}, {
        "xy": bad_positive(), "phi": bad_positive(),
        "uncertainty_xy": bad_positive(allow_zero=True) + [1.0]})
    valid_scenario = Scenario().to_dict()
    yield from slots("scenarios", "Scenario", lambda **k: Scenario(**k), valid_scenario, {
        "dx": bad_real(), "dphi": bad_real(), "h_scale": bad_positive(),
        "friction_scale": bad_positive(), "backlash": bad_positive(allow_zero=True),
        "camera_noise_scale": bad_positive(allow_zero=True), "seed": bad_seed(),
        "name": [None, 5], "marks_offset": bad_array([0.0, 0.0]) + [None],
        "camera_scale": bad_positive(), "payload_mass": bad_positive(allow_zero=True),
        "process_force": bad_array([0.0, 0.0, 0.0]) + [None],
        "process_ripple_hz": bad_positive(allow_zero=True), "process_start": bad_real(),
        "plan_to_force_limits": [1, "yes", None], "commissioned": [1, "yes", None]})
    from visalign_opt.loop.commissioning import calibrate_stage_size
    from visalign_opt.scenarios import commission

    plate = build_setup(Scenario(dx=0.0, dy=0.0, dphi=0.0), "qp4")
    yield from slots("loop", "calibrate_stage_size", lambda **k: calibrate_stage_size(**k),
                     {"plant": plate.plant, "rig": plate.scene, "controller": plate.controller,
                      "plan": plate.plan, "looks": 1}, {
                         "rotation": bad_positive() + [0.06], "looks": bad_int(1, 100),
                         "plan": [None, 5], "dt": bad_positive(), "settle_timeout": ["x"]},
                     optional=("dt",))
    yield from slots("scenarios", "commission", lambda s: commission(s), {"s": Scenario()},
                     {"s": [None, "nominal", Scenario().to_dict()]})
    from visalign_opt.worlds import FAMILIES, family_worlds, paper_world

    yield from slots("scenarios", "paper_world", lambda seed: paper_world(seed), {"seed": 0},
                     {"seed": bad_seed()})
    yield from slots("scenarios", "family_worlds", lambda **k: family_worlds(**k),
                     {"family": FAMILIES["geometry"], "n_random": 1, "seed": 0},
                     {"family": [None, "geometry", 1], "n_random": bad_int(0),
                      "seed": bad_seed()})
    yield from slots("scenarios", "random_scenarios", lambda **k: random_scenarios(**k),
                     {"n": 2, "seed": 0}, {"n": bad_int(0), "seed": bad_seed()})
    yield from slots("scenarios", "recipe", lambda name: recipe(name), {"name": "qp4"},
                     {"name": ["qp5", None, 4, ["qp4"]]})
    yield from slots("scenarios", "plant_params", lambda **k: plant_params(**k),
                     {"scenario": Scenario(), "controller": "qp4"},
                     {"scenario": [None, {}, "nominal"], "controller": ["x", None]})
    yield from slots("scenarios", "build_setup", lambda **k: build_setup(**k),
                     {"scenario": Scenario(), "controller": "qp4"},
                     {"scenario": [None, valid_scenario], "controller": ["pid9"],
                      "dt": bad_positive() + [1.0]}, optional=("dt",))
    yield from slots("scenarios", "make_controller", lambda **k: make_controller(**k),
                     {"name": "pid4", "stage": setup.stage, "params": setup.params, "dt": 1e-3},
                     {"name": ["x"], "stage": [None, "s"], "params": [None, {}],
                      "dt": bad_positive() + [1.0], "preload": bad_real()})
    yield from slots("scenarios", "run_scenario", lambda **k: run_scenario(**k),
                     {"scenario": Scenario(), "controller": "pid4"},
                     {"scenario": [None, valid_scenario], "controller": ["x", None],
                      "max_cycles": bad_int(1, 1000), "final_hold": bad_real() + [-1.0, 1e9],
                      "tolerance": ["t", 1.0]}, optional=("final_hold",))
    yield from slots("scenarios", "marks_in_view", lambda **k: marks_in_view(**k),
                     {"scenario": Scenario()}, {"scenario": [None, {}],
                                                "marks": bad_array([[0.0, 0.0], [1.0, 0.0]],
                                                                   rows=True)},
                     optional=("marks",))
    yield from slots("scenarios", "LoopTuning", lambda **k: LoopTuning(**k), {}, {
        "final_hold": bad_real() + [-1.0], "qp_rest_window": bad_positive(),
        "delay": [2, -1, True, 0.5, "1"],
        "fast_limits": [(1, 2), "abc", (1, 2, nan), (1, 2, -3)], "tolerance": [None, 1.0]})
    yield Case("scenarios", "run_scenario(beyond the stroke)", lambda: run_scenario(
        Scenario("far", dx=2.5e-3, dphi=7e-3), "pid4", final_hold=0.0)[1], "any")
    yield Case("scenarios", "random_scenarios(0)", lambda: random_scenarios(0), "any")
    yield from slots("metrics", "sweep_task", lambda item: sweep_task(item),
                     {"item": (valid_scenario, "qp4")},
                     {"item": [None, (), (valid_scenario,), ({"dx": "1"}, "qp4"),
                               ({"nope": 1}, "qp4"), (valid_scenario, "zz"), "ab",
                               ([1, 2], "qp4")]})
    row = {"controller": "qp4", "success": True, "tact_s": 0.3, "cycles": 1}
    yield from slots("metrics", "summarise", lambda rows: summarise(rows), {"rows": [row]}, {
        "rows": [None, "rows", [None], [{"controller": "qp4"}],
                 [{**row, "tact_s": nan}], [{**row, "success": "yes"}],
                 [{**row, "cycles": "x"}], [{**row, "hold_final_internal_N": inf}]]})
    yield Case("metrics", "summarise(no success)", lambda: summarise([{**row, "success": False}]),
               "any")
    yield Case("metrics", "summarise([])", lambda: summarise([]), "any")
    sweep_path = tmp / "sweep.jsonl"
    yield from slots("sweep", "run_sweep", lambda **k: run_sweep(**k), {
        "task": _square, "items": [1, 2], "keys": ["a", "b"], "results_path": str(sweep_path),
        "n_jobs": 1, "progress": False}, {
        "task": [None, 5], "items": [None, 5, [1]], "keys": [["a", "a"], [1, 2], "ab", None],
        "n_jobs": bad_int() + [0], "backend": ["nope", 5, ["loky"], "dask"],
        "results_path": bad_paths(tmp), "progress": ["yes"], "scheduler": ["", 5, ["local"]],
        "n_workers": [0, -1, "2", 2.5]})
    from visalign_opt.sweep import read_parquet, write_parquet

    yield from slots("sweep", "write_parquet", lambda **k: write_parquet(**k),
                     {"rows": [{"a": 1}], "path": str(tmp / "rows.parquet")}, {
                         "rows": [None, "rows", [1, 2], {"a": 1}, [{"a": 1}, {"a": "x"}]],
                         "path": bad_paths(tmp) + [str(tmp / "rows.csv")]})
    yield from slots("sweep", "read_parquet", lambda p: read_parquet(p),
                     {"p": str(tmp / "rows.parquet")}, {"p": [None, 5, str(tmp),
                                                             str(tmp / "no.parquet")]})
    corrupt = tmp / "corrupt.jsonl"
    corrupt.write_bytes(b'{"key": "a", "y": 1}\n[1, 2]\n"text"\n\xff\xfe garbage\n{"key": [1]}\n'
                        b'{"key": "b"')
    yield Case("sweep", "load_results(corrupt file)", lambda: load_results(corrupt), "any")
    yield Case("sweep", "run_sweep(corrupt file)", lambda: run_sweep(
        _square, [1, 2], ["a", "b"], results_path=corrupt, progress=False), "any")
    yield from slots("sweep", "load_results", lambda p: load_results(p), {"p": str(corrupt)},
                     {"p": [None, 5, str(tmp)]})


def _square(x: Any) -> dict[str, Any]:
    return {"x": x, "y": x * x}


def source_cases(tmp: Path) -> Iterator[Case]:
    """Frame sources: folders, videos, URLs and camera indices."""
    from visalign_opt.vision.sources import detect_frames, frame_source

    (tmp / "src_empty").mkdir(exist_ok=True)
    (tmp / "src_junk.avi").write_bytes(os.urandom(500))
    yield from slots("vision", "frame_source", lambda **k: frame_source(**k),
                     {"source": str(tmp)}, {
                         "source": [None, True, 3.5, [1], str(tmp / "src_empty"),
                                    str(tmp / "src_junk.avi"), str(tmp / "none.mp4"), "97",
                                    str(tmp / "x.txt")],
                         "fps": bad_positive()})
    yield from slots("vision", "detect_frames", lambda **k: list(detect_frames([], **k)), {},
                     {"workers": bad_int(1, 256)}, optional=("workers",))


def record_cases(tmp: Path) -> Iterator[Case]:
    """Recorded runs (align's record=, load_run, replay_run) and the SourceRig."""
    import json

    from visalign_opt.loop import align, load_run, replay_run
    from visalign_opt.scenarios import Scenario, build_setup
    from visalign_opt.vision import SourceRig

    setup = build_setup(Scenario(), "pid4")
    valid = {"plant": setup.plant, "scene": setup.scene, "controller": setup.controller,
             "plan": setup.plan, "max_cycles": 1}
    (tmp / "rec_full").mkdir(exist_ok=True)
    (tmp / "rec_full" / "x").write_text("x")
    yield from slots("loop", "align[record]", lambda **k: align(**k), valid, {
        "record": [p for p in bad_paths(tmp, kind="dir") if p is not None]
        + [str(tmp / "rec_full"), 5, b"x"]})
    run = tmp / "rec_run"
    if not run.exists():
        align(**{**valid, "plant": build_setup(Scenario(), "pid4").plant}, record=run)
    broken = []
    for k, text in enumerate(("", "[]", "{not json", json.dumps({"format": "visalign-run"}),
                              json.dumps({"format": "visalign-run", "version": 1}),
                              (run / "run.json").read_text().replace('"cameras"', '"camz"'))):
        (tmp / f"rec_bad{k}").mkdir(exist_ok=True)
        (tmp / f"rec_bad{k}" / "run.json").write_text(text)
        broken.append(str(tmp / f"rec_bad{k}"))
    yield from slots("loop", "load_run", lambda **k: load_run(**k), {"path": str(run)},
                     {"path": [None, 5, b"run", "", "bad\0name", str(tmp / "nothing"), str(tmp),
                               *broken]})
    yield from slots("loop", "replay_run", lambda **k: replay_run(**k), {"run": str(run)},
                     {"run": [None, 5, *broken], "tolerance": bad_positive(allow_zero=True),
                      "detector": [5, "x", [print], [print] * 3]}, optional=("detector",))
    scene = setup.scene
    folders = [str(run / "frames" / "camera-1"), str(run / "frames" / "camera-2")]
    yield from slots("vision", "SourceRig", lambda **k: SourceRig(**k),
                     {"cameras": scene.cameras, "specs": scene.specs, "sources": folders}, {
                         "cameras": [None, [1, 2], "cam", scene.cameras[:1]],
                         "specs": [None, [1, 2], scene.specs[:1]],
                         "sources": [None, "ab", folders[:1], [str(tmp / "none"), folders[1]],
                                     [3.5, 4.5], [[1], [2]]],
                         "truth": [5, "x"], "fps": bad_positive()}, optional=("truth",))


def stick_slip_cases() -> Iterator[Case]:
    """The stick-slip counter."""
    from visalign_opt.stick_slip import stick_slip

    t = np.arange(20) * 1e-3
    yield from slots("analysis", "stick_slip", lambda **k: stick_slip(**k),
                     {"t": t, "reference": np.zeros(20), "encoder": np.zeros(20)}, {
                         "t": bad_array(t) + [t[::-1], np.zeros(20), t[:1]],
                         "reference": bad_array(np.zeros(20)) + [np.zeros(3)],
                         "encoder": bad_array(np.zeros(20)) + [np.zeros(21)],
                         "min_stick": bad_positive(), "count": bad_positive()})


def reporting_cases(tmp: Path) -> Iterator[Case]:
    """Tables, JSON, figures and the HTML report."""
    from visalign_opt.reporting import (
        markdown_table,
        plot_internal_force,
        plot_joints,
        plot_misalignment,
        summary_us,
        time_calls,
        write_json,
        write_report,
    )
    from visalign_opt.scenarios import Scenario, run_scenario

    result, _ = run_scenario(Scenario(), "pid4", final_hold=0.0, keep_images=True)
    yield from slots("reporting", "write_json", lambda **k: write_json(**k),
                     {"path": str(tmp / "r.json"), "results": {"a": 1}},
                     {"path": [p for p in bad_paths(tmp) if p not in ("", None)] + [str(tmp)],
                      "results": [None, [1], "x"]})
    yield Case("reporting", "write_json(NaN values)", lambda: write_json(
        tmp / "nan.json", {"a": nan, "b": np.array([1.0, inf])}), "any")
    yield from slots("reporting", "markdown_table", lambda **k: markdown_table(**k),
                     {"rows": [{"a": 1}], "columns": ["a"]},
                     {"rows": [None, "rows", [1, 2], [None]], "columns": [None, [1], "a"],
                      "headers": [["a", "b"], 5]})
    yield from slots("reporting", "time_calls", lambda **k: time_calls(**k),
                     {"fn": lambda: None, "repeats": 2},
                     {"fn": [None, 5], "repeats": bad_int(1), "warmup": bad_int(0)})
    yield from slots("reporting", "summary_us", lambda s: summary_us(s), {"s": [1e-6]},
                     {"s": bad_array([1e-6, 2e-6], rows=True)})
    for name, fn in (("plot_misalignment", lambda p: plot_misalignment({"r": result}, p)),
                     ("plot_joints", lambda p: plot_joints(result, p)),
                     ("plot_internal_force", lambda p: plot_internal_force({"r": result}, p))):
        yield from slots("reporting", name, lambda fn=fn, p=None: fn(p), {},
                         {"p": bad_paths(tmp)[:3] + [str(tmp / "figure.xyz"), None]})
    yield from slots("reporting", "write_report", lambda **k: write_report(**k),
                     {"results": {"r": result}, "out_dir": str(tmp / "report")},
                     {"out_dir": bad_paths(tmp, kind="dir"), "results": [{}, None, [result]]})


# -- control/ and the loop functions of loop/align.py --------------------------------------------
#   control/allocation: RedundantAllocator(...), .allocate(wrench, internal_target, q, qd),
#       allocate(...), and the contradictory-stroke-rows problem (must not be found=True);
#   control/controllers: the three controllers' constructors and .step(t, encoders): a wrong
#       type is a library error, a non-finite or out-of-range value a fault (zero force);
#   control/trajectory: quintic_trajectory, KinematicLimits, TrajectoryPlanner.plan;
#   loop/align.py: track, run_from_rest, hold_pose (align() itself: see loop_cases).
def allocator_cases() -> Iterator[Case]:
    """The allocator with each backend, its constructor and the one-off ``allocate``."""
    from visalign_opt import Pose2D, paper_stage
    from visalign_opt.control.allocation import RedundantAllocator, allocate
    from visalign_opt.params import PlantParams

    stage, params = paper_stage(), PlantParams()
    for backend in ("daqp", "osqp", "active-set"):
        alloc = RedundantAllocator(stage, params, backend=backend)
        yield from slots("control", f"RedundantAllocator[{backend}].allocate",
                         lambda a=alloc, **k: a.allocate(Pose2D(), **k),
                         {"wrench": [1.0, 0.0, 0.0]},
                         {"wrench": bad_array([1.0, 0.0, 0.0]),
                          "internal_target": bad_real(),
                          "q": bad_array([0.0] * 4)}, optional=("q",))

        def past_stroke(a: Any = alloc) -> Any:
            q = np.full(4, stage.stroke + 0.1) * np.array([1, -1, 1, -1])
            return a.allocate(Pose2D(), [50.0, 0.0, 0.0], q=q, qd=np.zeros(4))

        yield Case("control", f"RedundantAllocator[{backend}] joints 0.1 m past stroke",
                   past_stroke, "any",
                   check=lambda r: "found=True on contradictory rows" if r.found else None)
    yield from slots("control", "allocate", lambda **k: allocate(stage, Pose2D(), **k),
                     {"wrench": [1.0, 0.0, 0.0]},
                     {"wrench": [[1 + 1j, 0, 0], [nan, 0, 0]], "backend": ["nope", 5]})
    yield from slots("control", "RedundantAllocator", lambda **k: RedundantAllocator(
        stage, params, **k), {}, {"dt": bad_positive(), "reserve": bad_positive(
            allow_zero=True) + [1e9], "failed": [("Q",), (0, 1), "UV", 9, None, 1.5, b"X",
                                                 {"X": 1}]})


def _nonfinite_real(v: Any) -> bool:
    """A real number that is NaN or inf (a sensor value, not a wrong type)."""
    return isinstance(v, float) and not math.isfinite(v)


def controller_cases() -> Iterator[Case]:
    """``step(t, encoders)`` of each controller, fresh from ``reset``, and the constructors.

    A wrong type (strings, bools, complex, lists for ``t``; non-numeric or misshapen
    encoders) must raise; a non-finite time or reading, or one beyond the stroke, is a fault:
    the result must be zero force with ``fault`` set (strict: :class:`ControlError`).
    """
    from visalign_opt import Pose2D, paper_stage
    from visalign_opt.control.controllers import FourAxisPID, RedundantQPController, ThreeAxisPID
    from visalign_opt.control.reference import HoldReference
    from visalign_opt.exceptions import ControlError
    from visalign_opt.params import PlantParams

    stage, params = paper_stage(), PlantParams()
    ref = HoldReference(stage, Pose2D())
    bad_t = [v for v in bad_real() if not _nonfinite_real(v)]
    fault_t = [v for v in bad_real() if _nonfinite_real(v)]
    bad_enc = bad_array([0.0] * 4) + [np.full(4, 0.1)]
    fault_enc = [v for v in bad_enc if isinstance(v, np.ndarray) and v.dtype == np.float64
                 and v.shape == (4,)]
    wrong_enc = [v for v in bad_enc if not any(v is f for f in fault_enc)]
    for cls in (RedundantQPController, FourAxisPID, ThreeAxisPID):
        ctrl = cls(stage, params, 1e-3)

        def step(c: Any = ctrl, **k: Any) -> Any:
            c.reset(ref, np.zeros(4))
            return c.step(**k)

        def safe_stop(u: Any, c: Any = ctrl) -> str | None:
            if c.fault is None:
                return "no fault"
            return None if np.array_equal(u, np.zeros(4)) else f"fault but force {u}"

        name = f"{cls.__name__}.step"
        valid = {"t": 0.001, "encoders": np.zeros(4)}
        yield from slots("control", name, step, valid, {"encoders": wrong_enc, "t": bad_t})
        for slot, values in (("encoders", fault_enc), ("t", fault_t)):
            for v in values:
                yield Case("control", f"{name}({slot}={_short(v)}) fault",
                           lambda s=slot, v=v, f=step, ok=valid: f(**{**ok, s: v}), "any",
                           check=safe_stop)
        strict = cls(stage, params, 1e-3)
        strict.raise_on_fault = True

        def strict_step(c: Any = strict) -> Any:
            c.reset(ref, np.zeros(4))
            return c.step(0.001, np.full(4, nan))

        def raises_control_error(c: Any = strict) -> Any:
            try:
                return strict_step(c)
            except ControlError:
                return None

        yield Case("control", f"{name}(NaN encoders, raise_on_fault) raises ControlError",
                   raises_control_error, "any",
                   check=lambda r: "no ControlError" if r is not None else None)
        yield Case("control", f"{name} before reset", lambda c=cls: c(stage, params, 1e-3).step(
            0.001, np.zeros(4)))
        yield from slots("control", cls.__name__, lambda c=cls, **k: c(stage, params, **k),
                         {}, {"dt": bad_positive(), "rest_window": bad_positive(),
                              "delay": [2, -1, 0.5, "1", True], "tuning": ["fast", 1.0, {}],
                              "settle_max": bad_real() + [-1.0]})


def trajectory_cases() -> Iterator[Case]:
    """The paper's quintic, the kinematic limits and the planner's ``plan``."""
    from visalign_opt import Pose2D, paper_stage
    from visalign_opt.control.trajectory import (
        KinematicLimits,
        TrajectoryPlanner,
        quintic_trajectory,
    )

    stage = paper_stage()
    yield from slots("control", "quintic_trajectory", lambda **k: quintic_trajectory(
        stage, Pose2D(), **k), {"p1": Pose2D(1e-4, 0, 0), "duration": 0.5},
        {"duration": bad_positive() + [1e12, 3601.0], "p1": [None, [1, 2, 3], "x"]})
    yield from slots("control", "KinematicLimits", lambda **k: KinematicLimits(**k), {}, {
        "velocity": bad_positive() + [[0.05] * 3, [0.05, 0.05, 0.05, -1.0]],
        "acceleration": bad_positive(), "jerk": bad_positive()})
    plan = TrajectoryPlanner(stage, KinematicLimits()).plan
    yield from slots("control", "TrajectoryPlanner.plan", lambda **k: plan(Pose2D(), **k),
                     {"p1": Pose2D(1e-4, 0.0, 0.0)},
                     {"p1": [None, [1e-4, 0, 0], "x", Pose2D(1.0, 0.0, 0.0)],
                      "duration": bad_positive() + [1e12]}, optional=("duration",))
    yield from slots("control", "TrajectoryPlanner.plan[no move]",
                     lambda **k: plan(Pose2D(), Pose2D(), **k), {},
                     {"duration": bad_positive()}, optional=("duration",))
    yield from slots("control", "TrajectoryPlanner", lambda **k: TrajectoryPlanner(
        stage, KinematicLimits(), **k), {}, {"duration": [nan, -1.0, "1", 1e12],
                                             "max_iterations": [0, 1.5, "3", True]},
        optional=("duration",))


def loop_function_cases() -> Iterator[Case]:
    """``track``, ``run_from_rest`` and ``hold_pose`` of ``loop/align.py``."""
    from visalign_opt import Pose2D, paper_stage
    from visalign_opt.control.controllers import FourAxisPID
    from visalign_opt.control.reference import HoldReference
    from visalign_opt.loop import hold_pose, run_from_rest, track
    from visalign_opt.params import PlantParams
    from visalign_opt.sim.plant import StagePlant

    stage = paper_stage()
    plant, ctrl = StagePlant(), FourAxisPID(stage, PlantParams(), 1e-3)
    ref = HoldReference(stage, Pose2D())
    yield from slots("loop", "track", lambda **k: track(plant, ctrl, **k),
                     {"reference": ref, "dt": 1e-3, "timeout": 0.01},
                     {"dt": bad_positive(), "timeout": bad_real() + [-1.0],
                      "reference": [None, 5]})
    yield from slots("loop", "run_from_rest", lambda **k: run_from_rest(plant, ctrl, ref, **k),
                     {"t_end": 0.01}, {"t_end": bad_real() + [-1.0], "dt": bad_positive()},
                     optional=("dt",))  # dt=None: the controller's period
    yield from slots("loop", "hold_pose", lambda **k: hold_pose(plant, ctrl, **k),
                     {"pose": Pose2D(), "dt": 1e-3, "duration": 0.01},
                     {"duration": bad_real() + [-1.0], "pose": [None, (0, 0, 0)]})


# -- the command line ------------------------------------------------------------------------------
def _captured(fn: Callable[[], Any]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = fn()
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    return int(code or 0), out.getvalue(), err.getvalue()


_SCRIPTS: dict[str, Any] = {}


def _script(rel: str) -> Any:
    """The module of ``experiments/NAME.py`` or ``benchmarks/NAME.py`` (loaded once)."""
    if rel not in _SCRIPTS:
        path = ROOT / rel
        if str(path.parent) not in sys.path:
            sys.path.insert(0, str(path.parent))
        spec = importlib.util.spec_from_file_location(f"_fuzz_{path.stem}", path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
        _SCRIPTS[rel] = module
    return _SCRIPTS[rel]


def cli(argv: list[str], codes: tuple[int, ...] = (2,), *, script: str | None = None,
        area: str = "cli") -> Case:
    """An in-process command line: ``visalign ARGV`` or ``script``'s ``main(ARGV)``."""
    def call() -> tuple[int, str, str]:
        if script is None:
            from visalign_opt.cli import main
        else:
            main = _script(script).main
        return _captured(lambda: main(argv))

    name = "visalign" if script is None else Path(script).name
    return Case(area, f"{name} {' '.join(argv)}"[:120], call, "cli", codes=codes,
                debug="--debug" in argv)


def cli_cases(tmp: Path) -> Iterator[Case]:
    """Bad arguments for every subcommand and script, and unwritable output paths."""
    from visalign_opt.vision import MarkSpec, render_marks
    from visalign_opt.vision.imageio import write_image

    img, _ = render_marks(MarkSpec(), circle=(250.0, 240.0), cross=(420.0, 240.0), rng=0)
    good = tmp / "cli_good.png"
    write_image(good, img)
    blank = tmp / "cli_blank.png"
    write_image(blank, np.full((480, 640), 180, np.uint8))
    junk = tmp / "cli_junk.png"
    junk.write_bytes(os.urandom(300))
    out_files = bad_paths(tmp)
    files = [p for p in out_files if isinstance(p, str) and p and "\0" not in p]
    dirs = [p for p in bad_paths(tmp, kind="dir") if isinstance(p, str) and p and "\0" not in p]
    bad_numbers = ["nan", "inf", "-inf", "abc", "", "1e400", "0x10"]

    yield cli([], (2,))
    yield cli(["frobnicate"])
    yield cli(["--no-such-flag"])
    # detect
    for path in (str(tmp / "missing.png"), str(junk), str(tmp), str(tmp / "x.jpg"), ""):
        yield cli(["detect", path])
    yield cli(["detect", str(blank)], (1,))
    rgba = tmp / "cli_rgba.png"
    write_image(rgba, np.dstack([img] * 4))
    yield cli(["detect", str(rgba)], (0, 1))
    deep = tmp / "cli_16.tif"
    write_image(deep, img.astype(np.uint16) * 257)
    yield cli(["detect", str(deep), "--json"], (0, 1))
    for name, data in (("trunc.png", good.read_bytes()[:300]), ("zero.bmp", b""),
                       ("text.tiff", b"II*\0" + os.urandom(100))):
        (tmp / name).write_bytes(data)
        yield cli(["detect", str(tmp / name)])
    yield cli(["detect", str(good), "--json"], (0,))
    for flag, values in (("--method", ["best", ""]), ("--pitch-um", bad_numbers + ["-1", "0"]),
                         ("--polarity", ["grey"]),
                         ("--overlay", files + [str(tmp / "o.jpg"), str(tmp / "ov")])):
        for v in values:
            yield cli(["detect", str(good), flag, v])
    yield cli(["detect", str(junk), "--debug"])
    empty = tmp / "cli_empty_folder"
    empty.mkdir(exist_ok=True)
    frames_dir = tmp / "cli_frames"
    frames_dir.mkdir(exist_ok=True)
    write_image(frames_dir / "f0.png", img)
    write_image(frames_dir / "f1.png", np.full((480, 640), 180, np.uint8))
    (tmp / "cli_junk.avi").write_bytes(os.urandom(300))
    for source in (str(empty), str(tmp / "cli_junk.avi"), str(tmp / "missing.mkv"), "99"):
        yield cli(["detect", source])
    yield cli(["detect", str(frames_dir), "--json"], (1,))  # one frame without marks
    yield cli(["detect", str(frames_dir), "--overlay", str(tmp / "ov.png")])
    yield cli(["--debug", "detect", str(junk)])
    # align
    for flag, values in (("--dx-um", bad_numbers), ("--dphi-urad", ["nan", "x"]),
                         ("--max-cycles", ["0", "-1", "1.5", "x", "5000"]),
                         ("--seed", ["-1", "1.5", str(2**70), "x"]),
                         ("--friction-scale", ["0", "-1", "nan"]), ("--backlash-um", ["-1"]),
                         ("--preload", ["nan", "inf"]), ("--controller", ["qp9", ""]),
                         ("--json", files)):
        for v in values:
            yield cli(["align", flag, v])
    yield cli(["align", "--dx-um", "1e9"], (1,))
    for v in dirs:  # a new folder under a file, or the file itself
        yield cli(["align", "--max-cycles", "1", "--record", v])
    for v in ("", str(tmp), str(tmp / "missing"), str(good)):
        yield cli(["replay", v])
    for v in bad_numbers + ["-1"]:
        yield cli(["replay", str(tmp), "--tolerance", v])
    yield cli(["align", "--dx-um", "2500", "--dphi-urad", "7000"], (1,))
    # compare, demo, bench
    for v in files:
        yield cli(["compare", "--fast", "--json", v])
    for v in dirs:
        yield cli(["compare", "--fast", "--plots", v])
        yield cli(["demo", "--out", v])
    for v in ("mars", "", "Paper"):
        yield cli(["demo", "--world", v])
        yield cli(["compare", "--family", v])
    yield cli(["bench", "nope"])
    for v in files:
        yield cli(["bench", "kinematics", "--json", v])
    # the scripts, in process
    for script in sorted(f"experiments/{p.name}" for p in (ROOT / "experiments").glob("*.py")):
        yield cli(["--no-such-flag"], script=script)
        for v in files[:4]:
            yield cli(["--json", v], script=script)
    mc = "experiments/monte_carlo.py"
    for flag, values in (("--n", ["-5", "0", "x", "1.5", "nan"]),
                         ("--n-jobs", ["0", "x", "1.5", "-5000"]),
                         ("--backend", ["nope", "", "dask"]),
                         ("--seed", ["-1", "x", str(2**70)]),
                         ("--scheduler", ["", "tcp://127.0.0.1:9"]), ("--n-workers", ["0", "x"]),
                         ("--results", files), ("--controllers", ["qp9"])):
        for v in values:
            yield cli([flag, v], script=mc)
    for v in dirs:
        yield cli(["--plots", v], script="experiments/paper_fig14.py")
    for flag, values in (("--seeds", ["0", "-1", "x", "1.5"]), ("--n-jobs", ["0", "x"])):
        for v in values:
            yield cli([flag, v], script="experiments/paper_fig14.py")
    fourth = "experiments/fourth_axis.py"
    for flag, values in (("--worlds", ["0", "-1", "x"]), ("--families", ["nope"]),
                         ("--n-jobs", ["0", "x"]), ("--md", files)):
        for v in values:
            yield cli([flag, v], script=fourth)
    for path in sorted((ROOT / "benchmarks").glob("*.py")):  # every benchmark, this one too
        if path.name.startswith("_"):
            continue
        script = f"benchmarks/{path.name}"
        yield cli(["--no-such-flag"], script=script)
        for v in files[:5]:
            yield cli(["--json", v], script=script)


def subprocess_cases(tmp: Path) -> Iterator[Case]:
    """A few real processes: the console entry point and scripts started by Python."""
    from visalign_opt.vision.imageio import write_image

    env = {**os.environ, "VISALIGN_FAST": "1", "MPLBACKEND": "Agg"}
    blocker = tmp / "a_file"
    blocker.write_text("x")
    # corrupt files through a real process: codecs print to the native stderr, which an
    # in-process run does not see
    write_image(tmp / "proc_good.png", np.full((64, 64), 128, np.uint8))
    png = (tmp / "proc_good.png").read_bytes()
    (tmp / "proc_trunc.png").write_bytes(png[: len(png) // 2])
    (tmp / "proc_bad.tiff").write_bytes(b"II*\0" + bytes(range(256)) * 2)
    runs = [
        ([sys.executable, "-m", "visalign_opt.cli", "detect", str(tmp / "proc_trunc.png")], (2,)),
        ([sys.executable, "-m", "visalign_opt.cli", "detect", str(tmp / "proc_bad.tiff")], (2,)),
        ([sys.executable, "-m", "visalign_opt.cli", "detect", str(tmp / "none.png")], (2,)),
        ([sys.executable, "-m", "visalign_opt.cli", "align", "--json", str(blocker / "m.json")],
         (2,)),
        ([sys.executable, "-m", "visalign_opt.cli", "align", "--seed", "-1"], (2,)),
        ([sys.executable, str(ROOT / "experiments" / "monte_carlo.py"), "--n", "-5"], (2,)),
        ([sys.executable, str(ROOT / "experiments" / "monte_carlo.py"), "--n-jobs", "0"], (2,)),
        ([sys.executable, str(ROOT / "experiments" / "monte_carlo.py"), "--backend", "nope"],
         (2,)),
        ([sys.executable, str(ROOT / "benchmarks" / "kinematics.py"), "--json", str(tmp)], (2,)),
        ([sys.executable, "-m", "visalign_opt.cli", "detect", str(tmp), "--debug"], (2,)),
    ]
    console = shutil.which("visalign")
    if console:  # the installed console script
        runs.append(([console, "align", "--max-cycles", "0"], (2,)))
    for argv, codes in runs:
        def call(argv: list[str] = argv) -> tuple[int, str, str]:
            proc = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=tmp,
                                  timeout=120)
            return proc.returncode, proc.stdout, proc.stderr

        label = " ".join(Path(a).name if a.startswith("/") else a for a in argv)
        yield Case("subprocess", label[:120], call, "cli", codes=codes, debug="--debug" in argv)


# -- generated from the signatures ----------------------------------------------------------------
def signature_cases(tmp: Path) -> tuple[list[Case], dict[str, Any]]:
    """The cases :mod:`_signatures` derives from the public signatures, and its coverage."""
    from _signatures import Pool, generate

    generated, coverage = generate(Pool(tmp))
    coverage["broken"] = {k: v.replace(str(tmp), "TMP") for k, v in coverage["broken"].items()}
    cases = [Case("signature", f"{g.entry}({g.parameter}={g.bad.label})", g.call, g.bad.expect,
                  check=g.check, kind=g.bad.kind) for g in generated]
    return cases, coverage


# -- the run ---------------------------------------------------------------------------------------
def all_cases(tmp: Path, rng: np.random.Generator, fast: bool,
              part: str = "all") -> tuple[list[Case], dict[str, Any]]:
    """Every case, in a fixed order (``fast``: every fourth, and no real processes).

    ``part``: ``"all"``, ``"hand"`` (the hand-made cases) or ``"signature"`` (the generated
    ones). Returns the cases and the signature coverage report (empty without them).
    """
    cases: list[Case] = []
    coverage: dict[str, Any] = {}
    if part in ("all", "hand"):
        cases += list(api_cases(tmp, rng)) + list(cli_cases(tmp))
    if part in ("all", "signature"):
        generated, coverage = signature_cases(tmp)
        cases += generated
    if fast:
        cases = cases[::4]
    elif part in ("all", "hand"):
        cases += list(subprocess_cases(tmp))
    return cases, coverage


def summarise_runs(runs: list[tuple[Case, str, str, float]], tmp: str = "") -> dict[str, Any]:
    """Counts per category (all and per area) and the failures.

    ``tmp``, the scratch folder of the run, is written as ``TMP`` in the labels.
    """

    def clean(text: str) -> str:
        return text.replace(tmp, "TMP") if tmp else text

    def counts(selected: list[tuple[Case, str, str, float]]) -> dict[str, int]:
        out = dict.fromkeys(CATEGORIES, 0)
        for _, cat, _, _ in selected:
            out[cat] += 1
        return out

    areas = sorted({r[0].area for r in runs})
    by_area = {a: counts([r for r in runs if r[0].area == a]) for a in areas}
    failures = [{"area": c.area, "label": clean(c.label), "category": cat,
                 "detail": clean(detail), "seconds": round(t, 3)}
                for c, cat, detail, t in runs if cat != HANDLED]
    generated = [r for r in runs if r[0].kind]
    by_kind = {k: counts([r for r in generated if r[0].kind == k])
               for k in sorted({r[0].kind for r in generated})}
    by_entry = {e: counts([r for r in generated if _entry(r[0]) == e])
                for e in sorted({_entry(r[0]) for r in generated})}
    return {"counts": counts(runs), "by_area": by_area, "n_target": len(runs),
            "signature": {"n": len(generated), "by_kind": by_kind, "by_entry": by_entry},
            "failures": failures,
            "slowest": sorted(({"label": clean(c.label), "seconds": round(t, 3)}
                               for c, _, _, t in runs), key=lambda d: -d["seconds"])[:5]}


def _entry(case: Case) -> str:
    """The entry point of a generated case (its label up to the parenthesis)."""
    return case.label.split("(", 1)[0]


@cli_main("fuzz.py")
def main(argv: list[str] | None = None) -> int:
    """Run the fuzz cases, print the table, write JSON; exit 1 unless the target is met."""
    import argparse

    extra = argparse.ArgumentParser(add_help=False)
    extra.add_argument("--seed", type=int, default=0)
    extra.add_argument("--part", choices=("all", "hand", "signature"), default="all")
    known, rest = extra.parse_known_args(argv)
    args = parse_args(__doc__.splitlines()[0] if __doc__ else "", rest,
                      default_json=DEFAULT_JSON)
    if known.seed < 0:
        raise SystemExit(f"fuzz.py: error: argument --seed: must be >= 0, got {known.seed}")
    rng = np.random.default_rng(known.seed)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="visalign_fuzz_") as folder:
        tmp = Path(folder)
        cases, coverage = all_cases(tmp, rng, args.fast, known.part)
        runs = []
        for case in cases:
            cat, detail, seconds = run_case(case)
            runs.append((case, cat, detail, seconds))
    elapsed = time.perf_counter() - t0
    result = summarise_runs(runs, str(tmp))
    rows = [{"area": a, **c} for a, c in result["by_area"].items()]
    rows.append({"area": "**all**", **result["counts"]})
    print(f"## Fuzz run: {result['n_target']} inputs (seed {known.seed}"
          f"{', fast' if args.fast else ''}, {elapsed:.0f} s)\n")
    print(markdown_table(rows, ["area", *CATEGORIES]))
    sig = result["signature"]
    if sig["n"]:
        print(f"\n## Generated from the signatures: {sig['n']} inputs over "
              f"{len(sig['by_entry'])} entry points ({coverage.get('parameters', 0)} parameters)"
              "\n")
        print(markdown_table([{"kind": k, **c} for k, c in sig["by_kind"].items()],
                             ["kind", *CATEGORIES]))
        if coverage.get("broken"):
            print("\nEntries without a valid call (not fuzzed): "
                  + ", ".join(sorted(coverage["broken"])))
    if result["failures"]:
        print("\n## Failures\n")
        print(markdown_table(result["failures"], ["area", "label", "category", "detail"]))
    met = all(result["counts"][c] == 0 for c in CATEGORIES if c != HANDLED)
    write_json(args.json or (FAST_JSON if args.fast else DEFAULT_JSON),
               {"benchmark": "fuzz", "seed": known.seed, "fast": args.fast,
                "elapsed_s": elapsed, "target_met": met, **result,
                "signature_coverage": coverage})
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
