"""Simulated worlds: :class:`Scenario`, the standard five and random draws of them.

A :class:`Scenario` says what the world is like (misalignment, geometry and friction errors,
backlash, camera noise, process force); :data:`STANDARD_SCENARIOS` are the worlds every
comparison runs on, :func:`random_scenarios` draws Monte-Carlo worlds and
:func:`marks_in_view` says whether the cameras can see a world's marks at all.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from .._validate import as_array, count, finite, flag, positive
from .._validate import seed as _seed
from ..exceptions import ParameterError
from ..pose import Pose2D
from ..sim.friction import FrictionVariant, draw_friction
from .tuning import TUNING, _vector

#: the paper's Fig. 14 rotation: h(cos φ + sin φ − 1)/2 = −617.6 µm at h = 0.15 m
FIG14_PHI = math.asin((1.0 - 2.0 * 617.6e-6 / 0.15) / math.sqrt(2.0)) - math.pi / 4.0


@dataclass(frozen=True)
class Scenario:
    """One simulated world.

    Attributes:
        name: label in reports.
        dx, dy, dphi: the initial misalignment (the correction the stage must make)
            [m, m, rad]; default the paper's Fig. 14 start.
        base_offset_u: true base-point error of limb U along its axis [m].
        h_scale: true stage size relative to nominal (1.003 = +0.3 %).
        friction_scale: true friction relative to the controller's nominal value.
        stiffness_scale: true limb stiffness relative to nominal.
        platform_mass_scale: true platform mass and inertia relative to nominal.
        carriage_mass_scale: true carriage mass relative to nominal.
        backlash: true backlash per limb [m].
        camera_noise_scale: camera noise relative to the default σ.
        marks_offset: where the marks' midpoint lies relative to the platform's rotation
            centre (x, y) [m]: the mark pairs sit at ``DEFAULT_MARKS + marks_offset`` and the
            cameras are centred on them.
        camera_scale: true object-side pixel pitch of the cameras relative to the datasheet
            value (1.0059: every offset the lenses show is 0.59 % smaller). Recipes that
            calibrate their cameras measure with the true pitch; the paper's recipe
            (``nominal_cameras``) with the datasheet one.
        payload_mass: a known payload on the platform [kg] (the controllers' model carries it
            too; the inertia grows in proportion, :meth:`PlantParams.with_payload`).
        process_force: an external wrench on the platform the controllers do not know
            (F_x [N], F_y [N], M_z [N m]) (:class:`~visalign_opt.sim.ProcessForce`).
        process_ripple_hz: 0 for a step of ``process_force``, else its ripple frequency [Hz].
        process_start: plant time the process force starts [s].
        plan_to_force_limits: plan minimum-time moves to the drives' force limits (through
            the nominal model of the powered axes; kinematic limits ``TUNING.force_limits``
            far above them) instead of to ``TUNING.fast_limits``.
        qp_preload: internal-force preload the QP controllers hold [N]; a stage known to
            have backlash is run with one (it takes up the play).
        seed: seed of the scenario's randomness (camera noise).
        commissioned: the machine was commissioned at installation (the default): the stage
            size our controllers position by is the one a known rotation measured on this
            machine (:func:`~visalign_opt.scenarios.commission`,
            :func:`~visalign_opt.loop.commissioning.calibrate_stage_size`); False gives the
            drawing's. The paper's recipe keeps the drawing's (its datasheet model) on a
            commissioned machine too (``ControllerRecipe.datasheet_model``).
        friction: how the true plant's guides differ from the nominal friction beyond
            ``friction_scale``: the law (Karnopp–Stribeck or LuGre with pre-sliding),
            per-carriage factors, direction asymmetry, position ripple
            (:class:`~visalign_opt.sim.friction.FrictionVariant`; a dict of its
            ``to_dict`` is accepted). The default changes nothing.
    """

    name: str = "nominal"
    dx: float = 750e-6
    dy: float = 25e-6
    dphi: float = FIG14_PHI
    base_offset_u: float = 0.0
    h_scale: float = 1.0
    friction_scale: float = 1.0
    stiffness_scale: float = 1.0
    platform_mass_scale: float = 1.0
    carriage_mass_scale: float = 1.0
    backlash: float = 0.0
    camera_noise_scale: float = 1.0
    marks_offset: tuple[float, float] = (0.0, 0.0)
    camera_scale: float = 1.0
    payload_mass: float = 0.0
    process_force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    process_ripple_hz: float = 0.0
    process_start: float = 0.0
    plan_to_force_limits: bool = False
    qp_preload: float = 0.0
    seed: int = 0
    commissioned: bool = True
    friction: FrictionVariant = FrictionVariant()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ParameterError(f"name must be a string, got {self.name!r}", name="name")
        for name in ("dx", "dy", "dphi", "base_offset_u", "qp_preload"):
            object.__setattr__(self, name, finite(getattr(self, name), name))
        for name, size in (("marks_offset", 2), ("process_force", 3)):
            object.__setattr__(self, name, _vector(getattr(self, name), name, size))
        object.__setattr__(self, "process_start", finite(self.process_start, "process_start"))
        for name in ("plan_to_force_limits", "commissioned"):
            object.__setattr__(self, name, flag(getattr(self, name), name))
        for name in ("h_scale", "friction_scale", "stiffness_scale", "platform_mass_scale",
                     "carriage_mass_scale", "camera_scale"):
            object.__setattr__(self, name, positive(getattr(self, name), name))
        for name in ("backlash", "camera_noise_scale", "payload_mass", "process_ripple_hz"):
            object.__setattr__(self, name, positive(getattr(self, name), name, allow_zero=True))
        seed = _seed(self.seed, "seed")
        if seed is None:  # a scenario's noise is always seeded
            raise ParameterError("seed must be an integer >= 0, got None", name="seed")
        object.__setattr__(self, "seed", seed)
        object.__setattr__(self, "friction", FrictionVariant.from_dict(self.friction))

    @classmethod
    def from_dict(cls, data: Any) -> Scenario:
        """The scenario of :meth:`to_dict`'s output; a :class:`ParameterError` for bad data."""
        if not isinstance(data, dict):
            raise ParameterError(f"a scenario must be a dict, got {type(data).__name__}",
                                 name="scenario")
        unknown = sorted(set(data) - set(cls.__dataclass_fields__), key=str)
        if unknown:
            raise ParameterError(f"unknown scenario fields {unknown}", name="scenario")
        return cls(**data)

    @property
    def misalignment(self) -> Pose2D:
        """The initial correction as a pose."""
        return Pose2D(self.dx, self.dy, self.dphi)

    @property
    def marks(self) -> np.ndarray:
        """Home positions of the mark pairs in the stage frame [m], shape (2, 2)."""
        from ..sim.scene import DEFAULT_MARKS

        return np.asarray(DEFAULT_MARKS, dtype=float) + np.asarray(self.marks_offset)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        data = asdict(self)
        data["friction"] = self.friction.to_dict()
        return data


STANDARD_SCENARIOS: tuple[Scenario, ...] = (
    Scenario("nominal"),
    Scenario("geometry", base_offset_u=50e-6, h_scale=1.003),
    Scenario("friction x2", friction_scale=2.0),
    Scenario("backlash 2 um", backlash=2e-6, qp_preload=TUNING.backlash_preload),
    Scenario("camera noise x2", camera_noise_scale=2.0),
)


def _default_half_fov() -> tuple[float, float]:
    """Half field of view (x, y) of the default camera [m] (640 × 480 px at 10 µm: 3.2, 2.4 mm)."""
    from ..vision.camera import Camera

    cam = Camera()
    return 0.5 * cam.shape[1] * cam.pixel_pitch, 0.5 * cam.shape[0] * cam.pixel_pitch


#: half field of view of the default cameras [m]
HALF_FOV = _default_half_fov()
#: how far inside the field of view a whole mark must stay [m]: ring radius 1 mm + 0.2 mm
FOV_MARGIN = 1.2e-3


def marks_in_view(scenario: Scenario, marks: Any = None) -> bool:
    """Whether every mark stays whole in its camera's view at the start and when aligned.

    Pre-alignment puts the marks into the cameras' fields of view (the paper, §2.1); a world
    whose panel marks lie so far out that the ring, once aligned onto them, would be cut by
    the image border is not one the visual alignment is asked to solve.

    Args:
        scenario: the world.
        marks: home positions of the mark pairs [m], shape (N, 2); default the scenario's.
    """
    _scenario(scenario)
    home = scenario.marks if marks is None else as_array(marks, "marks", (None, 2))
    panel = scenario.misalignment.apply(home)
    off = np.abs(panel - home)
    return bool(np.all(off[:, 0] <= HALF_FOV[0] - FOV_MARGIN)
                and np.all(off[:, 1] <= HALF_FOV[1] - FOV_MARGIN))


def random_scenarios(n: int, seed: int | None = 0, *, perturbed: bool = False,
                     friction_family: bool = False) -> list[Scenario]:
    """``n`` random worlds: misalignment ±1 mm, ±0.5°; geometry errors; friction spread.

    Worlds that put a mark out of the cameras' view are redrawn (see :func:`marks_in_view`).
    With ``perturbed`` each world's plant also differs from the controller's model: limb
    stiffness and friction ×0.5–2 (log-uniform), platform and carriage masses ×0.7–1.3 — the
    same worlds otherwise (the extra draws come from their own generator). With
    ``friction_family`` each world's guides also get a member of the friction family
    (:func:`~visalign_opt.sim.friction.draw_friction`: Karnopp–Stribeck or LuGre with
    pre-sliding, half each; per-carriage spread ±30 % of every parameter, direction asymmetry,
    position ripple), again from a generator of its own, so the worlds are otherwise the same.

    Raises:
        ParameterError: ``n`` not an integer >= 0, or ``seed`` not an integer >= 0.
    """
    n = count(n, "n", minimum=0, maximum=10**6)
    perturbed = flag(perturbed, "perturbed")
    friction_family = flag(friction_family, "friction_family")
    base = _seed(seed, "seed")
    rng = np.random.default_rng(base)
    plant_rng = np.random.default_rng(None if base is None else [base, 1])
    out: list[Scenario] = []
    while len(out) < n:
        i = len(out)
        candidate = Scenario(
            name=f"mc{i:05d}",
            dx=float(rng.uniform(-1e-3, 1e-3)), dy=float(rng.uniform(-1e-3, 1e-3)),
            dphi=float(rng.uniform(-math.radians(0.5), math.radians(0.5))),
            base_offset_u=float(rng.normal(0.0, 20e-6)),
            h_scale=float(1.0 + rng.normal(0.0, 1e-3)),
            friction_scale=float(rng.uniform(0.8, 1.25)),
            seed=int(rng.integers(2**31)))
        if marks_in_view(candidate):
            if perturbed:
                candidate = replace(
                    candidate, name=f"mp{i:05d}",
                    friction_scale=float(2.0 ** plant_rng.uniform(-1.0, 1.0)),
                    stiffness_scale=float(2.0 ** plant_rng.uniform(-1.0, 1.0)),
                    platform_mass_scale=float(plant_rng.uniform(0.7, 1.3)),
                    carriage_mass_scale=float(plant_rng.uniform(0.7, 1.3)))
            if friction_family:
                candidate = replace(
                    candidate, name=f"{candidate.name}f", friction=draw_friction(
                        np.random.default_rng(None if base is None else [base, 2, i])))
            out.append(candidate)
    return out


def _scenario(scenario: Any) -> Scenario:
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"scenario must be a Scenario, got {type(scenario).__name__}",
                             name="scenario")
    return scenario


__all__ = ["FIG14_PHI", "FOV_MARGIN", "HALF_FOV", "STANDARD_SCENARIOS", "Scenario",
           "marks_in_view", "random_scenarios"]
