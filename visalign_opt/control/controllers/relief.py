"""Stiction by design: an internal-force dither that settles a move and relieves the preload.

On an actuation-redundant stage the internal force s = nᵀu (n the null vector of Jᵀ) moves
no platform: at rest Jᵀf = 0 and the limb forces are f = s·n. A sine on s whose amplitude is
above the carriages' slip level F_slip = F_static / min|nᵢ| keeps every carriage sliding back
and forth along the internal mode, so the joints see kinetic, not static, friction — and
kinetic friction averaged over a dither period is nearly zero at zero mean velocity. The
servo then positions the platform as if friction were viscous: no stick-slip, no hunting,
no integrator wound up against stiction. The carriages' internal-mode motion (a few µm at
the default amplitude, as the encoders read nᵀq) is invisible to the least-squares FK the
servo measures by (it lies along n, orthogonal to the range of J).

The treatment, per move (:class:`InternalForceRelief` is its phase machine):

* ``MOVE`` — the reference runs; the carriages slide on kinetic friction, which the
  controller feeds forward; no dither (it would double the friction compensation); the servo
  integrates.
* ``SETTLE`` — the reference is over; dither on; the integral the servo built during the
  move is released (the dither removes the friction it made up for); until the *measured*
  pose error has stayed within the settle tolerance for ``window`` (closed-loop exit, not a
  timer; ``settle_max`` bounds it).
* ``RELIEF`` — the integrator holds; the dither's amplitude decays geometrically to
  ``floor``, so the carriages stop sliding one after another with the position loop still
  closed and the platform where the servo put it: a short decay (``settle_decay``) after a
  move, or the relief proper in the hold after alignment — a slow sweep from
  ``relief_amplitude`` (``relief_frequency``, ``relief_decay``) with the loop acting beyond a
  dead band (see the controller). The last slips leave the locked internal force near the
  preload: over 1000 commissioned random worlds 0.57 N median, 2.68 N at p99
  (``results/monte_carlo.json``; a carriage's last slip is a stick-slip jump of the order of
  F_s − F_c).
* a *trim* (:meth:`InternalForceRelief.settle_again`), when the relief proper has left the
  platform off: ``SETTLE`` once more, then a decay of ``trim_decay`` from the settling
  amplitude (see the controller's ``trims``).
* ``DONE`` — dither off; the servo keeps the loop closed with its integrator held (it cannot
  hunt against stiction it no longer integrates).

Parameters from the nominal friction (``PlantParams.friction_static``): the amplitude
(×``amplitude`` F_slip) slides the carriages for friction up to ×2 of the model with the
moving task force on top; the floor (×``floor``) is at the slip level of friction ×0.5.
The frequency (330 Hz) sits well above the servo's crossover (≈ 70 Hz) and between the
carriage-on-limb modes of the plant family (290 Hz at 10 N/µm, 411 Hz nominal, 581 Hz at
40 N/µm): near a mode the limbs' internal force rings up far beyond the commanded
amplitude (at 400 Hz, next to the nominal mode, it reached 300 N against 42 N commanded),
far from all of them the carriages barely slide on the stiff limbs; at 330 Hz the peak stays
below ~155 N over the family while the steps still settle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from ..._validate import as_instance, flag, instant, positive
from ...exceptions import ParameterError


class Phase(str, Enum):
    """Where a :class:`~visalign_opt.control.RedundantQPController` is in its move."""

    IDLE = "idle"
    MOVE = "move"
    SETTLE = "settle"
    RELIEF = "relief"
    DONE = "done"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class ReliefOptions:
    """Amplitude, frequency and timing of the internal-force dither.

    Attributes:
        amplitude: dither amplitude as a multiple of the nominal slip level
            F_slip = F_static / min|nᵢ| (14 N for the defaults) [-].
        floor: amplitude at the end of the decay, same unit [-]; at the slip level of
            friction ×0.5.
        frequency: dither frequency [Hz].
        window: the measured error must stay within tolerance this long to count settled [s].
        settle_decay: decay time from ``amplitude`` to ``floor`` after a move [s]: eight
            half periods at 330 Hz. Over the decay the carriages stop one after another
            while the servo still holds the platform; the faster the amplitude falls per
            half period near a carriage's slip level, the further from where the servo held
            it the platform is left (on stick-slip guides the dither rocks it a few µrad)
            and the more internal force the last slips lock. On 1000 commissioned perturbed
            worlds of the friction family, 6 ms (four half periods, the former value) left
            the true residual after the hold in tolerance in 98.6 % and one move in 88.9 %,
            tact p90 0.430 s; 12 ms: 99.5 %, 90.8 %, 0.334 s; on the perturbed worlds the
            tact rose 4-6 ms (p90 0.249 → 0.255 s). 24 ms was no better on 150 worlds and
            16 ms longer. Steps from rest (``benchmarks/servo_steps.py``): the worst
            internal force locked after the settle on Karnopp–Stribeck guides fell from
            18.6 N to 9.7 N (36 ms would reach 3.0 N); the cost, a 10 µm rotation step at
            friction ×2 now rests 1.5 counts off (within one at 6 ms).
        relief_decay: decay time of the relief proper (the hold after alignment) [s]: eight
            half periods of the sweep (as 1 s at 4 Hz did), 0.4 s shorter, so that a trim
            fits in the 1.2 s hold after it.
        relief_frequency: dither frequency of the relief proper [Hz]: far below the servo's
            crossover (≈ 70 Hz), so that the closed loop holds the platform against what the
            slips push it by, and the carriages follow quasi-statically (5 Hz and 4 Hz left
            the same force on the default world, 0.51 N).
        relief_amplitude: starting amplitude of the relief proper, × F_slip [-]: above the
            slip level of the friction spread the relief is made for (×0.8–1.25), not the
            settling dither's ×2: a smaller sweep moves the platform less.
        moving_decay: ``settle_decay`` of a dither that moves the platform (a stage with a
            failed drive) [s]: the carriages stop sliding one after another while the
            servo still holds the mean pose, so the platform stops where the servo put it;
            after 6 ms it stops a few µrad off.
        moving_floor: ``floor`` of that dither, × F_static per carriage [-]: below the slip
            level of the weakest carriage of the friction family (×0.5 with −30 %), so that
            every carriage has stuck before the dither ends. At the former ×0.5 and 20 ms,
            carriages of low-friction guides still slid when it ended, at full speed (the
            dither ends at a zero crossing of its force), and the platform coasted on
            5-13 µrad from where the servo held it, after every move: with a drive failed,
            15 of 200 commissioned perturbed worlds of the friction family (U failed) ran out
            of looks. At ×0.2 and 30 ms, 18 of 18 such worlds (the U and V failures) landed
            and 24 of 24 others stayed in tolerance.
        trim_decay: decay time after a trim's settle [s]: slow, so that the carriages stop
            one after another at small amplitude (a 6 ms decay, as after a move, left
            9.8 N at p90 on Karnopp–Stribeck guides of the friction family; 0.12 s 2.2 N).
    """

    amplitude: float = 3.0
    floor: float = 0.5
    frequency: float = 330.0
    window: float = 0.002
    settle_decay: float = 0.012
    relief_decay: float = 0.8
    relief_frequency: float = 5.0
    relief_amplitude: float = 1.6
    moving_decay: float = 0.03
    moving_floor: float = 0.2
    trim_decay: float = 0.12

    def __post_init__(self) -> None:
        for name in ("amplitude", "frequency", "window", "settle_decay", "relief_decay",
                     "relief_frequency", "relief_amplitude", "moving_decay", "trim_decay"):
            positive(getattr(self, name), f"relief {name}")
        positive(self.floor, "relief floor")
        positive(self.moving_floor, "relief moving_floor")
        if self.floor >= min(self.amplitude, self.relief_amplitude):
            raise ParameterError("relief floor must be below relief amplitude",
                                 name="relief_floor", value=self.floor)


class InternalForceRelief:
    """The dither's phase machine: move, settle (closed-loop exit), decay, done.

    Args:
        options: amplitudes and timing.
        slip_force: nominal internal force at which all carriages slip [N] (> 0).
        enabled: False gives no dither at all; the phases still run, with the decay skipped.
        continuous: start the decay at the settle sine's next zero crossing, continuing its
            slope (a dither that moves the platform must not jump: a restarted sine kicks
            it); default: restart the sine at the decay's start.
    """

    def __init__(self, options: ReliefOptions, slip_force: float, *,
                 enabled: bool = True, continuous: bool = False) -> None:
        self.options = as_instance(options, ReliefOptions, "options")
        self.slip_force = positive(slip_force, "slip_force")
        self.enabled = flag(enabled, "enabled")
        self.continuous = flag(continuous, "continuous")
        self.amplitude = options.amplitude * self.slip_force  # [N]
        self.floor = options.floor * self.slip_force  # [N]
        self.frequency = options.frequency
        self.window = options.window
        self.phase = Phase.IDLE
        self._t0 = 0.0  # start of the move [s]
        self._decay_t0 = 0.0  # start of the decay [s]
        self._decay = 0.0  # decay duration [s], a whole number of half periods
        self._decay_f = self.frequency  # decay frequency [Hz]
        self._decay_from = self.amplitude  # decay starting amplitude [N]
        self._decay_sign = 1.0  # the decay's sine continues the settle's (continuous) [-]
        self._within_since: float | None = None
        self.trimming = False  # the settle runs again after a relief proper (settle_again)

    def decay_time(self, relieve: bool, trim: bool = False) -> float:
        """Duration of the decay [s] after a move.

        ``relieve``: the relief proper; ``trim``: after a trim's settle.
        """
        relieve, trim = flag(relieve, "relieve"), flag(trim, "trim")
        if not self.enabled:
            return 0.0
        span = (self.options.relief_decay if relieve else
                self.options.trim_decay if trim else self.options.settle_decay)
        frequency = self._decay_frequency(relieve)
        half_periods = max(1, math.ceil(2.0 * span * frequency))
        return half_periods / (2.0 * frequency)

    def _decay_frequency(self, relieve: bool) -> float:
        return self.options.relief_frequency if relieve else self.frequency

    def begin_move(self, t: float) -> None:
        """A move starts at ``t`` [s]."""
        self._t0 = instant(t, "t")
        self.phase = Phase.MOVE
        self._within_since = None
        self.trimming = False

    def settle_again(self, t: float) -> None:
        """Back to the settle phase at ``t`` [s], the dither restarted: a trim.

        Its decay (the next :meth:`update` with ``relieve`` False) lasts ``trim_decay``.
        """
        self._t0 = instant(t, "t")
        self.phase = Phase.SETTLE
        self._within_since = None
        self.trimming = True

    def update(self, t: float, *, reference_over: bool, within: bool, timed_out: bool,
               relieve: bool) -> Phase:
        """Advance the phase at ``t`` [s] from what the controller measured; the new phase.

        Args:
            t: time [s].
            reference_over: the reference has ended.
            within: the measured pose error is within the settle tolerance now.
            timed_out: the settle phase has lasted the controller's ``settle_max``.
            relieve: this move ends with the relief proper (the long decay).
        """
        if not (type(t) is float and math.isfinite(t) and type(reference_over) is bool
                and type(within) is bool and type(timed_out) is bool
                and type(relieve) is bool):  # the controllers' calls take none of this
            t = instant(t, "t")
            for name, value in (("reference_over", reference_over), ("within", within),
                                ("timed_out", timed_out), ("relieve", relieve)):
                flag(value, name)
        if self.phase == Phase.MOVE and reference_over:
            self.phase = Phase.SETTLE
        if self.phase == Phase.SETTLE:
            if not within:
                self._within_since = None
            elif self._within_since is None:
                self._within_since = t
            held = self._within_since is not None and t - self._within_since >= self.window
            if held or timed_out:
                self.phase = Phase.RELIEF
                self._decay_t0 = float(t)
                self._decay_sign = 1.0
                if self.continuous:  # at the next zero crossing, with the same slope
                    half = 0.5 / self.frequency
                    k = math.ceil((t - self._t0) / half - 1e-9)
                    self._decay_t0 = self._t0 + k * half
                    self._decay_sign = -1.0 if k % 2 else 1.0
                self._decay = self.decay_time(relieve, self.trimming and not relieve)
                self._decay_f = self._decay_frequency(relieve)
                self._decay_from = (self.options.relief_amplitude * self.slip_force if relieve
                                    else self.amplitude)
        if self.phase == Phase.RELIEF and t - self._decay_t0 >= self._decay:
            self.phase = Phase.DONE
        return self.phase

    def dither(self, t: float) -> float:
        """The dither on the internal-force command at ``t`` [s] [N] (0 when off)."""
        if type(t) is not float or not math.isfinite(t):
            t = instant(t, "t")
        if not self.enabled or self.phase in (Phase.IDLE, Phase.MOVE, Phase.DONE):
            return 0.0
        if self.phase != Phase.RELIEF or t < self._decay_t0:  # (continuous: until it starts)
            return self.amplitude * math.sin(2.0 * math.pi * self.frequency
                                             * (t - self._t0))
        # the decay restarts the sine at its start, so that it ends at a zero crossing
        tau = t - self._decay_t0
        start = self._decay_from
        amplitude = start * (self.floor / start) ** (tau / self._decay)
        return self._decay_sign * amplitude * math.sin(2.0 * math.pi * self._decay_f * tau)


class PeriodMean:
    """The mean of the last ``n`` samples of a vector: a dither of period n samples cancels.

    What a settle judges while a dither moves the platform (the joint baselines, the redundant
    controller with a failed drive). Until ``n`` samples have come in since :meth:`reset`,
    the latest sample is returned.

    Args:
        n: samples per dither period (>= 1).
        size: length of each sample.
    """

    def __init__(self, n: int, size: int) -> None:
        self._buf = np.zeros((max(1, int(n)), size))
        self._count = 0

    def reset(self) -> None:
        """Forget the samples (a new move)."""
        self._count = 0

    def add(self, sample: np.ndarray) -> np.ndarray:
        """Store ``sample`` (size,); the mean of the last n, shape (size,) (or ``sample``)."""
        n = self._buf.shape[0]
        self._buf[self._count % n] = sample
        self._count += 1
        if self._count >= n:
            return np.mean(self._buf, axis=0)
        return self._buf[(self._count - 1) % n]


class RecentPeak:
    """The largest of the recent samples of a scalar, over the last one to two blocks.

    Samples come in blocks of ``n``; :attr:`value` is the largest sample of the current block
    and the one before it, so it covers at least the last ``n`` samples and at most 2n. What
    a trim judges of the settle before it (``settle_rules.TRIM_SETTLE_SPREAD``).

    Args:
        n: samples per block (>= 1).
    """

    def __init__(self, n: int) -> None:
        self.n = max(1, int(n))  # samples per block
        self.reset()

    def reset(self) -> None:
        """Forget the samples (a new settle)."""
        self._current, self._previous, self._count = 0.0, 0.0, 0

    def add(self, sample: float) -> None:
        """Store one sample."""
        if self._count == self.n:
            self._previous, self._current, self._count = self._current, 0.0, 0
        self._current = max(self._current, sample)
        self._count += 1

    @property
    def value(self) -> float:
        """The largest sample of the last one to two blocks (0 before any)."""
        return max(self._current, self._previous)


__all__ = ["InternalForceRelief", "Phase", "PeriodMean", "RecentPeak", "ReliefOptions"]
