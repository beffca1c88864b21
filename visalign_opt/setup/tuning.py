"""The look-and-move loop's tuned constants: :class:`LoopTuning` and :data:`TUNING`.

The one documented object every experiment, the CLI and the demo run the loop with (tolerance,
hold, control period, drive delay, settling and the planners' kinematic limits).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .._validate import as_array, drive_delay, in_range, positive
from ..exceptions import InputError, ParameterError
from ..loop import Tolerance


def _vector(value: Any, name: str, size: int) -> tuple[float, ...]:
    """A finite vector of ``size`` floats, as a tuple; a :class:`ParameterError` otherwise."""
    try:
        return tuple(float(v) for v in as_array(value, name, (size,)))
    except InputError as err:
        raise ParameterError(str(err), name=name) from None


@dataclass(frozen=True)
class LoopTuning:
    """The look-and-move loop's tuned constants, in one place.

    Attributes:
        tolerance: the loop's tolerance, 1 µm and 5 µrad on the measured misalignment, with
            a guard band of 2 µrad on the rotation (``uncertainty_phi``: the vision's rotation
            noise is about 1.5 µrad for marks 120 mm apart), so that the *true* rotation left
            is inside 5 µrad: on 200 random worlds it raised the share whose true residual
            after the hold is in tolerance from 95 % to 99.5 % for one more small correction
            move in 18 % of the worlds (such a move now settles without hunting).
        final_hold: post-alignment hold [s]: every controller is held this long after
            alignment, so that internal forces are compared at the same moment (the QP
            controller runs its relief then).
        dt: control period of every controller [s]: 0.25 ms, the period the servo design
            chose (:mod:`visalign_opt.control.servo.design`).
        delay: computation delay of the simulated drives [periods]: each command acts one
            period after the encoders it was computed from, as on a real drive
            (:class:`~visalign_opt.sim.CommandDelay`); the controllers are designed for it.
        coarse_fraction: a move counts settled within this fraction of its length (never
            tighter than the controller's own settle tolerance; see
            :func:`~visalign_opt.loop.align`): 0.1 µm per mm, so that the designed loop
            settles every move to its own tolerance and the first move lands.
        qp_settle_max: a move whose measured error has not stayed within its settle
            tolerance this long after the reference ends is measured as it is [s].
        qp_rest_window: encoders still for this long count as at rest [s].
        fast_limits: kinematic limits of our planned moves (velocity [m/s], acceleration
            [m/s²], jerk [m/s³]): the drives' real capability (≈ 14 m/s² in y with X passive,
            28 m/s² with four axes; DESIGN §7) less a margin.
        force_limits: kinematic limits of moves planned to the drives' force limits
            (``Scenario.plan_to_force_limits``): far enough above the capability that the
            motor forces bind.
        backlash_preload: internal-force preload the QP controllers hold on a stage known to
            have backlash [N] (it takes up the play).
        paper_quintic: rise time of the paper's quintic references [s].
    """

    tolerance: Tolerance = Tolerance(xy=1e-6, phi=5e-6, uncertainty_phi=2e-6)
    final_hold: float = 1.2
    dt: float = 2.5e-4
    delay: int = 1
    coarse_fraction: float = 1e-4
    qp_settle_max: float = 0.1
    qp_rest_window: float = 0.005
    fast_limits: tuple[float, float, float] = (0.05, 8.0, 2000.0)
    force_limits: tuple[float, float, float] = (0.1, 50.0, 1e4)
    backlash_preload: float = 30.0
    paper_quintic: float = 0.6

    def __post_init__(self) -> None:
        if not isinstance(self.tolerance, Tolerance):
            raise ParameterError(f"tolerance must be a Tolerance, got {self.tolerance!r}",
                                 name="tolerance")
        object.__setattr__(self, "final_hold", in_range(self.final_hold, "final_hold", 0.0, 60.0))
        object.__setattr__(self, "delay", drive_delay(self.delay))
        for name in ("dt", "coarse_fraction", "qp_settle_max", "qp_rest_window", "paper_quintic"):
            object.__setattr__(self, name, positive(getattr(self, name), name))
        object.__setattr__(self, "backlash_preload",
                           positive(self.backlash_preload, "backlash_preload", allow_zero=True))
        for name in ("fast_limits", "force_limits"):
            object.__setattr__(self, name, tuple(positive(v, name)
                                                 for v in _vector(getattr(self, name), name, 3)))

    @property
    def qp_options(self) -> dict[str, Any]:
        """The QP controller's loop keywords (delay, settle_max, rest_window)."""
        return {"delay": self.delay, "settle_max": self.qp_settle_max,
                "rest_window": self.qp_rest_window}


#: the tuning every experiment, the CLI and the demo use
TUNING = LoopTuning()


__all__ = ["TUNING", "LoopTuning"]
