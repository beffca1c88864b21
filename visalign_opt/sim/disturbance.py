"""A process force on the platform: a contact or drag that steps on, or a ripple.

:class:`ProcessForce` wraps a plant so that every ``step`` also applies an external platform
wrench w(t) = (F_x, F_y, M_z): zero before ``start``, then ``force`` — constant (a step:
contact, drag) or times sin(2π f (t − start)) (a ripple at ``frequency``). The controllers
do not know it; it is what a real process (a dispenser touching down, a cable drag, a pump's
vibration) does to the stage.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._validate import as_array, as_plant, finite, instant, positive
from ..exceptions import ParameterError


class ProcessForce:
    """A plant with an external platform wrench acting on it.

    Args:
        plant: the plant (``state``, ``step(u, dt, disturbance=)``, ``reset(...)``); its other
            attributes are reachable through the wrapper.
        force: the wrench's amplitude (F_x [N], F_y [N], M_z [N m]), shape (3,).
        frequency: 0 for a step, else the ripple's frequency [Hz].
        start: plant time the force starts [s].

    Raises:
        InputError: ``force`` not a finite (3,) array.
        ParameterError: ``frequency`` < 0 or ``start`` not finite.
    """

    def __init__(self, plant: Any, force: object, *, frequency: float = 0.0,
                 start: float = 0.0) -> None:
        self.plant = as_plant(plant)
        self.force = np.array(as_array(force, "force", (3,)))
        self.frequency = positive(frequency, "frequency", allow_zero=True)
        self.start = finite(start, "start")

    def wrench(self, t: float) -> np.ndarray:
        """The wrench acting at plant time ``t`` [s], shape (3,)."""
        t = instant(t, "t")
        if t < self.start:
            return np.zeros(3)
        if self.frequency == 0.0:
            return self.force.copy()
        return self.force * math.sin(2.0 * math.pi * self.frequency * (t - self.start))

    @property
    def state(self) -> Any:
        """The wrapped plant's latest state."""
        return self.plant.state

    def step(self, u: object, dt: float = 1e-3, **options: Any) -> Any:
        """Step the wrapped plant with the wrench of the period's start added."""
        if "disturbance" in options:
            raise ParameterError("a ProcessForce sets the disturbance itself",
                                 name="disturbance")
        return self.plant.step(u, dt, disturbance=self.wrench(float(self.plant.state.t)),
                               **options)

    def reset(self, *args: Any, **kwargs: Any) -> Any:
        """Reset the wrapped plant (the force follows the plant's clock)."""
        return self.plant.reset(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name == "plant":  # not set yet (a copy being built): no recursion through it
            raise AttributeError(name)
        return getattr(self.plant, name)


__all__ = ["ProcessForce"]
