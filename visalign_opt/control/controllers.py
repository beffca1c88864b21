"""Per-step stage controllers: the paper's 3-axis PID, a naive 4-axis PID and the redundant QP.

All three follow any :class:`~visalign_opt.control.reference.Reference` and share one protocol::

    ctrl.reset(reference, encoders, t=0.0)   # start a move from the current readings
    u = ctrl.step(t, encoders)               # motor forces (U, V, W, X) [N], shape (4,)
    ctrl.finished(t)                          # move (and relief) done, at rest by measurement

They see only what a real controller sees: encoder readings, their own commands, the nominal
stage model and the nominal plant parameters (masses, friction). Gains come from a stated
closed-loop bandwidth: a PID places a triple pole at ω = 2π·bandwidth on the nominal mass
(Kp = 3mω², Kd = 3mω, Ki = mω³), a PD a double pole (Kp = mω², Kd = 2mω).

:class:`RedundantQPController` estimates the pose by least-squares FK of all four encoders,
runs a task-space PID with feed-forward of the reference acceleration through the task-space
inertia M = M_p + Jᵀ diag(m) J and kinetic-friction feed-forward, and hands the wrench to the
:class:`~visalign_opt.control.allocation.RedundantAllocator`. At the end of a move, at rest, it
runs the friction-aware relief of DESIGN §6: the task wrench is ramped to zero (stiction holds
the platform), then the internal force command sweeps a sine of decaying amplitude from
above the nominal slip level to zero, so that the carriages slip along the internal mode
(which moves no platform) until the locked internal force is within one sweep decrement of
the preload.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
from numba import njit

from .._validate import as_array, finite, positive
from ..exceptions import InputError, ParameterError
from ..pose import Pose2D
from ..params import PlantParams
from ..stage import Stage
from .allocation import AllocationResult, RedundantAllocator
from .reference import Reference


def pid_gains(mass: float, bandwidth_hz: float, *, integral: bool = True
              ) -> tuple[float, float, float]:
    """Gains that place the closed-loop poles of ``mass``·ẍ = F at −ω (ω = 2π·bandwidth).

    Args:
        mass: the plant mass (or inertia) the loop drives [kg] or [kg·m²].
        bandwidth_hz: the closed-loop bandwidth [Hz].
        integral: PID with a triple pole (True) or PD with a double pole (False).

    Returns:
        (Kp [N/m], Kd [N·s/m], Ki [N/(m·s)]); Ki = 0 for the PD.
    """
    w = 2.0 * math.pi * positive(bandwidth_hz, "bandwidth_hz")
    m = positive(mass, "mass")
    if integral:
        return 3.0 * m * w * w, 3.0 * m * w, m * w**3
    return m * w * w, 2.0 * m * w, 0.0


def nominal_joint_mass(stage: Stage, params: PlantParams) -> np.ndarray:
    """Mass each joint's motor sees in the rigid nominal model: 1/(J M⁻¹ Jᵀ)ᵢᵢ [kg], (4,)."""
    jac = stage.jacobian(Pose2D())
    mass = (np.diag([params.platform_mass, params.platform_mass, params.inertia])
            + params.carriage_mass * jac.T @ jac)
    return 1.0 / np.diag(jac @ np.linalg.solve(mass, jac.T))


class _RestDetector:
    """At rest when no encoder moved more than one count over a time window."""

    def __init__(self, resolution: float, window: float) -> None:
        self._tol = 1.5 * max(resolution, 1e-12)
        self._window = window
        self._anchor = np.zeros(4)
        self._since = 0.0

    def reset(self, encoders: np.ndarray, t: float) -> None:
        self._anchor = encoders.copy()
        self._since = t

    def update(self, encoders: np.ndarray, t: float) -> bool:
        """Feed a reading; return True when at rest for the whole window."""
        if np.max(np.abs(encoders - self._anchor)) > self._tol:
            self._anchor = encoders.copy()
            self._since = t
        return t - self._since >= self._window


class _Controller:
    """Shared set-up: nominal model, period, reference bookkeeping and rest detection."""

    def __init__(self, stage: Stage, params: PlantParams | None, dt: float, *,
                 bandwidth: float, velocity_cutoff: float, rest_window: float,
                 settle_max: float) -> None:
        if not isinstance(stage, Stage) or stage.n_limbs != 4:
            raise ParameterError("controllers need a 4-limb Stage", name="stage")
        self.stage = stage
        self.params = PlantParams() if params is None else params
        self.dt = positive(dt, "dt")
        self.bandwidth = positive(bandwidth, "bandwidth")
        cutoff = positive(velocity_cutoff, "velocity_cutoff")
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff * self.dt)  # low-pass factor
        self.settle_max = positive(settle_max, "settle_max", allow_zero=True)
        self._rest = _RestDetector(self.params.encoder_resolution,
                                   positive(rest_window, "rest_window"))
        self.reference: Reference | None = None
        self.last_allocation: AllocationResult | None = None
        self._t0 = 0.0
        self._at_rest = False
        self._u = np.zeros(4)

    def _begin(self, reference: Reference, encoders: object, t: float) -> np.ndarray:
        if not isinstance(reference, Reference):
            raise InputError("reference must implement the Reference protocol (duration, "
                             "sample(t))", name="reference")
        enc = as_array(encoders, "encoders", (4,))
        self.reference = reference
        self._t0 = float(t)
        self._duration = float(reference.duration)
        self._rest.reset(enc, float(t))
        self._at_rest = False
        self._u = np.zeros(4)
        return enc

    def _check_encoders(self, encoders: object) -> np.ndarray:
        if self.reference is None:
            raise InputError("call reset(reference, encoders) before step()", name="reference")
        if (isinstance(encoders, np.ndarray) and encoders.shape == (4,)
                and encoders.dtype == np.float64 and math.isfinite(encoders.sum())):
            return encoders
        return as_array(encoders, "encoders", (4,))

    def _move_over(self, t: float) -> bool:
        return t - self._t0 >= self._duration


class _JointPID(_Controller):
    """Independent joint PIDs on the powered ``axes`` tracking the reference's q (IK)."""

    def __init__(self, stage: Stage, params: PlantParams | None, dt: float, *,
                 axes: tuple[int, ...], integral: bool, bandwidth: float,
                 velocity_cutoff: float, rest_window: float, settle_max: float,
                 settle_tolerance: float) -> None:
        super().__init__(stage, params, dt, bandwidth=bandwidth, velocity_cutoff=velocity_cutoff,
                         rest_window=rest_window, settle_max=settle_max)
        self.axes = axes
        self.settle_tolerance = positive(settle_tolerance, "settle_tolerance")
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

    def reset(self, reference: Reference, encoders: object, t: float = 0.0) -> None:
        """Start following ``reference`` from the current ``encoders`` [m] at time ``t`` [s]."""
        enc = self._begin(reference, encoders, t)
        self._err_max = math.inf
        self._integ[:] = 0.0
        self._prev = enc.copy()
        self._qd[:] = 0.0

    def step(self, t: float, encoders: object) -> np.ndarray:
        """Motor forces [N], shape (4,), for the readings ``encoders`` [m] at time ``t`` [s]."""
        enc = self._check_encoders(encoders)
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
        settled = self._at_rest and self._err_max <= self.settle_tolerance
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

    def __init__(self, stage: Stage, params: PlantParams | None = None, dt: float = 1e-3, *,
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

    def __init__(self, stage: Stage, params: PlantParams | None = None, dt: float = 1e-3, *,
                 integral: bool = True, bandwidth: float = 25.0, velocity_cutoff: float = 200.0,
                 rest_window: float = 0.02, settle_max: float = 0.3,
                 settle_tolerance: float = 0.3e-6) -> None:
        super().__init__(stage, params, dt, axes=(0, 1, 2, 3), integral=integral,
                         bandwidth=bandwidth, velocity_cutoff=velocity_cutoff,
                         rest_window=rest_window, settle_max=settle_max,
                         settle_tolerance=settle_tolerance)


@njit(cache=True)
def _paper_fk(enc, h, out):  # pragma: no cover - compiled
    """Closed-form least-squares FK of the paper's stage (see Stage.forward)."""
    u, v, w, x = enc[0], enc[1], enc[2], enc[3]
    arg = (1.0 + 0.5 * (u + v + w + x) / h) / np.sqrt(2.0)
    arg = min(max(arg, -1.0), 1.0)
    out[0] = 0.5 * (u - w)
    out[1] = 0.5 * (v - x)
    out[2] = np.arcsin(arg) - np.pi / 4.0


@njit(cache=True)
def _task_kernel(pose, enc, state, ref_p, ref_v, ref_a, ref_qd, gains, cfg, geo, wrench,
                 qd_out, integrate, rest_tol):  # pragma: no cover - compiled
    """Velocity estimates, task PID with inertia and friction feed-forward.

    state rows: 0 previous pose, 1 filtered pose velocity, 2 integral of the pose error,
    3 previous encoders (4), 4 filtered joint velocities (4), 5 rest anchor (4): reset to the
    encoders when one moved more than ``rest_tol`` from it. gains rows: kp, kd, ki (3).
    cfg: dt, alpha, m_p, I_p, m_c, F_c, viscous, v_eps, integral limits (3). geo: the
    allocator's Jacobian pieces. Writes wrench (3,) and qd_out (4,).

    Returns:
        (nᵀF̂, the internal part of the friction feed-forward [N]; anchor moved).
    """
    dt, alpha = cfg[0], cfg[1]
    moved = False
    for i in range(4):
        if abs(enc[i] - state[5, i]) > rest_tol:
            moved = True
    if moved:
        for i in range(4):
            state[5, i] = enc[i]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    for k in range(3):
        vel = (pose[k] - state[0, k]) / dt
        state[1, k] += alpha * (vel - state[1, k])
        state[0, k] = pose[k]
    for i in range(4):
        vel = (enc[i] - state[3, i]) / dt
        state[4, i] += alpha * (vel - state[4, i])
        state[3, i] = enc[i]
        qd_out[i] = state[4, i]
    jac = np.empty((4, 3))
    for i in range(4):
        jac[i, 0] = geo[4, i]
        jac[i, 1] = geo[5, i]
        jac[i, 2] = c * geo[0, i] + s * geo[1, i]
    acc = np.empty(3)
    for k in range(3):
        e = ref_p[k] - pose[k]
        if integrate:
            lim = cfg[8 + k]
            state[2, k] = min(max(state[2, k] + e * dt, -lim), lim)
        acc[k] = ref_a[k] + gains[0, k] * e + gains[1, k] * (ref_v[k] - state[1, k]) \
            + gains[2, k] * state[2, k]
    # w = (M_p + Jᵀ m_c J) a + Jᵀ F̂(q̇_ref)
    fric = np.empty(4)
    for i in range(4):
        v = ref_qd[i]
        fric[i] = cfg[5] * v / (abs(v) + cfg[7]) + cfg[6] * v
    mp = (cfg[2], cfg[2], cfg[3])
    internal = 0.0
    for k in range(3):
        total = mp[k] * acc[k]
        for i in range(4):
            jv = 0.0
            for j in range(3):
                jv += jac[i, j] * acc[j]
            total += jac[i, k] * (cfg[4] * jv + fric[i])
        wrench[k] = total
    for i in range(4):
        internal += fric[i] * geo[6, i]
    return internal, moved


class RedundantQPController(_Controller):
    """Task-space PID + per-step allocation QP, with friction-aware internal-force relief.

    Args:
        stage: nominal stage model (the controller never sees the true geometry).
        params: nominal plant parameters (masses, friction, force limit, encoder quantum).
        dt: control period [s].
        backend: allocation QP backend (see :class:`RedundantAllocator`).
        failed: failed actuators (indices or names): the same QP drives the stage on three.
        preload: internal-force setpoint f_pre [N] (0: minimise; > 0 removes backlash).
        relief: run the friction-aware relief at rest after each move (4 actuators only).
        bandwidth: task-space closed-loop bandwidth [Hz] of the continuous-time design; the
            1 ms sampling and the velocity filter lower the real damping, and with the
            default plant the PID loop stops being stable a little above 60 Hz
            (``experiments/loop_margin_benchmark.py``).
        integral: PID (True) or PD (False) in task space.
        friction_feedforward: add the nominal kinetic + viscous friction of the reference's
            joint velocities to the wrench and the internal-force target.
        velocity_cutoff: low-pass cutoff of the velocity estimates [Hz].
        rest_window: encoders still for this long count as at rest [s].
        settle_tolerance: pose error [m] (and [rad] / h) below which the move counts settled.
        settle_max: after the reference ends, start the relief after this long anyway [s].
        relief_ramp: time to ramp the task wrench to zero before the sweep [s].
        relief_time: duration of the decaying internal-force sweep [s]; rounded to a whole
            number of half periods so that the sweep ends at a zero crossing.
        relief_frequency: frequency of the sweep [Hz].
        relief_amplitude: initial sweep amplitude as a multiple of the nominal slip level
            F_slip = F_static / min|nᵢ| (14 N for the defaults) [-]; above the true slip level
            for friction up to 40 % above nominal.
        relief_floor: final sweep amplitude, same unit [-]; below the true slip level for
            friction down to 50 % of nominal. The amplitude decays linearly in between, so
            the last slip leaves the internal force within about one decrement of the preload.
        **allocator_options: passed to :class:`RedundantAllocator` (weights, stroke margin,
            brake_accel, velocity_limit, reserve, strict).
    """

    def __init__(self, stage: Stage, params: PlantParams | None = None, dt: float = 1e-3, *,
                 backend: str = "daqp", failed: Iterable[int | str] = (), preload: float = 0.0,
                 relief: bool = True, bandwidth: float = 40.0, integral: bool = True,
                 friction_feedforward: bool = True, velocity_cutoff: float = 200.0,
                 rest_window: float = 0.02, settle_tolerance: float = 0.3e-6,
                 settle_max: float = 0.3, relief_ramp: float = 0.02, relief_time: float = 1.0,
                 relief_frequency: float = 4.0, relief_amplitude: float = 1.4,
                 relief_floor: float = 0.5,
                 **allocator_options: Any) -> None:
        super().__init__(stage, params, dt, bandwidth=bandwidth, velocity_cutoff=velocity_cutoff,
                         rest_window=rest_window, settle_max=settle_max)
        p = self.params
        self.allocator = RedundantAllocator(stage, p, dt, backend=backend, failed=failed,
                                            **allocator_options)
        self.preload = finite(preload, "preload")  # [N]
        self.relief = bool(relief) and not self.allocator.failed
        self.integral = bool(integral)
        self.settle_tolerance = positive(settle_tolerance, "settle_tolerance")
        self.relief_ramp = positive(relief_ramp, "relief_ramp")
        self.relief_frequency = positive(relief_frequency, "relief_frequency")
        # a whole number of half periods, so that the sweep ends at a zero crossing
        half_periods = max(1, round(2.0 * positive(relief_time, "relief_time")
                                    * self.relief_frequency))
        self.relief_time = half_periods / (2.0 * self.relief_frequency)
        n0 = stage.internal_mode(Pose2D())
        self.slip_force = p.friction_static / float(np.min(np.abs(n0)))  # F_slip [N]
        self.relief_amplitude = positive(relief_amplitude, "relief_amplitude") * self.slip_force
        self.relief_floor = (positive(relief_floor, "relief_floor", allow_zero=True)
                             * self.slip_force)
        if self.relief_floor >= self.relief_amplitude:
            raise ParameterError("relief_floor must be below relief_amplitude",
                                 name="relief_floor", value=relief_floor)
        jac0 = stage.jacobian(Pose2D())
        task_mass = (np.diag([p.platform_mass, p.platform_mass, p.inertia])
                     + p.carriage_mass * jac0.T @ jac0)
        gains = np.array([pid_gains(m, bandwidth, integral=integral)
                          for m in np.ones(3)])  # acceleration-level: M is applied separately
        self._gains = np.ascontiguousarray(gains.T)  # rows kp, kd, ki
        ki = self._gains[2]
        # integral clamp: the integral term alone may ask for at most what the motors can give
        # along each task axis, Σᵢ u_max |J_ik| (N for x and y, N·m for φ)
        capacity = p.force_limit * np.sum(np.abs(jac0), axis=0)
        limits = np.where(ki > 0, capacity / (np.maximum(ki, 1e-300) * np.diag(task_mass)),
                          0.0)
        fc = p.friction_coulomb if friction_feedforward else 0.0
        fv = p.friction_viscous if friction_feedforward else 0.0
        self._cfg = np.array([self.dt, self._alpha, p.platform_mass, p.inertia, p.carriage_mass,
                              fc, fv, 1e-5, *limits])
        geo = self.allocator._geo  # col0, col90, null0, null90 of the nominal Jacobian
        self._geo = np.vstack([geo, jac0[:, 0], jac0[:, 1], n0])
        self._paper_h = stage.paper_h
        # length that turns a rotation error into a corner displacement: h for the paper stage
        self._phi_arm = 2.0 * float(np.max(np.abs(jac0[:, 2])))
        self._state = np.zeros((6, 4))
        self._rest_tol = 1.5 * max(p.encoder_resolution, 1e-12)
        self._rest_window = positive(rest_window, "rest_window")
        self._rest_since = 0.0
        self._pose = np.zeros(3)
        self._wrench = np.zeros(3)
        self._qd = np.zeros(4)
        self._ref = np.zeros((3, 3))
        self.phase = "idle"
        self._phase_t = 0.0
        self._ramp_from = np.zeros(3)
        self.internal_command = 0.0
        _task_kernel(self._pose, self._qd, self._state.copy(), self._pose, self._pose,
                     self._pose, self._qd, self._gains, self._cfg, self._geo, self._wrench,
                     self._qd.copy(), True, 1.0)  # compile before the first real step

    @property
    def settle_budget(self) -> float:
        """Longest time from the reference's end until :meth:`finished` can be True [s]."""
        extra = self.relief_ramp + self.relief_time if self.relief else 0.0
        return self.settle_max + extra + self._rest_window + 2.0 * self.dt

    # -- estimation ------------------------------------------------------------------------
    def _estimate(self, enc: np.ndarray) -> None:
        if self._paper_h is not None:
            _paper_fk(enc, self._paper_h, self._pose)
        else:
            pose = self.stage.forward(enc)
            self._pose[:] = (pose.x, pose.y, pose.phi)

    @property
    def pose_estimate(self) -> Pose2D:
        """The latest least-squares FK pose estimate from the encoders."""
        return Pose2D(*self._pose)

    # -- protocol --------------------------------------------------------------------------
    def reset(self, reference: Reference, encoders: object, t: float = 0.0) -> None:
        """Start following ``reference`` from the current ``encoders`` [m] at time ``t`` [s]."""
        enc = self._begin(reference, encoders, t)
        self._estimate(enc)
        self._state[:] = 0.0
        self._state[0, :3] = self._pose
        self._state[3] = enc
        self._state[5] = enc
        self._rest_since = float(t)
        self.allocator.reset()
        self.phase = "move"
        self._phase_t = float(t)
        self.internal_command = self.preload

    def step(self, t: float, encoders: object) -> np.ndarray:
        """Motor forces [N], shape (4,), for the readings ``encoders`` [m] at time ``t`` [s]."""
        enc = self._check_encoders(encoders)
        assert self.reference is not None  # _check_encoders raises before reset()
        ref = self.reference.sample(t - self._t0)
        self._estimate(enc)
        rp, r = ref.pose, self._ref
        r[0, 0], r[0, 1], r[0, 2] = rp.x, rp.y, rp.phi
        r[1] = ref.velocity
        r[2] = ref.acceleration
        moving = self.phase == "move" or not self.relief  # without relief: servo on
        fric_internal, moved = _task_kernel(
            self._pose, enc, self._state, r[0], r[1], r[2], ref.qd, self._gains, self._cfg,
            self._geo, self._wrench, self._qd, moving and self.integral and self._unsaturated(),
            self._rest_tol)
        if moved:
            self._rest_since = t
        self._at_rest = t - self._rest_since >= self._rest_window
        wrench, target = self._wrench, self.preload + fric_internal
        if not moving:
            wrench, target = self._relief_command(t)
        elif self.phase == "move" and self._settled(t):
            self._start_relief(t)
        self.internal_command = target
        res = self.allocator.allocate_fast(self._pose[2], wrench, target, enc, self._qd)
        self.last_allocation = res
        self._u = res.u
        return res.u

    def finished(self, t: float) -> bool:
        """Move over, relief (if any) done and the encoders at rest."""
        return self.phase == "done" and self._at_rest

    # -- phases ----------------------------------------------------------------------------
    def _unsaturated(self) -> bool:
        res = self.last_allocation
        return res is None or (res.found and not res.limited)

    def _settled(self, t: float) -> bool:
        if not self._move_over(t):
            return False
        if t - self._t0 >= self._duration + self.settle_max:
            return True
        if not self._at_rest:
            return False
        assert self.reference is not None  # only called from step(), after the check
        ref = self.reference.sample(t - self._t0).pose
        err = max(abs(ref.x - self._pose[0]), abs(ref.y - self._pose[1]),
                  abs(ref.phi - self._pose[2]) * self._phi_arm)
        return err <= self.settle_tolerance

    def _start_relief(self, t: float) -> None:
        self._ramp_from = self._wrench.copy()
        self._phase_t = t
        self.phase = "relief" if self.relief else "done"

    def _relief_command(self, t: float) -> tuple[np.ndarray, float]:
        """Task wrench and internal-force target during and after the relief."""
        tau = t - self._phase_t
        if self.phase == "done":
            return np.zeros(3), self.preload
        ramp = self.relief_ramp
        if tau < ramp:
            return self._ramp_from * (1.0 - tau / ramp), self.preload
        sweep = tau - ramp
        if sweep >= self.relief_time:
            self.phase = "done"
            return np.zeros(3), self.preload
        a0, a1 = self.relief_amplitude, self.relief_floor
        amplitude = a0 + (a1 - a0) * sweep / self.relief_time
        return np.zeros(3), self.preload + amplitude * math.sin(
            2.0 * math.pi * self.relief_frequency * sweep)


__all__ = ["FourAxisPID", "RedundantQPController", "ThreeAxisPID", "nominal_joint_mass",
           "pid_gains"]
