"""Shared pieces of the fuzz tests: the call contract, hypothesis strategies and settings.

The contract (issue 12): every public call gives a
:class:`~visalign_opt.exceptions.VisalignError` or a valid, finite result, within a time limit;
a bad input (wrong type, bool/complex/string values, NaN where not meaningful, empty) must give
the error, never a result.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from visalign_opt.exceptions import VisalignError

#: seconds a single call may take
TIME_LIMIT = 10.0

#: reproducible, no per-example deadline (the time limit is checked by :func:`outcome`)
FUZZ = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                phases=[Phase.explicit, Phase.generate, Phase.shrink],  # no "explain" pass
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])
FEW = settings(FUZZ, max_examples=25)


def nonfinite(obj: Any, depth: int = 0) -> str | None:
    """Where ``obj`` (numbers, arrays, poses, containers, dataclasses) holds NaN or inf."""
    if depth > 6 or obj is None or isinstance(obj, bool | np.bool_ | str | bytes):
        return None
    if isinstance(obj, float | np.floating | complex | np.complexfloating):
        return None if np.isfinite(obj) else repr(obj)
    if isinstance(obj, np.ndarray):
        ok = obj.dtype.kind not in "fc" or bool(np.all(np.isfinite(obj)))
        return None if ok else f"array {obj.shape}"
    if isinstance(obj, dict):
        return next((r for v in obj.values() if (r := nonfinite(v, depth + 1))), None)
    if isinstance(obj, list | tuple):
        return next((r for v in obj if (r := nonfinite(v, depth + 1))), None)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            if r := nonfinite(getattr(obj, f.name, None), depth + 1):
                return f"{f.name}: {r}"
    return None


def outcome(fn: Callable[[], Any]) -> tuple[Any, VisalignError | None]:
    """Call ``fn``; return (result, None) or (None, the library error).

    Fails the test on any other exception (numpy warnings included: a RuntimeWarning means a
    NaN was computed, a ComplexWarning a silent truncation), on a non-finite result and on a
    call over :data:`TIME_LIMIT`.
    """
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        warnings.simplefilter("error", np.exceptions.ComplexWarning)
        try:
            result = fn()
        except VisalignError as err:
            result, error = None, err
        else:
            error = None
    elapsed = time.perf_counter() - t0
    assert elapsed < TIME_LIMIT, f"call took {elapsed:.1f} s"
    if error is None:
        where = nonfinite(result)
        assert where is None, f"non-finite result: {where}"
    return result, error


def refused(fn: Callable[[], Any]) -> VisalignError:
    """Call ``fn`` and require a library error (a bad input must not pass silently)."""
    result, error = outcome(fn)
    assert error is not None, f"bad input accepted, returned {result!r:.200}"
    return error


# -- strategies -------------------------------------------------------------------------------
#: any float, NaN and inf included
any_float = st.floats(allow_nan=True, allow_infinity=True)
#: values that are not a real number at all
not_real = st.one_of(
    st.none(), st.booleans(), st.text(max_size=6), st.binary(max_size=4),
    st.complex_numbers(allow_nan=True, allow_infinity=True).filter(lambda z: z.imag != 0),
    st.lists(st.floats(), min_size=1, max_size=3), st.dictionaries(st.text(max_size=2),
                                                                   st.integers(), max_size=2),
    st.integers(min_value=2**1030, max_value=2**1100),  # beyond the float range
)
#: values that are not a finite real number
not_finite_real = st.one_of(not_real, st.sampled_from([float("nan"), float("inf"),
                                                       float("-inf"), np.float64("nan")]))
#: values that are not a finite real number > 0
not_positive = st.one_of(not_finite_real, st.floats(max_value=0.0, allow_nan=False,
                                                    allow_infinity=False),
                         st.integers(max_value=0))
#: values that are not an integer >= 0 (seeds)
not_seed = st.one_of(st.integers(max_value=-1), st.floats(), st.booleans(),
                     st.text(max_size=3), st.integers(min_value=2**64))
_BAD_DTYPES: dict[Any, st.SearchStrategy[Any]] = {
    np.dtype(np.bool_): st.booleans(),
    np.dtype(np.complex128): st.complex_numbers(max_magnitude=1.0),
    np.dtype("U3"): st.text(alphabet="ab1.-", max_size=3),  # numpy strips NUL characters
    # object arrays of plain numbers are valid (converted); these hold something else
    np.dtype("O"): st.one_of(st.none(), st.text(max_size=2), st.booleans()),
    np.dtype("datetime64[s]"): st.integers(0, 10**9).map(lambda i: np.datetime64(i, "s")),
}


def bad_dtype_array(shape: tuple[int, ...]) -> st.SearchStrategy[np.ndarray]:
    """Arrays of ``shape`` with a dtype no numeric entry point accepts."""
    return st.sampled_from(sorted(_BAD_DTYPES, key=str)).flatmap(
        lambda dt: hnp.arrays(dt, shape, elements=_BAD_DTYPES[dt]))


def wrong_shape_array(ok: Callable[[tuple[int, ...]], bool]) -> st.SearchStrategy[np.ndarray]:
    """Float arrays of any shape (0-3 dims, sides 0-5) for which ``ok(shape)`` is False."""
    shapes = hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5)
    return shapes.filter(lambda s: not ok(s)).flatmap(
        lambda s: hnp.arrays(np.float64, s, elements=st.floats(-1e-3, 1e-3)))


def nonfinite_array(shape: tuple[int, ...], scale: float = 1e-3) -> st.SearchStrategy[Any]:
    """Arrays of ``shape`` holding at least one NaN or inf."""
    size = int(np.prod(shape))

    def poison(args: tuple[np.ndarray, int, float]) -> np.ndarray:
        arr, i, bad = args
        arr = arr.copy()
        arr.flat[i % size] = bad
        return arr

    return st.tuples(hnp.arrays(np.float64, shape, elements=st.floats(-scale, scale)),
                     st.integers(0, size - 1),
                     st.sampled_from([np.nan, np.inf, -np.inf])).map(poison)


def bad_array(*shapes: tuple[int | None, ...], scale: float = 1e-3) -> st.SearchStrategy[Any]:
    """Anything that is not a finite float array of one of ``shapes`` (None: length >= 1).

    Args:
        *shapes: the accepted shapes (the first one shapes the wrong-dtype and NaN arrays).
        scale: magnitude of the finite entries.
    """
    concrete = tuple(2 if s is None else s for s in shapes[0])

    def fits(s: tuple[int, ...], shape: tuple[int | None, ...]) -> bool:
        return len(s) == len(shape) and all(
            (a >= 1 if b is None else a == b) for a, b in zip(s, shape, strict=True))

    return st.one_of(not_real.filter(lambda v: not isinstance(v, list)),
                     bad_dtype_array(concrete),
                     wrong_shape_array(lambda s: any(fits(s, shape) for shape in shapes)),
                     nonfinite_array(concrete, scale))


__all__ = ["FEW", "FUZZ", "TIME_LIMIT", "any_float", "bad_array", "bad_dtype_array",
           "nonfinite", "nonfinite_array", "not_finite_real", "not_positive", "not_real",
           "not_seed", "outcome", "refused", "wrong_shape_array"]
