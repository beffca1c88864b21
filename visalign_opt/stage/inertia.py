"""The rigid nominal model's task-space inertia (numpy; the compiled form is in ``_kernels``).

With the limbs rigid, the platform and the carriages move as one body in the task
coordinates p = (x, y, φ): the kinetic energy ½ṗᵀ M ṗ has

    M(p) = diag(m_p, m_p, I_z) + Jᵀ(p) diag(m_c) J(p)

with J = dq/dp the (4, 3) Jacobian and m_c the moving mass per carriage (DESIGN §6).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..exceptions import ParameterError

if TYPE_CHECKING:  # annotations only: the stage package does not import the model at run time
    from ..params import PlantParams
    from .kinematics import Stage


def task_inertia(stage: Stage, params: PlantParams, pose: object) -> np.ndarray:
    """Rigid task-space inertia M_p + m_c JᵀJ at ``pose``.

    Args:
        stage: the stage whose Jacobian maps p to q.
        params: nominal masses (``platform_mass`` [kg], ``platform_inertia`` [kg·m²],
            ``carriage_mass`` [kg], the same for every carriage).
        pose: a :class:`~visalign_opt.pose.Pose2D`, an array (x, y, φ) of shape (3,), or
            poses of shape (N, 3).

    Returns:
        M, shape (3, 3), or (N, 3, 3) for (N, 3) poses; blocks in [kg], [kg·m], [kg·m²].

    Raises:
        ParameterError: ``stage`` is not a Stage or ``params`` not PlantParams.
        InputError: a bad ``pose``.
    """
    from ..params import PlantParams
    from .kinematics import Stage

    if not isinstance(stage, Stage):
        raise ParameterError(f"stage must be a Stage, got {type(stage).__name__}", name="stage")
    if not isinstance(params, PlantParams):
        raise ParameterError(f"params must be PlantParams, got {type(params).__name__}",
                             name="params")
    jac = stage.jacobian(pose)  # (L, 3) or (N, L, 3)
    platform = np.diag([params.platform_mass, params.platform_mass, params.inertia])
    return platform + params.carriage_mass * np.swapaxes(jac, -1, -2) @ jac


__all__ = ["task_inertia"]
