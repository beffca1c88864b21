"""The redundant-actuation controller: discrete-time task servo + per-step allocation QP + relief.

:class:`RedundantQPController` estimates the pose by the least-squares FK of all four encoders
and runs the task-space servo law of :mod:`visalign_opt.control.servo` (observer with the
computation delay, PID with a managed integrator, filter at the limb mode; gains from the
sampled model by :func:`~visalign_opt.control.servo.design_servo`). The law's acceleration
becomes a wrench through the rigid task inertia M = M_p + Jᵀ diag(m) J, plus the nominal
Stribeck friction of the reference's joint velocities, and the
:class:`~visalign_opt.control.allocation.RedundantAllocator` turns it into four motor forces.

Stiction (DESIGN §6b): near rest the Stribeck friction turns an integrating loop into a
hunting one. The treatment is an internal-force dither along the null space, with a
closed-loop exit: :mod:`.relief` (phases move → settle → relief → done). The integrator runs
during the move, is released when the settle phase starts, holds after it, and holds inside
a dead band of half an encoder count; the loop stays closed in every phase.

With a failed drive there is no null space, and the dither moves the platform: it shakes
the platform's *rotation*, the one motion that moves all four carriages alike (on the paper
stage each by 75 mm × φ), so that the carriage whose drive failed is dragged through its
limb as far as the others are pushed, whichever drive it is. The dither is the torque four
drives would make pushing ``ReliefOptions.amplitude`` × F_static each along that rotation
(the three working drives make it: on the paper stage two of them, with twice that force),
at ``ReliefOptions.frequency`` rounded to a whole number of control periods (330 Hz → 333 Hz
at 0.25 ms), below the platform's rotation mode on its limbs (≈ 740 Hz), which a dragged
carriage could not follow. The settle judges the pose averaged over one dither period (which
cancels it); the decay starts at a zero crossing and lasts ``ReliefOptions.moving_decay``,
down to ``moving_floor``, so that the carriages stop sliding while the servo holds the mean
pose; the hold after alignment runs without the dither (it would move the aligned platform),
as the joint baselines' does.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace
from typing import Any

import numpy as np
from numba import njit

from ..._validate import finite, flag, instant, integer, positive
from ...exceptions import ControlError, ParameterError
from ...params import PlantParams
from ...pose import Pose2D
from ...stage import Stage
from ...stage._kernels import COEF_AX, COEF_AY, FK_OK, jacobian_phi, paper_forward_into
from ..allocation import RedundantAllocator
from ..reference import Reference
from ..servo import DEFAULT_DT, ServoDesign, ServoTuning, design_servo, servo_step
from ..servo.law import COEF_I_DEADBAND, COEF_KI, ST_INT
from .base import ControllerBase, drive_delay
from .relief import InternalForceRelief, PeriodMean, Phase, RecentPeak, ReliefOptions
from .settle_rules import (
    INTEGRAL_BLEED,
    INTEGRAL_LEARN_AFTER,
    INTEGRAL_LEARN_ERROR,
    MOVE_FORCE_MAX,
    RELIEF_DEADBAND,
    STEADY_FORCE_MIN,
    TRIM_ERROR,
    TRIM_LEARN_ERROR,
    TRIM_SETTLE_SPREAD,
    TRIM_SPREAD_BLOCK,
)

# -- kernel configuration vector (``cfg``) ---------------------------------------------------
CFG_DT = 0  #: control period [s]
CFG_ALPHA = 1  #: low-pass factor of the joint-velocity estimate [-]
CFG_MP = 2  #: platform mass [kg]
CFG_IP = 3  #: platform inertia [kg·m²]
CFG_MC = 4  #: carriage mass [kg]
CFG_FC = 5  #: Coulomb friction of the feed-forward [N]
CFG_FV = 6  #: viscous friction of the feed-forward [N·s/m]
CFG_VEPS = 7  #: velocity that smooths the Coulomb sign [m/s]
CFG_FS = 8  #: static (breakaway) friction of the feed-forward [N]
CFG_VS = 9  #: Stribeck velocity [m/s]
N_CFG = 10

#: distance the allocator's stroke rows keep from the hard stop [m]: with the drive's delay
#: the servo and the stroke rows chatter by ±25 µm where a target lies beyond the stroke
STROKE_MARGIN = 60e-6

#: velocity that smooths sign(v) in the kinetic-friction feed-forward [m/s]
FRICTION_SMOOTHING = 1e-5

#: the longest period of a failed-drive dither [control periods] (0.25 s at 0.25 ms)
MAX_DITHER_PERIOD = 1000
#: most trims per move [-]
MAX_TRIMS = 10


@njit(cache=True)
def _task_kernel(pose, enc, state, servo_coef, servo_state, ref_p, ref_v, ref_a, ref_qd, cfg,
                 coef, null0, wrench, qd_out, integrate, bleed, int_base, rest_tol,
                 hold_only):  # pragma: no cover
    """Joint-velocity estimate, rest anchor, servo law, wrench with feed-forward.

    state rows: 0 previous encoders (4), 1 filtered joint velocities (4), 2 rest anchor (4):
    reset to the encoders when one moved more than ``rest_tol`` from it. The servo's
    integrals first bleed toward ``int_base`` (n,): i ← base + (i − base)·``bleed`` (1: kept).
    With ``hold_only`` the wrench is
    the integrals' part alone (the steady force they have learned; no position or velocity
    feedback). Writes wrench (3,) and qd_out (4,).

    Returns:
        (nᵀF̂, the internal part of the friction feed-forward [N]; anchor moved).
    """
    dt, alpha = cfg[CFG_DT], cfg[CFG_ALPHA]
    moved = False
    for i in range(4):
        if abs(enc[i] - state[2, i]) > rest_tol:
            moved = True
    if moved:
        for i in range(4):
            state[2, i] = enc[i]
    for i in range(4):
        vel = (enc[i] - state[0, i]) / dt
        state[1, i] += alpha * (vel - state[1, i])
        state[0, i] = enc[i]
        qd_out[i] = state[1, i]
    for k in range(servo_state.shape[0]):
        servo_state[k, ST_INT] = int_base[k] + (servo_state[k, ST_INT] - int_base[k]) * bleed
    acc = np.empty(3)
    servo_step(servo_coef, servo_state, pose, ref_p, ref_v, ref_a, integrate, acc)
    if hold_only:
        for k in range(servo_state.shape[0]):
            acc[k] = servo_coef[k, COEF_KI] * servo_state[k, ST_INT]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    jac = np.empty((4, 3))
    for i in range(4):
        jac[i, 0] = coef[i, COEF_AX]
        jac[i, 1] = coef[i, COEF_AY]
        jac[i, 2] = jacobian_phi(coef, i, c, s)
    # w = (M_p + Jᵀ m_c J) a + Jᵀ F̂(q̇_ref)
    fric = np.empty(4)
    for i in range(4):
        v = ref_qd[i]
        # Stribeck: F_c + (F_s − F_c) exp(−(v/v_s)²), signed (smoothed), plus viscous
        level = cfg[CFG_FC] + (cfg[CFG_FS] - cfg[CFG_FC]) * np.exp(-(v / cfg[CFG_VS]) ** 2)
        fric[i] = level * v / (abs(v) + cfg[CFG_VEPS]) + cfg[CFG_FV] * v
    mp = (cfg[CFG_MP], cfg[CFG_MP], cfg[CFG_IP])
    internal = 0.0
    for k in range(3):
        total = mp[k] * acc[k]
        for i in range(4):
            jv = 0.0
            for j in range(3):
                jv += jac[i, j] * acc[j]
            total += jac[i, k] * (cfg[CFG_MC] * jv + fric[i])
        wrench[k] = total
    for i in range(4):
        internal += fric[i] * null0[i]
    return internal, moved


class RedundantQPController(ControllerBase):
    """Discrete-time task servo + per-step allocation QP, with stiction dither and relief.

    Args:
        stage: nominal stage model (the controller never sees the true geometry).
        params: nominal plant parameters (masses, friction, force limit, encoder quantum).
        dt: control period [s] (default 0.25 ms: see :mod:`visalign_opt.control.servo.design`).
        delay: computation delay of the drive [periods] (0 or 1): a command computed from the
            encoders of period k acts from period k + ``delay``. It must match the set-up
            (:class:`~visalign_opt.sim.CommandDelay`).
        tuning: the servo design's knobs (default
            :data:`~visalign_opt.control.servo.DEFAULT_TUNING`).
        backend: allocation QP backend (see :class:`RedundantAllocator`).
        failed: failed actuators (indices or names): the same QP drives the stage on three
            (without a null space: no relief, and the dither rotates the platform; see the
            module's description).
        preload: internal-force setpoint f_pre [N] (0: minimise; > 0 removes backlash).
        relief: end every move with the relief proper (the long dither decay); default only
            when asked per move (``reset(..., relief=True)``, as the hold after alignment does).
        integral: keep the servo's integrator (False: PD with observer).
        friction_feedforward: add the nominal kinetic + viscous friction of the reference's
            joint velocities to the wrench and the internal-force target.
        velocity_cutoff: low-pass cutoff of the joint-velocity estimate the allocator's
            braking rows use [Hz].
        rest_window: encoders still for this long count as at rest [s].
        settle_tolerance: measured pose error [m] (and [rad] × the stage's arm) within which
            a move counts settled (one encoder count by default).
        settle_max: the settle phase ends after this long even if not within tolerance [s].
        relief_options: the dither (:class:`ReliefOptions`); with a failed drive its
            ``amplitude`` is × F_static per carriage (the joint baselines' unit) and its
            ``frequency`` is rounded to a whole number of periods.
        failed_drive_dither: with a failed drive, end each move with the rotation dither
            (False: the stage settles on its P/D terms and stiction alone).
        trims: after the relief proper, settle again up to this many times while the
            measured pose error exceeds ``TRIM_ERROR`` and the settle before held it within
            ``TRIM_SETTLE_SPREAD`` (0: the relief's last slips stay; the pose first at the
            cost of some locked force, see ``TRIM_ERROR``).
        **allocator_options: passed to :class:`RedundantAllocator` (weights, stroke margin,
            brake_accel, velocity_limit, reserve, strict).
    """

    def __init__(self, stage: Stage, params: PlantParams | None = None,
                 dt: float = DEFAULT_DT, *, delay: int = 1, tuning: ServoTuning | None = None,
                 backend: str = "daqp", failed: Iterable[int | str] = (), preload: float = 0.0,
                 relief: bool = False, integral: bool = True, friction_feedforward: bool = True,
                 velocity_cutoff: float = 200.0, rest_window: float = 0.005,
                 settle_tolerance: float = 0.1e-6, settle_max: float = 0.1,
                 relief_options: ReliefOptions | None = None,
                 failed_drive_dither: bool = True, trims: int = 1,
                 **allocator_options: Any) -> None:
        delay = drive_delay(delay)
        design = design_servo(stage, params, positive(dt, "dt"), delay=delay,
                              tuning=tuning)
        super().__init__(stage, params, dt, bandwidth=design.tuning.bandwidth,
                         velocity_cutoff=velocity_cutoff, settle_max=settle_max)
        p = self.params
        self.delay = delay
        self.design: ServoDesign = design
        self._servo_coef = np.ascontiguousarray(design.coef.copy())
        jac0 = stage.jacobian(Pose2D())
        # length that turns a rotation error into a corner displacement: h for the paper stage
        self._phi_arm = 2.0 * float(np.max(np.abs(jac0[:, 2])))
        # the task inertia at home (its diagonal), a moment as the force at a corner: turns an
        # integral's acceleration into the force it holds [N]
        inertia = (np.diag([p.platform_mass, p.platform_mass, p.inertia])
                   + p.carriage_mass * jac0.T @ jac0)
        self._force_scale = np.diag(inertia) / np.array([1.0, 1.0, 0.5 * self._phi_arm])
        # the integrator holds within half an encoder count (a corner's worth for φ)
        half_count = 0.5 * p.encoder_resolution
        self._servo_coef[:, COEF_I_DEADBAND] = (half_count, half_count,
                                                half_count / self._phi_arm)
        # the stroke rows look one period further ahead per period of delay (a command acts
        # only after the commands already in flight), and keep a wider margin from the stop
        allocator_options.setdefault("stroke_margin", STROKE_MARGIN)
        self.allocator = RedundantAllocator(stage, p, self.dt * (1 + self.delay),
                                            backend=backend, failed=failed, **allocator_options)
        self.preload = finite(preload, "preload")  # [N]
        self.relief = flag(relief, "relief") and not self.allocator.failed
        self.integral = flag(integral, "integral")
        self.settle_tolerance = positive(settle_tolerance, "settle_tolerance")
        self._tolerance = self.settle_tolerance
        self.trims = integer(trims, "trims", minimum=0, maximum=MAX_TRIMS)
        self._trims = 0  # trims in this move
        self._trim_t0 = 0.0  # when the latest trim started [s]
        #: the settle's recent peak error, which a trim judges (TRIM_SETTLE_SPREAD)
        self._settle_peak = RecentPeak(round(TRIM_SPREAD_BLOCK / self.dt))
        n0 = stage.internal_mode(Pose2D())
        self.slip_force = p.friction_static / float(np.min(np.abs(n0)))  # F_slip [N]
        options = ReliefOptions() if relief_options is None else relief_options
        self.failed_drive_dither = (flag(failed_drive_dither, "failed_drive_dither")
                                    and bool(self.allocator.failed))
        #: the pose averaged over one dither period (a failed drive's dither moves the
        #: platform), None without that dither
        self._pose_mean: PeriodMean | None = None
        if self.failed_drive_dither:
            period = round(1.0 / (options.frequency * self.dt))  # [control periods]
            if not 2 <= period <= MAX_DITHER_PERIOD:
                raise ParameterError(
                    f"relief frequency {options.frequency:g} Hz gives a failed-drive dither of "
                    f"{period} control periods; it must be 2 to {MAX_DITHER_PERIOD} (at most "
                    "half the sampling rate)", name="relief_options", value=options.frequency)
            if options.moving_floor >= min(options.amplitude, options.relief_amplitude):
                raise ParameterError(
                    "relief moving_floor must be below the relief amplitudes: a failed "
                    "drive's dither decays to it", name="relief_options",
                    value=options.moving_floor)
            self._relief = InternalForceRelief(
                replace(options, frequency=1.0 / (period * self.dt),
                        settle_decay=options.moving_decay, floor=options.moving_floor),
                max(p.friction_static, 1e-12), continuous=True)
            self._pose_mean = PeriodMean(period, 3)
        else:
            self._relief = InternalForceRelief(options, max(self.slip_force, 1e-12),
                                               enabled=not self.allocator.failed)
        rotation = jac0[:, 2] / np.max(np.abs(jac0[:, 2]))  # joint motion of a rotation
        self._dither_wrench = jac0.T @ rotation  # (3,) wrench per newton of dither [N, N·m]
        self._relieve = self.relief  # this move ends with the relief proper
        self._bleed = math.exp(-self.dt / INTEGRAL_BLEED)
        self._learned = False  # a steady force learned since the move ended
        self._learn_periods = max(1, round(INTEGRAL_LEARN_AFTER / self.dt))
        self._after_move = 0  # control periods since the move ended
        ff = 1.0 if flag(friction_feedforward, "friction_feedforward") else 0.0
        self._cfg = np.array([self.dt, self._alpha, p.platform_mass, p.inertia, p.carriage_mass,
                              ff * p.friction_coulomb, ff * p.friction_viscous,
                              FRICTION_SMOOTHING, ff * p.friction_static,
                              max(p.stribeck_velocity, 1e-12)])
        self._coef = np.ascontiguousarray(stage.ik_coefficients)
        self._null0 = np.ascontiguousarray(n0)
        self._paper_h = stage.paper_h
        self._state = np.zeros((3, 4))
        self._servo_state = design.initial_state(np.zeros(3))
        self._int_base = np.zeros(self._servo_state.shape[0])  # the integrals at reset
        self._started = False
        self._rest_tol = 1.5 * max(p.encoder_resolution, 1e-12)
        self._rest_window = positive(rest_window, "rest_window")
        self._rest_since = 0.0
        self._pose = np.zeros(3)
        self._wrench = np.zeros(3)
        self._qd = np.zeros(4)
        self._ref = np.zeros((3, 3))
        self._goal = np.zeros(3)
        self.internal_command = 0.0
        _task_kernel(self._pose, self._qd, self._state.copy(), self._servo_coef,
                     self._servo_state.copy(), self._pose, self._pose, self._pose, self._qd,
                     self._cfg, self._coef, self._null0, self._wrench, self._qd.copy(), True,
                     1.0, self._int_base, 1.0, False)  # compile before the first real step

    @property
    def settle_budget(self) -> float:
        """Longest time from the reference's end until :meth:`finished` can be True [s]."""
        relief = self._pose_mean is None  # none with the failed-drive dither
        trims = self.trims * (self.settle_max + self._relief.decay_time(False, True)) if (
            relief and self._relief.enabled) else 0.0
        return (self.settle_max + self._relief.decay_time(relief) + trims + self._rest_window
                + 4.0 * self.dt)

    @property
    def usable_stroke(self) -> float:
        """±(stroke − the allocator's braking margin) [m]: the stroke rows stop a joint there."""
        return self.allocator.usable_stroke

    @property
    def phase(self) -> Phase:
        """Where the controller is: idle, move, settle, relief or done."""
        return self._relief.phase

    # -- estimation ------------------------------------------------------------------------
    def _estimate(self, enc: np.ndarray) -> None:
        if self._paper_h is not None:
            if paper_forward_into(enc, self._paper_h, self._pose) != FK_OK:
                raise ControlError(
                    f"encoder readings {enc} imply no real platform rotation (beyond the "
                    "stage's range): check the encoders")
        else:
            pose = self.stage.forward(enc)
            self._pose[:] = (pose.x, pose.y, pose.phi)

    @property
    def pose_estimate(self) -> Pose2D:
        """The latest least-squares FK pose estimate from the encoders."""
        return Pose2D(*self._pose)

    # -- protocol --------------------------------------------------------------------------
    def reset(self, reference: Reference, encoders: object, t: float = 0.0, *,
              settle_tolerance: float | None = None, relief: bool | None = None) -> None:
        """Start following ``reference`` from the current ``encoders`` [m] at time ``t`` [s].

        The servo's integrators, filter and last command carry over from the previous move
        (no bump at a new move); the observer restarts at the measured pose.

        Args:
            reference: what to follow.
            encoders: current readings [m], shape (4,).
            t: current time [s].
            settle_tolerance: the move counts settled within this pose error [m] (never
                tighter than the controller's ``settle_tolerance``).
            relief: end this move with the relief proper (default the controller's
                ``relief``); with a failed actuator there is none, and the move (the hold
                after alignment) runs without the dither, which would move the platform.
        """
        relief = self._relief_flag(relief)
        enc = self._begin(reference, encoders, t)
        self._tolerance = self._move_tolerance(settle_tolerance)
        relieve = self.relief if relief is None else bool(relief)
        self._relieve = relieve and not self.allocator.failed
        if self._pose_mean is not None:  # the failed-drive dither, off in a hold
            self._relief.enabled = not relieve
            self._pose_mean.reset()
        self._estimate(enc)
        if self._started and self._learned and self._learned_force() < MOVE_FORCE_MAX:
            self._servo_state[:, ST_INT] = self._int_base  # it lasted for its move
        previous = self._servo_state if self._started else None
        self._servo_state = self.design.initial_state(self._pose, previous=previous)
        self._started = True
        goal = self._end.pose
        self._goal[:] = (goal.x, goal.y, goal.phi)
        self._state[:] = 0.0
        self._state[0] = enc
        self._state[2] = enc
        self._rest_since = float(t)
        self.allocator.reset()
        self._relief.begin_move(t)
        self._after_move = 0
        self._learned = False
        self._trims = 0
        self._settle_peak.reset()
        # what the integrals carry into this move is the steady force learned before (the
        # friction part was released): the release after the move goes back to it
        self._int_base[:] = self._servo_state[:, ST_INT]
        self.internal_command = self.preload

    def step(self, t: float, encoders: object) -> np.ndarray:
        """Motor forces [N], shape (4,), for the readings ``encoders`` [m] at time ``t`` [s]."""
        enc = self._check_encoders(encoders, t)
        if enc is None:  # fault: the safe stop (see ControllerBase)
            return self._u
        assert self.reference is not None  # _check_encoders raises before reset()
        tau = t - self._t0
        ref = self.reference.sample(tau + self.delay * self.dt)  # when the command acts
        self._estimate(enc)
        error = self._error(self._pose if self._pose_mean is None
                            else self._pose_mean.add(self._pose))
        phase = self._relief.update(
            t, reference_over=tau >= self._duration, within=error <= self._tolerance,
            timed_out=(t - self._trim_t0 >= self.settle_max if self._relief.trimming
                       else tau >= self._duration + self.settle_max), relieve=self._relieve)
        if (phase == Phase.DONE and (self._relieve or self._relief.trimming)
                and self._trims < self.trims and error > TRIM_ERROR
                and self._settle_peak.value <= TRIM_SETTLE_SPREAD):
            # the relief proper (or the trim before) left the platform off, and the settle
            # before it could hold the platform closer: trim
            self._trims += 1
            self._settle_peak.reset()
            self._relieve = False
            self._trim_t0 = t
            self._after_move = 0
            self._relief.settle_again(t)
            phase = Phase.SETTLE
        if phase == Phase.SETTLE:
            self._settle_peak.add(error)
        rp, r = ref.pose, self._ref
        r[0, 0], r[0, 1], r[0, 2] = rp.x, rp.y, rp.phi
        r[1] = ref.velocity
        r[2] = ref.acceleration
        # integrator management: it runs during the move, where it takes up what the friction
        # feed-forward misses of the kinetic friction; once the dither makes the carriages
        # slide at the goal (settle) that friction averages out, so the integral is released
        # (INTEGRAL_BLEED) instead of pushing the platform past the goal. An error beyond
        # INTEGRAL_LEARN_ERROR that outlasts INTEGRAL_LEARN_AFTER in the settle is a steady
        # force: the integral learns it while the dither is on, and from then on holds it (a
        # smaller one the position loop holds; learning it, or the relief's excursions,
        # would learn friction and lock newtons in). After the dither the
        # carriages stick, and integrating through stiction would wind up and hunt. In the
        # relief proper, inside its dead band, the loop holds only the integral's force: the
        # joints carry the sweep alone, so that no position feedback biases where each
        # carriage slips (it leaves newtons locked)
        if phase != Phase.MOVE:
            self._after_move += 1
        hold_only = bool(phase == Phase.RELIEF and self._relieve
                         and error <= RELIEF_DEADBAND)
        trimming = self._relief.trimming and phase == Phase.RELIEF  # a trim's slow decay
        learning = ((phase == Phase.SETTLE and error > INTEGRAL_LEARN_ERROR
                     or trimming and error > TRIM_LEARN_ERROR)
                    and self._after_move > self._learn_periods)
        self._learned = self._learned or learning
        integrate = (self.integral and self._unsaturated() and not hold_only
                     and (phase == Phase.MOVE or learning))
        # released until a steady force is learned, then held (if it is one: STEADY_FORCE_MIN)
        releasing = phase != Phase.MOVE and not (
            self._learned and (learning or self._learned_force() >= STEADY_FORCE_MIN))
        fric_internal, moved = _task_kernel(
            self._pose, enc, self._state, self._servo_coef, self._servo_state, r[0], r[1],
            r[2], ref.qd, self._cfg, self._coef, self._null0, self._wrench, self._qd,
            integrate, self._bleed if releasing else 1.0, self._int_base, self._rest_tol,
            hold_only)
        if moved:
            self._rest_since = t
        self._at_rest = t - self._rest_since >= self._rest_window
        if self._pose_mean is None:
            target = self.preload + fric_internal + self._relief.dither(t)
        else:  # a failed drive: the dither rotates the platform
            target = self.preload + fric_internal
            self._wrench += self._relief.dither(t) * self._dither_wrench
        self.internal_command = target
        res = self.allocator.allocate_fast(self._pose[2], self._wrench, target, enc, self._qd)
        self.last_allocation = res
        self._u = res.u
        return res.u

    def finished(self, t: float) -> bool:
        """Move over, settled, dither decayed and the encoders at rest (``t`` [s] finite)."""
        if type(t) is not float or not math.isfinite(t):
            instant(t, "t")
        return self._relief.phase == Phase.DONE and self._at_rest

    # -- phases ----------------------------------------------------------------------------
    def _unsaturated(self) -> bool:
        res = self.last_allocation
        return res is None or (res.found and not res.limited)

    def _learned_force(self) -> float:
        """The largest force the integrals hold beyond what they carried into the move [N]."""
        held = (self._servo_coef[:, COEF_KI] * (self._servo_state[:, ST_INT] - self._int_base)
                * self._force_scale)
        return float(np.max(np.abs(held)))

    def _error(self, p: np.ndarray) -> float:
        """The pose ``p``'s error from the goal, largest of x, y and φ × arm [m]."""
        g = self._goal
        return max(abs(g[0] - p[0]), abs(g[1] - p[1]), abs(g[2] - p[2]) * self._phi_arm)


__all__ = ["RedundantQPController"]
