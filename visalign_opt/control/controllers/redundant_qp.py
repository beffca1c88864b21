"""The redundant-actuation controller: task-space PID + per-step allocation QP + relief.

:class:`RedundantQPController` estimates the pose by least-squares FK of all four encoders,
runs a task-space PID with feed-forward of the reference acceleration through the task-space
inertia M = M_p + Jᵀ diag(m) J and kinetic-friction feed-forward, and hands the wrench to the
:class:`~visalign_opt.control.allocation.RedundantAllocator`. At the end of a move, at rest, it
runs the :class:`~visalign_opt.control.controllers.relief.InternalForceRelief`.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
from numba import njit

from ..._validate import finite, positive
from ...exceptions import ControlError
from ...params import PlantParams
from ...pose import Pose2D
from ...stage import Stage, task_inertia
from ...stage._kernels import COEF_AX, COEF_AY, FK_OK, jacobian_phi, paper_forward_into
from ..allocation import RedundantAllocator
from ..reference import Reference
from .base import ControllerBase, pid_gains
from .relief import InternalForceRelief, Phase, ReliefOptions


@njit(cache=True)
def _task_kernel(pose, enc, state, ref_p, ref_v, ref_a, ref_qd, gains, cfg, coef, null0,
                 wrench, qd_out, integrate, rest_tol):  # pragma: no cover - compiled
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
        jac[i, 0] = coef[i, COEF_AX]
        jac[i, 1] = coef[i, COEF_AY]
        jac[i, 2] = jacobian_phi(coef, i, c, s)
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
        internal += fric[i] * null0[i]
    return internal, moved


class RedundantQPController(ControllerBase):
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
            (``benchmarks/loop_margin.py``).
        integral: PID (True) or PD (False) in task space.
        friction_feedforward: add the nominal kinetic + viscous friction of the reference's
            joint velocities to the wrench and the internal-force target.
        velocity_cutoff: low-pass cutoff of the velocity estimates [Hz].
        rest_window: encoders still for this long count as at rest [s].
        settle_tolerance: pose error [m] (and [rad] / h) below which the move counts settled.
        settle_max: after the reference ends, start the relief after this long anyway [s].
        relief_options: timing and amplitudes of the relief sweep (:class:`ReliefOptions`).
        **allocator_options: passed to :class:`RedundantAllocator` (weights, stroke margin,
            brake_accel, velocity_limit, reserve, strict).
    """

    def __init__(self, stage: Stage, params: PlantParams | None = None, dt: float = 1e-3, *,
                 backend: str = "daqp", failed: Iterable[int | str] = (), preload: float = 0.0,
                 relief: bool = True, bandwidth: float = 40.0, integral: bool = True,
                 friction_feedforward: bool = True, velocity_cutoff: float = 200.0,
                 rest_window: float = 0.02, settle_tolerance: float = 0.3e-6,
                 settle_max: float = 0.3, relief_options: ReliefOptions | None = None,
                 **allocator_options: Any) -> None:
        super().__init__(stage, params, dt, bandwidth=bandwidth, velocity_cutoff=velocity_cutoff,
                         settle_max=settle_max)
        p = self.params
        self.allocator = RedundantAllocator(stage, p, dt, backend=backend, failed=failed,
                                            **allocator_options)
        self.preload = finite(preload, "preload")  # [N]
        self.relief = bool(relief) and not self.allocator.failed
        self.integral = bool(integral)
        self.settle_tolerance = positive(settle_tolerance, "settle_tolerance")
        self._tolerance = self.settle_tolerance
        n0 = stage.internal_mode(Pose2D())
        self.slip_force = p.friction_static / float(np.min(np.abs(n0)))  # F_slip [N]
        self._relief = InternalForceRelief(
            ReliefOptions() if relief_options is None else relief_options,
            max(self.slip_force, 1e-12))
        self._relieve = self.relief  # this move ends with a relief
        jac0 = stage.jacobian(Pose2D())
        task_mass = task_inertia(stage, p, Pose2D())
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
        self._coef = np.ascontiguousarray(stage.ik_coefficients)
        self._null0 = np.ascontiguousarray(n0)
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
        self.internal_command = 0.0
        _task_kernel(self._pose, self._qd, self._state.copy(), self._pose, self._pose,
                     self._pose, self._qd, self._gains, self._cfg, self._coef, self._null0,
                     self._wrench, self._qd.copy(), True, 1.0)  # compile before the first real step

    @property
    def settle_budget(self) -> float:
        """Longest time from the reference's end until :meth:`finished` can be True [s]."""
        extra = self._relief.ramp + self._relief.duration if self.relief else 0.0
        return self.settle_max + extra + self._rest_window + 2.0 * self.dt

    @property
    def phase(self) -> Phase:
        """Where the controller is: idle, move, relief or done."""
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

        Args:
            reference: what to follow.
            encoders: current readings [m], shape (4,).
            t: current time [s].
            settle_tolerance: the move counts settled within this pose error [m] (never
                tighter than the controller's ``settle_tolerance``).
            relief: run the internal-force relief at the end of this move (default the
                controller's ``relief``); never with a failed actuator.
        """
        enc = self._begin(reference, encoders, t)
        self._tolerance = self._move_tolerance(settle_tolerance)
        self._relieve = (self.relief if relief is None else bool(relief)) \
            and not self.allocator.failed
        self._estimate(enc)
        self._state[:] = 0.0
        self._state[0, :3] = self._pose
        self._state[3] = enc
        self._state[5] = enc
        self._rest_since = float(t)
        self.allocator.reset()
        self._relief.begin_move(t)
        self.internal_command = self.preload

    def step(self, t: float, encoders: object) -> np.ndarray:
        """Motor forces [N], shape (4,), for the readings ``encoders`` [m] at time ``t`` [s]."""
        enc = self._check_encoders(encoders, t)
        if enc is None:  # fault: the safe stop (see ControllerBase)
            return self._u
        assert self.reference is not None  # _check_encoders raises before reset()
        ref = self.reference.sample(t - self._t0)
        self._estimate(enc)
        rp, r = ref.pose, self._ref
        r[0, 0], r[0, 1], r[0, 2] = rp.x, rp.y, rp.phi
        r[1] = ref.velocity
        r[2] = ref.acceleration
        phase = self._relief.phase
        moving = phase == Phase.MOVE or not self._relieve  # without relief: servo on
        fric_internal, moved = _task_kernel(
            self._pose, enc, self._state, r[0], r[1], r[2], ref.qd, self._gains, self._cfg,
            self._coef, self._null0, self._wrench, self._qd,
            moving and self.integral and self._unsaturated(),
            self._rest_tol)
        if moved:
            self._rest_since = t
        self._at_rest = t - self._rest_since >= self._rest_window
        wrench, target = self._wrench, self.preload + fric_internal
        if not moving:
            wrench, target = self._relief.command(t, self.preload)
        elif phase == Phase.MOVE and self._settled(t):
            self._relief.start(t, self._wrench, relieve=self._relieve)
        self.internal_command = target
        res = self.allocator.allocate_fast(self._pose[2], wrench, target, enc, self._qd)
        self.last_allocation = res
        self._u = res.u
        return res.u

    def finished(self, t: float) -> bool:
        """Move over, relief (if any) done and the encoders at rest."""
        return self._relief.phase == Phase.DONE and self._at_rest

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
        return err <= self._tolerance


__all__ = ["RedundantQPController"]
