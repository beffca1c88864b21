"""The nominal physical model of the 4PPR ballscrew stage (DESIGN §5): masses, limbs, friction.

One neutral home for the numbers that both the simulator (``sim/``) and the controllers and
planner (``control/``) use, so that neither imports the other. The geometry — side ``h`` and
stroke — lives only on :class:`~visalign_opt.stage.Stage`.

The paper gives none; these are documented assumptions for a 150 mm stage, all overridable:
``PlantParams(friction_coulomb=10.0)`` or ``dataclasses.replace(params, ...)``.

Friction (DESIGN §5, §6d). Two laws, chosen by ``friction_law``:

* ``"stribeck"`` (the default): Karnopp–Stribeck with true sticking. A sliding carriage feels
  sign(v)·g(v) + σ2·v with the Stribeck curve g(v) = F_c + (F_s − F_c)·exp(−(v/v_s)²); one at
  rest stays exactly at rest while its net force is within ±F_s.
* ``"lugre"``: the LuGre model (Canudas de Wit, Olsson, Åström, Lischinsky 1995) with a bristle
  deflection z per carriage: ``ż = v − σ0·|v|·z / g(v)``, ``F = σ0·z + σ1·ż + σ2·v``. At steady
  sliding it is the same Stribeck curve; below breakaway the carriage pre-slides like a
  hysteretic spring of initial stiffness σ0 over about g/σ0 (0.5–0.7 µm by default), and the
  force lags a changing velocity (frictional lag).

The defaults σ0 = 10 N/µm (F_c / σ0 = 0.5 µm: linear rolling guides pre-slide over ~0.1–1 µm)
and σ1 = √(σ0·m_c) ≈ 5.5 kN·s/m (damping ratio ≈ 0.5 of the pre-sliding mode of the 3 kg
carriage, σ1 = √(σ0·m) as in the 1995 paper's example) are assumptions, like the rest.

Every friction parameter has a per-carriage factor (U, V, W, X) on top of the nominal value,
``friction_scale`` scales all of an axis's friction forces (F_c, F_s, σ2, σ0, σ1; for LuGre
that is the force of any motion times the factor, the pre-sliding distance unchanged), and
the Coulomb and static levels may differ with the direction (``friction_negative_ratio``) and
ripple with position: level × (1 + A·sin(2π·c/λ + φ_i)) at carriage position c.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from ._validate import as_array, as_instance, choice, finite, in_range, positive
from .exceptions import InputError, ParameterError

#: the friction laws the plant knows (``PlantParams.friction_law``)
FRICTION_LAWS = ("stribeck", "lugre")
#: per-carriage factor fields (U, V, W, X), each > 0; 1 = the nominal value
FRICTION_SCALES = ("friction_scale", "coulomb_scale", "static_scale", "viscous_scale",
                   "stribeck_velocity_scale", "lugre_sigma0_scale", "lugre_sigma1_scale",
                   "friction_negative_ratio")
_ONES = (1.0, 1.0, 1.0, 1.0)
_ZEROS = (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of the stage plant. SI units throughout.

    Attributes:
        platform_mass: platform + mask [kg].
        platform_inertia: I_z [kg·m²] (8 kg · (0.15 m)² / 6 for the default stage).
        carriage_mass: per-axis moving mass incl. reflected rotor inertia [kg].
        force_limit: motor force saturation per axis [N].
        limb_stiffness: limb axial stiffness [N/m] (20 N/µm).
        limb_damping_ratio: damping ratio of the limb spring with the carriage mass [-].
        friction_coulomb: Coulomb (kinetic) friction per axis [N].
        friction_static: static (breakaway, Stribeck peak) friction per axis [N].
        stribeck_velocity: Stribeck velocity [m/s].
        friction_viscous: viscous friction [N·s/m].
        backlash: total backlash dead-zone width per limb [m].
        encoder_resolution: encoder quantum [m].
        hard_stop_stiffness: stiffness of the end stops beyond the stroke [N/m].
        hard_stop_damping_ratio: damping ratio of the end stop with the carriage mass [-].
        powered: which axes (U, V, W, X) have a powered motor; X off is the 3-axis stage.
        friction_scale: per-axis factors (U, V, W, X) on all of that axis's friction: the
            Coulomb, static and viscous friction and the LuGre σ0, σ1 (> 0 each).
        friction_law: ``"stribeck"`` (Karnopp–Stribeck, true sticking) or ``"lugre"``
            (pre-sliding, frictional lag); see the module docstring.
        lugre_sigma0: LuGre bristle stiffness σ0 [N/m] (10 N/µm).
        lugre_sigma1: LuGre bristle damping σ1 [N·s/m] (√(σ0·m_c) ≈ 5.5 kN·s/m); σ2 is
            ``friction_viscous``.
        coulomb_scale: per-carriage factors (U, V, W, X) on ``friction_coulomb`` (> 0 each).
        static_scale: per-carriage factors on ``friction_static``; each carriage's static
            level must stay >= its Coulomb level.
        viscous_scale: per-carriage factors on ``friction_viscous``.
        stribeck_velocity_scale: per-carriage factors on ``stribeck_velocity``.
        lugre_sigma0_scale: per-carriage factors on ``lugre_sigma0``.
        lugre_sigma1_scale: per-carriage factors on ``lugre_sigma1``.
        friction_negative_ratio: per-carriage ratio of the Coulomb and static levels when
            sliding (or pushed) towards −q to those towards +q (> 0 each; 1 = symmetric);
            the viscous term is symmetric.
        friction_ripple: amplitude A of the position ripple of the Coulomb and static
            levels, as a fraction in [0, 1) (0 = none).
        friction_ripple_wavelength: its wavelength λ along the carriage [m] (5 mm: one lead
            of a 5 mm ballscrew).
        friction_ripple_phase: per-carriage phase φ_i of the ripple [rad].
    """

    platform_mass: float = 8.0
    platform_inertia: float = 0.03
    carriage_mass: float = 3.0
    force_limit: float = 200.0
    limb_stiffness: float = 20e6
    limb_damping_ratio: float = 0.05
    friction_coulomb: float = 5.0
    friction_static: float = 7.0
    stribeck_velocity: float = 1e-4
    friction_viscous: float = 50.0
    backlash: float = 0.0
    encoder_resolution: float = 1e-7
    hard_stop_stiffness: float = 1e8
    hard_stop_damping_ratio: float = 0.2
    powered: tuple[bool, bool, bool, bool] = (True, True, True, True)
    friction_scale: tuple[float, float, float, float] = _ONES
    friction_law: str = "stribeck"
    lugre_sigma0: float = 1e7
    lugre_sigma1: float = 5.5e3
    coulomb_scale: tuple[float, float, float, float] = _ONES
    static_scale: tuple[float, float, float, float] = _ONES
    viscous_scale: tuple[float, float, float, float] = _ONES
    stribeck_velocity_scale: tuple[float, float, float, float] = _ONES
    lugre_sigma0_scale: tuple[float, float, float, float] = _ONES
    lugre_sigma1_scale: tuple[float, float, float, float] = _ONES
    friction_negative_ratio: tuple[float, float, float, float] = _ONES
    friction_ripple: float = 0.0
    friction_ripple_wavelength: float = 5e-3
    friction_ripple_phase: tuple[float, float, float, float] = _ZEROS

    def __post_init__(self) -> None:
        zero_ok = {"backlash", "friction_coulomb", "friction_static", "friction_viscous",
                   "limb_damping_ratio", "encoder_resolution", "hard_stop_damping_ratio",
                   "lugre_sigma1"}
        special = {"powered", "friction_law", "friction_ripple", "friction_ripple_phase",
                   *FRICTION_SCALES}
        for f in fields(self):
            if f.name in special:
                continue
            # a real number (Python or numpy), stored as float: strings, bools, None refused
            value = positive(getattr(self, f.name), f.name, allow_zero=f.name in zero_ok)
            object.__setattr__(self, f.name, value)
        if self.friction_static < self.friction_coulomb:
            raise ParameterError("friction_static must be >= friction_coulomb",
                                 name="friction_static", value=self.friction_static)
        choice(self.friction_law, "friction_law", FRICTION_LAWS)
        object.__setattr__(self, "friction_ripple",
                           in_range(self.friction_ripple, "friction_ripple", 0.0, 1.0,
                                    hi_open=True))
        powered = self.powered
        if (not isinstance(powered, tuple | list | np.ndarray) or len(powered) != 4
                or not all(isinstance(b, bool | np.bool_) for b in powered)):
            raise ParameterError(f"powered must be 4 booleans (U, V, W, X), got {powered!r}",
                                 name="powered", value=powered)
        object.__setattr__(self, "powered", tuple(bool(b) for b in powered))
        for name in FRICTION_SCALES:
            object.__setattr__(self, name, _per_axis(self, name, positive))
        object.__setattr__(self, "friction_ripple_phase",
                           _per_axis(self, "friction_ripple_phase", finite))
        for i, (c, s) in enumerate(zip(self.coulomb_scale, self.static_scale, strict=True)):
            if self.friction_static * s < self.friction_coulomb * c:
                raise ParameterError(
                    f"static_scale[{i}] puts carriage {'UVWX'[i]}'s static friction "
                    f"({self.friction_static * s:g} N) below its Coulomb friction "
                    f"({self.friction_coulomb * c:g} N)", name="static_scale",
                    value=self.static_scale)

    @property
    def inertia(self) -> float:
        """Platform rotational inertia I_z [kg·m²] (the same as ``platform_inertia``)."""
        return self.platform_inertia

    def with_friction(self, factor: float) -> PlantParams:
        """These parameters with every friction force times ``factor``.

        Coulomb, static and viscous friction and the LuGre σ0, σ1 all scale, so that under
        either law the friction of any motion is ``factor`` times as large (the LuGre
        pre-sliding distance g/σ0 stays the same).
        """
        factor = positive(factor, "factor", allow_zero=True)
        return replace(self, friction_coulomb=self.friction_coulomb * factor,
                       friction_static=self.friction_static * factor,
                       friction_viscous=self.friction_viscous * factor,
                       lugre_sigma0=self.lugre_sigma0 * factor,
                       lugre_sigma1=self.lugre_sigma1 * factor)

    def with_payload(self, mass: float) -> PlantParams:
        """These parameters with ``mass`` [kg] more on the platform, spread like the platform.

        Its inertia grows in proportion (I_z = m h²/6 for the square plate).
        """
        scale = (self.platform_mass + positive(mass, "mass", allow_zero=True)) \
            / self.platform_mass
        return replace(self, platform_mass=self.platform_mass * scale,
                       platform_inertia=self.platform_inertia * scale)

    @classmethod
    def three_axis(cls, **overrides: object) -> PlantParams:
        """The paper's configuration: X unpowered (back-driven; friction and inertia remain)."""
        return cls(powered=(True, True, True, False), **overrides)  # type: ignore[arg-type]


def _per_axis(params: PlantParams, name: str,
              check: Callable[[object, str], float]) -> tuple[float, float, float, float]:
    """Field ``name`` of ``params`` as 4 floats (U, V, W, X), each passed through ``check``."""
    value = getattr(params, name)
    try:
        arr = as_array(value, name, (4,))
    except InputError as err:
        raise ParameterError(f"{name} must be 4 numbers (U, V, W, X): {err}", name=name,
                             value=value) from None
    a, b, c, d = (check(float(x), name) for x in arr)
    return a, b, c, d


def as_plant_params(value: object, name: str = "params", *, optional: bool = False) -> Any:
    """A :class:`~visalign_opt.params.PlantParams` (or None with ``optional``), else raise."""
    return as_instance(value, PlantParams, name, optional=optional)
