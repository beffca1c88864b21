"""The nominal physical model of the 4PPR ballscrew stage (DESIGN §5): masses, limbs, friction.

One neutral home for the numbers that both the simulator (``sim/``) and the controllers and
planner (``control/``) use, so that neither imports the other. The geometry — side ``h`` and
stroke — lives only on :class:`~visalign_opt.stage.Stage`.

The paper gives none; these are documented assumptions for a 150 mm stage, all overridable:
``PlantParams(friction_coulomb=10.0)`` or ``dataclasses.replace(params, ...)``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from ._validate import as_array, positive
from .exceptions import InputError, ParameterError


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
        friction_scale: per-axis factors (U, V, W, X) on the Coulomb, static and viscous
            friction, for axes that differ from the nominal values (> 0 each).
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
    friction_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        zero_ok = {"backlash", "friction_coulomb", "friction_static", "friction_viscous",
                   "limb_damping_ratio", "encoder_resolution", "hard_stop_damping_ratio"}
        for f in fields(self):
            if f.name in ("powered", "friction_scale"):
                continue
            # a real number (Python or numpy), stored as float: strings, bools, None refused
            value = positive(getattr(self, f.name), f.name, allow_zero=f.name in zero_ok)
            object.__setattr__(self, f.name, value)
        if self.friction_static < self.friction_coulomb:
            raise ParameterError("friction_static must be >= friction_coulomb",
                                 name="friction_static", value=self.friction_static)
        powered = self.powered
        if (not isinstance(powered, tuple | list | np.ndarray) or len(powered) != 4
                or not all(isinstance(b, bool | np.bool_) for b in powered)):
            raise ParameterError(f"powered must be 4 booleans (U, V, W, X), got {powered!r}",
                                 name="powered", value=powered)
        object.__setattr__(self, "powered", tuple(bool(b) for b in powered))
        try:
            scale = as_array(self.friction_scale, "friction_scale", (4,))
        except InputError as err:
            raise ParameterError(f"friction_scale must be 4 numbers (U, V, W, X): {err}",
                                 name="friction_scale", value=self.friction_scale) from None
        object.__setattr__(self, "friction_scale",
                           tuple(positive(float(x), "friction_scale") for x in scale))

    @property
    def inertia(self) -> float:
        """Platform rotational inertia I_z [kg·m²] (the same as ``platform_inertia``)."""
        return self.platform_inertia

    def with_friction(self, factor: float) -> PlantParams:
        """These parameters with Coulomb, static and viscous friction all times ``factor``."""
        factor = positive(factor, "factor", allow_zero=True)
        return replace(self, friction_coulomb=self.friction_coulomb * factor,
                       friction_static=self.friction_static * factor,
                       friction_viscous=self.friction_viscous * factor)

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
