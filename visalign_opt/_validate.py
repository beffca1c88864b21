"""Shared input validation: arrays with a named shape, real scalars in range, seeds, paths.

Every public entry point validates its arguments with these helpers *before* converting them,
so that a wrong type, dtype or value is refused with a library error that names the parameter
(:class:`~visalign_opt.exceptions.InputError` for arrays and paths,
:class:`~visalign_opt.exceptions.ParameterError` for scalars), never a numpy or Python error
from deep inside. The policy:

- arrays: integer or floating dtypes only; booleans, complex numbers, strings, ``None`` and
  other objects (which numpy would turn into an object array, or silently truncate) are
  refused; NaN and inf are refused unless the caller allows them; an empty array is refused
  unless the caller allows it;
- scalars: a real number (Python or numpy, or a 0-d real array); not a bool, a string, a
  complex number or ``None``;
- integers and seeds: an integral number (not a bool and not a float such as ``2.0``); a seed
  is ``None`` or an integer >= 0, a random generator a :class:`numpy.random.Generator` or seed;
- switches: a bool (see :func:`flag`); counts: an integer in a range (:func:`count`); times:
  a finite number (:func:`instant`);
- library objects: an instance of the expected class (:func:`as_instance`; the checks of
  the library's own types live beside them, below this module's importers and above it:
  ``stage.kinematics.as_stage``, ``params.as_plant_params``, ``pose.as_pose``,
  ``control.reference.as_reference``, ``control.trajectory.limits.as_limits``), so that a
  dict, None or another class is refused by name and not at its first attribute;
- output paths: checked before any work starts (see :func:`output_path`).
"""

from __future__ import annotations

import numbers
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import InputError, ParameterError

#: dtype kinds an array argument may have (signed, unsigned integers and floats)
NUMERIC_KINDS = "iuf"
_KIND_NAMES = {"b": "boolean", "c": "complex", "O": "object", "U": "string", "S": "bytes",
               "V": "structured", "M": "datetime", "m": "timedelta"}
#: the largest seed accepted (numpy takes larger ones, but nobody means them)
MAX_SEED = 2**63 - 1


def _describe(value: Any) -> str:
    """A short description of ``value`` for an error message (type and a clipped repr)."""
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(value).__name__} {text}"


def as_array(
    value: Any,
    name: str,
    shape: tuple[int | None, ...],
    *,
    dtype: type = float,
    finite: bool = True,
    allow_empty: bool = False,
) -> np.ndarray:
    """Return ``value`` as an array of the given shape, or raise :class:`InputError`.

    Args:
        value: an array or a (nested) sequence of real numbers.
        name: the parameter name used in the error message.
        shape: expected shape; ``None`` entries accept any length.
        dtype: the dtype to convert to (default float64).
        finite: reject NaN and inf.
        allow_empty: accept an array with no elements (a zero-length ``None`` axis).

    Raises:
        InputError: not numeric (bool, complex, string, object, ragged), wrong shape, empty or
            not finite.
    """
    if isinstance(value, np.ndarray):
        raw = value
    else:
        if value is None or isinstance(value, str | bytes | dict | set | frozenset):
            raise InputError(f"{name} must be an array of numbers, got {_describe(value)}",
                             name=name)
        try:
            raw = np.asarray(value)
        except (TypeError, ValueError, OverflowError) as err:  # ragged nesting, odd objects
            raise InputError(f"{name} must be an array of numbers, got {_describe(value)}",
                             name=name) from err
        if raw.dtype.kind in NUMERIC_KINDS and _holds_bool(value):  # numpy made them ints
            raise InputError(f"{name} must be real numbers (integer or float), got boolean "
                             f"values {_describe(value)}", name=name)
    if raw.dtype.kind == "O":
        raw = _plain_numbers(raw, value, name)
    kind = raw.dtype.kind
    if kind not in NUMERIC_KINDS:
        what = _KIND_NAMES.get(kind, str(raw.dtype))
        raise InputError(f"{name} must be real numbers (integer or float), got {what} values"
                         + (f" {_describe(value)}" if not isinstance(value, np.ndarray) else ""),
                         name=name)
    if raw.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, raw.shape, strict=True)
    ):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        if len(shape) == 1:
            want = want[:-1] + ",)"
        raise InputError(f"{name} must have shape {want}, got {raw.shape}", name=name)
    if raw.size == 0 and not allow_empty:
        raise InputError(f"{name} must not be empty, got shape {raw.shape}", name=name)
    arr: np.ndarray = raw if raw.dtype == dtype else raw.astype(dtype)
    if finite and not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {arr!r}", name=name)
    return arr


def as_numbers(value: Any, name: str, *, finite: bool = True) -> np.ndarray:
    """``value`` as a float array of any shape (a scalar, a vector, ...), else InputError."""
    if isinstance(value, np.ndarray) and value.dtype == float and (
            not finite or np.all(np.isfinite(value))):
        return value
    try:
        ndim = 0 if isinstance(value, str | bytes | dict) else np.ndim(value)
    except ValueError:  # ragged nesting
        ndim = 1
    return as_array(value, name, (None,) * ndim, finite=finite, allow_empty=True)


def _plain_numbers(raw: np.ndarray, value: Any, name: str) -> np.ndarray:
    """An object array of plain real numbers as float64 (anything else is refused)."""
    flat = raw.ravel()
    if all(isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_) for v in flat):
        try:
            return flat.astype(float).reshape(raw.shape)
        except OverflowError as err:  # an int beyond the float range
            raise InputError(f"{name} holds a number beyond the float range", name=name) from err
    what = "" if isinstance(value, np.ndarray) else f" {_describe(value)}"
    raise InputError(f"{name} must be real numbers (integer or float), got object values{what}",
                     name=name)


def _holds_bool(value: Any, depth: int = 0) -> bool:
    """True when a (nested) list or tuple holds a bool (numpy would convert it to 0 or 1)."""
    if isinstance(value, bool | np.bool_):
        return True
    if isinstance(value, list | tuple) and depth < 3:
        return any(_holds_bool(v, depth + 1) for v in value)
    if isinstance(value, np.ndarray):
        return value.dtype.kind == "b"
    return False


def as_points(value: Any, name: str, dim: int = 2) -> tuple[np.ndarray, bool]:
    """Points as an (N, dim) float array and whether a single point of shape (dim,) was given.

    No points (an empty list, or an array of shape (0, dim)) is valid: numpy's convention,
    empty in, empty out.

    Raises:
        InputError: not a finite (dim,) or (N, dim) array of real numbers.
    """
    if isinstance(value, list | tuple) and not value:
        return np.zeros((0, dim)), False
    if isinstance(value, np.ndarray) and value.ndim == 1:
        return as_array(value, name, (dim,)).reshape(1, dim), True
    if isinstance(value, list | tuple) and value and all(
            isinstance(v, numbers.Real) or (isinstance(v, np.ndarray) and v.ndim == 0)
            for v in value):
        return as_array(value, name, (dim,)).reshape(1, dim), True
    return as_array(value, name, (None, dim), allow_empty=True), False


def real(value: object, name: str) -> float:
    """Return ``value`` as a float if it is a real number, else raise :class:`ParameterError`.

    Python and numpy integers and floats and 0-d real arrays are accepted; bools, strings,
    complex numbers, ``None`` and everything else are refused. NaN and inf pass (see
    :func:`finite`).
    """
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in NUMERIC_KINDS:
        value = value[()]
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{name} must be a real number, got {_describe(value)}", name=name,
                             value=value)
    try:
        return float(value)
    except (OverflowError, TypeError, ValueError) as err:  # an int beyond the float range
        raise ParameterError(f"{name} is out of range, got {_describe(value)}", name=name,
                             value=value) from err


def finite(value: object, name: str) -> float:
    """Return ``value`` as a finite float (see :func:`real`), else raise ParameterError."""
    v = real(value, name)
    if not np.isfinite(v):
        raise ParameterError(f"{name} must be finite, got {value!r}", name=name, value=value)
    return v


def positive(value: object, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as float if it is finite and > 0 (or >= 0), else raise ParameterError."""
    v = real(value, name)
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ParameterError(f"{name} must be finite and {bound}, got {value!r}", name=name,
                             value=value)
    return v


def in_range(value: object, name: str, lo: float | None = None, hi: float | None = None, *,
             lo_open: bool = False, hi_open: bool = False) -> float:
    """Return ``value`` as a finite float within [lo, hi] (ends open if asked), else raise.

    Args:
        value: the number.
        name: the parameter name used in the error message.
        lo: lower bound, or None for none.
        hi: upper bound, or None for none.
        lo_open: the lower bound itself is excluded.
        hi_open: the upper bound itself is excluded.

    Raises:
        ParameterError: not a finite real number, or outside the range.
    """
    v = finite(value, name)
    low_ok = lo is None or (v > lo if lo_open else v >= lo)
    high_ok = hi is None or (v < hi if hi_open else v <= hi)
    if not (low_ok and high_ok):
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        span = (f"{left}{'-inf' if lo is None else f'{lo:g}'}, "
                f"{'inf' if hi is None else f'{hi:g}'}{right}")
        raise ParameterError(f"{name} must be in {span}, got {value!r}", name=name, value=value)
    return v


def integer(value: object, name: str, *, minimum: int | None = None,
            maximum: int | None = None) -> int:
    """Return ``value`` as an int if it is an integral number in range, else raise.

    Python and numpy integers (and 0-d integer arrays) are accepted; bools and floats (even
    ``2.0``) are refused.

    Raises:
        ParameterError: not an integer, or outside [minimum, maximum].
    """
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iu":
        value = value[()]
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise ParameterError(f"{name} must be an integer, got {_describe(value)}", name=name,
                             value=value)
    v = int(value)
    if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
        lo = "" if minimum is None else f">= {minimum}"
        hi = "" if maximum is None else f"<= {maximum}"
        raise ParameterError(f"{name} must be an integer {' and '.join(s for s in (lo, hi) if s)}"
                             f", got {value!r}", name=name, value=value)
    return v


def count(value: object, name: str, *, minimum: int = 1, maximum: int = 10**7) -> int:
    """A number of samples, steps or repetitions: an integer in [minimum, maximum].

    The upper bound keeps a count from asking for more memory than the machine has.
    """
    return integer(value, name, minimum=minimum, maximum=maximum)


def indices(value: object, name: str, n: int) -> tuple[int, ...]:
    """A non-empty sequence of distinct indices into ``n`` things (joints, axes), as a tuple.

    A list, a tuple or a 1-D array (integer, or object of plain integers) of integers in
    [0, n); floats such as ``1.0`` and bools are refused, as for :func:`integer`.
    """
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if not isinstance(value, list | tuple) or not value:
        raise ParameterError(f"{name} must be a non-empty sequence of indices in 0..{n - 1}, "
                             f"got {_describe(value)}", name=name, value=value)
    out = tuple(integer(i, name, minimum=0, maximum=n - 1) for i in value)
    if len(set(out)) != len(out):
        raise ParameterError(f"{name} must not repeat an index, got {out}", name=name,
                             value=value)
    return out


def instant(value: object, name: str = "t") -> float:
    """A time [s]: a finite real number (see :func:`real`), else :class:`ParameterError`."""
    return finite(value, name)


def drive_delay(delay: object) -> int:
    """The drive's computation delay [periods] as an int, 0 or 1; a ParameterError otherwise."""
    if isinstance(delay, bool) or not isinstance(delay, int | np.integer) or delay not in (0, 1):
        raise ParameterError(f"delay must be 0 or 1 periods, got {delay!r}", name="delay",
                             value=delay)
    return int(delay)


def flag(value: object, name: str) -> bool:
    """A yes/no switch: a Python or numpy bool, else :class:`ParameterError`.

    ``1``, ``"yes"`` or a list are refused: a switch given something else is a mistake the
    caller should hear about, not a truthiness to guess.
    """
    if not isinstance(value, bool | np.bool_):
        raise ParameterError(f"{name} must be True or False, got {_describe(value)}", name=name,
                             value=value)
    return bool(value)


def as_instance(value: object, cls: type | tuple[type, ...], name: str, *,
             optional: bool = False) -> Any:
    """``value`` if it is an instance of ``cls`` (or None with ``optional``), else raise.

    The check the typed arguments get at the entry, so that a dict, None or an object of
    another class is refused by name instead of failing at its first attribute.

    Raises:
        ParameterError: not an instance of ``cls``.
    """
    if optional and value is None:
        return None
    if not isinstance(value, cls):
        names = " or ".join(c.__name__ for c in (cls if isinstance(cls, tuple) else (cls,)))
        raise ParameterError(f"{name} must be a {names}{' or None' if optional else ''}, got "
                             f"{_describe(value)}", name=name, value=value)
    return value


def as_plant(value: object, name: str = "plant") -> Any:
    """A plant to wrap or drive: it has ``state`` and callable ``step`` and ``reset``."""
    if not (callable(getattr(value, "step", None)) and callable(getattr(value, "reset", None))
            and hasattr(value, "state")):
        raise ParameterError(f"{name} must be a plant (state, step(u, dt), reset()), got "
                             f"{_describe(value)}", name=name, value=value)
    return value


def stroke_limit(value: object, st: Any, name: str = "stroke") -> float:
    """The joint stroke a move may use, ±[m]: None (the stage's full stroke) or (0, stroke].

    One number shared by the planner, the references and the controller (its
    ``usable_stroke``), so that a move beyond it is refused once, by the first to see it.
    """
    if value is None:
        return float(st.stroke)
    return in_range(value, name, 0.0, float(st.stroke), lo_open=True)


def seed(value: object, name: str = "seed") -> int | None:
    """Return a random seed: ``None`` or an integer in [0, 2**63 - 1], else raise ParameterError."""
    if value is None:
        return None
    try:
        return integer(value, name, minimum=0, maximum=MAX_SEED)
    except ParameterError:
        raise ParameterError(f"{name} must be None or an integer >= 0 (at most 2**63 - 1), got "
                             f"{_describe(value)}", name=name, value=value) from None


def rng(value: object, name: str = "rng") -> np.random.Generator:
    """Return a :class:`numpy.random.Generator` from a generator, a seed (see :func:`seed`) or None.

    Raises:
        ParameterError: anything else (a negative seed, a float, a string ...).
    """
    if isinstance(value, np.random.Generator):
        return value
    try:
        return np.random.default_rng(seed(value, name))
    except ParameterError:
        raise ParameterError(f"{name} must be a numpy Generator, None or a seed (an integer "
                             f">= 0), got {_describe(value)}", name=name, value=value) from None


def choice(value: object, name: str, choices: Iterable[Any]) -> Any:
    """Return ``value`` if it is one of ``choices``, else raise :class:`ParameterError`."""
    options = tuple(choices)
    try:
        ok = isinstance(value, str | int | float | type(None)) and value in options
    except TypeError:  # unhashable or odd comparisons
        ok = False
    if not ok:
        raise ParameterError(f"{name} must be one of {', '.join(map(repr, options))}, got "
                             f"{_describe(value)}", name=name, value=value)
    return value


def output_path(path: object, name: str, *, kind: str = "file",
                suffixes: Iterable[str] | None = None) -> Path:
    """Check that an output file (or folder) can be written there, before any work starts.

    Nothing is created. The path must not be empty; for ``kind="file"`` it must not be an
    existing folder (nor end with a separator) and, if it exists, be writable; for
    ``kind="dir"`` it must not be an existing file. The nearest existing parent must be a
    writable folder: a parent that is a file fails here, not halfway through the work.

    Args:
        path: a string or path-like.
        name: the parameter (or command-line option) name used in the error message.
        kind: ``"file"`` or ``"dir"``.
        suffixes: allowed file suffixes (lower case, with the dot), or None for any.

    Returns:
        The path as a :class:`~pathlib.Path`.

    Raises:
        InputError: the path cannot be written (with the reason).
    """
    if kind not in ("file", "dir"):
        raise ValueError(f"kind must be 'file' or 'dir', got {kind!r}")  # a programming error
    if not isinstance(path, str | os.PathLike):
        raise InputError(f"{name} must be a path, got {_describe(path)}", name=name)
    text = os.fspath(path)
    if not isinstance(text, str) or not text.strip() or "\0" in text:
        raise InputError(f"{name} must be a non-empty path, got {path!r}", name=name)
    p = Path(text)
    if kind == "file":
        if text.endswith(("/", os.sep)) or p.is_dir():
            raise InputError(f"{name}: {text} is a folder, expected a file name", name=name)
        if suffixes is not None:
            allowed = tuple(suffixes)
            if p.suffix.lower() not in allowed:
                raise InputError(f"{name} must end with one of {', '.join(allowed)}, got "
                                 f"{p.name!r}", name=name)
        if p.exists() and not os.access(p, os.W_OK):
            raise InputError(f"{name}: {text} is not writable", name=name)
    elif p.exists() and not p.is_dir():
        raise InputError(f"{name}: {text} is a file, expected a folder", name=name)
    elif p.is_dir() and not os.access(p, os.W_OK | os.X_OK):
        raise InputError(f"{name}: folder {text} is not writable", name=name)
    parent = p.parent if kind == "file" or not p.exists() else p
    while not parent.exists():
        if parent == parent.parent:
            break
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise InputError(f"{name}: cannot write {text}: {parent} is a file, not a folder",
                         name=name)
    if parent.exists() and not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{name}: cannot write {text}: folder {parent} is not writable",
                         name=name)
    return p


def write_text(path: Path, text: str, name: str) -> None:
    """Write ``text`` to ``path`` (parents created), an OS failure as :class:`InputError`."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    except OSError as err:
        raise InputError(f"{name}: cannot write {path}: {err.strerror or err}",
                         name=name) from err


__all__ = ["MAX_SEED", "NUMERIC_KINDS", "as_array", "as_instance", "as_numbers",
           "as_plant", "as_points",
           "choice", "count", "finite", "flag", "in_range", "indices", "instant", "integer",
           "output_path", "positive", "real", "rng", "seed", "stroke_limit", "write_text"]
