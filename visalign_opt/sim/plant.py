"""The simulated 4PPR stage: a 3-DOF platform on four compliant limbs with frictional carriages.

Model (DESIGN §5). Platform pose p = (x, y, phi) with mass matrix M_p = diag(m, m, I_z);
four carriages with positions c_i in joint coordinates (c_i = q_i when the limb is unloaded)::

    M_p p̈ = J(p)ᵀ f + w                      (w: external platform wrench)
    m_c c̈_i = u_i − f_i + F_stop,i − F_fric,i
    f_i = k dz(c_i − g_i(p)) + d (ċ_i − J_i(p) ṗ)   (only while the limb is in contact)

g_i is the **true** limb geometry (``true_stage``; it may differ from the controller's nominal
``stage``), dz the backlash dead zone of total width ``backlash``, F_stop a stiff spring-damper
beyond ±stroke, and F_fric the carriage friction of ``params.friction_law``:

* ``"stribeck"`` (default): Stribeck friction with true sticking. A sliding carriage feels
  sign(ċ)·(F_c + (F_s − F_c) exp(−(ċ/v_s)²)) + σ ċ; a carriage at rest stays exactly at rest
  while its net force is within ±F_s (F_s > F_c gives stick-slip).
* ``"lugre"``: the LuGre law with a bristle deflection z_i per carriage (part of the state,
  :attr:`PlantState.friction_state`): the same curve at steady sliding, spring-like hysteretic
  pre-sliding below breakaway (over ~g/σ0, 0.5–0.7 µm by default) and frictional lag; its
  carriages creep instead of sticking exactly.

Each carriage has its own friction parameters, direction asymmetry and position ripple
(:class:`~visalign_opt.params.PlantParams`, :mod:`._friction`). The limb damping is
d = 2 ζ √(k m_c), the end-stop damping likewise with the stop stiffness.

Sign conventions:

* u_i > 0 pushes carriage i towards +q_i (along +a_i);
* f_i > 0 is compression: the limb pushes the platform along +a_i and the carriage back;
  hence at rest Jᵀ f = 0, i.e. f = s·n, and for motor forces u = s·n (friction aside) the
  platform stays still and the limb forces are s·n;
* the internal force is nᵀf with n the unit null vector of the **true** Jᵀ, n[0] > 0
  (n = (1, −1, 1, −1)/2 for the paper's stage).

The end stops sit at ±``true_stage.stroke`` on the carriage coordinates (the nominal stage's
``stroke`` is the controller's planning limit; ``Stage.perturbed`` keeps it).
Encoders read the carriage positions rounded to the nearest multiple of ``encoder_resolution``.
Unpowered axes (``params.powered``) ignore their command but keep their inertia and friction
(the paper's 3-axis stage is X unpowered). The integrator (see :mod:`._dynamics`) takes
sub-steps short enough for the stiffest mode; ``step`` advances one control period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import as_array, flag, positive
from .._validate import rng as as_rng
from ..exceptions import InputError, ParameterError, SimulationError, StrokeError
from ..params import PlantParams
from ..pose import Pose2D
from ..stage import Stage, paper_stage
from . import _dynamics
from ._friction import FR_SIGMA0, LAW_CODES, LAW_LUGRE, friction_table

#: default ω_max · h of the sub-steps (position Verlet is stable below 2)
DEFAULT_COURANT = 0.01
#: longest control period :meth:`StagePlant.step` accepts [s]: the motor forces are held over
#: the whole period, so a longer one is not a control period (and, at ~1.5 µs sub-steps, one
#: call would run for seconds to hours); advance longer times by repeated steps
MAX_DT = 10e-3
#: most integration sub-steps one :meth:`StagePlant.step` may take (about 0.2 s of compute);
#: a ``substep`` so short that a period needs more is refused instead of hanging
MAX_SUBSTEPS = 1_000_000


@dataclass(frozen=True, slots=True, eq=False)
class PlantState:
    """The plant's true state after a step (all arrays are fresh copies).

    Attributes:
        t: simulated time since reset [s].
        pose: true platform pose.
        velocity: true (ẋ, ẏ, φ̇) [m/s, m/s, rad/s], shape (3,).
        carriage: true carriage positions in joint coordinates (U, V, W, X) [m], shape (4,).
        carriage_velocity: carriage velocities [m/s], shape (4,); exactly 0 while stuck
            (Karnopp–Stribeck law; LuGre carriages creep and are never exactly still).
        encoders: quantised carriage readings [m], shape (4,).
        limb_forces: limb forces f [N], shape (4,), compression > 0.
        internal_force: nᵀf [N] with n the unit null vector of the true Jᵀ.
        at_stop: carriages beyond ±stroke now, shape (4,) bool.
        stop_hit: carriages that have been beyond ±stroke since reset, shape (4,) bool.
        u_applied: motor forces actually applied after saturation and powering [N], (4,).
        friction_state: the LuGre bristle deflections z [m], shape (4,); the friction of a
            carriage at rest is about σ0·z (pre-sliding). Zeros under the Stribeck law.
    """

    t: float
    pose: Pose2D
    velocity: np.ndarray
    carriage: np.ndarray
    carriage_velocity: np.ndarray
    encoders: np.ndarray
    limb_forces: np.ndarray
    internal_force: float
    at_stop: np.ndarray
    stop_hit: np.ndarray
    u_applied: np.ndarray
    friction_state: np.ndarray

    @property
    def stuck(self) -> np.ndarray:
        """Carriages held by static friction (velocity exactly zero), shape (4,) bool.

        Never true for a moving LuGre carriage: that law has no exact sticking.
        """
        return self.carriage_velocity == 0.0


class StagePlant:
    """Physical 4PPR stage simulator.

    Args:
        stage: the nominal stage (the controller's model); default :func:`paper_stage`.
        params: physical parameters; default :class:`PlantParams` (DESIGN §5).
        true_stage: the real geometry (default: ``stage``), e.g.
            ``stage.perturbed(axis_offsets=[50e-6, 0, 0, 0])``.
        rng: random generator kept for stochastic extensions; the model itself is
            deterministic and draws nothing from it.
        substep: longest integration sub-step [s]; default ``DEFAULT_COURANT / ω_max`` with
            ω_max the stiffest mode (limbs and end stops), about 1.5 µs with the defaults.

    Raises:
        ParameterError: a stage without 4 limbs, a non-positive ``substep``, or a ``rng``
            that is neither None, a Generator nor a seed >= 0.
    """

    def __init__(self, stage: Stage | None = None, params: PlantParams | None = None, *,
                 true_stage: Stage | None = None, rng: np.random.Generator | None = None,
                 substep: float | None = None) -> None:
        stage = paper_stage() if stage is None else stage
        params = PlantParams() if params is None else params
        true_stage = stage if true_stage is None else true_stage
        for name, st in (("stage", stage), ("true_stage", true_stage)):
            if not isinstance(st, Stage) or st.n_limbs != 4:
                raise ParameterError(f"{name} must be a 4-limb Stage, got {st!r}", name=name)
        if not isinstance(params, PlantParams):
            raise ParameterError(f"params must be a PlantParams, got {params!r}", name="params")
        self.stage = stage
        self.true_stage = true_stage
        self.params = params
        self.rng = None if rng is None else as_rng(rng, "rng")
        self._geo = np.ascontiguousarray(true_stage.ik_coefficients)  # g(p), (4, 5)
        self._prm = _dynamics.pack_params(params, true_stage.stroke)
        self._powered = np.array(params.powered, dtype=float)
        self._fric = friction_table(params)  # (4, N_FRIC)
        self._law = LAW_CODES[params.friction_law]
        self.omega_max = self._stiffest_mode()
        self.substep = (DEFAULT_COURANT / self.omega_max if substep is None
                        else positive(substep, "substep"))
        self._x = np.zeros(7)
        self._v = np.zeros(7)
        self._z = np.zeros(4)  # LuGre bristle deflections [m]
        self._stop_hit = np.zeros(4, dtype=bool)
        self._u = np.zeros(4)
        self._t = 0.0
        self._t_base, self._k = 0.0, 0  # t = t_base + k dt while dt stays the same
        self._dt = math.nan  # no period yet: the first step validates its dt
        self._n_sub = 1
        self._zero3 = np.zeros(3)
        self._state = self.reset()

    # -- set-up -----------------------------------------------------------------------
    def _stiffest_mode(self) -> float:
        """Highest undamped natural frequency [rad/s] at home, end stops engaged."""
        p = self.params
        jac = self.true_stage.jacobian(Pose2D())  # (4, 3)
        k = p.limb_stiffness
        stiff = np.zeros((7, 7))
        stiff[:3, :3] = k * jac.T @ jac
        stiff[:3, 3:] = -k * jac.T
        stiff[3:, :3] = -k * jac
        stiff[3:, 3:] = (k + p.hard_stop_stiffness) * np.eye(4)
        inv_sqrt_m = 1.0 / np.sqrt(np.array([p.platform_mass, p.platform_mass, p.inertia]
                                            + [p.carriage_mass] * 4))
        eig = np.linalg.eigvalsh(stiff * np.outer(inv_sqrt_m, inv_sqrt_m))
        return float(math.sqrt(max(eig.max(), 0.0)))

    def substeps(self, dt: float) -> int:
        """Number of integration sub-steps used for a control period ``dt`` [s].

        Raises:
            ParameterError: ``dt`` not a number in (0, :data:`MAX_DT`], or needing more than
                :data:`MAX_SUBSTEPS` sub-steps of this plant's ``substep``.
        """
        dt = self._period(dt)
        n = max(1, math.ceil(dt / self.substep - 1e-9))
        if n > MAX_SUBSTEPS:
            raise ParameterError(
                f"dt = {dt:g} s needs {n} sub-steps of {self.substep:.3g} s, more than "
                f"{MAX_SUBSTEPS}; use a longer substep or a shorter dt", name="dt", value=dt)
        return n

    @staticmethod
    def _period(dt: object) -> float:
        """``dt`` as a float in (0, MAX_DT] [s], else :class:`ParameterError`."""
        value = positive(dt, "dt")
        if value > MAX_DT:
            raise ParameterError(
                f"dt must be <= {MAX_DT:g} s (one control period; advance longer times by "
                f"repeated steps), got {dt!r}", name="dt", value=dt)
        return value

    # -- state ------------------------------------------------------------------------
    @property
    def state(self) -> PlantState:
        """The state after the last :meth:`reset` or :meth:`step`."""
        return self._state

    def reset(self, pose: Pose2D | None = None, *, settle: bool = False,
              carriage: object = None, velocity: object = None,
              carriage_velocity: object = None, friction_state: object = None) -> PlantState:
        """Put the platform at the true ``pose`` (at rest by default); time and flags restart.

        Args:
            pose: true platform pose; default home.
            settle: integrate 50 ms unpowered so that any initial limb load relaxes until
                friction holds the carriages (useful with ``carriage``).
            carriage: initial carriage positions [m], shape (4,); default: the unloaded
                positions ``true_stage.inverse(pose)``.
            velocity: initial platform velocity (ẋ, ẏ, φ̇), shape (3,); default at rest.
            carriage_velocity: initial carriage velocities [m/s], shape (4,); default 0.
            friction_state: initial LuGre bristle deflections z [m], shape (4,); default 0
                (unloaded). Only the LuGre law has them.

        Raises:
            StrokeError: a carriage would start beyond the end stops.
            InputError: a non-zero ``friction_state`` under the Stribeck law.
        """
        pose = Pose2D() if pose is None else pose
        if not isinstance(pose, Pose2D):
            raise InputError(f"pose must be a Pose2D, got {pose!r}", name="pose")
        c = (self.true_stage.inverse(pose, check=False) if carriage is None
             else as_array(carriage, "carriage", (4,)))
        v = np.zeros(3) if velocity is None else as_array(velocity, "velocity", (3,))
        cv = (np.zeros(4) if carriage_velocity is None
              else as_array(carriage_velocity, "carriage_velocity", (4,)))
        z = (np.zeros(4) if friction_state is None
             else as_array(friction_state, "friction_state", (4,)))
        if self._law != LAW_LUGRE and np.any(z != 0.0):
            raise InputError("friction_state must be zero: the Stribeck law has no bristles "
                             "(friction_law='lugre' has)", name="friction_state")
        stroke = self.true_stage.stroke
        over = np.abs(c) > stroke
        if over.any():
            names = tuple(self.true_stage.names[i] for i in np.flatnonzero(over))
            raise StrokeError(
                f"reset puts carriages {', '.join(names)} beyond the ±"
                f"{stroke * 1e3:g} mm end stops", joints=names, q=c,
                excess=tuple(float(e) for e in np.abs(c[over]) - stroke),
                limit=stroke)
        self._x[:3], self._x[3:] = pose.as_array(), c
        self._v[:3], self._v[3:] = v, cv
        self._z[:] = z
        self._stop_hit[:] = False
        self._u[:] = 0.0
        self._t, self._t_base, self._k, self._dt = 0.0, 0.0, 0, math.nan
        if flag(settle, "settle"):
            zero = np.zeros(4)
            for _ in range(50):
                self.step(zero, 1e-3)
            self._t, self._t_base, self._k, self._dt = 0.0, 0.0, 0, math.nan
        self._state = self._observe()
        return self._state

    def step(self, u: object, dt: float = 1e-3, *, disturbance: object = None) -> PlantState:
        """Advance one control period with motor forces held constant (zero-order hold).

        Args:
            u: motor force commands (U, V, W, X) [N], shape (4,); saturated to
                ±``force_limit``; ignored on unpowered axes.
            dt: control period [s], in (0, :data:`MAX_DT`] (10 ms).
            disturbance: external platform wrench (F_x [N], F_y [N], M_z [N m]), shape (3,).

        Raises:
            InputError: ``u`` or ``disturbance`` of the wrong shape or not finite.
            ParameterError: ``dt`` not a number in (0, :data:`MAX_DT`], or needing more than
                :data:`MAX_SUBSTEPS` sub-steps.
            SimulationError: the state became non-finite.
        """
        if isinstance(u, np.ndarray) and u.shape == (4,) and u.dtype == np.float64:
            u_cmd = u  # fast path; finiteness is checked in the kernel
        else:
            u_cmd = as_array(u, "u", (4,))
        if type(dt) is not float or dt != self._dt:  # validated once per new period
            dt = self._period(dt)
            if dt != self._dt:
                self._n_sub, self._dt = self.substeps(dt), dt
                self._t_base, self._k = self._t, 0
        wrench = self._zero3 if disturbance is None else as_array(disturbance, "disturbance",
                                                                  (3,))
        out = np.empty(13)
        ok = _dynamics.step(self._x, self._v, self._z, u_cmd, self._powered, wrench,
                            self._n_sub, dt / self._n_sub, self._geo, self._prm, self._fric,
                            self._law, self.params.encoder_resolution, self._stop_hit,
                            self._u, out)
        if not ok:
            if not np.all(np.isfinite(u_cmd)):
                raise InputError(f"u must be finite, got {u_cmd!r}", name="u")
            raise SimulationError(f"plant state became non-finite at t = {self._t:.6g} s; "
                                  "reduce `substep` or check the parameters")
        self._k += 1
        self._t = self._t_base + self._k * dt  # no drift from summing dt
        self._state = self._make_state(out)
        return self._state

    def _observe(self) -> PlantState:
        out = np.empty(13)
        _dynamics.observe(self._x, self._v, self._geo, self._prm,
                          self.params.encoder_resolution, out)
        return self._make_state(out)

    def _make_state(self, out: np.ndarray) -> PlantState:
        """The state now, from the kernel's readings ``out`` (13,) and the integrator's arrays."""
        x, v = self._x, self._v
        px, py, phi = x[:3].tolist()  # Python floats: Pose2D keeps them without converting
        return PlantState(
            t=self._t, pose=Pose2D(px, py, phi), velocity=v[:3].copy(),
            carriage=x[3:].copy(), carriage_velocity=v[3:].copy(), encoders=out[5:9],
            limb_forces=out[:4], internal_force=float(out[4]), at_stop=out[9:13] > 0.5,
            stop_hit=self._stop_hit.copy(), u_applied=self._u.copy(),
            friction_state=self._z.copy())

    def energy(self) -> float:
        """Mechanical energy [J]: kinetic + limb springs (outside backlash) + end stops.

        Under the LuGre law the bristle springs' Σ σ0_i z_i² / 2 are added.
        """
        p, x, v = self.params, self._x, self._v
        kin = 0.5 * (p.platform_mass * (v[0] ** 2 + v[1] ** 2) + p.inertia * v[2] ** 2
                     + p.carriage_mass * float(v[3:] @ v[3:]))
        gap = x[3:] - self.true_stage.inverse(x[:3], check=False)
        e = np.sign(gap) * np.maximum(np.abs(gap) - 0.5 * p.backlash, 0.0)
        pen = np.maximum(np.abs(x[3:]) - self.true_stage.stroke, 0.0)
        energy = float(kin + 0.5 * p.limb_stiffness * e @ e
                       + 0.5 * p.hard_stop_stiffness * pen @ pen)
        if self._law == LAW_LUGRE:
            energy += 0.5 * float(self._fric[:, FR_SIGMA0] @ self._z ** 2)
        return energy


__all__ = ["DEFAULT_COURANT", "MAX_DT", "MAX_SUBSTEPS", "PlantState", "StagePlant"]
