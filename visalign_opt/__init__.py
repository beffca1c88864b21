"""visalign_opt: visual mask-panel alignment on an actuation-redundant 4PPR parallel stage.

Light names (pose, stage kinematics, misalignment, errors) import eagerly; the vision,
control, simulation and loop layers load on first use, so ``import visalign_opt`` stays
cheap and does not pull in OpenCV or CasADi.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from typing import Any

# Compiled kernels are cached in the user's cache folder, not beside the installed sources:
# files numba leaves inside site-packages survive `pip uninstall` and then shadow a later
# (editable) install of the package. Set before numba is first imported; a value the user
# set wins.
os.environ.setdefault(
    "NUMBA_CACHE_DIR",
    str(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "visalign_opt"
        / "numba"))

from ._lazy import lazy_getattr
from ._version import __version__
from .exceptions import (
    AlignmentFailed,
    AllocationInfeasible,
    CalibrationError,
    ControlError,
    InputError,
    KinematicsError,
    MarkNotFound,
    MisalignmentError,
    ParameterError,
    SimulationError,
    StageGeometryError,
    StrokeError,
    TrajectoryInfeasible,
    VisalignError,
    VisionError,
)
from .params import PlantParams
from .pose import Pose2D
from .stage import Limb, Stage, misalignment, misalignment_paper, paper_stage

_LAZY = {
    "align": "loop",
    "AlignmentResult": "loop",
}
_load_lazy = lazy_getattr(__name__, _LAZY)


def __getattr__(name: str) -> Any:
    if name in ("vision", "control", "sim"):  # subpackages, imported on first use
        return importlib.import_module(f"{__name__}.{name}")
    return _load_lazy(name)


__all__ = [
    "AlignmentFailed",
    "AlignmentResult",
    "AllocationInfeasible",
    "CalibrationError",
    "ControlError",
    "InputError",
    "KinematicsError",
    "Limb",
    "MarkNotFound",
    "MisalignmentError",
    "ParameterError",
    "PlantParams",
    "Pose2D",
    "SimulationError",
    "Stage",
    "StageGeometryError",
    "StrokeError",
    "TrajectoryInfeasible",
    "VisalignError",
    "VisionError",
    "__version__",
    "align",
    "misalignment",
    "misalignment_paper",
    "paper_stage",
]
