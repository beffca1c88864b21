"""Stability margins and closed-loop error decay of a servo design on a family of plants.

Loop broken at the plant input: L(z) = K(z) z^{−d} P(z), with P the sampled two-mass axis
(acceleration command → measured drive coordinate, zero-order hold), z^{−d} the plant's
computation delay and K = −(law's y → a transfer) the controller; the law's observer keeps
using its own commands (it is inside K). Evaluated on the unit circle up to the Nyquist
frequency.

The two-mass plant can cross 0 dB and −180° more than once (the limb resonance peak, the
phase of the integrator + double integrator below crossover). All crossings are found on a
dense logarithmic grid and refined by root finding, and the reported margins are the worst:

* phase margin: the smallest 180° − ``|∠L|`` over **all** gain crossovers (``|L|`` = 1);
* gain margin: the smallest −20 log₁₀|L| over the phase crossovers (∠L = −180° mod 360°,
  i.e. Im L = 0 with Re L < 0, Nyquist frequency included) where ``|L|`` < 1 — how much more gain
  the loop takes;
* gain-reduction margin: the largest (least negative) −20 log₁₀|L| over the phase crossovers
  where ``|L|`` > 1 — how much less gain it takes (a type-3 loop is conditionally stable: the
  phase starts at −270°);
* closed-loop stability and error decay: the spectral radius ρ of the closed-loop state
  matrix (plant, delay register and law), per period and as ρ^(1 ms / dt) per millisecond.
  Margins describe a stable loop only; ``stable`` says whether it is.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import brentq

from ...params import PlantParams
from ...pose import Pose2D
from ...stage import Stage
from .design import (
    DEFAULT_DT,
    ServoDesign,
    ServoTuning,
    closed_loop_matrix,
    controller_matrices,
    design_joint_servo,
    design_servo,
)
from .law import COEF_DT
from .model import Resolvent, SampledModel, frequency_response, joint_axis_plant, task_axis_plants


@dataclass(frozen=True)
class Margins:
    """Margins and decay of one loop.

    Attributes:
        gain_margin_db: gain increase to instability [dB] (inf: none found).
        phase_margin_deg: smallest phase margin over all gain crossovers [deg].
        gain_reduction_db: gain decrease to instability [dB], ≤ 0 (−inf: none).
        crossovers_hz: all gain-crossover frequencies [Hz].
        phase_crossovers_hz: all phase-crossover frequencies [Hz].
        pm_frequency_hz: the crossover that sets the phase margin [Hz] (nan: none).
        gm_frequency_hz: the phase crossover that sets the gain margin [Hz] (nan: none).
        decay_per_period: spectral radius ρ of the closed-loop matrix [-].
        decay_per_ms: ρ^(1 ms / dt) [-].
        dominant_hz: frequency of the slowest-decaying closed-loop pole [Hz].
    """

    gain_margin_db: float
    phase_margin_deg: float
    gain_reduction_db: float
    crossovers_hz: tuple[float, ...]
    phase_crossovers_hz: tuple[float, ...]
    pm_frequency_hz: float
    gm_frequency_hz: float
    decay_per_period: float
    decay_per_ms: float
    dominant_hz: float

    @property
    def stable(self) -> bool:
        """Closed loop asymptotically stable (ρ < 1)."""
        return self.decay_per_period < 1.0


def controller_response(coef: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """K(e^{jω dt}) = −(law's y → a response) [1/s²], complex, shape (N,)."""
    ac, bc, cc, dc = controller_matrices(coef)
    return -frequency_response(ac, bc, cc, dc, float(coef[COEF_DT]), omega)


def loop_response(coef: np.ndarray, model: SampledModel, omega: np.ndarray) -> np.ndarray:
    """L(e^{jω dt}) = K · P (plant delay included in ``model``), complex, shape (N,)."""
    return _loop(coef, model)(omega)


def _loop(coef: np.ndarray, model: SampledModel) -> Callable[[np.ndarray], np.ndarray]:
    ctrl = Resolvent(*controller_matrices(coef), float(coef[COEF_DT]))
    plant = Resolvent(model.a, model.b, model.c, model.d, model.dt)
    return lambda omega: -ctrl(omega) * plant(omega)


def decay(coef: np.ndarray, model: SampledModel) -> tuple[float, float, float]:
    """(ρ per period, ρ per ms, frequency of the slowest pole [Hz]) of the closed loop."""
    eig = np.linalg.eigvals(closed_loop_matrix(model, coef))
    i = int(np.argmax(np.abs(eig)))
    rho = float(abs(eig[i]))
    freq = abs(float(np.angle(eig[i]))) / (2.0 * math.pi * model.dt)
    return rho, rho ** (1e-3 / model.dt), freq


def margins(coef: np.ndarray, model: SampledModel, *, f_min: float = 1.0,
            n_grid: int = 6000, refine: bool = True) -> Margins:
    """Gain/phase margins (worst over all crossings) and decay of law ``coef`` on ``model``.

    Args:
        coef: one axis's law coefficients, shape (N_COEF,); its dt must equal the model's.
        model: the sampled plant with its delay (``AxisPlant.sampled``).
        f_min: lowest frequency searched [Hz].
        n_grid: grid points (log-spaced up to the Nyquist frequency) before refinement.
        refine: locate each crossing by root finding (False: linear interpolation on the
            grid, faster, for searches).

    Returns:
        The :class:`Margins`.
    """
    dt = model.dt
    if abs(float(coef[COEF_DT]) - dt) > 1e-15 * max(dt, 1.0):
        raise ValueError("the law's period and the model's differ")
    nyq = math.pi / dt
    omega = np.geomspace(2.0 * math.pi * f_min, nyq, n_grid)

    response = _loop(coef, model)

    def loop(w: float) -> complex:
        return complex(response(np.array([w]))[0])

    resp = response(omega)
    logmag = np.log(np.maximum(np.abs(resp), 1e-300))
    crossings: list[tuple[float, float]] = []  # (frequency, phase margin)
    for i in np.flatnonzero(np.sign(logmag[:-1]) != np.sign(logmag[1:])):
        if refine:
            w = brentq(lambda x: math.log(abs(loop(x))), omega[i], omega[i + 1], xtol=1e-10)
            val = loop(w)
        else:
            t = logmag[i] / (logmag[i] - logmag[i + 1])
            w = omega[i] + t * (omega[i + 1] - omega[i])
            val = resp[i] + t * (resp[i + 1] - resp[i])
        crossings.append((w, 180.0 - abs(math.degrees(np.angle(val)))))
    phase_pts: list[tuple[float, float]] = []  # (frequency, −20 log10 |L|)
    im = resp.imag
    for i in np.flatnonzero(np.sign(im[:-1]) != np.sign(im[1:])):
        if resp.real[i] >= 0.0 and resp.real[i + 1] >= 0.0:
            continue
        if refine:
            w = brentq(lambda x: loop(x).imag, omega[i], omega[i + 1], xtol=1e-10)
            val = loop(w)
        else:
            t = im[i] / (im[i] - im[i + 1])
            w = omega[i] + t * (omega[i + 1] - omega[i])
            val = resp[i] + t * (resp[i + 1] - resp[i])
        if val.real < 0.0:
            phase_pts.append((w, -20.0 * math.log10(abs(val))))
    end = loop(nyq)
    if end.real < 0.0 and not any(abs(w - nyq) < 1e-4 * nyq for w, _ in phase_pts):
        phase_pts.append((nyq, -20.0 * math.log10(abs(end))))
    pm, pm_w = (min(crossings, key=lambda c: c[1])[::-1] if crossings
                else (math.inf, math.nan))
    ups = [p for p in phase_pts if p[1] > 0.0]
    downs = [p for p in phase_pts if p[1] <= 0.0]
    gm, gm_w = (min(ups, key=lambda p: p[1])[::-1] if ups else (math.inf, math.nan))
    gr = max(p[1] for p in downs) if downs else -math.inf
    rho, rho_ms, dom = decay(coef, model)
    hz = 1.0 / (2.0 * math.pi)
    return Margins(float(gm), float(pm), float(gr), tuple(w * hz for w, _ in crossings),
                   tuple(w * hz for w, _ in phase_pts), float(pm_w * hz), float(gm_w * hz),
                   rho, rho_ms, dom)


def high_frequency_gain(coef: np.ndarray, *, f_min: float = 50.0, n_grid: int = 800) -> float:
    """Largest ``|K|`` above ``f_min`` [Hz] up to Nyquist [1/s²]: the command per metre of noise.

    Times the nominal mass and the encoder quantum it is the force one count of encoder
    noise can cause at high frequency (quantisation noise gain).
    """
    dt = float(coef[COEF_DT])
    omega = np.geomspace(2.0 * math.pi * f_min, math.pi / dt, n_grid)
    return float(np.abs(controller_response(coef, omega)).max())


def noise_force_per_count(design: ServoDesign, stage: Stage, resolution: float = 1e-7
                          ) -> np.ndarray:
    """Largest motor force one encoder count of noise causes at high frequency [N], (n,).

    For a task design: a count on joint j moves the FK estimate of axis i by
    ((JᵀJ)⁻¹Jᵀ)_ij · q; the law answers with up to ``high_frequency_gain`` times that, the
    wrench is M_nom times it and the pseudo-inverse spreads it over the motors; the worst
    joint and motor are reported. For a joint design: m_j · ``|K|_hf`` · q.

    Args:
        design: the design.
        stage: its stage (for the Jacobian of a task design).
        resolution: encoder quantum q [m].
    """
    hf = np.array([high_frequency_gain(ax.coef) for ax in design.axes])
    if design.kind != "task":
        return design.nominal_mass * hf * resolution
    jac = stage.jacobian(Pose2D())
    gram_inv = np.linalg.inv(jac.T @ jac)
    fk = gram_inv @ jac.T  # (3, 4)
    alloc = jac @ gram_inv  # (4, 3)
    spread = np.abs(fk).max(axis=1) * np.abs(alloc).max(axis=0)
    return design.nominal_mass * hf * resolution * spread


@dataclass(frozen=True)
class PlantVariant:
    """One member of the plant family the default tuning must survive.

    Attributes:
        stiffness: limb stiffness [N/m]; None: the nominal parameters'.
        platform_factor: factor on platform mass and inertia [-].
        carriage_factor: factor on the carriage mass [-].
        delay: the plant's computation delay [periods] (the design is made for it).
        damping_ratio: limb damping ratio [-]; None: the nominal parameters'.
    """

    stiffness: float | None = None
    platform_factor: float = 1.0
    carriage_factor: float = 1.0
    delay: int = 1
    damping_ratio: float | None = None

    def params(self, nominal: PlantParams) -> PlantParams:
        """The plant's parameters: ``nominal`` with this variant's changes."""
        k = nominal.limb_stiffness if self.stiffness is None else self.stiffness
        zeta = nominal.limb_damping_ratio if self.damping_ratio is None else self.damping_ratio
        return replace(nominal, limb_stiffness=k, limb_damping_ratio=zeta,
                       platform_mass=nominal.platform_mass * self.platform_factor,
                       platform_inertia=nominal.platform_inertia * self.platform_factor,
                       carriage_mass=nominal.carriage_mass * self.carriage_factor)

    def label(self, nominal: PlantParams) -> str:
        """Short description, e.g. ``k 10 N/µm, platform ×0.7, carriage ×1.3, delay 1``."""
        k = nominal.limb_stiffness if self.stiffness is None else self.stiffness
        text = (f"k {k / 1e6:g} N/µm, platform ×{self.platform_factor:g}, "
                f"carriage ×{self.carriage_factor:g}, delay {self.delay}")
        if self.damping_ratio is not None:
            text += f", limb ζ {self.damping_ratio:g}"
        return text


#: limb stiffnesses of the family [N/m]
FAMILY_STIFFNESS = (10e6, 15e6, 20e6, 30e6, 40e6)
#: mass factors of the family [-]
FAMILY_MASS_FACTORS = (0.7, 1.3)


def plant_family(*, stiffness: Sequence[float] = FAMILY_STIFFNESS,
                 factors: Sequence[float] = FAMILY_MASS_FACTORS,
                 delays: Sequence[int] = (0, 1),
                 damping_ratio: float | None = None) -> list[PlantVariant]:
    """The family of issue 16: a stiffness sweep, mass changes and their stiffness corners.

    Per delay: each stiffness at nominal masses; at the nominal stiffness each platform and
    carriage factor alone and together; at the extreme stiffnesses every (platform,
    carriage) factor corner. ``damping_ratio`` sets the limb damping of every member
    (default: the nominal one).
    """
    out: list[PlantVariant] = []
    k_lo, k_hi = min(stiffness), max(stiffness)
    z = damping_ratio
    for d in delays:
        out += [PlantVariant(k, 1.0, 1.0, d, z) for k in stiffness]
        for f in factors:
            out += [PlantVariant(None, f, 1.0, d, z), PlantVariant(None, 1.0, f, d, z)]
        out += [PlantVariant(None, fp, fc, d, z) for fp in factors for fc in factors]
        out += [PlantVariant(k, fp, fc, d, z) for k in (k_lo, k_hi) for fp in factors
                for fc in factors]
    return out


def plant_margins(design: ServoDesign, stage: Stage, variant: PlantVariant | None = None, *,
                  nominal: PlantParams | None = None, n_grid: int = 6000) -> list[Margins]:
    """Margins and decay of ``design`` on one plant of the family, per axis of the design.

    Args:
        design: a task or joint design (its coefficients and nominal masses are used as
            they are, whatever delay it assumed).
        stage: the stage.
        variant: the plant (stiffness, mass factors, delay, limb damping); default the
            nominal plant with the design's delay.
        nominal: the parameters the variant modifies; default :class:`PlantParams`.
        n_grid: frequency grid size.

    Returns:
        One :class:`Margins` per axis, in the design's order.
    """
    nom = PlantParams() if nominal is None else nominal
    var = PlantVariant(delay=design.delay) if variant is None else variant
    true = var.params(nom)
    if design.kind == "task":
        plants = list(task_axis_plants(stage, true).axes)
    else:
        index = {name: i for i, name in enumerate(stage.names)}
        plants = [joint_axis_plant(stage, true, index[name]) for name in design.names]
    out = []
    for ax, plant, mass in zip(design.axes, plants, design.nominal_mass, strict=True):
        model = replace(plant, nominal_mass=float(mass)).sampled(design.dt, var.delay)
        out.append(margins(ax.coef, model, n_grid=n_grid))
    return out


def evaluate_family(stage: Stage, params: PlantParams | None = None, dt: float = DEFAULT_DT,
                    *, tuning: ServoTuning | None = None,
                    variants: Sequence[PlantVariant] | None = None, kind: str = "task",
                    design_delay: int | None = None, n_grid: int = 3000
                    ) -> list[dict[str, object]]:
    """Margins and decay of the design on every member of the family, per axis.

    Args:
        stage: the nominal stage.
        params: nominal parameters (the design's); default :class:`PlantParams`.
        dt: control period [s].
        tuning: design knobs; default the design's default.
        variants: family members; default :func:`plant_family`.
        kind: ``"task"`` (axes x, y, φ) or ``"joint"`` (joint U only: all four are alike
            on the paper stage).
        design_delay: the delay the design assumes; default each member's own delay.
        n_grid: frequency grid size for the margins.

    Returns:
        One dict per (variant, axis): ``variant`` label, ``stiffness_n_per_um``,
        ``platform_factor``, ``carriage_factor``, ``delay``, ``design_delay``, ``axis``,
        ``gm_db``, ``pm_deg``, ``gain_reduction_db``, ``decay_per_period``,
        ``decay_per_ms``, ``dominant_hz``, ``stable``, ``nominal`` (the nominal plant).
    """
    nom = PlantParams() if params is None else params
    fam = plant_family() if variants is None else list(variants)
    designs: dict[int, ServoDesign] = {}
    rows: list[dict[str, object]] = []
    for var in fam:
        dd = var.delay if design_delay is None else design_delay
        if dd not in designs:
            designs[dd] = (design_servo(stage, nom, dt, delay=dd, tuning=tuning)
                           if kind == "task" else
                           design_joint_servo(stage, nom, dt, delay=dd, tuning=tuning,
                                              joints=(0,)))
        design = designs[dd]
        true = var.params(nom)
        for ax, m in zip(design.axes, plant_margins(design, stage, var, nominal=nom,
                                                    n_grid=n_grid), strict=True):
            rows.append({
                "variant": var.label(nom), "stiffness_n_per_um": true.limb_stiffness / 1e6,
                "platform_factor": var.platform_factor, "carriage_factor": var.carriage_factor,
                "delay": var.delay, "design_delay": dd, "axis": ax.name,
                "gm_db": m.gain_margin_db, "pm_deg": m.phase_margin_deg,
                "gain_reduction_db": m.gain_reduction_db,
                "decay_per_period": m.decay_per_period, "decay_per_ms": m.decay_per_ms,
                "dominant_hz": m.dominant_hz, "stable": m.stable,
                "nominal": (var.stiffness in (None, nom.limb_stiffness)
                            and var.platform_factor == 1.0 and var.carriage_factor == 1.0
                            and var.damping_ratio in (None, nom.limb_damping_ratio)),
            })
    return rows


__all__ = ["FAMILY_MASS_FACTORS", "FAMILY_STIFFNESS", "Margins", "PlantVariant",
           "controller_response", "decay", "evaluate_family", "high_frequency_gain",
           "loop_response", "margins", "noise_force_per_count", "plant_family",
           "plant_margins"]
