"""Joint-space baselines: the paper's 3-axis PID and a naive 4-axis PID, on the same design.

:class:`ThreeAxisPID` is the paper's controller (joint PIDs on U, V, W following the
reference's IK; X unpowered). :class:`FourAxisPID` runs four independent joint PIDs: with a
geometric error their targets are inconsistent and the integrators fight through the limbs.

Both get their gains from the same discrete-time procedure as the redundant controller
(:func:`~visalign_opt.control.servo.design_joint_servo`: the SISO joint's two-mass model,
sampled with the hold and the drive's computation delay, observer, limb-mode filter, placed
PID; margins in ``benchmarks/servo_margins.py``), and the same stiction treatment where the
architecture allows it: a dither at the end of each move whose amplitude comes from the
nominal static friction, with the same closed-loop exit and decay
(:class:`~visalign_opt.control.controllers.relief.InternalForceRelief`'s phase machine).
Joints have no null space, so their dither is a force on each powered joint, in phase, and
it moves the platform (from rest, measured on the simulator: the paper's three joints at
330 Hz shake it 2.6 µm and 52 µrad peak to peak, four joints at 1 kHz 7.8 µrad), where the
redundant controller's moves none. That difference is the architecture's, not the tuning's.
The hold after alignment (``reset(..., relief=True)``) runs without the dither, which would
move the aligned platform; the integrators run in every phase.
"""

from __future__ import annotations

import math

import numpy as np

from ..._validate import flag, positive
from ...params import PlantParams
from ...stage import Stage
from ..reference import Reference
from ..servo import DEFAULT_DT, ServoTuning, design_joint_servo, servo_applied, servo_step
from ..servo.law import COEF_I_DEADBAND, COEF_KI
from .base import ControllerBase, RestDetector, drive_delay
from .relief import InternalForceRelief, PeriodMean, Phase, ReliefOptions

#: the joint dither's amplitude, × the nominal static friction of one carriage [-]: the force
#: per carriage of the redundant controller's dither (3 × F_slip along n, with ``|nᵢ|`` = ½).
#: Measured on 200 random worlds (``experiments/monte_carlo.py --n 200``), aligned: four
#: joints at 1 kHz 100 / 100 / 100 / 89 % at 1.5 / 2 / 3 / 6 ×; the paper's recipe at
#: 330 Hz 90 / 99.5 / 92.5 % at 1.5 / 2 / 3 ×
JOINT_DITHER_AMPLITUDE = 3.0
#: decay of the joint dither after a move [s]: four half periods of the 330 Hz dither of a
#: dragged carriage, twelve of the 1 kHz one (the baselines keep the decay they were
#: measured with; the redundant controller's settle decays over 12 ms)
JOINT_DITHER_DECAY = 0.006


class _JointPID(ControllerBase):
    """Independent designed joint PIDs on the powered ``axes`` tracking the reference's q (IK)."""

    def __init__(self, stage: Stage, params: PlantParams | None, dt: float, *,
                 axes: tuple[int, ...], integral: bool, delay: int, tuning: ServoTuning | None,
                 dither: bool, rest_window: float, settle_max: float,
                 settle_tolerance: float) -> None:
        delay = drive_delay(delay)
        design = design_joint_servo(stage, params, positive(dt, "dt"), delay=delay,
                                    tuning=tuning, joints=axes)
        super().__init__(stage, params, dt, bandwidth=design.tuning.bandwidth,
                         velocity_cutoff=200.0, settle_max=settle_max)
        p = self.params
        self.design = design
        self.delay = delay
        self.axes = axes
        self._axes = np.array(axes)
        self.integral = flag(integral, "integral")
        self._coef = np.ascontiguousarray(design.coef.copy())
        # the integrator holds within half an encoder count; a PD has none
        self._coef[:, COEF_I_DEADBAND] = 0.5 * p.encoder_resolution
        if not self.integral:
            self._coef[:, COEF_KI] = 0.0
        self._mass = design.nominal_mass  # [kg] per powered joint: u = m a
        self._rest = RestDetector(p.encoder_resolution, positive(rest_window, "rest_window"))
        self.settle_tolerance = positive(settle_tolerance, "settle_tolerance")
        self._tolerance = self.settle_tolerance
        self._err_max = math.inf
        self.dither = flag(dither, "dither")
        self._dithering = self.dither  # this move ends with the dither
        # all carriages powered: each is dithered at a quarter of the sampling rate (1 kHz at
        # the default 0.25 ms; four samples a period, and the settle judges the error averaged
        # over one period, which cancels it exactly). It still moves the platform: in phase
        # on four joints it is a pure rotation, and the platform's rotation on its limbs
        # (≈ 740 Hz with the carriages) is too light to stay still (7.8 µrad at 1 kHz); at
        # 330 Hz the same amplitude aligned only 50.5 % of 200 random worlds. An unpowered
        # carriage (the paper's X) can only be dragged through its limb: then the dither runs
        # at the redundant controller's 330 Hz, below the limb mode, where it moves the
        # platform and the dragged carriage with it (at 1 kHz and 6 ×, 55 %)
        dragged = len(axes) < 4
        frequency = ReliefOptions().frequency if dragged else 0.25 / self.dt
        self._stiction = InternalForceRelief(
            ReliefOptions(amplitude=JOINT_DITHER_AMPLITUDE, frequency=frequency,
                          settle_decay=JOINT_DITHER_DECAY),
            max(p.friction_static, 1e-12), enabled=self.dither)
        self._errors = PeriodMean(1 if dragged else 4, len(axes))
        self._servo_state: np.ndarray | None = None
        self._accel = np.zeros(len(axes))

    @property
    def settle_budget(self) -> float:
        """Longest time from the reference's end until :meth:`finished` can be True [s]."""
        return self.settle_max + self._stiction.decay_time(False) + self._rest.window

    @property
    def phase(self) -> Phase:
        """Where the controller is: idle, move, settle, relief (the dither's decay) or done."""
        return self._stiction.phase

    def reset(self, reference: Reference, encoders: object, t: float = 0.0, *,
              settle_tolerance: float | None = None, relief: bool | None = None) -> None:
        """Start following ``reference`` from the current ``encoders`` [m] at time ``t`` [s].

        The integrators, filters and last command carry over from the previous move (no bump
        at a new move); the observers restart at the measured joints.

        Args:
            reference: what to follow.
            encoders: current readings [m], shape (4,).
            t: current time [s].
            settle_tolerance: the move counts settled within this joint error [m] (never
                tighter than ``settle_tolerance`` of the controller).
            relief: this move is the hold after alignment (joint PIDs have no internal-force
                relief): it runs without the dither, which would move the aligned platform.
        """
        relief = self._relief_flag(relief)
        enc = self._begin(reference, encoders, t)
        self._rest.reset(enc, float(t))
        self._tolerance = self._move_tolerance(settle_tolerance)
        self._err_max = math.inf
        self._errors.reset()
        self._servo_state = self.design.initial_state(enc[self._axes],
                                                      previous=self._servo_state)
        self._dithering = self.dither and not relief
        self._stiction.enabled = self._dithering
        self._stiction.begin_move(t)

    def step(self, t: float, encoders: object) -> np.ndarray:
        """Motor forces [N], shape (4,), for the readings ``encoders`` [m] at time ``t`` [s]."""
        enc = self._check_encoders(encoders, t)
        if enc is None:  # fault: the safe stop (see ControllerBase)
            return self._u
        assert self.reference is not None and self._servo_state is not None  # after reset()
        tau = t - self._t0
        ax = self._axes
        err = self._errors.add(self.reference.sample(tau).q[ax] - enc[ax])
        self._err_max = float(np.max(np.abs(err)))
        self._stiction.update(
            t, reference_over=tau >= self._duration, within=self._err_max <= self._tolerance,
            timed_out=tau >= self._duration + self.settle_max, relieve=False)
        # the integrators run in every phase: they hold what the dither cannot average out
        # (the dragged carriage of an unpowered axis, the four joints' fight over
        # inconsistent targets); on 200 random worlds (dither 2 × and 6 ×), releasing them
        # after the move as the redundant controller does aligned 98.0 % (paper's recipe) and
        # 88.5 % (four joints), against 99.5 % and 89.0 %
        state = self._servo_state
        ref = self.reference.sample(tau + self.delay * self.dt)  # when the command acts
        servo_step(self._coef, state, enc[ax], ref.q[ax], ref.qd[ax], ref.qdd[ax],
                   self.integral, self._accel)
        u = np.zeros(4)
        u[ax] = self._mass * self._accel + self._stiction.dither(t)
        umax = self.params.force_limit
        clipped = np.clip(u, -umax, umax)
        if np.any(clipped != u):  # tell the observers what the drive will apply
            servo_applied(self._coef, state, clipped[ax] / self._mass)
        self._u = clipped
        self._at_rest = self._rest.update(enc, t)
        return self._u

    def finished(self, t: float) -> bool:
        """Dither decayed (or the move settled, without one) and the encoders at rest.

        After ``settle_budget`` past the reference's end it reports finished anyway.
        """
        if self.reference is None or not self._move_over(t):
            return False
        if t - self._t0 >= self._duration + self.settle_budget:
            return True
        if self._dithering:
            return self._stiction.phase == Phase.DONE and self._at_rest
        return self._at_rest and self._err_max <= self._tolerance


class ThreeAxisPID(_JointPID):
    """The paper's controller: joint PIDs on U, V, W following the reference; X unpowered.

    Args:
        stage: nominal stage model.
        params: nominal plant parameters (masses, friction, force limit, encoder resolution).
        dt: control period [s].
        delay: computation delay of the drive [periods] (0 or 1), as in the set-up.
        tuning: the design's knobs (default
            :data:`~visalign_opt.control.servo.JOINT_TUNING`).
        dither: end each move with the joint dither (False: the integrators alone break
            stiction).
        rest_window: encoders still for this long count as at rest [s].
        settle_max: after the reference ends, the settle phase lasts at most this long [s].
        settle_tolerance: largest joint error [m] at which a move counts settled.
    """

    def __init__(self, stage: Stage, params: PlantParams | None = None, dt: float = DEFAULT_DT, *,
                 delay: int = 1, tuning: ServoTuning | None = None, dither: bool = True,
                 rest_window: float = 0.02, settle_max: float = 0.3,
                 settle_tolerance: float = 0.3e-6) -> None:
        super().__init__(stage, params, dt, axes=(0, 1, 2), integral=True, delay=delay,
                         tuning=tuning, dither=dither, rest_window=rest_window,
                         settle_max=settle_max, settle_tolerance=settle_tolerance)


class FourAxisPID(_JointPID):
    """Naive redundant control: four independent joint PIDs to the IK targets.

    With a geometric error the four targets are inconsistent and, with ``integral=True``,
    the integrators fight through the stiff limbs (the internal force grows toward the
    force limit). Arguments as :class:`ThreeAxisPID`, plus ``integral`` (PID or PD: the
    same design without its integral term).
    """

    def __init__(self, stage: Stage, params: PlantParams | None = None, dt: float = DEFAULT_DT, *,
                 integral: bool = True, delay: int = 1, tuning: ServoTuning | None = None,
                 dither: bool = True, rest_window: float = 0.02, settle_max: float = 0.3,
                 settle_tolerance: float = 0.3e-6) -> None:
        super().__init__(stage, params, dt, axes=(0, 1, 2, 3), integral=integral, delay=delay,
                         tuning=tuning, dither=dither, rest_window=rest_window,
                         settle_max=settle_max, settle_tolerance=settle_tolerance)


__all__ = ["JOINT_DITHER_AMPLITUDE", "FourAxisPID", "ThreeAxisPID"]
