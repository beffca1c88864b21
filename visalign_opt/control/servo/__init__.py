"""Discrete-time servo design for the stage: sampled models, gains, runtime law, margins.

Modules (one job each):

* :mod:`.model` — the per-axis two-mass models (task x, y, φ; SISO joints), sampled with the
  hold and the computation delay;
* :mod:`.design` — the design procedure: observer, filter, pole placement of the gains on
  the sampled model (:func:`design_servo`, :func:`design_joint_servo`);
* :mod:`.tunings` — the design's knobs (:class:`ServoTuning`) and the tunings found for them
  (:data:`DEFAULT_TUNING`, :data:`JOINT_TUNING`, the control-period study);
* :mod:`.law` — the runtime law (numba kernel :func:`servo_step` and its Python reference),
  with its state and coefficient layouts;
* :mod:`.margins` — gain/phase margins and closed-loop error decay on a plant family;
* :mod:`.tune` — the offline search that chose :data:`DEFAULT_TUNING`;
* :mod:`.harness` — the law in closed loop on :class:`~visalign_opt.sim.plant.StagePlant`
  (model-versus-simulator check).
"""

from __future__ import annotations

from .design import (
    DEFAULT_DT,
    DEFAULT_TUNING,
    JOINT_TUNING,
    AxisDesign,
    ServoDesign,
    ServoTuning,
    design_axis,
    design_joint_servo,
    design_servo,
)
from .law import N_COEF, N_STATE, initial_state, servo_applied, servo_step, servo_step_py
from .model import AxisPlant, SampledModel, joint_axis_plant, task_axis_plants

__all__ = [
    "DEFAULT_DT",
    "DEFAULT_TUNING",
    "JOINT_TUNING",
    "N_COEF",
    "N_STATE",
    "AxisDesign",
    "AxisPlant",
    "SampledModel",
    "ServoDesign",
    "ServoTuning",
    "design_axis",
    "design_joint_servo",
    "design_servo",
    "initial_state",
    "joint_axis_plant",
    "servo_applied",
    "servo_step",
    "servo_step_py",
    "task_axis_plants",
]
