"""Control layer: the force-allocation QP, trajectory planning and the controllers.

Names load lazily so that importing the allocator does not import CasADi.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "Reference": "reference",
    "TrajectorySample": "reference",
    "HoldReference": "reference",
    "RedundantAllocator": "allocation",
    "AllocationResult": "allocation",
    "AllocationProblem": "allocation",
    "TrajectoryPlanner": "trajectory",
    "Trajectory": "trajectory",
    "KinematicLimits": "trajectory",
    "DynamicLimits": "trajectory",
    "quintic_trajectory": "trajectory",
    "fastest_quintic": "trajectory",
    "kinematic_bound": "trajectory",
    "ThreeAxisPID": "controllers",
    "FourAxisPID": "controllers",
    "RedundantQPController": "controllers",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = sorted(_LAZY)
