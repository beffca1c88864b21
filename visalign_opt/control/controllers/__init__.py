"""Per-step stage controllers: the paper's 3-axis PID, a naive 4-axis PID and the redundant QP.

All follow :class:`~visalign_opt.loop.protocols.Controller`; see :mod:`.base` for what they
share, :mod:`.joint_pid` for the joint-space baselines, :mod:`.redundant_qp` for the
task-space controller with the allocation QP and :mod:`.relief` for the stiction dither's
phases and the internal-force relief.
"""

from __future__ import annotations

from .base import ControllerBase
from .joint_pid import FourAxisPID, ThreeAxisPID
from .redundant_qp import RedundantQPController
from .relief import InternalForceRelief, Phase, ReliefOptions

__all__ = ["ControllerBase", "FourAxisPID", "InternalForceRelief", "Phase",
           "RedundantQPController", "ReliefOptions", "ThreeAxisPID"]
