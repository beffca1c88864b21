"""Discrete-time design of the servo law: gains from the sampled model, not from a formula.

The procedure, per axis (task x, y, φ or one joint), for a control period dt and a
computation delay of 0 or 1 period:

1. **Model.** The rigid nominal axis sampled exactly (zero-order hold): the double integrator
   p̈ = a, with the delay as a one-period input register (:func:`rigid_model`). The limb
   compliance is *not* in the design model — it differs by ×4 over the plant family — but
   in the evaluation model (:mod:`.margins`), which is how the tuning below was chosen.
2. **Observer.** A current Luenberger observer on that model that knows its own commands,
   including the one still acting during the delay; its two poles sit at the roots of
   z = exp(s dt), s² + 2ζ_o ω_o s + ω_o² = 0 (:func:`observer_gains`). With delay 1 the law
   feeds back the observer's one-period prediction (the state when the new command starts),
   which removes the delay from the rigid loop.
3. **Filter.** A biquad F(z) (Tustin image of a unit-DC-gain continuous section: a low-pass
   ω_d², or a section with zeros ω_n) on the feedback acceleration, to shape the loop at the
   limb mode (:func:`filter_coefficients`). A low-pass gain-stabilises the mode (keeps the
   loop gain below 1 there); the default's zeros below the mode band and poles above it
   phase-stabilise it (enough lead at 340–1250 Hz that the delay does not undo the mode's
   passive damping), which leaves more bandwidth for the rigid-body loop.
4. **Gains.** k_p, k_d, k_i place three roots of the characteristic polynomial of the full
   sampled rigid loop — plant, register, observer, prediction, filter and the PID together
   — at z = exp(s dt) for the continuous targets s = W(−ζ ± j√(1−ζ²)) and s = −αW
   (:func:`place_gains`). The loop's characteristic polynomial is affine in (k_p, k_d, k_i)
   (the three gains meet in one scalar signal, so the feedback is rank one), so the three
   conditions are three linear equations.
5. **Integrator management.** The integral of the measured error is an explicit, clamped
   state: ``|k_i I|`` ≤ ``integral_share`` × the axis's acceleration capacity (force limit over
   the nominal mass); the caller can freeze it or give it a dead band (see :mod:`.law`).

The free parameters of steps 2–4 (W, ζ, α, ω_o/W, ζ_o and the filter's) are the
:class:`ServoTuning`. :data:`DEFAULT_TUNING` was found once, offline, by
:func:`~visalign_opt.control.servo.tune.search_tuning`: the smallest worst-case error decay
per ms over the plant family (limb stiffness 10–40 N/µm, platform and carriage masses
×0.7–1.3, delay 0 and 1, axes x and φ) subject to phase margin ≥ 42°, gain margin ≥ 6.5 dB
on the nominal plant (delay 0 and 1), a bounded high-frequency controller gain (encoder
quantisation noise) and a decaying loop at half the limb damping.
``python -m visalign_opt.control.servo.tune --zeros`` re-runs it.

Control period: :data:`DEFAULT_DT` = 0.25 ms (4 kHz). The limb mode lies at 340–1250 Hz over
the family; at 1 kHz it is at or beyond the Nyquist frequency, and one period of delay plus
the hold cost 0.54° of phase per Hz of crossover (27° at 50 Hz); at 4 kHz they cost 6.8° at
50 Hz, and the ~13 µs controller step (plus ≲ 1 µs for this law) fits in the 250 µs period.
The same search, run per period (:data:`PERIOD_STUDY`), reaches a worst decay over the
family of 0.924 per ms at 1 ms, 0.906 at 0.5 ms and 0.886 at 0.25 ms: only 0.25 ms meets
the ≤ 0.9 target with the margins kept.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..._validate import as_instance, in_range, indices, real
from ...exceptions import ParameterError
from ...params import PlantParams, as_plant_params
from ...pose import Pose2D
from ...stage import Stage
from ...stage.kinematics import as_stage
from . import law
from .model import MAX_DT, AxisPlant, SampledModel, joint_axis_plant, sample, task_axis_plants
from .tunings import (
    DEFAULT_DT,
    DEFAULT_TUNING,
    JOINT_TUNING,
    LOW_DAMPING_TUNING,
    PERIOD_STUDY,
    ServoTuning,
)


@dataclass(frozen=True, eq=False)
class AxisDesign:
    """The design of one axis.

    Attributes:
        plant: the nominal two-mass model of the axis.
        model: that model sampled at dt with the design's delay (evaluation model).
        rigid: the rigid sampled model the gains were placed on.
        coef: the law's coefficients, shape (N_COEF,) (see :mod:`.law`).
        poles: the placed continuous-time poles [rad/s], shape (3,).
        accel_capacity: acceleration the motors can give on this axis [m/s²] or [rad/s²];
            None when unlimited (the integrator is not clamped).
    """

    plant: AxisPlant
    model: SampledModel
    rigid: SampledModel
    coef: np.ndarray
    poles: np.ndarray
    accel_capacity: float | None

    @property
    def name(self) -> str:
        """Axis name."""
        return self.plant.name

    @property
    def gains(self) -> tuple[float, float, float]:
        """(k_p [1/s²], k_d [1/s], k_i [1/s³]) at acceleration level."""
        c = self.coef
        return float(c[law.COEF_KP]), float(c[law.COEF_KD]), float(c[law.COEF_KI])

    @property
    def force_gains(self) -> tuple[float, float, float]:
        """The same gains times the nominal mass: (K_p [N/m], K_d [N·s/m], K_i [N/(m·s)])."""
        m = self.plant.nominal_mass
        kp, kd, ki = self.gains
        return m * kp, m * kd, m * ki


@dataclass(frozen=True, eq=False)
class ServoDesign:
    """Everything the runtime law needs, per axis, plus the models it was designed on.

    Attributes:
        dt: control period [s].
        delay: computation delay [periods] (0 or 1).
        tuning: the knobs used.
        axes: per-axis designs, in the law's axis order.
        coef: the law's coefficient array, float64 (n_axes, N_COEF), C-contiguous.
        nominal_mass: per-axis nominal mass, shape (n_axes,): force (or wrench component)
            = nominal_mass · a.
        kind: ``"task"`` (x, y, φ) or ``"joint"``.
        coupling: off-diagonal coupling of the task axes the design neglects [-] (0 for
            the paper's stage; 0 for joint designs by construction).
    """

    dt: float
    delay: int
    tuning: ServoTuning
    axes: tuple[AxisDesign, ...]
    coef: np.ndarray
    nominal_mass: np.ndarray
    kind: str
    coupling: float = 0.0
    names: tuple[str, ...] = field(default=())

    @property
    def n_axes(self) -> int:
        """Number of axes n."""
        return len(self.axes)

    def initial_state(self, y: object, *, previous: np.ndarray | None = None) -> np.ndarray:
        """A law state at rest at the measured ``y`` (shape (n,)), shape (n, N_STATE).

        ``previous`` carries integrators, filter and last command over (bumpless restart).
        """
        arr = np.asarray(y, dtype=float)
        if arr.shape != (self.n_axes,):
            raise ParameterError(f"y must have shape ({self.n_axes},)", name="y")
        return law.initial_state(arr, previous=previous)


# -- building blocks ----------------------------------------------------------------------
def observer_gains(omega: float, damping: float, dt: float) -> tuple[float, float]:
    """Gains (l₁ [-], l₂ [1/s]) of the current observer of the sampled double integrator.

    The prior-estimate error evolves as e⁺ = A (I − L C) e with A = [[1, dt], [0, 1]],
    C = [1, 0]; its eigenvalues are placed at exp(s dt) for the roots s of
    s² + 2 ζ ω s + ω².
    """
    roots = np.roots([1.0, 2.0 * damping * omega, omega * omega])
    z = np.exp(roots * dt)
    c1, c2 = float(np.real(-(z[0] + z[1]))), float(np.real(z[0] * z[1]))
    # A − (A L) C = [[1 − m₁, dt], [−m₂, 1]]: trace 2 − m₁, determinant 1 − m₁ + dt m₂
    m1 = 2.0 + c1
    m2 = (c2 - 1.0 + m1) / dt
    l2 = m2
    l1 = m1 - dt * m2  # L = A⁻¹ (m₁, m₂)
    return l1, l2


def filter_coefficients(tuning: ServoTuning, dt: float) -> np.ndarray:
    """Biquad (b₀, b₁, b₂, a₁, a₂) of the feedback filter, unit DC gain, shape (5,).

    The Tustin image (s = (2/dt)(z − 1)/(z + 1)) of ω_d²/(s² + 2ζ_d ω_d s + ω_d²) or, with
    zeros, (ω_d/ω_n)² (s² + 2ζ_n ω_n s + ω_n²)/(s² + 2ζ_d ω_d s + ω_d²).
    """
    w = tuning.omega
    wd, zd = tuning.filter_pole * w, tuning.filter_pole_damping
    if tuning.filter_zero is None:
        num = (0.0, 0.0, wd * wd)
    else:
        wn, zn = tuning.filter_zero * w, tuning.filter_zero_damping
        g = (wd / wn) ** 2
        num = (g, 2.0 * g * zn * wn, wd * wd)
    den = (1.0, 2.0 * zd * wd, wd * wd)
    k = 2.0 / dt

    def tustin(c: tuple[float, float, float]) -> tuple[float, float, float]:
        c2, c1, c0 = c
        return (c2 * k * k + c1 * k + c0, 2.0 * (c0 - c2 * k * k), c2 * k * k - c1 * k + c0)

    n0, n1, n2 = tustin(num)
    d0, d1, d2 = tustin(den)
    return np.array([n0 / d0, n1 / d0, n2 / d0, d1 / d0, d2 / d0])


@lru_cache(maxsize=64)
def rigid_model(dt: float, delay: int) -> SampledModel:
    """The sampled rigid axis p̈ = a (zero-order hold), with ``delay`` periods of delay."""
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0]])
    c = np.array([[1.0, 0.0]])
    return sample(a, b, c, np.zeros((1, 1)), dt=dt, delay=delay, name="rigid")


def controller_matrices(coef: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                    np.ndarray]:
    """The law of one axis as a linear system y → a (zero reference, no clamp or dead band).

    States in the law's order (``ST_POS`` … ``ST_F2``). Used for the placement, the margins
    and the closed-loop decay; ``tests/test_servo_design.py`` checks it against the law.

    Args:
        coef: one axis's coefficients, shape (N_COEF,).

    Returns:
        (Ac (6, 6), Bc (6, 1), Cc (1, 6), Dc (1, 1)).
    """
    c = coef
    n = law.N_STATE
    dt, l1, l2 = c[law.COEF_DT], c[law.COEF_L_POS], c[law.COEF_L_VEL]
    h2 = 0.5 * dt * dt
    predict = c[law.COEF_DELAY] > 0.5

    def row(**entries: float) -> np.ndarray:
        r = np.zeros(n + 1)  # state columns then the input y
        for key, val in entries.items():
            r[n if key == "y" else getattr(law, key)] += val
        return r

    p = row(ST_POS=1.0 - l1, y=l1)
    v = row(ST_POS=-l2, ST_VEL=1.0, y=l2)
    a_prev = row(ST_CMD=1.0)
    if predict:
        p_ctl, v_ctl = p + dt * v + h2 * a_prev, v + dt * a_prev
    else:
        p_ctl, v_ctl = p, v
    integ = row(ST_INT=1.0, y=-dt)
    fb = -c[law.COEF_KP] * p_ctl - c[law.COEF_KD] * v_ctl + c[law.COEF_KI] * integ
    f1, f2 = row(ST_F1=1.0), row(ST_F2=1.0)
    out = c[law.COEF_B0] * fb + f1
    f1_next = c[law.COEF_B1] * fb - c[law.COEF_A1] * out + f2
    f2_next = c[law.COEF_B2] * fb - c[law.COEF_A2] * out
    applied = a_prev if predict else out
    nxt = np.zeros((n, n + 1))
    nxt[law.ST_POS] = p + dt * v + h2 * applied
    nxt[law.ST_VEL] = v + dt * applied
    nxt[law.ST_INT] = integ
    nxt[law.ST_CMD] = out
    nxt[law.ST_F1] = f1_next
    nxt[law.ST_F2] = f2_next
    return nxt[:, :n], nxt[:, n:], out[None, :n], out[None, n:]


def closed_loop_matrix(model: SampledModel, coef: np.ndarray) -> np.ndarray:
    """State matrix of the sampled plant ``model`` in a loop with the law (zero reference).

    The plant's input is the law's output a (through the model's own delay register); the
    law's input is the plant's output y. States: plant (n_p), then the law (N_STATE).
    """
    ac, bc, cc, dc = controller_matrices(coef)
    ap, bp, cp = model.a, model.b, model.c
    if np.any(model.d != 0.0):
        raise ParameterError("plant models with feed-through are not supported", name="model")
    n1, n2 = ap.shape[0], ac.shape[0]
    a = np.zeros((n1 + n2, n1 + n2))
    a[:n1, :n1] = ap + bp @ dc @ cp
    a[:n1, n1:] = bp @ cc
    a[n1:, :n1] = bc @ cp
    a[n1:, n1:] = ac
    return a


#: the integrator limit that clamps nothing (the largest float: coefficients stay finite)
NO_CLAMP = sys.float_info.max


def _coefficients(tuning: ServoTuning, dt: float, delay: int, gains: tuple[float, float, float],
                  i_limit: float = math.inf) -> np.ndarray:
    coef = np.zeros(law.N_COEF)
    l1, l2 = observer_gains(tuning.observer * tuning.omega, tuning.observer_damping, dt)
    coef[law.COEF_KP], coef[law.COEF_KD], coef[law.COEF_KI] = gains
    coef[law.COEF_L_POS], coef[law.COEF_L_VEL] = l1, l2
    coef[law.COEF_DT] = dt
    coef[law.COEF_DELAY] = float(delay)
    coef[law.COEF_B0:law.COEF_A2 + 1] = filter_coefficients(tuning, dt)
    coef[law.COEF_I_LIMIT] = min(i_limit, NO_CLAMP)  # finite: the coefficients hold no inf
    coef[law.COEF_I_DEADBAND] = 0.0
    return coef


def place_gains(tuning: ServoTuning, dt: float, delay: int) -> tuple[float, float, float]:
    """(k_p, k_d, k_i) that put three roots of the sampled rigid loop at the targets.

    The characteristic polynomial χ(z) = det(zI − A_cl(k)) of the rigid sampled model in a
    loop with the law (observer, prediction, filter included) is affine in the gains k, so
    χ(z₁) = 0 (real and imaginary part, z₁ the complex target) and χ(z₃) = 0 (z₃ real) are
    three linear equations.

    Raises:
        ParameterError: the targets cannot be placed (singular system).
    """
    model = rigid_model(dt, delay)
    z = np.exp(tuning.target_poles() * dt)
    n = model.n_states + law.N_STATE
    eye = np.eye(n)

    def chi(gains: tuple[float, float, float]) -> np.ndarray:
        a = closed_loop_matrix(model, _coefficients(tuning, dt, delay, gains))
        return np.array([np.linalg.det(z[0] * eye - a), np.linalg.det(z[2] * eye - a)])

    f0 = chi((0.0, 0.0, 0.0))
    cols = [chi(tuple(float(v) for v in e)) - f0 for e in np.eye(3)]  # type: ignore[arg-type]
    f = np.column_stack(cols)
    mat = np.vstack([f[0].real, f[0].imag, f[1].real])
    rhs = -np.array([f0[0].real, f0[0].imag, f0[1].real])
    scale = np.abs(mat).max(axis=1)
    mat, rhs = mat / scale[:, None], rhs / scale
    if np.linalg.cond(mat) > 1e12:
        raise ParameterError("the target poles cannot be placed with this structure",
                             name="tuning")
    k = np.linalg.solve(mat, rhs)
    return float(k[0]), float(k[1]), float(k[2])


def _tuning(tuning: object, default: ServoTuning) -> ServoTuning:
    """``tuning``, or ``default`` for None; a :class:`ParameterError` for anything else."""
    if tuning is None:
        return default
    if not isinstance(tuning, ServoTuning):
        raise ParameterError(f"tuning must be a ServoTuning, got {type(tuning).__name__}",
                             name="tuning")
    return tuning


def design_axis(plant: AxisPlant, dt: float, *, delay: int = 1,
                tuning: ServoTuning | None = None,
                accel_capacity: float = math.inf) -> AxisDesign:
    """Design the law for one axis (steps 1–5 of the module docstring).

    Args:
        plant: the axis's nominal two-mass model (for the evaluation model and M_nom).
        dt: control period [s].
        delay: computation delay [periods], 0 or 1.
        tuning: the knobs; default :data:`DEFAULT_TUNING`.
        accel_capacity: the acceleration the motors can give on this axis, for the
            integrator clamp [m/s²] or [rad/s²]; inf: no clamp.

    Returns:
        The :class:`AxisDesign`.
    """
    plant = as_instance(plant, AxisPlant, "plant")
    dt = in_range(dt, "dt", 0.0, MAX_DT, lo_open=True)
    if isinstance(delay, bool) or delay not in (0, 1):
        raise ParameterError("delay must be 0 or 1 period", name="delay", value=delay)
    tun = _tuning(tuning, DEFAULT_TUNING)
    accel_capacity = real(accel_capacity, "accel_capacity")
    if not accel_capacity > 0:
        raise ParameterError("accel_capacity must be > 0 (inf: no clamp)",
                             name="accel_capacity", value=accel_capacity)
    gains = place_gains(tun, dt, delay)
    ki = gains[2]
    i_limit = (tun.integral_share * accel_capacity / ki
               if ki > 0 and math.isfinite(accel_capacity) else math.inf)
    coef = _coefficients(tun, dt, delay, gains, i_limit)
    return AxisDesign(plant, plant.sampled(dt, delay), rigid_model(dt, delay), coef,
                      tun.target_poles(),
                      float(accel_capacity) if math.isfinite(accel_capacity) else None)


def _pack(axes: list[AxisDesign], dt: float, delay: int, tuning: ServoTuning, kind: str,
          coupling: float) -> ServoDesign:
    coef = np.ascontiguousarray(np.vstack([a.coef for a in axes]))
    mass = np.array([a.plant.nominal_mass for a in axes])
    return ServoDesign(dt, delay, tuning, tuple(axes), coef, mass, kind, coupling,
                       tuple(a.name for a in axes))


def design_servo(stage: Stage, params: PlantParams | None = None, dt: float = DEFAULT_DT, *,
                 delay: int = 1, tuning: ServoTuning | None = None,
                 pose: Pose2D | None = None) -> ServoDesign:
    """The task-space servo design (x, y, φ) for the redundant controller.

    Args:
        stage: the nominal stage.
        params: nominal plant parameters (masses, limbs, force limit); default
            :class:`PlantParams`.
        dt: control period [s] (0.25–1 ms is the intended range).
        delay: computation delay [periods], 0 or 1.
        tuning: the knobs; default :data:`DEFAULT_TUNING`.
        pose: linearisation pose for the axis models; default home.

    Returns:
        The :class:`ServoDesign` (kind ``"task"``); the wrench is
        w = diag(nominal_mass) · a (+ friction feed-forward), a from :func:`.law.servo_step`.
    """
    stage = as_stage(stage)
    p = PlantParams() if params is None else as_plant_params(params)
    tun = _tuning(tuning, DEFAULT_TUNING)
    models = task_axis_plants(stage, p, pose=pose)
    capacity = p.force_limit * np.sum(np.abs(models.jacobian), axis=0)  # [N], [N·m]
    axes = [design_axis(ax, dt, delay=delay, tuning=tun,
                        accel_capacity=float(capacity[i] / ax.nominal_mass))
            for i, ax in enumerate(models.axes)]
    return _pack(axes, dt, delay, tun, "task", models.coupling)


def design_joint_servo(stage: Stage, params: PlantParams | None = None,
                       dt: float = DEFAULT_DT, *, delay: int = 1,
                       tuning: ServoTuning | None = None,
                       joints: tuple[int, ...] = (0, 1, 2, 3)) -> ServoDesign:
    """The same procedure for SISO joint axes (the joint-PID baselines).

    Each joint is the two-mass model of :func:`~.model.joint_axis_plant` (its carriage on
    the motor, the rest of the rigid joint mass behind the limb); the motor force is
    u_j = nominal_mass_j · a_j.

    Args:
        stage: the nominal stage.
        params: nominal plant parameters; default :class:`PlantParams`.
        dt: control period [s].
        delay: computation delay [periods], 0 or 1.
        tuning: the knobs; default :data:`JOINT_TUNING`.
        joints: which joints, in the law's axis order.

    Returns:
        The :class:`ServoDesign` (kind ``"joint"``).
    """
    stage = as_stage(stage)
    p = PlantParams() if params is None else as_plant_params(params)
    tun = _tuning(tuning, JOINT_TUNING)
    joints = indices(joints, "joints", stage.n_limbs)
    axes = []
    for j in joints:
        plant = joint_axis_plant(stage, p, j)
        axes.append(design_axis(plant, dt, delay=delay, tuning=tun,
                                accel_capacity=p.force_limit / plant.nominal_mass))
    return _pack(axes, dt, delay, tun, "joint", 0.0)


__all__ = ["DEFAULT_DT", "DEFAULT_TUNING", "JOINT_TUNING", "LOW_DAMPING_TUNING", "PERIOD_STUDY",
           "AxisDesign", "ServoDesign", "ServoTuning", "closed_loop_matrix",
           "controller_matrices", "design_axis", "design_joint_servo", "design_servo",
           "filter_coefficients", "observer_gains", "place_gains", "rigid_model"]
