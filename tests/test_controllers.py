"""Tests of the stage controllers, open-loop properties and closed loop on the simulator."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_plant
from problems import TARGET

from visalign_opt.control.controllers import (
    FourAxisPID,
    RedundantQPController,
    ThreeAxisPID,
)
from visalign_opt.control.reference import HoldReference, PoseQuintic
from visalign_opt.exceptions import InputError, ParameterError, StrokeError
from visalign_opt.loop import run_from_rest
from visalign_opt.params import PlantParams
from visalign_opt.pose import Pose2D
from visalign_opt.sim.plant import StagePlant
from visalign_opt.stage import Stage, paper_stage
from visalign_opt.stage.geometry import paper_limbs

STAGE = paper_stage()
PARAMS = PlantParams()
T_END = 3.2  # 0.6 s move + hold; the relief ends near 1.9 s


def _move(goal=TARGET, rise=0.6):
    return PoseQuintic(STAGE, Pose2D(), goal, rise)


@pytest.mark.parametrize(("cls", "three_axis"), [(FourAxisPID, False), (ThreeAxisPID, True)])
def test_joint_baselines_dither_after_a_move_and_hold_still(cls, three_axis):
    """The joint dither runs after a move and decays in budget; the hold after alignment has none.

    After a move the dither shakes the encoders, then decays within ``settle_budget``; the hold
    after alignment (``relief=True``) commands nothing at rest at the goal.
    """
    for relief in (False, True):
        plant = make_plant(STAGE, PARAMS, three_axis=three_axis, base_error=False)
        ctrl = cls(STAGE, PARAMS)
        ctrl.reset = _with_relief(ctrl.reset, relief)
        phases: list[str] = []
        out = run_from_rest(plant, ctrl, HoldReference(STAGE), ctrl.settle_budget + 0.05,
                            on_step=_recorder(phases, ctrl))
        settle = np.array([p == "settle" for p in phases])
        tr = out.run.traces
        if relief:
            assert not settle.any() or np.ptp(tr.encoders[:settle.size][settle]) == 0.0
            assert np.max(np.abs(tr.u)) < 0.5  # [N]: the loop at rest, no dither
        else:
            assert np.ptp(tr.encoders[:settle.size][settle], axis=0).max() >= 0.3e-6
            assert phases[-1] == "done"
            assert out.finished_at is not None and out.finished_at <= ctrl.settle_budget
        assert ctrl._u[3] == 0.0 or not three_axis  # X stays unpowered


def _recorder(phases, ctrl):
    return lambda _k: phases.append(str(ctrl.phase))


def _with_relief(reset, relief):
    def wrapped(reference, encoders, t=0.0, **options):
        options["relief"] = relief
        return reset(reference, encoders, t, **options)
    return wrapped


def test_qp_relief_leaves_below_1n_and_100x_below_four_axis_pid():
    """50 µm U base error: the QP ends within 1 N, 4-axis PID ≥ 100× more at the same time."""
    qp = run_from_rest(make_plant(STAGE, PARAMS),
                       RedundantQPController(STAGE, PARAMS, relief=True), _move(), T_END)
    pid = run_from_rest(make_plant(STAGE, PARAMS), FourAxisPID(STAGE, PARAMS, integral=True),
                          _move(), T_END)
    assert abs(qp.final_internal) <= 1.0
    assert qp.finished_at is not None and qp.finished_at < T_END
    assert abs(pid.final_internal) >= 100 * max(abs(qp.final_internal), 0.01)
    assert not qp.stop_hit


@pytest.mark.parametrize("friction", [0.8, 1.2])
def test_qp_relief_within_3n_when_friction_is_20_percent_off(friction):
    """With the plant's friction ±20 % off the nominal, the final internal force is ≤ 3 N."""
    plant = make_plant(STAGE, PARAMS, friction=friction)
    out = run_from_rest(plant, RedundantQPController(STAGE, PARAMS, relief=True), _move(), T_END)
    assert abs(out.final_internal) <= 3.0


def test_preload_setpoint_is_held_within_one_newton():
    """With preload 5 N the relief leaves the true internal force within ±1 N of 5 N."""
    out = run_from_rest(make_plant(STAGE, PARAMS),
                          RedundantQPController(STAGE, PARAMS, preload=5.0, relief=True), _move(),
                          T_END)
    assert abs(out.final_internal - 5.0) <= 1.0


def test_target_beyond_the_usable_stroke_is_refused_before_the_move():
    """A move aimed past the usable stroke (stroke − braking margin) raises StrokeError."""
    ctrl = RedundantQPController(STAGE, PARAMS)
    edge = ctrl.usable_stroke
    assert edge == pytest.approx(STAGE.stroke - ctrl.allocator.stroke_margin)
    for x in (3.5e-3, edge + 5e-6):  # past the full stroke; inside it, past the margin
        with pytest.raises(StrokeError, match="usable stroke"):
            ctrl.reset(_move(Pose2D(x, 0.0, 0.0), 0.3), np.zeros(4))


def test_target_just_inside_the_usable_stroke_is_reached_without_touching_the_stop():
    """10 µm inside the usable stroke: reached within a count, the hard stop never touched."""
    ctrl = RedundantQPController(STAGE, PARAMS)
    goal = Pose2D(ctrl.usable_stroke - 10e-6, 0.0, 0.0)
    plant = make_plant(STAGE, PARAMS, base_error=False)
    out = run_from_rest(plant, ctrl, _move(goal, 0.3), 0.6)
    assert not out.stop_hit
    assert abs(out.error[0]) <= 0.15e-6 and abs(out.error[1]) <= 0.15e-6


@pytest.mark.parametrize("three_axis_plant", [True, False])
def test_failed_actuator_still_reaches_the_target(three_axis_plant):
    """X failed: its command stays exactly 0 and the true pose gets within 3 µm, 40 µrad."""
    plant = make_plant(STAGE, PARAMS, three_axis=three_axis_plant, base_error=False)
    ctrl = RedundantQPController(STAGE, PARAMS, failed=("X",))
    commands = []
    out = run_from_rest(plant, ctrl, _move(), 1.5,
                          on_step=lambda _k: commands.append(ctrl.last_allocation.u[3]))
    assert np.all(np.array(commands) == 0.0)
    err = out.error * 1e6  # [µm, µm, µrad]
    assert abs(err[0]) < 3.0 and abs(err[1]) < 3.0 and abs(err[2]) < 40.0  # µm, µrad


def test_three_axis_pid_reaches_the_target_with_x_unpowered():
    """The paper's PID on U, V, W (X command 0) brings a perfect stage within 3 µm."""
    plant = make_plant(STAGE, PARAMS, three_axis=True, base_error=False)
    ctrl = ThreeAxisPID(STAGE, PARAMS)
    commands = []
    out = run_from_rest(plant, ctrl, _move(), 1.5,
                          on_step=lambda _k: commands.append(ctrl._u[3]))
    assert np.all(np.array(commands) == 0.0)
    err = out.error * 1e6  # [µm, µm, µrad]
    assert abs(err[0]) < 3.0 and abs(err[1]) < 3.0 and abs(err[2]) < 40.0  # µm, µrad


def test_four_axis_pid_integrators_fight_a_geometric_error():
    """With a base error, 4-axis PID with integral drives the internal force past 100 N."""
    out = run_from_rest(make_plant(STAGE, PARAMS), FourAxisPID(STAGE, PARAMS), _move(), 2.0)
    assert abs(out.final_internal) > 100.0


def test_finished_only_after_the_move_and_at_rest():
    """finished() is False during the move, True after the relief and within settle_budget."""
    plant = make_plant(STAGE, PARAMS)
    ctrl = RedundantQPController(STAGE, PARAMS)
    flags = []
    run_from_rest(plant, ctrl, _move(), T_END,
                    on_step=lambda k: flags.append((k * ctrl.dt, ctrl.finished(k * ctrl.dt))))
    assert not any(f for t, f in flags if t < 0.6)
    assert flags[-1][1]
    first = next(t for t, f in flags if f)
    assert first - 0.6 <= ctrl.settle_budget  # the budget a loop should wait for
    assert ctrl.phase == "done"
    res = ctrl.last_allocation
    assert res is not None and res.found and res.solve_time > 0


def test_protocol_errors_are_library_errors():
    """step() before reset(), bad encoder shapes and bad options raise the library's errors."""
    ctrl = RedundantQPController(STAGE, PARAMS)
    with pytest.raises(InputError):
        ctrl.step(0.0, np.zeros(4))
    ctrl.reset(HoldReference(STAGE), np.zeros(4))
    with pytest.raises(InputError):
        ctrl.step(0.0, np.zeros(3))
    assert ctrl.fault is None  # a NaN reading is a fault (safe stop), not a caller's error
    assert np.array_equal(ctrl.step(0.0, [0.0, np.nan, 0.0, 0.0]), np.zeros(4))
    assert ctrl.fault is not None and "non-finite" in ctrl.fault
    with pytest.raises(InputError):
        ctrl.reset("not a reference", np.zeros(4))
    with pytest.raises(ParameterError):
        RedundantQPController(STAGE, PARAMS, delay=2)
    with pytest.raises(ParameterError):
        ThreeAxisPID(STAGE, PARAMS, dt=0.0)
    for make in (RedundantQPController, FourAxisPID, ThreeAxisPID):
        with pytest.raises(ParameterError, match="ServoTuning"):
            make(STAGE, PARAMS, tuning="fast")
    with pytest.raises(ParameterError, match="delay"):
        FourAxisPID(STAGE, PARAMS, delay=2)


def test_general_geometry_uses_least_squares_fk_and_reaches_the_target():
    """A stage without the paper's closed form (Gauss–Newton FK) still reaches the target."""
    general = Stage(paper_limbs(0.15), 3e-3)
    plant = StagePlant(general, PARAMS)
    out = run_from_rest(plant, RedundantQPController(general, PARAMS), PoseQuintic(
        general, Pose2D(), TARGET, 0.6), 1.5)
    err = out.error * 1e6  # [µm, µm, µrad]
    assert abs(err[0]) < 3.0 and abs(err[1]) < 3.0 and abs(err[2]) < 40.0  # µm, µrad


@pytest.mark.parametrize("make", [
    lambda: RedundantQPController(STAGE, PARAMS), lambda: FourAxisPID(STAGE, PARAMS),
    lambda: ThreeAxisPID(STAGE, PARAMS)])
@pytest.mark.parametrize("encoders", [[0.1, 0.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 0.0],
                                      [0.0, 0.0, -3.01e-3, 0.0]])
def test_bad_readings_give_the_safe_stop_or_a_control_error(make, encoders):
    """Readings beyond the stroke and its stops, or NaN: zero force and a fault; strict raises."""
    from visalign_opt import ControlError

    ctrl = make()
    ctrl.reset(PoseQuintic(STAGE, Pose2D(), TARGET, 0.3), np.zeros(4), 0.0)
    ctrl.step(0.0, np.zeros(4))  # a normal step first
    u = ctrl.step(1e-3, np.array(encoders))
    assert np.array_equal(u, np.zeros(4)) and ctrl.fault is not None
    assert np.array_equal(ctrl.step(2e-3, np.zeros(4)), np.zeros(4))  # latched until reset
    ctrl = make()
    ctrl.raise_on_fault = True
    ctrl.reset(PoseQuintic(STAGE, Pose2D(), TARGET, 0.3), np.zeros(4), 0.0)
    with pytest.raises(ControlError, match="fault"):
        ctrl.step(0.0, np.array(encoders))


def test_align_reports_a_controller_fault():
    """A stage whose encoders jump beyond the stroke mid-move ends the alignment as a fault."""
    from visalign_opt.loop import align
    from visalign_opt.scenarios import Scenario, build_setup

    setup = build_setup(Scenario(), "qp4")
    plant = setup.plant
    real_step = plant.step

    def broken_step(u, dt):
        state = real_step(u, dt)
        if state.t > 0.01:
            state.encoders[0] = 0.1  # a broken encoder reads 100 mm
        return state

    plant.step = broken_step
    result = align(plant, setup.scene, setup.controller, setup.plan)
    assert not result.success and result.reason == "fault" and "U" in result.message


def test_inconsistent_readings_within_the_stroke_are_a_fault():
    """One encoder slipped by 1 mm (inside the stroke): the closure residual gives it away."""
    ctrl = RedundantQPController(STAGE, PARAMS)
    ctrl.reset(PoseQuintic(STAGE, Pose2D(), TARGET, 0.3), np.zeros(4), 0.0)
    q = STAGE.inverse(Pose2D(1e-3, -0.5e-3, 2e-3))
    assert ctrl.step(0.0, q).any() and ctrl.fault is None  # consistent: normal step
    q[1] += 1e-3
    assert np.array_equal(ctrl.step(1e-3, q), np.zeros(4))
    assert ctrl.fault is not None and "closure" in ctrl.fault
