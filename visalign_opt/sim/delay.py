"""A drive's computation delay: each command reaches the motors whole periods after it was computed.

A real servo reads its encoders at the start of a period, computes, and its command takes effect
at the start of the next one (or later). :class:`CommandDelay` wraps any plant so that the
command given to ``step`` at period k is applied during period k + ``periods``; until then the
motors keep the commands already in flight (zero force after a reset).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from .._validate import as_array, as_plant, count

#: the longest delay a CommandDelay holds [periods] (10 s at 1 kHz)
MAX_PERIODS = 10_000


class CommandDelay:
    """A plant whose commands are applied ``periods`` control periods late.

    Args:
        plant: the plant (``state``, ``step(u, dt)``, ``reset(...)``); its other attributes
            are reachable through the wrapper.
        periods: whole control periods of delay, 0 to :data:`MAX_PERIODS` (0 passes commands
            straight through).

    Raises:
        ParameterError: ``plant`` not a plant, ``periods`` not an integer in that range.
    """

    def __init__(self, plant: Any, periods: int = 1) -> None:
        self.plant = as_plant(plant)
        self.periods = count(periods, "periods", minimum=0, maximum=MAX_PERIODS)
        self._pending: deque[np.ndarray] = deque(np.zeros(4) for _ in range(self.periods))

    @property
    def state(self) -> Any:
        """The wrapped plant's latest state."""
        return self.plant.state

    def step(self, u: object, dt: float = 1e-3, **options: Any) -> Any:
        """Queue ``u`` [N], shape (4,); apply the command of ``periods`` periods ago for ``dt``.

        Raises:
            InputError: ``u`` not finite numbers of shape (4,); refused when given, so
                nothing is queued.
        """
        if self.periods == 0:
            return self.plant.step(u, dt, **options)
        if (isinstance(u, np.ndarray) and u.shape == (4,) and u.dtype == np.float64
                and all(map(math.isfinite, u.tolist()))):
            command = u.copy()  # fast path: finite forces as the controllers return them
        else:  # anything else is checked (and refused with the library's InputError)
            command = np.array(as_array(u, "u", (4,)))
        self._pending.append(command)  # a copy: the caller may reuse its array
        return self.plant.step(self._pending.popleft(), dt, **options)

    def reset(self, *args: Any, **kwargs: Any) -> Any:
        """Reset the wrapped plant; the commands in flight are dropped (zero force)."""
        for cmd in self._pending:
            cmd[:] = 0.0
        return self.plant.reset(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name == "plant":  # not set yet (a copy being built): no recursion through it
            raise AttributeError(name)
        return getattr(self.plant, name)


__all__ = ["MAX_PERIODS", "CommandDelay"]
