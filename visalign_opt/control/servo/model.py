"""Sampled per-axis models of the stage for the servo design: two masses, one limb spring.

What the servo loop sees on one axis (DESIGN §5, linearised at a pose, home by default):
the motors push the carriages, the encoders read the carriages, and the compliant limbs
carry the platform. With the forces allocated by the pseudo-inverse, u = J (JᵀJ)⁻¹ w, and
the pose estimated by least-squares FK of the encoders, s = (JᵀJ)⁻¹ Jᵀ c, the carriage
coordinates split into the task part c = J s and the internal mode n (which the wrench does
not drive). With G = JᵀJ, equal limbs (stiffness k, damping d = 2ζ√(k m_c)) and carriage
mass m_c::

    m_c G s̈ = w − G (k (s − p) + d (ṡ − ṗ))        (carriages, in task coordinates)
    M_p p̈  = G (k (s − p) + d (ṡ − ṗ))             (platform, M_p = diag(m, m, I_z))

so the task axes decouple exactly when G is diagonal — true for the paper's square stage at
every pose (G = diag(2, 2, 4a²), a = h(cos φ − sin φ)/2). Each axis i is then a two-mass
system :class:`AxisPlant`: drive mass m₁ = m_c G_ii, load mass m₂ = (M_p)_ii, spring
K = k G_ii, damper D = d G_ii, measured output the drive coordinate s_i (collocated).
:func:`task_axis_plants` reports the off-diagonal coupling of G so a general geometry shows
how far this is from exact.

The servo law commands an acceleration a per axis; the wrench is w = M_nom a with the
controller's rigid nominal task inertia M_nom = M_p + m_c G (nominal parameters), so the
plant an axis controller sees is ``a → s`` with the true masses and the nominal M_nom.

A SISO joint axis (the joint-PID baselines) uses the same two-mass form:
:func:`joint_axis_plant` puts the joint's own carriage on the motor side and the rest of
the rigid joint mass 1/(J M⁻¹ Jᵀ)_jj behind the limb spring — an approximation (the joints
are coupled through the platform), stated where it is used.

Sampling (:meth:`AxisPlant.sampled`): exact zero-order hold over the control period dt, and
``delay`` whole periods of computation delay as a register in front of the plant (the
command computed from the encoders read at step k acts from step k + delay).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.linalg import expm

from ..._validate import as_instance, in_range, integer, positive
from ...exceptions import ParameterError
from ...params import PlantParams, as_plant_params
from ...pose import Pose2D, as_pose
from ...stage import Stage
from ...stage.kinematics import as_stage

#: the longest control period a servo is designed or sampled for [s]
MAX_DT = 1.0

#: names of the task axes, in the order the law uses
TASK_AXES = ("x", "y", "phi")


@dataclass(frozen=True)
class AxisPlant:
    """Two-mass model of one servo axis (drive = carriages, load = platform).

    Units are those of the axis: [kg], [N/m], [N·s/m] for a translation, [kg·m²],
    [N·m/rad], [N·m·s/rad] for the rotation.

    Attributes:
        name: axis name (``"x"``, ``"y"``, ``"phi"`` or a joint name).
        drive_mass: mass the motor force acts on directly, m₁ (carriages).
        load_mass: mass behind the limb spring, m₂ (platform).
        stiffness: limb spring on this axis, K.
        damping: limb damper on this axis, D.
        nominal_mass: the controller's rigid mass M_nom: the force is M_nom · a for a
            commanded acceleration a.
    """

    name: str
    drive_mass: float
    load_mass: float
    stiffness: float
    damping: float
    nominal_mass: float

    def __post_init__(self) -> None:
        as_instance(self.name, str, "name")
        for field in ("drive_mass", "load_mass", "stiffness", "nominal_mass"):
            positive(getattr(self, field), field)
        positive(self.damping, "damping", allow_zero=True)

    @property
    def rigid_mass(self) -> float:
        """Total true mass m₁ + m₂ (what the rigid-body motion feels)."""
        return self.drive_mass + self.load_mass

    @property
    def gain(self) -> float:
        """Rigid-body loop-gain factor M_nom / (m₁ + m₂) [-] (1 on the nominal plant)."""
        return self.nominal_mass / self.rigid_mass

    @property
    def resonance(self) -> float:
        """Limb-mode (resonance) frequency √(K (1/m₁ + 1/m₂)) [rad/s]."""
        return math.sqrt(self.stiffness * (1.0 / self.drive_mass + 1.0 / self.load_mass))

    @property
    def antiresonance(self) -> float:
        """Zero of the collocated response, √(K/m₂) [rad/s] (the load on its spring)."""
        return math.sqrt(self.stiffness / self.load_mass)

    @property
    def mode_damping_ratio(self) -> float:
        """Damping ratio of the limb mode of the free two-mass system [-]."""
        mu = self.drive_mass * self.load_mass / self.rigid_mass
        return self.damping / (2.0 * math.sqrt(self.stiffness * mu))

    def continuous(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Continuous-time state space of ``a → s``.

        States (s, ṡ, p, ṗ): drive and load coordinates and rates; input the commanded
        acceleration a (force M_nom · a on the drive); output the drive coordinate s.

        Returns:
            (A (4, 4), B (4, 1), C (1, 4), D (1, 1)).
        """
        m1, m2, k, d = self.drive_mass, self.load_mass, self.stiffness, self.damping
        a = np.array([[0.0, 1.0, 0.0, 0.0],
                      [-k / m1, -d / m1, k / m1, d / m1],
                      [0.0, 0.0, 0.0, 1.0],
                      [k / m2, d / m2, -k / m2, -d / m2]])
        b = np.array([[0.0], [self.nominal_mass / m1], [0.0], [0.0]])
        c = np.array([[1.0, 0.0, 0.0, 0.0]])
        return a, b, c, np.zeros((1, 1))

    def sampled(self, dt: float, delay: int = 1) -> SampledModel:
        """Zero-order-hold sampling at ``dt`` [s] with ``delay`` periods of input delay.

        Args:
            dt: control period [s].
            delay: whole periods between reading the encoders and applying the command
                computed from them (0 or more).

        Returns:
            The sampled model; its states are (s, ṡ, p, ṗ, then the delay register, oldest
            first: the command applied during the current period is the first register).
        """
        return _sampled(self, in_range(dt, "dt", 0.0, MAX_DT, lo_open=True),
                        integer(delay, "delay", minimum=0, maximum=100))

    def scaled(self, *, stiffness: float = 1.0, drive_mass: float = 1.0,
               load_mass: float = 1.0) -> AxisPlant:
        """The same axis with the stiffness and masses scaled (nominal mass kept).

        The damper follows the simulator's rule d = 2ζ√(k m_c): it scales with
        √(stiffness · drive_mass).
        """
        stiffness = positive(stiffness, "stiffness")
        drive_mass = positive(drive_mass, "drive_mass")
        load_mass = positive(load_mass, "load_mass")
        return replace(self, stiffness=self.stiffness * stiffness,
                       drive_mass=self.drive_mass * drive_mass,
                       load_mass=self.load_mass * load_mass,
                       damping=self.damping * math.sqrt(stiffness * drive_mass))


@lru_cache(maxsize=256)
def _sampled(plant: AxisPlant, dt: float, delay: int) -> SampledModel:
    return sample(*plant.continuous(), dt=dt, delay=delay, name=plant.name)


@dataclass(frozen=True)
class SampledModel:
    """A discrete-time state space x⁺ = A x + B a, y = C x + D a at period ``dt``.

    Attributes:
        a: state matrix, shape (n, n).
        b: input matrix, shape (n, 1).
        c: output matrix, shape (1, n).
        d: feed-through, shape (1, 1).
        dt: sampling period [s].
        delay: input delay [periods] included in the states.
        name: what it models.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    dt: float
    delay: int
    name: str = ""

    @property
    def n_states(self) -> int:
        """Number of states n."""
        return int(self.a.shape[0])

    def frequency_response(self, omega: np.ndarray) -> np.ndarray:
        """H(e^{jωdt}) at the angular frequencies ``omega`` [rad/s], complex, shape (N,)."""
        return Resolvent(self.a, self.b, self.c, self.d, self.dt)(omega)

    def to_control(self) -> Any:
        """The model as a python-control discrete ``StateSpace`` (imports ``control``)."""
        import control

        return control.ss(self.a, self.b, self.c, self.d, self.dt)


def sample(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, *, dt: float,
           delay: int = 0, name: str = "") -> SampledModel:
    """Exact zero-order-hold discretisation of a SISO (A, B, C, D), plus an input delay.

    Args:
        a: continuous state matrix, shape (n, n).
        b: input matrix, shape (n, 1).
        c: output matrix, shape (1, n).
        d: feed-through, shape (1, 1) (delayed with the input when ``delay`` > 0).
        dt: period [s].
        delay: whole periods of input delay (a shift register of that length).
        name: label.

    Returns:
        The :class:`SampledModel`, states (plant states, register oldest first).
    """
    dt = positive(dt, "dt")
    if int(delay) != delay or delay < 0:
        raise ParameterError("delay must be a whole number of periods >= 0", name="delay",
                             value=delay)
    delay = int(delay)
    n = a.shape[0]
    big = np.zeros((n + 1, n + 1))
    big[:n, :n] = a * dt
    big[:n, n:] = b * dt
    e = expm(big)
    ad, bd = e[:n, :n], e[:n, n:]
    if delay == 0:
        return SampledModel(ad, bd, c.copy(), d.copy(), dt, 0, name)
    m = n + delay
    a2 = np.zeros((m, m))
    a2[:n, :n] = ad
    a2[:n, n:n + 1] = bd  # the oldest register entry drives the plant
    for i in range(delay - 1):
        a2[n + i, n + i + 1] = 1.0  # shift towards the plant
    b2 = np.zeros((m, 1))
    b2[m - 1, 0] = 1.0
    c2 = np.zeros((1, m))
    c2[:, :n] = c
    d2 = np.zeros((1, 1))
    if np.any(d != 0.0):
        c2[0, n] = float(d[0, 0])
    return SampledModel(a2, b2, c2, d2, dt, delay, name)


def frequency_response(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, dt: float,
                       omega: np.ndarray) -> np.ndarray:
    """C (zI − A)⁻¹ B + D at z = e^{jω dt}, complex, shape (N,) for N frequencies [rad/s].

    See :class:`Resolvent` (build one to evaluate the same system many times).
    """
    return Resolvent(a, b, c, d, dt)(omega)


class Resolvent:
    """A SISO discrete system prepared for fast, accurate frequency responses.

    The states are balanced (diagonal similarity) and reduced to Hessenberg form once; each
    call is then one batched solve over the frequencies. Balancing matters: positions,
    velocities and accelerations differ by orders of magnitude, and near z = 1 the
    resolvent of the integrators is nearly singular by nature.

    Args:
        a: state matrix, shape (n, n).
        b: input matrix, shape (n, 1).
        c: output matrix, shape (1, n).
        d: feed-through, shape (1, 1).
        dt: sampling period [s].
    """

    def __init__(self, a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray,
                 dt: float) -> None:
        from scipy.linalg import hessenberg, matrix_balance

        ab, t = matrix_balance(a, permute=False)
        self._h, q = hessenberg(ab, calc_q=True)
        self._b = (q.T @ np.linalg.solve(t, b[:, 0])).astype(complex)
        self._c = (c[0] @ t) @ q
        self._d = float(d[0, 0])
        self._eye = np.eye(a.shape[0])
        self.dt = float(dt)

    def __call__(self, omega: np.ndarray) -> np.ndarray:
        """The response at angular frequencies ``omega`` [rad/s], complex, shape (N,)."""
        z = np.exp(1j * np.asarray(omega, dtype=float).ravel() * self.dt)
        mats = z[:, None, None] * self._eye - self._h  # (N, n, n), one resolvent each
        rhs = np.broadcast_to(self._b, (z.size, self._b.size))[..., None]
        return np.linalg.solve(mats, rhs)[..., 0] @ self._c + self._d


@dataclass(frozen=True)
class TaskAxes:
    """The three decoupled task-axis models of a stage at a pose.

    Attributes:
        axes: (x, y, φ) :class:`AxisPlant` models.
        coupling: largest ``|G_ij|`` / √(G_ii G_jj), i ≠ j, of G = JᵀJ [-]: 0 means the axes
            decouple exactly; the models ignore it otherwise.
        jacobian: the nominal Jacobian used, shape (4, 3).
    """

    axes: tuple[AxisPlant, AxisPlant, AxisPlant]
    coupling: float
    jacobian: np.ndarray


def _task_mass(params: PlantParams, gram: np.ndarray) -> np.ndarray:
    return (np.diag([params.platform_mass, params.platform_mass, params.inertia])
            + params.carriage_mass * gram)


def limb_damping(params: PlantParams) -> float:
    """Limb damper d = 2ζ√(k m_c) [N·s/m], as the simulator computes it."""
    return 2.0 * params.limb_damping_ratio * math.sqrt(params.limb_stiffness
                                                       * params.carriage_mass)


def task_axis_plants(stage: Stage, params: PlantParams | None = None, *,
                     nominal: PlantParams | None = None, pose: Pose2D | None = None) -> TaskAxes:
    """The per-axis two-mass models of the task loop (x, y, φ).

    Args:
        stage: the stage (its Jacobian at ``pose``).
        params: the physical parameters of the plant modelled (masses, limbs); default
            :class:`PlantParams`.
        nominal: the controller's nominal parameters, which set M_nom; default ``params``.
        pose: linearisation pose; default home.

    Returns:
        The :class:`TaskAxes`.
    """
    stage = as_stage(stage)
    p = PlantParams() if params is None else as_plant_params(params)
    nom = p if nominal is None else as_plant_params(nominal, "nominal")
    jac = stage.jacobian(Pose2D() if pose is None else as_pose(pose))
    gram = jac.T @ jac
    diag = np.diag(gram)
    norm = np.sqrt(np.outer(diag, diag))
    off = np.abs(gram / norm - np.eye(3))
    m_nom = np.diag(_task_mass(nom, gram))
    m_p = (p.platform_mass, p.platform_mass, p.inertia)
    d = limb_damping(p)
    axes = tuple(AxisPlant(TASK_AXES[i], float(p.carriage_mass * diag[i]), float(m_p[i]),
                           float(p.limb_stiffness * diag[i]), float(d * diag[i]),
                           float(m_nom[i]))
                 for i in range(3))
    return TaskAxes(axes, float(off.max()), jac)  # type: ignore[arg-type]


def nominal_joint_masses(stage: Stage, params: PlantParams) -> np.ndarray:
    """Rigid mass each joint's motor sees, 1/(J M⁻¹ Jᵀ)_jj [kg], shape (4,).

    M = M_p + m_c JᵀJ is the rigid task inertia; the same figure the joint PIDs use.
    """
    jac = stage.jacobian(Pose2D())
    mass = _task_mass(params, jac.T @ jac)
    return 1.0 / np.diag(jac @ np.linalg.solve(mass, jac.T))


def joint_axis_plant(stage: Stage, params: PlantParams | None = None, joint: int = 0, *,
                     nominal: PlantParams | None = None) -> AxisPlant:
    """Two-mass model of one joint axis for a SISO joint loop.

    The joint's carriage (m_c) is the drive mass; the rest of the rigid joint mass
    m_j = 1/(J M⁻¹ Jᵀ)_jj (platform and the other carriages as seen through the rigid
    kinematics) sits behind the limb spring k. This neglects the coupling between joints
    through the platform (the joint loops are designed one by one).

    Args:
        stage: the stage.
        params: physical parameters of the plant modelled; default :class:`PlantParams`.
        joint: joint index (0..3).
        nominal: the controller's parameters (M_nom = nominal m_j); default ``params``.

    Returns:
        The joint's :class:`AxisPlant` (units [kg], [N/m]).
    """
    stage = as_stage(stage)
    p = PlantParams() if params is None else as_plant_params(params)
    nom = p if nominal is None else as_plant_params(nominal, "nominal")
    joint = integer(joint, "joint")
    if not 0 <= joint < stage.n_limbs:
        raise ParameterError(f"joint must be in 0..{stage.n_limbs - 1}", name="joint",
                             value=joint)
    m_true = float(nominal_joint_masses(stage, p)[joint])
    m_nom = float(nominal_joint_masses(stage, nom)[joint])
    load = m_true - p.carriage_mass
    if load <= 0.0:
        raise ParameterError("the rigid joint mass does not exceed the carriage mass",
                             name="params")
    return AxisPlant(stage.names[joint], p.carriage_mass, load, p.limb_stiffness,
                     limb_damping(p), m_nom)


def full_task_response(stage: Stage, params: PlantParams, omega: np.ndarray, *,
                       nominal: PlantParams | None = None,
                       pose: Pose2D | None = None) -> np.ndarray:
    """Frequency response of the full 7-DOF linear stage, acceleration command → FK pose.

    The reference the per-axis models are checked against: platform (3) and carriages (4)
    with the limb springs and dampers, forces u = J (JᵀJ)⁻¹ M_nom a, output the
    least-squares FK (JᵀJ)⁻¹ Jᵀ c of the carriages (continuous time, no sampling).

    Args:
        stage: the stage.
        params: the plant's parameters.
        omega: angular frequencies [rad/s], shape (N,).
        nominal: parameters for M_nom; default ``params``.
        pose: linearisation pose; default home.

    Returns:
        Complex transfer matrices, shape (N, 3, 3): [k, i, j] is output i for input j.
    """
    nom = params if nominal is None else nominal
    jac = stage.jacobian(Pose2D() if pose is None else pose)
    gram = jac.T @ jac
    m_nom = _task_mass(nom, gram)
    k, d = params.limb_stiffness, limb_damping(params)
    mass = np.diag([params.platform_mass, params.platform_mass, params.inertia]
                   + [params.carriage_mass] * 4)
    geo = np.block([[gram, -jac.T], [-jac, np.eye(4)]])  # q = (p, c)
    stiff, damp = k * geo, d * geo
    inp = np.zeros((7, 3))
    inp[3:] = jac @ np.linalg.solve(gram, m_nom)
    out = np.zeros((3, 7))
    out[:, 3:] = np.linalg.solve(gram, jac.T)
    res = np.empty((len(omega), 3, 3), dtype=complex)
    for i, w in enumerate(np.asarray(omega, dtype=float)):
        s = 1j * w
        res[i] = out @ np.linalg.solve(s * s * mass + s * damp + stiff, inp)
    return res


__all__ = ["MAX_DT", "TASK_AXES", "AxisPlant", "Resolvent", "SampledModel", "TaskAxes",
           "frequency_response", "full_task_response", "joint_axis_plant", "limb_damping",
           "nominal_joint_masses", "sample", "task_axis_plants"]
