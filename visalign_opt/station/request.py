"""What a run of the operator station is asked to do: the world, the controller(s), the pace.

:class:`RunRequest` is what the page or a host asks for: a world of :data:`WORLDS`, a
controller of :data:`CONTROLLER_LABELS`, an optional second controller to compare on the
same world, the pace. It is checked when it is made, so a world beyond the stroke or the
cameras' view is refused before any run starts (a :class:`~visalign_opt.exceptions.StrokeError`
or :class:`~visalign_opt.exceptions.ParameterError`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from .._validate import finite, in_range, integer
from ..exceptions import ParameterError, StrokeError
from ..scenarios import Scenario, marks_in_view

#: worlds the station offers: key -> label
WORLDS: dict[str, str] = {
    "paper": "the paper's world (Figs. 14-15: marks 9.15 mm off centre, lenses 0.59 % off)",
    "manual": "manual Δx, Δy, Δφ on the nominal stage",
}
#: controllers the station offers: key -> label (the recipes of ``visalign_opt.scenarios``)
CONTROLLER_LABELS: dict[str, str] = {
    "qp4": "4-axis QP", "qp3": "3-axis QP", "pid3": "the paper's recipe (3-axis joint PID)",
    "pid4": "naive 4-axis PID", "qp4-c": "4-axis QP, its step compiled to C",
    "qp3-c": "3-axis QP, its step compiled to C",
    "pid3-c": "the paper's recipe, its step compiled to C",
    "pid4-c": "naive 4-axis PID, its step compiled to C"}


@dataclass(frozen=True)
class RunRequest:
    """What to run: the world, the controller(s) and the pace.

    Attributes:
        world: a key of :data:`WORLDS`.
        seed: camera-noise seed (an integer ≥ 0).
        dx_um, dy_um, dphi_urad: the manual world's correction [µm, µm, µrad] (default the
            paper's Fig. 14 start); ignored by the paper's world.
        controller: a key of :data:`CONTROLLER_LABELS`.
        compare: a second controller run on the same world after the first, or None.
        speed: simulated seconds per wall second the run is held to, in (0, 100].
    """

    world: str = "paper"
    seed: int = 0
    dx_um: float = Scenario().dx * 1e6
    dy_um: float = Scenario().dy * 1e6
    dphi_urad: float = Scenario().dphi * 1e6
    controller: str = "qp4"
    compare: str | None = None
    speed: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.world, str) or self.world not in WORLDS:
            raise ParameterError(f"world must be one of {list(WORLDS)}, got {self.world!r}",
                                 name="world")
        object.__setattr__(self, "seed", integer(self.seed, "seed", minimum=0,
                                                 maximum=2**31 - 1))
        for name in ("dx_um", "dy_um", "dphi_urad"):
            object.__setattr__(self, name, finite(getattr(self, name), name))
        for name, allow_none in (("controller", False), ("compare", True)):
            value = getattr(self, name)
            if (value is None and allow_none) or (isinstance(value, str)
                                                  and value in CONTROLLER_LABELS):
                continue
            raise ParameterError(f"{name} must be one of {list(CONTROLLER_LABELS)}"
                                 f"{' or null' if allow_none else ''}, got {value!r}", name=name)
        object.__setattr__(self, "speed", in_range(self.speed, "speed", 0.0, 100.0,
                                                   lo_open=True))
        self.scenario()  # a world beyond the stroke or the cameras' view is refused now

    @classmethod
    def from_json(cls, data: Any) -> RunRequest:
        """The request of a JSON object (unknown keys refused); library errors otherwise."""
        if not isinstance(data, dict):
            raise ParameterError(f"a run request must be a JSON object, got "
                                 f"{type(data).__name__}", name="request")
        unknown = sorted(set(map(str, data)) - set(cls.__dataclass_fields__))
        if unknown:
            raise ParameterError(f"unknown run parameters {unknown}; known: "
                                 f"{sorted(cls.__dataclass_fields__)}", name="request")
        return cls(**data)

    @property
    def controllers(self) -> tuple[str, ...]:
        """The lanes' controllers, in order."""
        return (self.controller,) if self.compare is None else (self.controller, self.compare)

    def scenario(self) -> Scenario:
        """The world as a :class:`~visalign_opt.scenarios.Scenario`.

        Raises:
            StrokeError: the manual correction needs a joint beyond the stroke.
            ParameterError: it would move a mark out of its camera's view.
        """
        if self.world == "paper":
            from ..worlds import paper_world

            return paper_world(self.seed)
        from ..stage import paper_stage

        world = Scenario("manual", dx=self.dx_um * 1e-6, dy=self.dy_um * 1e-6,
                         dphi=self.dphi_urad * 1e-6, seed=self.seed)
        asked = f"Δx {self.dx_um:g} µm, Δy {self.dy_um:g} µm, Δφ {self.dphi_urad:g} µrad"
        try:
            paper_stage().inverse(world.misalignment)
        except StrokeError as err:  # it names the joints and the excess
            raise StrokeError(f"{asked}: {err}", joints=err.joints, q=err.q,
                              excess=err.excess, limit=err.limit) from None
        if not marks_in_view(world):
            from ..scenarios import FOV_MARGIN, HALF_FOV

            raise ParameterError(
                f"{asked} moves a mark out of its camera's view (each mark must stay within "
                f"±{(HALF_FOV[0] - FOV_MARGIN) * 1e3:.1f} mm in x and "
                f"±{(HALF_FOV[1] - FOV_MARGIN) * 1e3:.1f} mm in y of its camera's centre)",
                name="dx_um")
        return world

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dataclasses.asdict(self)


__all__ = ["CONTROLLER_LABELS", "WORLDS", "RunRequest"]
