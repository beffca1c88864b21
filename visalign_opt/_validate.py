"""Shared input validation: arrays with a named shape, finite values, scalars in range."""

from __future__ import annotations

from typing import Any

import numpy as np

from .exceptions import InputError, ParameterError


def as_array(
    value: Any,
    name: str,
    shape: tuple[int | None, ...],
    *,
    dtype: type = float,
    finite: bool = True,
) -> np.ndarray:
    """Return ``value`` as an array of the given shape, or raise :class:`InputError`.

    Args:
        value: anything numpy can convert.
        name: the parameter name used in the error message.
        shape: expected shape; ``None`` entries accept any length.
        dtype: the dtype to convert to (default float64).
        finite: reject NaN and inf.
    """
    try:
        arr: np.ndarray = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as err:
        raise InputError(f"{name} must be numeric, got {type(value).__name__}", name=name) from err
    if arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)
    ):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"{name} must have shape {want}, got {arr.shape}", name=name)
    if finite and not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {arr!r}", name=name)
    return arr


def finite(value: object, name: str) -> float:
    """Return ``value`` as a finite float (not a bool), else raise :class:`ParameterError`."""
    if isinstance(value, bool):
        raise ParameterError(f"{name} must be a number, got {value!r}", name=name, value=value)
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as err:
        raise ParameterError(f"{name} must be a number, got {value!r}", name=name,
                             value=value) from err
    if not np.isfinite(v):
        raise ParameterError(f"{name} must be finite, got {value!r}", name=name, value=value)
    return v


def positive(value: float, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as float if it is finite and > 0 (or >= 0), else raise ParameterError."""
    if isinstance(value, bool):
        raise ParameterError(f"{name} must be a number, got {value!r}", name=name, value=value)
    try:
        v = float(value)
    except (TypeError, ValueError) as err:
        raise ParameterError(f"{name} must be a number, got {value!r}", name=name) from err
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ParameterError(f"{name} must be finite and {bound}, got {value!r}", name=name,
                             value=value)
    return v
