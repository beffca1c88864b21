"""A family of friction models for perturbed worlds: one member, and a random draw of one.

A :class:`FrictionVariant` says how one stage's guides differ from the nominal friction of
:class:`~visalign_opt.params.PlantParams`: the law (Karnopp–Stribeck or LuGre), per-carriage
factors on every friction parameter, a direction asymmetry and a position ripple. It turns
into PlantParams overrides (:meth:`FrictionVariant.overrides`, :meth:`FrictionVariant.apply`);
the default variant changes nothing.

:func:`draw_friction` draws a member for the Monte-Carlo perturbation: the law, each
carriage's Coulomb, static, viscous, Stribeck-velocity and LuGre σ0, σ1 factors uniform in
1 ± ``spread`` (±30 %), a negative-direction ratio in 1 ± ``asymmetry``, a ripple of
amplitude up to ``ripple`` with a log-uniform wavelength and random phases.

A scenario carries one as a field and applies it to its true plant parameters::

    true = scenario.friction.apply(true)                    # in plant_params
    friction=draw_friction(np.random.default_rng([seed, 2, i]))  # in random_scenarios
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from .._validate import in_range, positive
from .._validate import rng as as_rng
from ..exceptions import ParameterError
from ..params import FRICTION_LAWS, PlantParams

Quad = tuple[float, float, float, float]
_ONES: Quad = (1.0, 1.0, 1.0, 1.0)
_ZEROS: Quad = (0.0, 0.0, 0.0, 0.0)

#: FrictionVariant field → the PlantParams field it sets
PLANT_FIELDS = {
    "law": "friction_law",
    "coulomb": "coulomb_scale",
    "static": "static_scale",
    "viscous": "viscous_scale",
    "stribeck_velocity": "stribeck_velocity_scale",
    "sigma0": "lugre_sigma0_scale",
    "sigma1": "lugre_sigma1_scale",
    "negative_ratio": "friction_negative_ratio",
    "ripple": "friction_ripple",
    "ripple_wavelength": "friction_ripple_wavelength",
    "ripple_phase": "friction_ripple_phase",
}


@dataclass(frozen=True)
class FrictionVariant:
    """One member of the friction family: how a stage's guides differ from nominal.

    Per-carriage tuples are (U, V, W, X). The values are checked as the PlantParams fields
    they set (:data:`PLANT_FIELDS`), against the nominal friction of ``PlantParams()``.

    Attributes:
        law: ``"stribeck"`` or ``"lugre"`` (``PlantParams.friction_law``).
        coulomb: factors on the Coulomb friction.
        static: factors on the static friction (each carriage's static level must stay at or
            above its Coulomb level).
        viscous: factors on the viscous friction.
        stribeck_velocity: factors on the Stribeck velocity.
        sigma0: factors on the LuGre bristle stiffness σ0.
        sigma1: factors on the LuGre bristle damping σ1.
        negative_ratio: Coulomb and static levels towards −q relative to those towards +q.
        ripple: amplitude of the position ripple of the levels, a fraction in [0, 1).
        ripple_wavelength: its wavelength [m].
        ripple_phase: its phase per carriage [rad].
    """

    law: str = "stribeck"
    coulomb: Quad = _ONES
    static: Quad = _ONES
    viscous: Quad = _ONES
    stribeck_velocity: Quad = _ONES
    sigma0: Quad = _ONES
    sigma1: Quad = _ONES
    negative_ratio: Quad = _ONES
    ripple: float = 0.0
    ripple_wavelength: float = 5e-3
    ripple_phase: Quad = _ZEROS

    def __post_init__(self) -> None:
        # PlantParams checks (and normalises to floats) every value it will be given
        checked = PlantParams(**self.overrides())
        for name, plant_name in PLANT_FIELDS.items():
            object.__setattr__(self, name, getattr(checked, plant_name))

    def overrides(self) -> dict[str, Any]:
        """The PlantParams fields this variant sets, as keyword arguments."""
        return {plant_name: getattr(self, name) for name, plant_name in PLANT_FIELDS.items()}

    def apply(self, params: PlantParams) -> PlantParams:
        """``params`` with this variant's law and friction shape (its other fields kept).

        Raises:
            ParameterError: ``params`` is not a PlantParams, or its nominal friction makes a
                carriage's static level fall below its Coulomb level.
        """
        if not isinstance(params, PlantParams):
            raise ParameterError(f"params must be a PlantParams, got {params!r}",
                                 name="params")
        return replace(params, **self.overrides())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (tuples become lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: Any) -> FrictionVariant:
        """The variant of :meth:`to_dict`'s output (or a variant itself).

        Raises:
            ParameterError: not a dict or a variant, unknown keys, or bad values.
        """
        if isinstance(data, FrictionVariant):
            return data
        if not isinstance(data, dict):
            raise ParameterError(f"a friction variant must be a dict, got "
                                 f"{type(data).__name__}", name="friction")
        unknown = sorted(set(data) - {f.name for f in fields(cls)}, key=str)
        if unknown:
            raise ParameterError(f"unknown friction variant fields {unknown}", name="friction")
        values: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v
                                  for k, v in data.items()}
        return cls(**values)


def draw_friction(rng: object = None, *, nominal: PlantParams | None = None,
                  lugre_share: float = 0.5, spread: float = 0.3, asymmetry: float = 0.1,
                  ripple: float = 0.05,
                  wavelength: tuple[float, float] = (1e-3, 10e-3)) -> FrictionVariant:
    """A random member of the friction family.

    Always 35 draws from ``rng`` in the same order (law; the seven per-carriage factor sets;
    ripple amplitude, wavelength, phases), so that changing one option does not reshuffle the
    others. A carriage whose static factor would put its static level below its Coulomb level
    (for the nominal F_s / F_c) gets a static level equal to its Coulomb level.

    Args:
        rng: a :class:`numpy.random.Generator` or a seed.
        nominal: the nominal friction the factors apply to (default ``PlantParams()``).
        lugre_share: probability of the LuGre law, in [0, 1].
        spread: per-carriage factors uniform in [1 − spread, 1 + spread], spread in [0, 1).
        asymmetry: negative-direction ratios uniform in 1 ± asymmetry, in [0, 1).
        ripple: largest ripple amplitude (uniform in [0, ripple]), in [0, 1).
        wavelength: (shortest, longest) ripple wavelength [m], drawn log-uniform.

    Raises:
        ParameterError: an option out of range or a bad ``rng``.
    """
    gen = as_rng(rng, "rng")
    nominal = PlantParams() if nominal is None else nominal
    if not isinstance(nominal, PlantParams):
        raise ParameterError(f"nominal must be a PlantParams, got {nominal!r}", name="nominal")
    lugre_share = in_range(lugre_share, "lugre_share", 0.0, 1.0)
    spread = in_range(spread, "spread", 0.0, 1.0, hi_open=True)
    asymmetry = in_range(asymmetry, "asymmetry", 0.0, 1.0, hi_open=True)
    ripple = in_range(ripple, "ripple", 0.0, 1.0, hi_open=True)
    if not isinstance(wavelength, tuple | list | np.ndarray) or len(wavelength) != 2:
        raise ParameterError(f"wavelength must be (shortest, longest) [m], got {wavelength!r}",
                             name="wavelength", value=wavelength)
    lo, hi = (positive(w, "wavelength") for w in wavelength)
    if hi < lo:
        raise ParameterError(f"wavelength must be (shortest, longest), got {wavelength!r}",
                             name="wavelength", value=wavelength)

    law = FRICTION_LAWS[1] if gen.uniform() < lugre_share else FRICTION_LAWS[0]
    coulomb, static, viscous, v_s, sigma0, sigma1 = (
        gen.uniform(1.0 - spread, 1.0 + spread, 4) for _ in range(6))
    negative = gen.uniform(1.0 - asymmetry, 1.0 + asymmetry, 4)
    amplitude = gen.uniform(0.0, ripple)
    lam = math.exp(gen.uniform(math.log(lo), math.log(hi)))
    phase = gen.uniform(0.0, 2.0 * math.pi, 4)
    if nominal.friction_static > 0.0:  # keep F_s >= F_c on every carriage
        floor = coulomb * (nominal.friction_coulomb / nominal.friction_static)
        static = np.maximum(static, floor * (1.0 + 1e-12))  # the margin absorbs rounding

    def quad(a: np.ndarray) -> Quad:
        return float(a[0]), float(a[1]), float(a[2]), float(a[3])

    return FrictionVariant(law=law, coulomb=quad(coulomb), static=quad(static),
                           viscous=quad(viscous), stribeck_velocity=quad(v_s),
                           sigma0=quad(sigma0), sigma1=quad(sigma1),
                           negative_ratio=quad(negative), ripple=float(amplitude),
                           ripple_wavelength=lam, ripple_phase=quad(phase))


__all__ = ["PLANT_FIELDS", "FrictionVariant", "draw_friction"]
