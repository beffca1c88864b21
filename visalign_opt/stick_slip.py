"""Stick-slip in one joint's trace: stick intervals and slip jumps (the paper's Fig. 15).

A joint *sticks* when its encoder does not change for at least ``min_stick`` while its
reference moves on by at least one encoder count (the control error builds up); it *slips*
when it breaks away: the encoder travel between two sticks (or after the last one) is one
slip (a jump when the joint then sticks again at once; a stretch of the move when it breaks
away at the start and follows). A joint that follows its reference smoothly has no stick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import as_array, positive
from .exceptions import InputError

#: default shortest stick counted [s]: 20 periods of the 0.25 ms loop
MIN_STICK = 5e-3
#: default encoder count [m]
COUNT = 1e-7


@dataclass(frozen=True)
class StickSlip:
    """What :func:`stick_slip` found in one joint's trace.

    Attributes:
        sticks: the stick intervals (start, end) [s], in time order.
        jumps: the encoder change of each slip [m] (signed), one per slip.
        peak_error: largest ``|reference − encoder|`` over the trace [m].
        duration: length of the trace [s].
    """

    sticks: tuple[tuple[float, float], ...]
    jumps: tuple[float, ...]
    peak_error: float
    duration: float

    @property
    def stick_time(self) -> float:
        """Total time stuck [s]."""
        return float(sum(b - a for a, b in self.sticks))

    @property
    def longest_stick(self) -> float:
        """The longest stick interval [s] (0 if none)."""
        return max((b - a for a, b in self.sticks), default=0.0)

    @property
    def largest_jump(self) -> float:
        """The largest ``|slip jump|`` [m] (0 if none)."""
        return max((abs(j) for j in self.jumps), default=0.0)

    def summary(self) -> dict[str, float | int]:
        """JSON-ready figures in µm and ms."""
        return {"sticks": len(self.sticks), "stick_time_ms": self.stick_time * 1e3,
                "longest_stick_ms": self.longest_stick * 1e3,
                "stick_fraction": self.stick_time / self.duration if self.duration else 0.0,
                "slips": len(self.jumps), "largest_jump_um": self.largest_jump * 1e6,
                "mean_jump_um": (float(np.mean(np.abs(self.jumps))) * 1e6 if self.jumps
                                 else 0.0),
                "peak_error_um": self.peak_error * 1e6}


def stick_slip(t: object, reference: object, encoder: object, *, min_stick: float = MIN_STICK,
               count: float = COUNT) -> StickSlip:
    """Find the stick intervals and slip jumps of one joint.

    Args:
        t: sample times [s], shape (N,), increasing.
        reference: the joint's reference [m], shape (N,).
        encoder: its encoder readings [m], shape (N,).
        min_stick: shortest stick counted [s].
        count: encoder resolution [m]; a change below half of it is no change.

    Raises:
        InputError: the arrays are not finite, not of one length N ≥ 2, or ``t`` does not
            increase.
        ParameterError: ``min_stick`` or ``count`` not > 0.
    """
    t = as_array(t, "t", (None,))
    ref = as_array(reference, "reference", (t.size,))
    enc = as_array(encoder, "encoder", (t.size,))
    min_stick = positive(min_stick, "min_stick")
    count = positive(count, "count")
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise InputError("t must hold at least 2 increasing samples", name="t")
    # runs of samples with the same encoder reading: [start, end] indices
    changed = np.flatnonzero(np.abs(np.diff(enc)) >= 0.5 * count) + 1
    starts = np.concatenate(([0], changed))
    ends = np.concatenate((changed - 1, [t.size - 1]))
    sticks = [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)
              if t[b] - t[a] >= min_stick and abs(ref[b] - ref[a]) >= count]
    jumps = []
    for k, (_, end) in enumerate(sticks):
        nxt = sticks[k + 1][0] if k + 1 < len(sticks) else t.size - 1
        if nxt > end:
            jumps.append(float(enc[nxt] - enc[end]))
    return StickSlip(tuple((float(t[a]), float(t[b])) for a, b in sticks), tuple(jumps),
                     float(np.max(np.abs(ref - enc))), float(t[-1] - t[0]))


__all__ = ["COUNT", "MIN_STICK", "StickSlip", "stick_slip"]
