"""Joint-space baselines: the paper's 3-axis PID and a naive 4-axis PID.

:class:`ThreeAxisPID` is the paper's controller (joint PIDs on U, V, W following the
reference's IK; X unpowered). :class:`FourAxisPID` runs four independent joint PIDs: with a
geometric error their targets are inconsistent and the integrators fight through the limbs.
"""

from __future__ import annotations

import math

import numpy as np

from ..._validate import positive
from ...params import PlantParams
from ...stage import Stage
from ..reference import Reference
from ..servo import DEFAULT_DT
from .base import ControllerBase, RestDetector, nominal_joint_mass, pid_gains


class _JointPID(ControllerBase):
    """Independent joint PIDs on the powered ``axes`` tracking the reference's q (IK)."""

    def __init__(self, stage: Stage, params: PlantParams | None, dt: float, *,
                 axes: tuple[int, ...], integral: bool, bandwidth: float,
                 velocity_cutoff: float, rest_window: float, settle_max: float,
                 settle_tolerance: float) -> None:
        super().__init__(stage, params, dt, bandwidth=bandwidth, velocity_cutoff=velocity_cutoff,
                         settle_max=settle_max)
        self._rest = RestDetector(self.params.encoder_resolution,
                                  positive(rest_window, "rest_window"))
        self._rest_window = self._rest.window
        self.axes = axes
        self.settle_tolerance = positive(settle_tolerance, "settle_tolerance")
        self._tolerance = self.settle_tolerance
        self._err_max = math.inf
        self.integral = bool(integral)
        mass = nominal_joint_mass(stage, self.params)
        gains = np.array([pid_gains(m, bandwidth, integral=integral) for m in mass])
        mask = np.zeros(4)
        mask[list(axes)] = 1.0
        self.kp, self.kd, self.ki = (gains[:, k] * mask for k in range(3))
        self._integ = np.zeros(4)
        self._prev = np.zeros(4)
        self._qd = np.zeros(4)
        umax = self.params.force_limit
        self._integ_limit = np.where(self.ki > 0, umax / np.maximum(self.ki, 1e-300), 0.0)

    @property
    def settle_budget(self) -> float:
        """Longest time from the reference's end until :meth:`finished` can be True [s]."""
        return self.settle_max

    def reset(self, reference: Reference, encoders: object, t: float = 0.0, *,
              settle_tolerance: float | None = None, relief: bool | None = None) -> None:
        """Start following ``reference`` from the current ``encoders`` [m] at time ``t`` [s].

        Args:
            reference: what to follow.
            encoders: current readings [m], shape (4,).
            t: current time [s].
            settle_tolerance: the move counts settled within this joint error [m] (never
                tighter than ``settle_tolerance`` of the controller).
            relief: ignored: joint PIDs have no internal-force relief.
        """
        enc = self._begin(reference, encoders, t)
        self._rest.reset(enc, float(t))
        self._tolerance = self._move_tolerance(settle_tolerance)
        self._err_max = math.inf
        self._integ[:] = 0.0
        self._prev = enc.copy()
        self._qd[:] = 0.0

    def step(self, t: float, encoders: object) -> np.ndarray:
        """Motor forces [N], shape (4,), for the readings ``encoders`` [m] at time ``t`` [s]."""
        enc = self._check_encoders(encoders, t)
        if enc is None:  # fault: the safe stop (see ControllerBase)
            return self._u
        assert self.reference is not None  # _check_encoders raises before reset()
        ref = self.reference.sample(t - self._t0)
        self._qd += self._alpha * ((enc - self._prev) / self.dt - self._qd)
        self._prev = enc.copy()
        err = ref.q - enc
        self._err_max = float(np.max(np.abs(err[list(self.axes)])))
        if self.integral:  # clamped integrator (anti-windup at the force limit)
            np.clip(self._integ + err * self.dt, -self._integ_limit, self._integ_limit,
                    out=self._integ)
        u = self.kp * err + self.kd * (ref.qd - self._qd) + self.ki * self._integ
        umax = self.params.force_limit
        self._u = np.clip(u, -umax, umax)
        self._at_rest = self._rest.update(enc, t)
        return self._u

    def finished(self, t: float) -> bool:
        """Reference ended, encoders at rest within ``settle_tolerance`` (or ``settle_max``)."""
        if self.reference is None or not self._move_over(t):
            return False
        settled = self._at_rest and self._err_max <= self._tolerance
        return settled or t - self._t0 >= self._duration + self.settle_max


class ThreeAxisPID(_JointPID):
    """The paper's controller: joint PIDs on U, V, W following the reference; X unpowered.

    Args:
        stage: nominal stage model.
        params: nominal plant parameters (for masses, force limit, encoder resolution).
        dt: control period [s].
        bandwidth: closed-loop bandwidth of each joint loop [Hz].
        velocity_cutoff: low-pass cutoff of the encoder velocity estimate [Hz].
        rest_window: encoders still for this long count as at rest [s].
        settle_max: after the reference ends, report finished after this long anyway [s].
        settle_tolerance: largest joint error [m] at which a move at rest counts settled.
    """

    def __init__(self, stage: Stage, params: PlantParams | None = None, dt: float = DEFAULT_DT, *,
                 bandwidth: float = 40.0, velocity_cutoff: float = 200.0,
                 rest_window: float = 0.02, settle_max: float = 0.3,
                 settle_tolerance: float = 0.3e-6) -> None:
        super().__init__(stage, params, dt, axes=(0, 1, 2), integral=True, bandwidth=bandwidth,
                         velocity_cutoff=velocity_cutoff, rest_window=rest_window,
                         settle_max=settle_max, settle_tolerance=settle_tolerance)


class FourAxisPID(_JointPID):
    """Naive redundant control: four independent joint PIDs to the IK targets.

    With a geometric error the four targets are inconsistent and, with ``integral=True``,
    the integrators fight through the stiff limbs (the internal force grows to the force
    limit). Arguments as :class:`ThreeAxisPID`, plus ``integral`` (PID or PD).

    The default bandwidth is lower (25 Hz) than the other controllers' (40 Hz): along the
    internal mode the four loops push only the carriages (3 kg, against the ~400 Hz limb
    mode), not the 7–8 kg each gain was designed for, so that mode runs ~1.6× faster than
    stated; at 40 Hz it locks into a force-limit cycle after fast moves.
    """

    def __init__(self, stage: Stage, params: PlantParams | None = None, dt: float = DEFAULT_DT, *,
                 integral: bool = True, bandwidth: float = 25.0, velocity_cutoff: float = 200.0,
                 rest_window: float = 0.02, settle_max: float = 0.3,
                 settle_tolerance: float = 0.3e-6) -> None:
        super().__init__(stage, params, dt, axes=(0, 1, 2, 3), integral=integral,
                         bandwidth=bandwidth, velocity_cutoff=velocity_cutoff,
                         rest_window=rest_window, settle_max=settle_max,
                         settle_tolerance=settle_tolerance)


__all__ = ["FourAxisPID", "ThreeAxisPID"]
