"""The servo law in closed loop on the simulator: does the sampled model predict StagePlant?

A deliberately small loop, free of everything the model leaves out: the plant is
:class:`~visalign_opt.sim.plant.StagePlant` with friction off and exact encoders, the
reference is a tiny task step (1 nm, or 1 nm at the platform corner for φ) so that no limit
is touched, the pose comes from the stage's FK of the encoders, the wrench is
w = diag(M_nom) a and the motor forces are the plain pseudo-inverse u = J (JᵀJ)⁻¹ w (no QP),
and the computation delay is applied here: the forces computed from the encoders read at
step k are applied from step k + delay.

The error decay is measured as the loop-margin benchmark does (an envelope fit of the error,
:func:`envelope_decay`) and compared with the same fit on the sampled model's own trajectory
from the same start (and the trajectories themselves), and with the spectral radius of the
model's closed loop. A task step excites the limb mode only weakly (×10⁻³ of the rigid-body
modes), so where the limb mode is the slowest pole (10 N/µm) a step's envelope decays
faster than ρ; the simulator still follows the model's trajectory to ~10⁻⁵ of the step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ...params import PlantParams
from ...pose import Pose2D
from ...stage import Stage
from .design import ServoDesign, closed_loop_matrix
from .law import ST_POS, servo_step
from .margins import decay
from .model import task_axis_plants


def envelope_decay(err: np.ndarray, *, start: float = 0.3, floor: float = 1e-6) -> float:
    """Per-sample decay factor of a (possibly oscillating) decaying error [-].

    The fit uses the *record* points of the tail — samples whose ``|error|`` is at least every
    later ``|error|`` (the peaks of an oscillation, every sample of a monotone decay) — from the
    first one below ``start`` × max|err| (past the step's transient) down to ``floor`` ×
    max|err|, and fits log|err| against the sample index by least squares.

    Args:
        err: error samples, shape (n,), one per control period.
        start: upper end of the fitted range, relative to the largest ``|err|`` [-].
        floor: lower end of the fitted range, relative to the largest ``|err|`` [-].

    Returns:
        exp(fitted slope per sample): < 1 decays, > 1 grows; nan with fewer than 3 points.
    """
    mag = np.abs(np.asarray(err, dtype=float))
    peak = float(mag.max())
    if not peak > 0.0:
        return math.nan
    tail_max = np.maximum.accumulate(mag[::-1])[::-1]
    record = mag >= tail_max
    first = int(np.argmax(tail_max < start * peak))
    idx = np.flatnonzero(record & (np.arange(mag.size) >= first)
                         & (mag > floor * peak) & (mag < start * peak))
    if idx.size < 3:
        return math.nan
    slope = np.polyfit(idx.astype(float), np.log(mag[idx]), 1)[0]
    return float(math.exp(slope))


@dataclass(frozen=True, eq=False)
class StepDecay:
    """Decay of a tiny task step, simulator against model.

    Attributes:
        axis: the axis stepped.
        dt: control period [s].
        measured_per_ms: envelope decay of the simulator's error, per ms [-].
        model_fit_per_ms: the same fit on the sampled model's error trajectory, per ms [-].
        model_rho_per_ms: spectral radius of the model's closed loop, per ms [-].
        trajectory_mismatch: max ``|e_sim − e_model|`` / step over the run [-].
        errors: simulator's error (FK of the encoders − reference), shape (n,) [m] or [rad].
        model_errors: the model's error trajectory, shape (n,).
    """

    axis: str
    dt: float
    measured_per_ms: float
    model_fit_per_ms: float
    model_rho_per_ms: float
    trajectory_mismatch: float
    errors: np.ndarray
    model_errors: np.ndarray

    @property
    def relative_error(self) -> float:
        """``|measured − model ρ|`` / model ρ, per ms [-]."""
        return abs(self.measured_per_ms - self.model_rho_per_ms) / self.model_rho_per_ms


def plant_step_decay(design: ServoDesign, stage: Stage, plant_params: PlantParams | None = None,
                     *, axis: int = 0, step: float = 1e-9, duration: float = 0.15,
                     delay: int | None = None) -> StepDecay:
    """Run ``design``'s law on a frictionless StagePlant after a tiny step on one task axis.

    Args:
        design: a task design (:func:`~.design.design_servo`).
        stage: the stage (nominal and true geometry).
        plant_params: the simulated plant's parameters (a family member); friction is set
            to zero and the encoders to exact; default :class:`PlantParams`.
        axis: task axis stepped (0 x, 1 y, 2 φ).
        step: step size [m]; for φ the rotation that moves the platform corner this far.
        duration: simulated time [s].
        delay: computation delay applied in the loop [periods]; default the design's.

    Returns:
        The :class:`StepDecay`.
    """
    from ...sim.plant import StagePlant

    if design.kind != "task":
        raise ValueError("plant_step_decay needs a task design")
    d = design.delay if delay is None else int(delay)
    dt = design.dt
    base = PlantParams() if plant_params is None else plant_params
    true = replace(base, friction_coulomb=0.0, friction_static=0.0, friction_viscous=0.0,
                   encoder_resolution=0.0)
    plant = StagePlant(stage, true)
    jac = stage.jacobian(Pose2D())
    alloc = jac @ np.linalg.inv(jac.T @ jac)  # u = J (JᵀJ)⁻¹ w
    arm = 0.5 * float(stage.paper_h) if stage.paper_h is not None else 0.075
    size = step / arm if axis == 2 else step
    ref = np.zeros(3)
    ref[axis] = size
    zero = np.zeros(3)
    n = int(round(duration / dt))
    enc = plant.state.encoders
    y = np.array(stage.forward(enc).as_array())
    state = design.initial_state(y)
    acc = np.zeros(3)
    pending = [np.zeros(4) for _ in range(d)]
    err = np.empty(n)
    for k in range(n):
        enc = plant.state.encoders
        y[:] = stage.forward(enc).as_array()
        err[k] = y[axis] - size
        servo_step(design.coef, state, y, ref, zero, zero, True, acc)
        u = alloc @ (design.nominal_mass * acc)
        pending.append(u)
        plant.step(pending.pop(0), dt)
    # the model: the same start, written as an initial condition with zero reference
    ax = design.axes[axis]
    plant_model = replace(task_axis_plants(stage, true).axes[axis],
                          nominal_mass=float(design.nominal_mass[axis]))
    model = plant_model.sampled(dt, d)
    a_cl = closed_loop_matrix(model, ax.coef)
    x = np.zeros(a_cl.shape[0])
    x[0] = x[2] = -size  # drive and load displaced by −step relative to the reference
    x[model.n_states + ST_POS] = -size  # observer initialised at the reading
    model_err = np.empty(n)
    c_out = model.c[0]
    for k in range(n):
        model_err[k] = float(c_out @ x[:model.n_states])
        x = a_cl @ x
    per_ms = 1e-3 / dt
    _, rho_ms, _ = decay(ax.coef, model)
    return StepDecay(design.axes[axis].name, dt, envelope_decay(err) ** per_ms,
                     envelope_decay(model_err) ** per_ms, rho_ms,
                     float(np.max(np.abs(err - model_err)) / size), err, model_err)


__all__ = ["StepDecay", "envelope_decay", "plant_step_decay"]
