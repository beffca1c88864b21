"""What a move may ask of the stage: per-joint kinematic limits and the motors' force budget.

The dynamic side is the nominal model :class:`~visalign_opt.params.PlantParams`, used rigidly:
platform M_p p̈ = Jᵀ f; carriage uᵢ = m_c q̈ᵢ + F_fric,i(q̇ᵢ) + fᵢ, with an unpowered axis held at
uᵢ = 0 (its carriage is dragged by the platform). In planning, friction is a bounded
disturbance: each powered motor keeps a reserve for its own friction and for the share of the
passive carriages' friction it has to overcome (:func:`usable_force`); the feed-forward uses
the smoothed nominal friction (:func:`nominal_friction`). The per-axis ``friction_scale`` of a
``PlantParams`` describes one plant's deviation from the nominal values and is not used here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..._validate import as_array, as_instance, as_numbers, positive
from ...exceptions import InputError, ParameterError, TrajectoryInfeasible
from ...params import PlantParams, as_plant_params
from ...pose import Pose2D
from ...stage import Stage
from ...stage.kinematics import as_stage

#: a joint whose move is shorter than this [m] (below any encoder count) counts as still
STILL = 1e-9


def _per_joint(value: Any, name: str) -> np.ndarray:
    """A limit as a (4,) float array: one finite number > 0, or four of them.

    Raises:
        ParameterError: a scalar that is not a finite real number > 0 (strings, bools,
            complex numbers, bytes, None and other objects included), or such an entry.
        InputError: a sequence or array that is not four real numbers.
    """
    if isinstance(value, list | tuple) or (isinstance(value, np.ndarray) and value.ndim > 0):
        arr = as_array(value, name, (4,))
        for v in arr:
            positive(v, name)
        return np.array(arr, dtype=float)
    return np.full(4, positive(value, name))


@dataclass(frozen=True)
class KinematicLimits:
    """Per-joint limits for planning (DESIGN §5 defaults: 50 mm/s, 2 m/s², 100 m/s³).

    Attributes:
        velocity: ``|q̇ᵢ|`` limit [m/s], scalar or shape (4,).
        acceleration: ``|q̈ᵢ|`` limit [m/s²], scalar or shape (4,).
        jerk: ``|q⃛ᵢ|`` limit [m/s³], scalar or shape (4,).
    """

    velocity: Any = 0.05
    acceleration: Any = 2.0
    jerk: Any = 100.0

    def __post_init__(self) -> None:
        for name in ("velocity", "acceleration", "jerk"):
            object.__setattr__(self, name, _per_joint(getattr(self, name), name))

    def as_matrix(self) -> np.ndarray:
        """Rows velocity, acceleration, jerk; one column per joint (U, V, W, X): shape (3, 4)."""
        return np.vstack([self.velocity, self.acceleration, self.jerk])


def check_dynamics(dynamics: object) -> PlantParams | None:
    """Validate a planner's nominal model: None or a :class:`PlantParams` with ≥ 3 motors.

    Raises:
        ParameterError: anything else, or fewer than three powered axes.
    """
    if dynamics is None:
        return None
    if not isinstance(dynamics, PlantParams):
        raise ParameterError("dynamics must be a PlantParams (the nominal model) or None, got "
                             f"{type(dynamics).__name__}", name="dynamics")
    if sum(dynamics.powered) < 3:
        raise ParameterError("dynamics.powered must have at least 3 powered axes (U, V, W, X)",
                             name="powered", value=dynamics.powered)
    return dynamics


def nominal_friction(v: Any, params: PlantParams) -> np.ndarray:
    """Nominal friction force [N] at joint velocities ``v`` [m/s] (smoothed Coulomb + viscous).

    F(v) = F_c tanh(v / v_s) + b v, with v_s the Stribeck velocity; same shape as ``v``.
    """
    as_plant_params(params)
    v = as_numbers(v, "v")
    return (params.friction_coulomb * np.tanh(v / params.stribeck_velocity)
            + params.friction_viscous * v)


def usable_force(params: PlantParams, stage: Stage, velocity: np.ndarray,
                 moving: np.ndarray | None = None) -> np.ndarray:
    """Force bound left for motion per axis [N], shape (4,); 0 for unpowered axes.

    Each moving axis's friction is bounded by F_static + b·vᵢ (vᵢ its velocity limit); a
    carriage that does not move needs none. A passive axis k's friction reaches the powered
    motors through the limb forces, g = (J_pᵀ)⁻¹ J_kᵀ at home.

    Args:
        params: the nominal model (force limit, friction, powered axes).
        stage: the stage (its Jacobian at home).
        velocity: per-joint velocity limits [m/s], shape (4,).
        moving: which joints move (default all), shape (4,).

    Raises:
        TrajectoryInfeasible: the friction reserve leaves no force on a powered axis.
    """
    as_plant_params(params)
    stage = as_stage(stage, limbs=4)
    velocity = as_numbers(velocity, "velocity")
    if velocity.shape not in ((), (4,)):
        raise InputError(f"velocity must be a number or shape (4,), got {velocity.shape}",
                         name="velocity")
    moving = np.ones(4, dtype=bool) if moving is None else np.asarray(moving, dtype=bool)
    worst = np.where(moving, params.friction_static + params.friction_viscous
                     * velocity, 0.0)
    powered = np.array(params.powered)
    reserve = np.where(powered, worst, 0.0)
    jac = stage.jacobian(Pose2D())
    for k in np.flatnonzero(~powered):
        g = np.linalg.solve(jac[powered].T, jac[k])
        reserve[powered] += np.abs(g) * worst[k]
    usable = np.where(powered, params.force_limit - reserve, 0.0)
    if np.any(usable[powered] <= 0):
        raise TrajectoryInfeasible(
            f"friction reserve {reserve.max():.3g} N leaves no force within the "
            f"{params.force_limit:g} N limit", diagnostics={"reserve_N": reserve.tolist()})
    return usable


def as_limits(value: object, name: str = "limits") -> KinematicLimits:
    """A :class:`KinematicLimits`, else a :class:`~visalign_opt.exceptions.ParameterError`."""
    return as_instance(value, KinematicLimits, name)


__all__ = ["STILL", "KinematicLimits", "as_limits", "check_dynamics", "nominal_friction",
           "usable_force"]
