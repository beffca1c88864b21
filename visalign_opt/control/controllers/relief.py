"""The friction-aware internal-force relief run at rest after a move (DESIGN §6).

At rest Jᵀf = 0, so the limb forces are f = s·n and the locked internal force s is whatever
stiction left (up to ~ΣF_static/2). The relief ramps the task wrench to zero (stiction holds the
platform), then sweeps the internal-force command nᵀu as a sine of decaying amplitude from
above the nominal slip level to below it, so that the carriages slip along the internal mode
(which moves no platform) until the locked internal force is within about one sweep decrement
of the preload.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from ..._validate import positive
from ...exceptions import ParameterError


class Phase(str, Enum):
    """Where a :class:`~visalign_opt.control.RedundantQPController` is in its move."""

    IDLE = "idle"
    MOVE = "move"
    RELIEF = "relief"
    DONE = "done"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class ReliefOptions:
    """Timing and amplitude of the relief sweep.

    Attributes:
        ramp: time to ramp the task wrench to zero before the sweep [s].
        duration: duration of the decaying internal-force sweep [s]; rounded to a whole
            number of half periods so that the sweep ends at a zero crossing.
        frequency: frequency of the sweep [Hz].
        amplitude: initial sweep amplitude as a multiple of the nominal slip level
            F_slip = F_static / min|nᵢ| (14 N for the defaults) [-]; above the true slip level
            for friction up to 40 % above nominal.
        floor: final sweep amplitude, same unit [-]; below the true slip level for friction
            down to 50 % of nominal. The amplitude decays linearly in between, so the last
            slip leaves the internal force within about one decrement of the preload.
    """

    ramp: float = 0.02
    duration: float = 1.0
    frequency: float = 4.0
    amplitude: float = 1.4
    floor: float = 0.5

    def __post_init__(self) -> None:
        positive(self.ramp, "relief ramp")
        positive(self.duration, "relief duration")
        positive(self.frequency, "relief frequency")
        positive(self.amplitude, "relief amplitude")
        positive(self.floor, "relief floor", allow_zero=True)
        if self.floor >= self.amplitude:
            raise ParameterError("relief floor must be below relief amplitude",
                                 name="relief_floor", value=self.floor)


class InternalForceRelief:
    """The relief's phase machine: ramp the task wrench down, then sweep nᵀu around the preload.

    Args:
        options: timing and amplitudes.
        slip_force: nominal internal force at which all carriages slip [N].
    """

    def __init__(self, options: ReliefOptions, slip_force: float) -> None:
        self.options = options
        self.slip_force = positive(slip_force, "slip_force")
        self.ramp = options.ramp
        self.frequency = options.frequency
        # a whole number of half periods, so that the sweep ends at a zero crossing
        half_periods = max(1, round(2.0 * options.duration * self.frequency))
        self.duration = half_periods / (2.0 * self.frequency)
        self.amplitude = options.amplitude * self.slip_force  # [N]
        self.floor = options.floor * self.slip_force  # [N]
        self.phase = Phase.IDLE
        self._t0 = 0.0
        self._ramp_from = np.zeros(3)

    def begin_move(self, t: float) -> None:
        """A move starts at ``t`` [s]."""
        self.phase = Phase.MOVE
        self._t0 = float(t)

    def start(self, t: float, wrench: np.ndarray, *, relieve: bool) -> None:
        """The move has settled at ``t`` [s] with task ``wrench``; relieve, or be done."""
        self._ramp_from = np.array(wrench, dtype=float)
        self._t0 = float(t)
        self.phase = Phase.RELIEF if relieve else Phase.DONE

    def command(self, t: float, preload: float) -> tuple[np.ndarray, float]:
        """Task wrench (3,) and internal-force target [N] at ``t`` [s] during and after it."""
        tau = t - self._t0
        if self.phase == Phase.DONE:
            return np.zeros(3), preload
        if tau < self.ramp:
            return self._ramp_from * (1.0 - tau / self.ramp), preload
        sweep = tau - self.ramp
        if sweep >= self.duration:
            self.phase = Phase.DONE
            return np.zeros(3), preload
        a0, a1 = self.amplitude, self.floor
        amplitude = a0 + (a1 - a0) * sweep / self.duration
        return np.zeros(3), preload + amplitude * math.sin(
            2.0 * math.pi * self.frequency * sweep)


__all__ = ["InternalForceRelief", "Phase", "ReliefOptions"]
