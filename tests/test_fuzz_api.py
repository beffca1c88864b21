"""Property-based fuzzing of the public API outside control/: library error or finite result."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from fuzzing import (
    FEW,
    FUZZ,
    any_float,
    bad_array,
    not_finite_real,
    not_positive,
    not_real,
    not_seed,
    outcome,
    refused,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from visalign_opt import (
    InputError,
    ParameterError,
    PlantParams,
    Pose2D,
    StrokeError,
    misalignment,
    misalignment_paper,
    paper_stage,
)
from visalign_opt.pose import rotation, wrap_angle
from visalign_opt.stage import misalignment_fit

STAGE = paper_stage()
reals = st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False)


# -- pose and stage --------------------------------------------------------------------------------
@FUZZ
@given(bad=not_finite_real, field=st.sampled_from(["x", "y", "phi"]))
def test_pose_refuses_anything_but_finite_reals(bad, field):
    """Pose2D's fields, rotation() and wrap_angle() refuse strings, bools, complex, NaN/inf."""
    refused(lambda: Pose2D(**{field: bad}))
    refused(lambda: rotation(bad))
    refused(lambda: wrap_angle(bad))


@FUZZ
@given(bad=bad_array((2,), (None, 2)))
def test_pose_apply_refuses_bad_points(bad):
    """Pose2D.apply refuses anything but finite (2,) or (N, 2) real points."""
    refused(lambda: Pose2D(1e-3, 0.0, 0.1).apply(bad))


@FUZZ
@given(bad=bad_array((3,), (None, 3)))
def test_stage_refuses_bad_poses(bad):
    """inverse, jacobian, internal_mode refuse complex, bool, strings, NaN, empty, ragged."""
    for fn in (STAGE.inverse, STAGE.jacobian, STAGE.internal_mode):
        if bad is None and fn == STAGE.internal_mode:
            continue  # None is its default: the home pose
        refused(lambda fn=fn: fn(bad))


def test_issue_cases_of_the_stage():
    """The issue's examples: complex is not truncated, NaN strokes and NaN limits are refused.

    No poses (shape (0, 3)) give no joints (shape (0, 4)), numpy's convention.
    """
    assert STAGE.inverse(np.zeros((0, 3))).shape == (0, 4)
    refused(lambda: STAGE.inverse([1e-4 + 1j, 0, 0]))
    refused(lambda: STAGE.check_stroke([np.nan, 0, 0, 0]))
    refused(lambda: STAGE.forward([1e-4, 0, 0, 0], max_inconsistency=np.nan))
    with pytest.raises(InputError, match="q"):
        STAGE.check_stroke([0.0, 0.0, 0.0])


def _no_readings(v) -> bool:
    """An empty (0, 4) array: no readings, a valid input (empty in, empty out)."""
    return isinstance(v, np.ndarray) and v.shape == (0, 4)


@FUZZ
@given(one=bad_array((4,)), many=bad_array((4,), (None, 4)).filter(lambda v: not _no_readings(v)))
def test_stage_refuses_bad_readings(one, many):
    """Stage.forward, closure_residual (one reading) and the stroke checks refuse bad input."""
    for fn in (STAGE.forward, STAGE.closure_residual):
        refused(lambda fn=fn: fn(one))
    for fn in (STAGE.check_stroke, STAGE.stroke_excess):  # these take (4,) or (N, 4)
        refused(lambda fn=fn: fn(many))


@FUZZ
@given(bad=st.one_of(not_finite_real.filter(lambda v: v is not None),
                     st.floats(max_value=-1e-300)))
def test_max_inconsistency_must_be_a_finite_bound(bad):
    """max_inconsistency is None or a finite number >= 0; NaN no longer disables the check."""
    refused(lambda: STAGE.forward(np.zeros(4), max_inconsistency=bad))


@FUZZ
@given(pose=hnp.arrays(np.float64, 3, elements=reals))
def test_any_finite_pose_gives_joints_or_a_stroke_error(pose):
    """Every finite pose gives finite joints (check=False) and, checked, joints or StrokeError."""
    q, _ = outcome(lambda: STAGE.inverse(pose, check=False))
    _, err = outcome(lambda: STAGE.inverse(pose))
    assert err is None or isinstance(err, StrokeError)
    if q is not None:
        outcome(lambda: STAGE.check_stroke(q))


@FUZZ
@given(q=hnp.arrays(np.float64, 4, elements=reals))
def test_any_finite_readings_give_a_pose_or_a_library_error(q):
    """Stage.forward and forward_3axis never return NaN, whatever the finite readings."""
    outcome(lambda: STAGE.forward(q, return_report=True))
    outcome(lambda: STAGE.forward_3axis(q[:3]))


@FUZZ
@given(h=not_positive, stroke=not_positive)
def test_paper_stage_refuses_bad_sizes(h, stroke):
    """paper_stage(h, stroke) needs two finite numbers > 0 (numpy numbers are fine)."""
    refused(lambda: paper_stage(h=h))
    refused(lambda: paper_stage(stroke=stroke))
    assert paper_stage(np.float32(0.15), np.int64(1)).stroke == 1.0


@FUZZ
@given(bad=bad_array((None, 2)), fn=st.sampled_from([misalignment, misalignment_fit]))
def test_misalignment_refuses_bad_marks(bad, fn):
    """The misalignment fits refuse complex, bool, NaN, empty and wrongly shaped mark arrays."""
    marks = [[-0.06, 0.0], [0.06, 0.0]]
    refused(lambda: fn(bad, marks))
    refused(lambda: fn(marks, bad))


@FUZZ
@given(panel=hnp.arrays(np.float64, (2, 2), elements=reals),
       mask=hnp.arrays(np.float64, (2, 2), elements=reals))
def test_misalignment_of_any_finite_marks(panel, mask):
    """Any finite pairs give a finite correction or a MisalignmentError (coincident marks)."""
    outcome(lambda: misalignment(panel, mask))
    outcome(lambda: misalignment_fit(panel, mask))
    outcome(lambda: misalignment_paper(panel, mask))


# -- plant parameters and the plant ----------------------------------------------------------------
_FIELDS = [f.name for f in dataclasses.fields(PlantParams) if f.name not in ("powered",
                                                                            "friction_scale")]


@FUZZ
@given(field=st.sampled_from(_FIELDS), bad=st.one_of(not_finite_real,
                                                     st.floats(max_value=-1e-300)))
def test_plant_params_fields_are_typed_and_checked(field, bad):
    """Each PlantParams field refuses strings, None, bools, complex, NaN/inf and negatives."""
    refused(lambda: PlantParams(**{field: bad}))


def test_plant_params_store_floats():
    """PlantParams stores numpy numbers as floats and refuses strings (the issue's example)."""
    p = PlantParams(platform_mass=np.float32(8.0), force_limit=np.int64(150),
                    friction_scale=np.ones(4), powered=np.array([True, True, True, False]))
    assert type(p.platform_mass) is float and type(p.force_limit) is float
    assert p.friction_scale == (1.0, 1.0, 1.0, 1.0) and p.powered[3] is False
    with pytest.raises(ParameterError, match="platform_mass"):
        PlantParams(platform_mass="8.0")
    with pytest.raises(ParameterError, match="friction_scale"):
        PlantParams(friction_scale=(1, 1, 1, True))


@pytest.fixture(scope="module")
def plant():
    from visalign_opt.sim.plant import StagePlant

    return StagePlant()


@FUZZ
@given(u=bad_array((4,), scale=10.0), dt=st.one_of(not_positive, st.floats(0.0101, 1e12)))
def test_plant_step_refuses_bad_commands_and_periods(plant, u, dt):
    """StagePlant.step refuses bad forces, and any dt that is not in (0, 10 ms]: no hang."""
    refused(lambda: plant.step(u))
    refused(lambda: plant.step(np.zeros(4), dt))


def test_plant_step_issue_cases(plant):
    """A dt of 1e6 s is refused at once; complex forces are not truncated."""
    from visalign_opt.sim.plant import MAX_DT

    with pytest.raises(ParameterError, match="dt"):
        plant.step(np.zeros(4), 1e6)
    refused(lambda: plant.step(np.array([1j, 0, 0, 0])))
    assert plant.step(np.zeros(4), MAX_DT).t > 0


@FEW
@given(u=hnp.arrays(np.float64, 4, elements=st.floats(-1e300, 1e300)),
       dt=st.floats(1e-6, 1e-2))
def test_plant_step_with_any_finite_force(plant, u, dt):
    """Any finite force and period give a finite state (forces saturate) or a library error."""
    plant.reset()
    outcome(lambda: plant.step(u, dt))


# -- the renderer, cameras, calibration ----------------------------------------------------------
_RENDER_BAD = {
    "background": st.one_of(not_finite_real.filter(lambda v: v is not None),
                            st.floats(max_value=-1e-9), st.floats(min_value=1e4 + 1)),
    "noise_sigma": st.one_of(not_positive.filter(lambda v: v != 0), st.floats(1e3 + 1, 1e300)),
    "blur_sigma": st.one_of(not_finite_real, st.floats(max_value=-1e-9)),
    "vignetting": st.one_of(not_finite_real, st.floats(max_value=-1e-9), st.floats(min_value=1)),
    "dust": st.one_of(st.floats(), st.text(max_size=2), st.integers(max_value=-1)),
    "rng": not_seed,
    "cross_angle": not_finite_real,
    "circle": bad_array((2,), scale=100.0).filter(lambda v: v is not None),
    "shape": st.one_of(st.tuples(st.integers(-5, 0), st.integers(1, 5)),
                       st.tuples(st.floats(0.1, 9.9).filter(lambda v: v != int(v)),
                                 st.just(5)), not_real.filter(lambda v: not isinstance(v, list))),
}


@FUZZ
@given(data=st.data(), option=st.sampled_from(sorted(_RENDER_BAD)))
def test_render_marks_refuses_bad_options(data, option):
    """render_marks refuses each bad option (NaN background no longer gives a NaN image)."""
    from visalign_opt.vision import MarkSpec, render_marks

    bad = data.draw(_RENDER_BAD[option])
    kwargs = {"circle": (30.0, 30.0), "shape": (48, 64), option: bad}
    refused(lambda: render_marks(MarkSpec.paper().scaled(0.2), **kwargs))


@FUZZ
@given(poses=bad_array((None, 3)))
def test_calibration_refuses_bad_poses(poses):
    """calibrate_camera refuses bad pose arrays, including empty ones."""
    from visalign_opt.vision import calibrate_camera

    refused(lambda: calibrate_camera(poses, np.zeros((2, 2))))


@FEW
@given(pixels=hnp.arrays(np.float64, (6, 2), elements=st.one_of(
    st.floats(-1e9, 1e9), st.just(math.nan))))
def test_calibration_with_any_pixels(pixels):
    """Any pixels (NaN rows skipped) give a finite calibration or a CalibrationError."""
    from visalign_opt.vision import calibrate_camera

    poses = np.array([[0, 0, 0], [1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-3], [1e-4, 1e-4, 0],
                      [-1e-4, 0, -1e-3]])
    outcome(lambda: calibrate_camera(poses, pixels))


# -- scenarios, the loop, sweeps and outputs -------------------------------------------------------
@FUZZ
@given(field=st.sampled_from(["dx", "dy", "dphi", "h_scale", "friction_scale", "backlash",
                              "camera_noise_scale", "qp_preload", "seed"]),
       bad=not_finite_real)
def test_scenario_fields_are_checked(field, bad):
    """Scenario refuses strings, None, bools, complex and NaN/inf in its fields."""
    from visalign_opt.scenarios import Scenario

    refused(lambda: Scenario(**{field: bad}))


@FUZZ
@given(n=st.one_of(st.integers(max_value=-1), st.floats(), st.text(max_size=2), st.none()),
       seed=not_seed)
def test_random_scenarios_checks_count_and_seed(n, seed):
    """random_scenarios(-5) and negative seeds are library errors, not an empty list or numpy's."""
    from visalign_opt.scenarios import random_scenarios

    refused(lambda: random_scenarios(n))
    refused(lambda: random_scenarios(1, seed))


@pytest.fixture(scope="module")
def setup():
    from visalign_opt.scenarios import Scenario, build_setup

    return build_setup(Scenario(), "pid4")


_ALIGN_BAD = {
    "final_hold": st.one_of(not_finite_real, st.floats(max_value=-1e-9), st.floats(61, 1e300)),
    "coarse_fraction": st.one_of(not_positive, st.floats(min_value=1.0001)),
    "settle_timeout": st.one_of(not_positive, st.floats(61, 1e300)),
    "max_cycles": st.one_of(st.integers(max_value=0), st.integers(min_value=1001), st.floats(),
                            st.text(max_size=2), st.booleans()),
    "dt": not_positive.filter(lambda v: v is not None),  # None: the controller's period
    "tolerance": st.one_of(st.floats(), st.text(max_size=2), st.tuples(st.floats())),
    "strict": st.one_of(st.integers(), st.text(max_size=2), st.none()),
    "detector": st.one_of(st.integers(), st.text(max_size=2), st.lists(st.integers(),
                                                                      max_size=3)),
}


@FUZZ
@given(data=st.data(), option=st.sampled_from(sorted(_ALIGN_BAD)))
def test_align_refuses_bad_arguments_before_the_first_look(setup, data, option):
    """The loop checks every argument first: final_hold=nan/inf, coarse_fraction=nan are refused."""
    from visalign_opt.loop import align

    bad = data.draw(_ALIGN_BAD[option])
    t0 = setup.plant.state.t
    refused(lambda: align(setup.plant, setup.scene, setup.controller, setup.plan,
                          **{option: bad}))
    assert setup.plant.state.t == t0  # nothing ran


@FEW
@given(n_jobs=st.one_of(st.just(0), st.floats(), st.text(max_size=2), st.booleans()),
       backend=st.text(min_size=1, max_size=6).filter(
           lambda b: b not in ("loky", "threading", "sequential", "multiprocessing")))
def test_run_sweep_checks_workers_and_backend(tmp_path_factory, n_jobs, backend):
    """n_jobs = 0 and an unknown backend are library errors, not joblib's ValueError."""
    from visalign_opt.sweep import run_sweep

    path = tmp_path_factory.mktemp("sweep") / "r.jsonl"
    refused(lambda: run_sweep(abs, [1], ["a"], results_path=path, n_jobs=n_jobs,
                              progress=False))
    refused(lambda: run_sweep(abs, [1], ["a"], results_path=path, backend=backend,
                              progress=False))
    assert not path.exists()


@pytest.mark.parametrize("kind", ["folder", "parent is a file", "empty", "not a path"])
def test_output_paths_are_checked_before_writing(tmp_path, kind):
    """write_json, write_image, run_sweep and write_report refuse unwritable paths cleanly."""
    from visalign_opt.reporting import write_json
    from visalign_opt.sweep import run_sweep
    from visalign_opt.vision.imageio import write_image

    blocker = tmp_path / "file"
    blocker.write_text("x")
    path = {"folder": tmp_path, "parent is a file": blocker / "out.png", "empty": "",
            "not a path": 5}[kind]
    refused(lambda: write_image(path, np.zeros((4, 4), np.uint8)))
    refused(lambda: run_sweep(abs, [1], ["a"], results_path=path, progress=False))
    if kind != "empty":  # write_json("") writes nothing, by design
        refused(lambda: write_json(path, {"a": 1}))
    assert blocker.read_text() == "x"


@FEW
@given(real=any_float)
def test_seeds_are_checked_everywhere(real):
    """A negative or non-integer seed is a library error in the renderer, scene and scenario."""
    from visalign_opt.scenarios import Scenario
    from visalign_opt.sim.scene import Scene
    from visalign_opt.vision import MarkSpec, render_marks

    for bad in (-1, real):
        refused(lambda bad=bad: render_marks(MarkSpec(), rng=bad))
        refused(lambda bad=bad: Scene(rng=bad))
        refused(lambda bad=bad: Scenario(seed=bad))


# -- every other public entry point: one table, one property ---------------------------------------
def _entries():
    """(name, call(**kwargs), valid kwargs, {argument: strategy of bad values})."""
    from visalign_opt.loop import Tolerance
    from visalign_opt.metrics import summarise
    from visalign_opt.reporting import markdown_table, summary_us, time_calls
    from visalign_opt.scenarios import (
        LoopTuning,
        Scenario,
        build_setup,
        make_controller,
        marks_in_view,
        plant_params,
        recipe,
        sweep_task,
    )
    from visalign_opt.sim.mujoco_model import build_mjcf
    from visalign_opt.sim.plant import StagePlant
    from visalign_opt.sim.scene import Scene
    from visalign_opt.stage import Limb, grubler_mobility, task_inertia
    from visalign_opt.sweep import load_results
    from visalign_opt.vision import Camera, MarkDetection, MarkSpec, coverage, overlap_case
    from visalign_opt.vision.render import illumination

    not_none = not_finite_real.filter(lambda v: v is not None)
    not_int = st.one_of(st.floats(), st.text(max_size=2), st.booleans(), st.none())
    not_text = st.one_of(st.integers(), st.floats(), st.none(), st.lists(st.text(), max_size=2))
    objects = st.one_of(st.none(), st.integers(), st.text(max_size=3), st.dictionaries(
        st.text(max_size=2), st.integers(), max_size=2))
    spec = MarkSpec.paper()
    scene = Scene(rng=0)
    plant = StagePlant()
    cam = Camera()
    return [
        ("Scene", Scene, {"rng": 0}, {"fps": not_positive, "noise_sigma": not_finite_real,
                                      "marks": bad_array((None, 2), scale=0.1),
                                      "cameras": st.one_of(st.integers(), st.text(min_size=1)),
                                      "render_options": st.one_of(
                                          st.integers(), st.dictionaries(
                                              st.sampled_from(["colour", "size"]),
                                              st.integers(), min_size=1)),
                                      "rng": not_seed, "spec": objects}),
        ("Scene.capture", scene.capture, {"source": Pose2D()},
         {"source": objects, "t": not_none}),
        ("coverage", coverage, {"spec": spec, "circle": (5.0, 5.0), "shape": (20, 20)},
         {"spec": objects, "circle": bad_array((2,), scale=10.0).filter(lambda v: v is not None),
          "cross_angle": not_finite_real}),
        ("illumination", illumination, {"shape": (20, 20)},
         {"shape": bad_array((2,), scale=10.0), "vignetting": not_finite_real}),
        ("overlap_case", overlap_case, {"spec": spec, "circle": (0.0, 0.0), "cross": (9.0, 0.0)},
         {"spec": objects, "cross_angle": not_finite_real,
          "cross": bad_array((2,)).filter(lambda v: v is not None)}),
        ("Camera", Camera, {}, {"position": bad_array((2,)), "rotation": not_finite_real,
                                "pixel_pitch": not_positive, "flip_y": objects}),
        ("Camera.to_stage", cam.to_stage, {"px": (1.0, 2.0)}, {"px": bad_array((2,), (None, 2))}),
        ("Limb", Limb, {"base": [0.0, 0.0], "axis": [1.0, 0.0], "attach": [0.0, 0.1]},
         {"base": bad_array((2,)), "axis": bad_array((2,)), "name": not_text}),
        ("grubler_mobility", grubler_mobility, {"n_links": 10, "n_joints": 12,
                                                "joint_freedoms": 12},
         {"n_links": not_int, "dim": not_int}),
        ("task_inertia", task_inertia, {"stage": STAGE, "params": PlantParams(),
                                        "pose": Pose2D()},
         {"stage": objects, "params": objects, "pose": bad_array((3,))}),
        ("build_mjcf", build_mjcf, {}, {"timestep": not_positive, "stage": objects.filter(
            lambda v: v is not None), "params": objects.filter(lambda v: v is not None)}),
        ("StagePlant", StagePlant, {}, {"substep": not_positive.filter(lambda v: v is not None),
                                        "rng": not_seed, "params": objects.filter(
                                            lambda v: v is not None)}),
        ("StagePlant.reset", plant.reset, {}, {"pose": objects.filter(lambda v: v is not None),
                                               "carriage": bad_array((4,)).filter(
                                                   lambda v: v is not None)}),
        ("MarkSpec", MarkSpec, {}, {"ring_outer_radius": not_positive, "cross_width":
                                    not_positive, "pixel_pitch": not_positive,
                                    "polarity": not_text}),
        ("MarkSpec.scaled", spec.scaled, {"factor": 1.0}, {"factor": not_positive}),
        ("MarkDetection", MarkDetection, {"circle": None, "cross": None, "cross_angle": None,
                                          "status": "no_marks", "method": "paper"},
         {"circle": st.one_of(st.tuples(not_none, st.floats()), st.text(min_size=1)),
          "status": st.text(max_size=4)}),
        ("Tolerance", Tolerance, {}, {"xy": not_positive, "phi": not_positive}),
        ("LoopTuning", LoopTuning, {}, {"final_hold": not_finite_real,
                                        "qp_rest_window": not_positive, "tolerance": objects}),
        ("Scenario.from_dict", Scenario.from_dict, {"data": {}},
         {"data": st.one_of(objects.filter(lambda v: not isinstance(v, dict) or v),
                            st.dictionaries(st.sampled_from(["dx", "seed", "name"]),
                                            not_none, min_size=1))}),
        ("sweep_task", sweep_task, {"item": ({}, "qp4")},
         {"item": st.one_of(objects, st.tuples(objects, st.text(max_size=3)))}),
        ("summarise", summarise, {"rows": []},
         {"rows": st.one_of(objects.filter(lambda v: v is not None and v != {}), st.lists(
             st.fixed_dictionaries({"controller": st.just("qp4"), "success": objects}),
             min_size=1, max_size=2))}),
        ("markdown_table", markdown_table, {"rows": [], "columns": ["a"]},
         {"rows": st.one_of(st.integers(), st.lists(st.integers(), min_size=1)),
          "columns": st.one_of(st.integers(), st.lists(st.integers(), min_size=1))}),
        ("time_calls", time_calls, {"fn": lambda: None, "repeats": 1},
         {"fn": objects, "repeats": st.one_of(not_int, st.integers(max_value=0))}),
        ("summary_us", summary_us, {"samples_s": [1e-6]},
         {"samples_s": bad_array((None,))}),
        ("make_controller", make_controller, {"name": "pid4", "stage": STAGE,
                                              "params": PlantParams(), "dt": 1e-3},
         {"name": not_text, "dt": st.one_of(not_positive, st.floats(0.011, 1e9)),
          "preload": not_finite_real}),
        ("build_setup", build_setup, {"scenario": Scenario(), "controller": "pid4"},
         {"scenario": objects, "dt": st.one_of(not_positive.filter(lambda v: v is not None),
                                               st.floats(0.011, 1e9))}),
        ("plant_params", plant_params, {"scenario": Scenario(), "controller": "qp4"},
         {"scenario": objects, "controller": not_text}),
        ("marks_in_view", marks_in_view, {"scenario": Scenario()},
         {"scenario": objects, "marks": bad_array((None, 2)).filter(lambda v: v is not None)}),
        ("recipe", recipe, {"name": "qp4"}, {"name": not_text}),
        ("load_results", load_results, {"path": "none.jsonl"},
         {"path": st.one_of(st.integers(), st.none(), st.just(""), st.lists(st.text()))}),
    ]


ENTRIES = _entries()


@settings(FUZZ, max_examples=300)
@given(data=st.data(), index=st.integers(0, len(ENTRIES) - 1))
def test_every_public_entry_refuses_bad_arguments(data, index):
    """Each public constructor and function refuses each bad argument with a library error."""
    name, fn, valid, bad = ENTRIES[index]
    slot = data.draw(st.sampled_from(sorted(bad)), label=f"{name} argument")
    value = data.draw(bad[slot], label=slot)
    refused(lambda: fn(**{**valid, slot: value}))
