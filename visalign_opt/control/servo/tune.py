"""The offline search that chose the default tuning: worst case over the plant family.

Objective: the largest closed-loop error decay per ms, ρ^(1 ms/dt), over the search family —
limb stiffness 10, 15, 20, 30, 40 N/µm × platform and carriage mass factors {0.7, 1, 1.3}² ×
delay {0, 1} × axes x and φ (y is x's twin) — with each design made for its plant's delay.
Constraints, as penalties: on the nominal plant, for delay 0 and 1 and both axes, phase
margin ≥ ``pm_min`` and gain margin ≥ ``gm_min``; the controller's high-frequency gain ``|K|``
above 50 Hz at most ``hf_max`` [1/s²] (encoder quantisation noise: one count of 0.1 µm then
moves a motor force by at most 14 kg × 1e-7 m × hf_max / 4, 0.5 N for 1.5e6); and, because
the limb damping ratio (0.05) is an assumption, the same family with the limb damping ratio
at ``low_damping`` (half of it) must still decay, ρ per ms ≤ ``low_damping_decay``.

Method: :func:`scipy.optimize.differential_evolution` (seeded, so reproducible) over the
:class:`~.design.ServoTuning` knobs, then a Nelder–Mead polish. It takes minutes; the result
is stored as :data:`~.design.DEFAULT_TUNING`. Re-run with
``python -m visalign_opt.control.servo.tune [--dt 2.5e-4] [--zeros] [--low-damping 0.025]``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from ...params import PlantParams
from ...stage import Stage, paper_stage
from .design import DEFAULT_DT, ServoTuning, closed_loop_matrix, design_axis
from .margins import PlantVariant, high_frequency_gain, margins
from .model import AxisPlant, SampledModel, joint_axis_plant, task_axis_plants

#: the knobs searched and their bounds (low-pass filter)
BOUNDS_LOWPASS = {"bandwidth": (8.0, 60.0), "damping": (0.3, 0.98), "real_pole": (0.3, 4.0),
                  "observer": (1.5, 30.0), "observer_damping": (0.2, 0.99),
                  "filter_pole": (2.0, 40.0), "filter_pole_damping": (0.2, 1.5)}
#: the same with the filter's zeros free (a lead/lag or notch-like biquad)
BOUNDS_ZEROS = {**BOUNDS_LOWPASS, "filter_zero": (1.0, 60.0),
                "filter_zero_damping": (0.05, 1.5)}


@dataclass(frozen=True)
class SearchResult:
    """Outcome of :func:`search_tuning`.

    Attributes:
        tuning: the best tuning found.
        worst_decay_per_ms: its worst decay per ms over the search family [-].
        penalty: its constraint penalty (0: all constraints met) [-].
        evaluations: cost evaluations used.
    """

    tuning: ServoTuning
    worst_decay_per_ms: float
    penalty: float
    evaluations: int


class _Family:
    """The search family's sampled plants, per delay (built once).

    ``kind`` ``"task"``: axes x and φ (y is x's twin); ``"joint"``: joint U (the paper
    stage's four joints are alike). Each member is built from its own ``PlantParams``
    (the simulator's damping rule included); M_nom stays the nominal one.
    """

    def __init__(self, stage: Stage, params: PlantParams, dt: float,
                 stiffness: Sequence[float], factors: Sequence[float],
                 low_damping: float | None, kind: str = "task") -> None:
        self.dt = dt
        self.kind = kind
        self.indices = (0, 2) if kind == "task" else (0,)
        self.nominal = self._axes(stage, params, params)
        self.plants: dict[int, list[tuple[int, SampledModel]]] = {0: [], 1: []}
        self.weak: dict[int, list[tuple[int, SampledModel]]] = {0: [], 1: []}
        for k in stiffness:
            for fp in factors:
                for fc in factors:
                    var = PlantVariant(k, fp, fc).params(params)
                    axes = self._axes(stage, var, params)
                    weak = (None if low_damping is None else
                            self._axes(stage, replace(var, limb_damping_ratio=low_damping),
                                       params))
                    for delay in (0, 1):
                        for i in self.indices:
                            self.plants[delay].append((i, axes[i].sampled(dt, delay)))
                            if weak is not None:
                                self.weak[delay].append((i, weak[i].sampled(dt, delay)))

    def _axes(self, stage: Stage, true: PlantParams, nominal: PlantParams
              ) -> dict[int, AxisPlant]:
        if self.kind == "task":
            axes = task_axis_plants(stage, true, nominal=nominal).axes
            return {i: axes[i] for i in self.indices}
        return {0: joint_axis_plant(stage, true, 0, nominal=nominal)}

    def axis(self, i: int) -> AxisPlant:
        return self.nominal[i]


def evaluate_tuning(tuning: ServoTuning, family: _Family, *, pm_min: float = 42.0,
                    gm_min: float = 6.5, hf_max: float = 1.5e6,
                    low_damping_decay: float = 0.99) -> tuple[float, float]:
    """(worst decay per ms over the family, constraint penalty) of one tuning."""
    dt = family.dt
    per_ms = 1e-3 / dt
    worst, weak, penalty = 0.0, 0.0, 0.0
    for delay in (0, 1):
        coefs = {i: design_axis(family.axis(i), dt, delay=delay, tuning=tuning).coef
                 for i in family.indices}
        for i, model in family.plants[delay]:
            eig = np.linalg.eigvals(closed_loop_matrix(model, coefs[i]))
            worst = max(worst, float(np.abs(eig).max()))
        for i, model in family.weak[delay]:
            eig = np.linalg.eigvals(closed_loop_matrix(model, coefs[i]))
            weak = max(weak, float(np.abs(eig).max()))
        for i in family.indices:
            m = margins(coefs[i], family.axis(i).sampled(dt, delay), n_grid=600, refine=False)
            penalty += max(0.0, pm_min - m.phase_margin_deg) / 10.0
            penalty += max(0.0, gm_min - m.gain_margin_db) / 2.0
        penalty += max(0.0, math.log(high_frequency_gain(coefs[0], n_grid=300) / hf_max))
    if family.weak[0]:
        penalty += 10.0 * max(0.0, weak ** per_ms - low_damping_decay)
    return worst ** per_ms, penalty


def search_tuning(stage: Stage | None = None, params: PlantParams | None = None,
                  dt: float = DEFAULT_DT, *, zeros: bool = False, seed: int = 0,
                  maxiter: int = 70, popsize: int = 10, polish_iter: int = 800,
                  stiffness: Sequence[float] = (10e6, 15e6, 20e6, 30e6, 40e6),
                  factors: Sequence[float] = (0.7, 1.0, 1.3), pm_min: float = 42.0,
                  gm_min: float = 6.5, hf_max: float = 1.5e6,
                  low_damping: float | None = 0.025, low_damping_decay: float = 0.99,
                  kind: str = "task", x0: ServoTuning | None = None) -> SearchResult:
    """Search the tuning that minimises the family's worst decay under the constraints.

    Args:
        stage: nominal stage; default :func:`paper_stage`.
        params: nominal parameters; default :class:`PlantParams`.
        dt: control period [s].
        zeros: also search the filter's zeros (see :data:`BOUNDS_ZEROS`).
        seed: differential-evolution seed.
        maxiter: differential-evolution generations.
        popsize: population size factor.
        polish_iter: Nelder–Mead iterations after it.
        stiffness: limb stiffnesses of the search family [N/m].
        factors: platform and carriage mass factors of the search family [-].
        pm_min: required phase margin on the nominal plant [deg].
        gm_min: required gain margin on the nominal plant [dB].
        hf_max: largest controller gain above 50 Hz [1/s²].
        low_damping: limb damping ratio of the robustness check [-]; None: no check.
        low_damping_decay: largest decay per ms allowed at that damping [-].
        kind: ``"task"`` (axes x and φ) or ``"joint"`` (a SISO joint axis).
        x0: a tuning to seed the population with (e.g. the current default).

    Returns:
        The :class:`SearchResult`.
    """
    from scipy.optimize import differential_evolution, minimize

    st = paper_stage() if stage is None else stage
    p = PlantParams() if params is None else params
    family = _Family(st, p, dt, stiffness, factors, low_damping, kind)
    bounds = BOUNDS_ZEROS if zeros else BOUNDS_LOWPASS
    names = list(bounds)
    count = [0]

    def tuning_of(x: np.ndarray) -> ServoTuning:
        kw = dict(zip(names, (float(v) for v in x), strict=True))
        kw["damping"] = min(kw["damping"], 0.995)
        return ServoTuning(**kw)

    def cost(x: np.ndarray) -> float:
        count[0] += 1
        try:
            worst, pen = evaluate_tuning(tuning_of(x), family, pm_min=pm_min, gm_min=gm_min,
                                         hf_max=hf_max, low_damping_decay=low_damping_decay)
        except (ValueError, np.linalg.LinAlgError):
            return 10.0
        return min(worst, 3.0) + pen if math.isfinite(worst) else 10.0

    init: str | np.ndarray = "latinhypercube"
    if x0 is not None:
        rng = np.random.default_rng(seed)
        lo = np.array([bounds[n][0] for n in names])
        hi = np.array([bounds[n][1] for n in names])
        n_pop = popsize * len(names)
        pop = lo + (hi - lo) * rng.random((n_pop, len(names)))
        start = [getattr(x0, n) if getattr(x0, n) is not None else 0.5 * (lo[i] + hi[i])
                 for i, n in enumerate(names)]
        pop[0] = np.clip(start, lo, hi)
        init = pop
    res = differential_evolution(cost, [bounds[n] for n in names], seed=seed, maxiter=maxiter,
                                 popsize=popsize, tol=1e-8, polish=False, init=init)
    best = minimize(cost, res.x, method="Nelder-Mead",
                    options={"maxiter": polish_iter, "xatol": 1e-5, "fatol": 1e-8})
    x = best.x if best.fun <= res.fun else res.x
    tuning = tuning_of(x)
    worst, pen = evaluate_tuning(tuning, family, pm_min=pm_min, gm_min=gm_min, hf_max=hf_max,
                                 low_damping_decay=low_damping_decay)
    return SearchResult(tuning, worst, pen, count[0])


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: run the search and print the tuning found."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--dt", type=float, default=DEFAULT_DT, help="control period [s]")
    parser.add_argument("--zeros", action="store_true", help="search the filter zeros too")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--maxiter", type=int, default=70)
    parser.add_argument("--low-damping", type=float, default=0.025,
                        help="limb damping ratio of the robustness check (0: none)")
    parser.add_argument("--joint", action="store_true", help="tune a SISO joint axis")
    args = parser.parse_args(argv)
    res = search_tuning(dt=args.dt, zeros=args.zeros, seed=args.seed, maxiter=args.maxiter,
                        low_damping=args.low_damping or None,
                        kind="joint" if args.joint else "task")
    print(res.tuning)
    print(f"worst decay per ms {res.worst_decay_per_ms:.4f}, penalty {res.penalty:.3g}, "
          f"{res.evaluations} evaluations")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())


__all__ = ["BOUNDS_LOWPASS", "BOUNDS_ZEROS", "SearchResult", "evaluate_tuning", "main",
           "search_tuning"]
