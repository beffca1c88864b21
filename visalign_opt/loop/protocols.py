"""The seams of the alignment loop: what a plant, a camera rig and a controller must offer.

:func:`~visalign_opt.loop.align` and :func:`~visalign_opt.loop.track` talk to their parts only
through these Protocols, so the simulator (:class:`~visalign_opt.sim.StagePlant`,
:class:`~visalign_opt.sim.Scene`) and a real stage or camera pair are interchangeable.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from ..pose import Pose2D
from ..stage import Stage

if TYPE_CHECKING:
    from ..control.allocation import AllocationResult
    from ..control.reference import Reference
    from ..vision.camera import Camera
    from ..vision.marks import MarkSpec


class PlantState(Protocol):
    """One reading of the stage after a control period (SI units)."""

    @property
    def t(self) -> float:
        """Time since the plant's reset [s]."""
        ...

    @property
    def pose(self) -> Pose2D:
        """True platform pose (in simulation; a real stage reports its best estimate)."""
        ...

    @property
    def encoders(self) -> np.ndarray:
        """Encoder readings (U, V, W, X) [m], shape (4,)."""
        ...

    @property
    def u_applied(self) -> np.ndarray:
        """Motor forces applied during the last period [N], shape (4,)."""
        ...

    @property
    def limb_forces(self) -> np.ndarray:
        """Limb forces [N], shape (4,) (NaN where not measured)."""
        ...

    @property
    def internal_force(self) -> float:
        """Internal force nᵀf [N] (NaN where not measured)."""
        ...


@runtime_checkable
class Plant(Protocol):
    """A stage that takes motor forces for one control period and reports its state."""

    @property
    def state(self) -> PlantState:
        """The latest state."""
        ...

    def step(self, u: np.ndarray, dt: float) -> PlantState:
        """Apply motor forces ``u`` [N], shape (4,), for ``dt`` [s]; return the new state."""
        ...


class Capture(Protocol):
    """Frames of one instant from every camera."""

    @property
    def images(self) -> Sequence[np.ndarray]:
        """One frame per camera, shape (H, W) each."""
        ...

    @property
    def t_frame(self) -> float:
        """Time from the capture request until the frames are available [s]."""
        ...


@runtime_checkable
class CameraRig(Protocol):
    """The cameras over the marks: calibrated geometry, mark specs and a capture."""

    @property
    def cameras(self) -> Sequence[Camera]:
        """One calibrated camera per mark pair."""
        ...

    @property
    def specs(self) -> Sequence[MarkSpec]:
        """The mark geometry in each camera's pixels (same order as ``cameras``)."""
        ...

    def capture(self, pose: Pose2D, *, t: float | None = None) -> Capture:
        """Frames showing the platform at ``pose`` (a capture request at tact time ``t``)."""
        ...

    def true_misalignment(self, pose: Pose2D) -> Pose2D | None:
        """Ground-truth correction at ``pose`` (None where a real rig does not know it)."""
        ...


@runtime_checkable
class Controller(Protocol):
    """A per-period stage controller following a :class:`~visalign_opt.control.Reference`.

    One move is ``reset(...)`` once, then ``step`` every period until ``finished``.
    """

    @property
    def stage(self) -> Stage:
        """The nominal stage model the controller positions by."""
        ...

    @property
    def dt(self) -> float:
        """The control period the controller was built for [s]."""
        ...

    @property
    def settle_budget(self) -> float:
        """Longest time from the reference's end until :meth:`finished` can be True [s]."""
        ...

    @property
    def usable_stroke(self) -> float:
        """The joint stroke the controller can reach, ± [m] (inside its braking margin)."""
        ...

    @property
    def fault(self) -> str | None:
        """Why the controller entered its safe stop, or None."""
        ...

    @property
    def last_allocation(self) -> AllocationResult | None:
        """The allocation QP's result of the last step, or None (no QP)."""
        ...

    def reset(self, reference: Reference, encoders: np.ndarray, t: float = 0.0, *,
              settle_tolerance: float | None = None, relief: bool | None = None) -> None:
        """Start following ``reference`` from ``encoders`` [m] at ``t`` [s].

        ``settle_tolerance`` [m] overrides the controller's own for this move;
        ``relief`` asks for (or suppresses) the internal-force relief at its end. A reference
        that ends beyond :attr:`usable_stroke` raises
        :class:`~visalign_opt.exceptions.StrokeError` (nothing moves).
        """
        ...

    def step(self, t: float, encoders: np.ndarray) -> np.ndarray:
        """Motor forces [N], shape (4,), for ``encoders`` [m] read at ``t`` [s]."""
        ...

    def finished(self, t: float) -> bool:
        """The move (and relief, if any) is done and the stage is at rest."""
        ...


__all__ = ["CameraRig", "Capture", "Controller", "Plant", "PlantState"]
