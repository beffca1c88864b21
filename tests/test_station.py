"""The operator station without a server: probes, the safe stop, requests, runs and their stream."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from visalign_opt.exceptions import ParameterError, StationBusy, StrokeError
from visalign_opt.loop import align, track
from visalign_opt.pose import Pose2D
from visalign_opt.reporting.tables import finite_or_none
from visalign_opt.scenarios import build_setup
from visalign_opt.station import (
    AbortableController,
    Brake,
    ObservedPlant,
    Pacer,
    RunRequest,
    Station,
    safe_stop,
)
from visalign_opt.station.frames import live_view, to_uint8
from visalign_opt.station.probes import ABORT_FAULT, REST_SPEED, true_at_rest
from visalign_opt.worlds import paper_world

#: the issue's bound on the stop after an abort [s of stage time]
STOP_BOUND = 0.05


class Recorder:
    def __init__(self) -> None:
        self.states: list = []
        self.frames: list = []

    def sample(self, state, q_ref) -> None:
        self.states.append((state.t, q_ref))

    def live(self, images, t) -> None:
        self.frames.append((images, t))


@pytest.mark.parametrize("name", ["qp4", "pid4"])
@pytest.mark.parametrize("abort_at", [0.004, 0.015, 0.03])
def test_abort_stops_the_stage_within_50_ms(name, abort_at):
    """An abort during the paper world's move brakes the true stage to rest within 50 ms."""
    world = paper_world(0)
    setup = build_setup(world, name)
    ctrl = AbortableController(setup.controller)
    reference = setup.plan(setup.stage, Pose2D(), world.misalignment)
    k_abort = round(abort_at / ctrl.dt)
    run = track(setup.plant, ctrl, reference, dt=ctrl.dt, timeout=0.5,
                on_step=lambda k: k == k_abort and ctrl.abort())
    assert ctrl.fault == ABORT_FAULT and run.traces.t.size == k_abort + 1
    report = safe_stop(setup.plant, ctrl)
    assert report.true_state and report.speed_at_abort > 5e-3  # it was moving
    assert 0 < report.stop_time <= STOP_BOUND
    for _ in range(200):  # and it stays at rest, braked (no motor force)
        state = setup.plant.step(ctrl.step(setup.plant.state.t, setup.plant.state.encoders),
                                 ctrl.dt)
        assert true_at_rest(state) and np.all(state.u_applied == 0.0)


def test_abort_ends_align_with_the_fault():
    """An abort during align ends the run with reason "fault" and the abort's message."""
    world = paper_world(0)
    setup = build_setup(world, "qp4")
    ctrl = AbortableController(setup.controller)
    steps = {"n": 0}

    class Counting:
        def __init__(self, plant):
            self.plant = plant

        @property
        def state(self):
            return self.plant.state

        def step(self, u, dt):
            steps["n"] += 1
            if steps["n"] == 40:
                ctrl.abort()
            return self.plant.step(u, dt)

    result = align(Counting(setup.plant), setup.scene, ctrl, setup.plan)
    assert not result.success and str(result.reason) == "fault"
    assert ABORT_FAULT in result.message
    assert safe_stop(setup.plant, ctrl).stop_time <= STOP_BOUND


def test_align_on_look_sees_every_look():
    """The on_look hook of align sees each look's cycle as it happens, the hold's look too."""
    setup = build_setup(paper_world(0), "qp4")
    seen = []
    result = align(setup.plant, setup.scene, setup.controller, setup.plan, final_hold=0.05,
                   on_look=seen.append)
    assert result.success
    assert seen == [*result.cycles, result.final_look]
    with pytest.raises(ParameterError, match="on_look"):
        align(setup.plant, setup.scene, setup.controller, setup.plan, on_look=3)


def test_brake_damps_and_releases():
    """The brake pushes against the motion, within its limit, and lets go once at rest."""
    brake = Brake(1e-3, damping=1000.0, force_limit=50.0, window=1, rest_time=2e-3)
    brake.start(np.zeros(4), 0.0)
    u = brake.step(1e-3, np.array([1e-4, -1e-5, 0.0, 0.0]))  # 0.1 m/s, 10 mm/s
    assert u[0] == -50.0 and u[1] == pytest.approx(10.0) and u[2] == 0.0
    for k in range(2, 6):
        u = brake.step(k * 1e-3, np.array([1e-4, -1e-5, 0.0, 0.0]))
    assert brake.at_rest and np.all(u == 0.0)
    with pytest.raises(ParameterError):
        Brake(1e-3, window=0)


def test_safe_stop_needs_an_abort():
    """safe_stop refuses a controller that was not aborted."""
    setup = build_setup(paper_world(0), "qp4")
    with pytest.raises(ParameterError, match="abort"):
        safe_stop(setup.plant, AbortableController(setup.controller))


def test_observed_plant_publishes_decimated_states_and_live_frames():
    """The plant wrapper publishes every 4th state and live frames at 15 fps of stage time."""
    setup = build_setup(paper_world(0), "qp4")
    sink = Recorder()
    live = live_view(setup.scene, 0)
    plant = ObservedPlant(setup.plant, sink, decimation=4, live_rig=live, live_fps=15.0)
    for _ in range(800):  # 0.2 s
        plant.step(np.zeros(4), 2.5e-4)
    assert len(sink.states) == 200
    assert len(sink.frames) == 3  # at t ≈ 0, 1/15 and 2/15 s
    assert sink.frames[0][0][0].shape == (240, 320)
    assert plant.energy() == setup.plant.energy()  # other attributes pass through
    with pytest.raises(ParameterError):
        ObservedPlant(setup.plant, sink, decimation=0)


def test_live_view_leaves_the_loop_frames_alone():
    """Rendering the live view does not change the loop's own camera noise."""
    a, b = (build_setup(paper_world(3), "qp4").scene for _ in range(2))
    live_view(b, 0).capture(Pose2D())
    assert np.array_equal(a.capture(Pose2D()).images[0], b.capture(Pose2D()).images[0])
    assert live_view(object()) is None


def test_pacer_holds_real_time():
    """The pacer sleeps so that simulated time does not run ahead of speed × wall time."""
    pacer = Pacer(2.0)
    for _ in range(50):
        pacer.advance(2e-3)  # 0.1 s simulated at 2x: 0.05 s wall
    assert pacer.wall >= 0.05 - 3e-3 and 1.5 < pacer.factor <= 2.1
    assert Pacer(math.inf).speed == math.inf
    with pytest.raises(ParameterError):
        Pacer(0.0)


@pytest.mark.parametrize("data, error, text", [
    ({"world": "manual", "dx_um": 5000}, StrokeError, "stroke"),
    ({"world": "manual", "dx_um": 2500}, StrokeError, "W by"),
    ({"world": "manual", "dy_um": 1500, "dphi_urad": 0}, ParameterError, "view"),
    ({"world": "manual", "dx_um": "abc"}, ParameterError, "dx_um must be a real number"),
    ({"world": "manual", "dy_um": math.nan}, ParameterError, "dy_um must be finite"),
    ({"world": "mars"}, ParameterError, "world must be one of"),
    ({"controller": "lqr"}, ParameterError, "controller must be one of"),
    ({"compare": 4}, ParameterError, "compare must be one of"),
    ({"seed": -1}, ParameterError, "seed"),
    ({"speed": 0}, ParameterError, "speed"),
    ({"colour": "red"}, ParameterError, "unknown run parameters"),
    ([1, 2], ParameterError, "JSON object"),
])
def test_bad_requests_are_refused_in_one_line(data, error, text):
    """A bad run request raises the library's error with a one-line message naming it."""
    with pytest.raises(error, match=text) as info:
        RunRequest.from_json(data)
    assert "\n" not in str(info.value)


def test_a_run_streams_and_ends_aligned_with_the_cli_json():
    """A paper-world run streams traces, frames and looks, and ends aligned with the CLI JSON."""
    station = Station()
    run = station.start(RunRequest(speed=100.0))
    with pytest.raises(StationBusy):
        station.start(RunRequest())
    cursor, updates = None, []
    while True:
        done = run.done
        update, cursor = run.delta(cursor)
        updates.append(update)
        if done:
            break
        run.wait(0.02)
    assert run.status == "aligned"
    n = sum(len(u.get("samples", {}).get("t", [])) for u in updates)
    assert n == run.lanes[0].telemetry.n_samples > 1000
    kinds = {f["kind"] for u in updates for f in u.get("frames", [])}
    assert kinds == {"look", "live"}
    result = run.result()
    assert set(result) == {"scenario", "controller", "metrics"}
    assert result["controller"] == "qp4" and result["metrics"]["success"] is True
    state = run.state()
    assert [c["index"] for c in state["lanes"][0]["cycles"]] == [0, 1, 2]
    assert state["lanes"][0]["cycles"][0]["timing_ms"]["motion"] > 0
    assert finite_or_none({"a": [math.nan, 1.0]}) == {"a": [None, 1.0]}
    station.close()


def test_compare_runs_both_controllers_on_the_same_world():
    """A comparison runs both lanes on the same world and returns one CLI JSON per controller."""
    station = Station()
    run = station.start(RunRequest(controller="qp4", compare="pid4", speed=100.0))
    assert run.wait(120)
    result = run.result()
    assert [r["controller"] for r in result["compare"]] == ["qp4", "pid4"]
    assert result["compare"][0]["scenario"] == result["compare"][1]["scenario"]


def test_the_c_step_runs_on_the_station_as_python_does():
    """A lane on the compiled step (qp4-c) aligns the paper world as the Python lane does."""
    station = Station()
    run = station.start(RunRequest(controller="qp4-c", compare="qp4", speed=100.0))
    assert run.wait(120)
    on_c, python = (r["metrics"] for r in run.result()["compare"])
    assert [r["controller"] for r in run.result()["compare"]] == ["qp4-c", "qp4"]
    assert on_c["success"] and on_c["cycles"] == python["cycles"]
    for axis in ("residual_x_um", "residual_y_um"):  # the true residual, within 1 nm
        assert abs(on_c[axis] - python[axis]) < 1e-3
    assert abs(on_c["residual_phi_urad"] - python["residual_phi_urad"]) < 1e-2
    station.close()


def test_abort_before_the_first_move_skips_the_lanes():
    """An abort while the set-up is built ends the run aborted, the stage never driven."""
    station = Station()
    run = station.start(RunRequest(controller="qp4", compare="qp3", speed=100.0))
    run.abort()
    assert run.wait(60)
    assert run.status == "aborted"
    assert all(lane.status == "aborted" for lane in run.lanes)
    assert run.lanes[0].stop is None or run.lanes[0].stop.stop_time <= STOP_BOUND


def test_a_broken_setup_is_an_error_not_a_crash():
    """A set-up factory that fails leaves the run in "error" with a one-line message."""
    def broken(scenario, controller):
        raise RuntimeError("the rig is unplugged\nsecond line")

    run = Station(setup_factory=broken).start(RunRequest())
    assert run.wait(10)
    assert run.status == "error"
    assert run.lanes[0].message == ("internal error: RuntimeError: the rig is unplugged "
                                    "second line")
    assert run.result() == {"error": f"qp4: {run.lanes[0].message}"}


def test_a_rig_without_ground_truth_aligns():
    """A rig that does not know the true misalignment (real cameras) aligns all the same."""
    class NoTruth:  # the simulated scene, but its looks carry no ground truth
        def __init__(self, scene):
            self._scene = scene

        def __getattr__(self, name):
            return getattr(self._scene, name)

        def true_misalignment(self, pose):
            return None

    def factory(scenario, controller):
        setup = build_setup(scenario, controller)
        return dataclasses.replace(setup, scene=NoTruth(setup.scene))

    run = Station(setup_factory=factory, live_view_factory=None).start(RunRequest(speed=100))
    assert run.wait(120)
    assert run.status == "aligned", run.lanes[0].message
    assert all(c["true"] is None for c in run.lanes[0].to_dict()["cycles"])
    assert not any("true" in line["text"] for line in run.log)
    assert set(run.result()["metrics"]) == {"success", "reason", "cycles", "tact_s"}


def test_an_error_mid_move_brakes_the_stage_to_rest():
    """A drive fault while the stage moves fast: the lane reports it, and the stage brakes."""
    from visalign_opt.exceptions import SimulationError

    class FaultyDrive:  # the simulated plant; one period in the first move fails
        def __init__(self, plant):
            self._plant, self.steps, self.speed = plant, 0, None

        def __getattr__(self, name):
            return getattr(self._plant, name)

        def step(self, u, dt):
            self.steps += 1
            if self.steps == 60:  # 15 ms into the first move
                self.speed = float(np.max(np.abs(self._plant.state.carriage_velocity)))
                raise SimulationError("drive X: communication lost")
            return self._plant.step(u, dt)

    drives = []

    def factory(scenario, controller):
        setup = build_setup(scenario, controller)
        drives.append(FaultyDrive(setup.plant))
        return dataclasses.replace(setup, plant=drives[-1])

    run = Station(setup_factory=factory, live_view_factory=None).start(RunRequest(speed=100))
    assert run.wait(120)
    lane = run.lanes[0]
    assert lane.status == "error" and "communication lost" in lane.message
    assert drives[0].speed > 1e-3  # it was moving (> 1 mm/s) when the fault came
    assert lane.stop is not None and lane.stop.true_state and lane.stop.stop_time <= 0.05
    assert true_at_rest(drives[0].state)  # the simulator's true state


def test_to_uint8_scales_other_dtypes():
    """Frames of uint16 and float are scaled to 8-bit grey for display."""
    assert to_uint8(np.full((2, 2), 65535, np.uint16)).max() == 255
    assert to_uint8(np.array([[0.0, 2.0]])).tolist() == [[0, 255]]
    assert REST_SPEED > 0
