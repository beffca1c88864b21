"""A process force on the platform: the wrapper, and the servo's rejection of a steady force.

Judged on the simulator's true pose: a 20 N drag on the platform must not leave the step
short (the integral learns the steady force once the settle outlasts INTEGRAL_LEARN_AFTER),
and without the integral the same step is left microns short, so the test can fail.
"""

from __future__ import annotations

import numpy as np
import pytest

from visalign_opt import paper_stage
from visalign_opt.control import RedundantQPController
from visalign_opt.control.reference import PoseQuintic
from visalign_opt.exceptions import InputError, ParameterError
from visalign_opt.loop import track
from visalign_opt.params import PlantParams
from visalign_opt.pose import Pose2D
from visalign_opt.scenarios import CONTROLLERS, Scenario, plant_params, run_scenario
from visalign_opt.sim import CommandDelay, ProcessForce, StagePlant

STAGE = paper_stage()
NOMINAL = PlantParams()
COUNT = 1e-7


def test_wrench_is_zero_before_the_start_then_a_step_or_a_ripple():
    plant = StagePlant(STAGE, NOMINAL)
    step = ProcessForce(plant, (20.0, 0.0, 0.0), start=0.01)
    assert np.all(step.wrench(0.0) == 0.0) and np.all(step.wrench(0.02) == [20.0, 0.0, 0.0])
    ripple = ProcessForce(plant, (0.0, 5.0, 0.0), frequency=50.0)
    assert ripple.wrench(0.005)[1] == pytest.approx(5.0)  # a quarter period of 50 Hz
    assert ripple.wrench(0.01)[1] == pytest.approx(0.0, abs=1e-12)


def test_the_force_moves_the_free_platform_as_newton_says():
    """No motor force, no friction: 20 N on the platform accelerates it and two carriages."""
    params = PlantParams(friction_coulomb=0.0, friction_static=0.0, friction_viscous=0.0)
    plant = ProcessForce(StagePlant(STAGE, params), (20.0, 0.0, 0.0))
    for _ in range(40):
        state = plant.step(np.zeros(4), 2.5e-4)
    # x is carried by the platform and the two carriages along x (U, W: 3 kg each), and the
    # two across it slide freely; a = F / (m_p + 2 m_c)
    expected = 0.5 * 20.0 / (params.platform_mass + 2 * params.carriage_mass) * state.t ** 2
    assert state.pose.x == pytest.approx(expected, rel=0.05)


def test_bad_arguments_are_refused():
    plant = StagePlant(STAGE, NOMINAL)
    with pytest.raises(InputError):
        ProcessForce(plant, (1.0, 2.0))
    with pytest.raises(ParameterError):
        ProcessForce(plant, (1.0, 0.0, 0.0), frequency=-1.0)
    with pytest.raises(ParameterError, match="disturbance"):
        ProcessForce(plant, (1.0, 0.0, 0.0)).step(np.zeros(4), 1e-3, disturbance=np.zeros(3))
    with pytest.raises(ParameterError, match="process_force"):
        Scenario(process_force=(1.0, 0.0))
    with pytest.raises(ParameterError, match="payload_mass"):
        Scenario(payload_mass=-1.0)


def _step_under_drag(**controller_options):
    plant = CommandDelay(ProcessForce(StagePlant(STAGE, NOMINAL), (20.0, 0.0, 0.0)), 1)
    ctrl = RedundantQPController(STAGE, NOMINAL, **controller_options)
    goal = Pose2D(0.0, 1e-6, 0.0)
    run = track(plant, ctrl, PoseQuintic(STAGE, Pose2D(), goal, 5e-3), dt=ctrl.dt,
                timeout=0.3, stop_when_done=False)
    err = run.traces.pose - np.array([goal.x, goal.y, goal.phi])
    return run.traces.t - run.traces.t[0], np.max(np.abs(err[:, :2]), axis=1)


def test_a_steady_drag_is_learned_and_the_step_lands():
    """20 N along x from the start: by 0.1 s within two counts (true pose) and stays.

    The encoders see the carriages; the limbs' compliance under the drag (20 N at
    20 N/µm per limb) leaves the platform a little off what they say, which the vision's
    next look sees and corrects.
    """
    t, err = _step_under_drag()
    assert np.all(err[t >= 0.1] <= 2 * COUNT), err[t >= 0.1].max()


def test_without_the_integral_the_drag_leaves_the_step_short():
    _, err = _step_under_drag(integral=False)
    assert err[-1] > 10 * COUNT


def test_payload_is_in_the_model_and_the_plant_and_heavier_stage_still_aligns():
    nominal, true = plant_params(Scenario(payload_mass=22.0), "qp4")
    assert nominal.platform_mass == true.platform_mass == pytest.approx(30.0)
    assert nominal.platform_inertia == pytest.approx(PlantParams().platform_inertia * 30 / 8)
    result, _ = run_scenario(Scenario(payload_mass=22.0, plan_to_force_limits=True), "qp4")
    assert result.success


def test_a_recipe_names_its_unpowered_axes():
    assert CONTROLLERS["qp3"].powered == (True, True, True, False)
    assert CONTROLLERS["qp4"].powered == (True, True, True, True)
    from dataclasses import replace

    failed_v = replace(CONTROLLERS["qp3"], name="qp4-V", unpowered=("V",))
    assert failed_v.powered == (True, False, True, True)
    assert plant_params(Scenario(), failed_v)[1].powered == (True, False, True, True)
    with pytest.raises(ParameterError, match="unpowered"):
        replace(CONTROLLERS["qp3"], unpowered=("Q",))
    with pytest.raises(ParameterError, match="unpowered"):
        replace(CONTROLLERS["qp4"], unpowered=("X",))
