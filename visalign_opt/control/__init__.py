"""Control layer: allocation QP, trajectory planning, controllers, friction identification.

Names load lazily so that importing the allocator does not import CasADi.
"""

from __future__ import annotations

from .._lazy import lazy_getattr

_LAZY = {
    "Reference": "reference",
    "TrajectorySample": "reference",
    "HoldReference": "reference",
    "PoseQuintic": "reference",
    "RedundantAllocator": "allocation",
    "AllocationResult": "allocation",
    "AllocationProblem": "allocation",
    "allocate": "allocation",
    "TrajectoryPlanner": "trajectory",
    "Trajectory": "trajectory",
    "KinematicLimits": "trajectory",
    "quintic_trajectory": "trajectory",
    "fastest_quintic": "trajectory",
    "kinematic_bound": "trajectory",
    "min_time_1d": "trajectory",
    "ThreeAxisPID": "controllers",
    "FourAxisPID": "controllers",
    "RedundantQPController": "controllers",
    "ReliefOptions": "controllers",
    "InternalForceRelief": "controllers",
    "Phase": "controllers",
    "FrictionIdentifier": "friction_id",
    "FrictionEstimate": "friction_id",
}

__getattr__ = lazy_getattr(__name__, _LAZY)


__all__ = sorted(_LAZY)
