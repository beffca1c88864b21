"""Recorded runs: read back bit for bit, replayed, able to fail, and driving align again.

What align writes reads back exactly; replay reproduces it and sees a changed frame, pose or
detector; the recorded frames drive align again through a SourceRig.
"""

from __future__ import annotations

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest

from visalign_opt.cli import main
from visalign_opt.exceptions import InputError, ParameterError
from visalign_opt.loop import load_run, replay_run
from visalign_opt.scenarios import align_setup, build_setup
from visalign_opt.vision import SourceRig, detect_marks, write_image
from visalign_opt.vision.sources import Frame
from visalign_opt.worlds import paper_world


def _align(setup, **kwargs):
    return align_setup(setup, **{"keep_images": True, **kwargs})


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A paper-world run on the simulated stage, recorded, with its setup's scenario."""
    path = tmp_path_factory.mktemp("runs") / "paper"
    scenario = paper_world(0)
    result = _align(build_setup(scenario, "qp4"), final_hold=0.3, record=path)
    assert result.success and result.final_look is not None
    return path, result, scenario


def test_the_record_reads_back_bit_for_bit(recorded):
    path, result, _ = recorded
    run = load_run(path)
    looks = [*result.cycles, result.final_look]
    assert [look.index for look in run.looks] == [c.index for c in looks]
    assert [look.after_hold for look in run.looks] == [False] * len(result.cycles) + [True]
    for look, cycle in zip(run.looks, looks, strict=True):
        assert look.pose_estimate == cycle.pose_estimate and look.measured == cycle.measured
        assert look.true == cycle.true and look.target == cycle.target
        for k, image in enumerate(cycle.images):  # lossless: the very pixels captured
            assert np.array_equal(run.image(look, k), image)
        if cycle.traces is not None:
            got = run.traces(look.traces)
            assert all(np.array_equal(getattr(got, f), getattr(cycle.traces, f), equal_nan=True)
                       for f in ("t", "encoders", "q_ref", "u", "internal_force", "qp_time"))
    assert np.array_equal(run.traces("hold").encoders, result.hold.encoders)
    assert run.meta["reason"] == "aligned" and run.fit == build_setup(recorded[2], "qp4").fit


def test_replay_reproduces_detections_and_misalignments(recorded):
    report = replay_run(recorded[0])
    assert report.reproduced and report.detections_reproduced
    assert len(report.looks) == len(recorded[1].cycles) + 1
    assert report.max_misalignment_diff <= 1e-12


def test_replay_sees_a_changed_frame_and_a_changed_pose(recorded, tmp_path):
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(recorded[0], copy)
    run = load_run(copy)
    frame = copy / run.looks[0].frames[1]
    image = cv2.imread(str(frame), cv2.IMREAD_UNCHANGED)
    write_image(frame, np.roll(image, 1, axis=1))  # the second camera's marks 1 px right
    meta = json.loads((copy / "run.json").read_text())
    meta["looks"][1]["pose_estimate"][0] += 1e-9  # the second look's centre 1 nm off
    (copy / "run.json").write_text(json.dumps(meta))
    report = replay_run(copy)
    assert not report.reproduced
    first, second = report.looks[:2]
    assert first.detections_equal == (True, False)
    assert first.centre_diff_px == pytest.approx(1.0, abs=0.02)
    # ring and cross moved together: the correction changes only through its centre
    assert first.misalignment_diff > 1e-8
    assert all(second.detections_equal) and 0 < second.misalignment_diff < 1e-6
    assert main(["replay", str(copy)]) == 1


def test_replay_with_another_detector_reports_the_difference(recorded):
    specs = load_run(recorded[0]).specs
    report = replay_run(recorded[0], detector=[
        lambda image, spec=spec: detect_marks(image, spec, method="paper") for spec in specs])
    assert not report.detections_reproduced and "DIFFERS" in report.report()
    # the paper's flow is a few tenths of a pixel off the sub-pixel fit (its benchmark)
    assert all(0.01 < look.centre_diff_px < 2.0 for look in report.looks)
    assert 1e-7 < report.max_misalignment_diff < 1e-4


def test_recorded_frames_drive_align_again_through_a_source_rig(recorded):
    """The same scenario's stage, the recorded frames for cameras: the same run."""
    path, result, scenario = recorded
    setup = build_setup(scenario, "qp4")
    rig = SourceRig(setup.scene.cameras, setup.scene.specs,
                    [path / "frames" / "camera-1", path / "frames" / "camera-2"])
    again = _align(replace(setup, scene=rig), final_hold=0.3)
    assert again.success and again.n_moves == result.n_moves
    for a, b in zip([*again.cycles, again.final_look], [*result.cycles, result.final_look],
                    strict=True):
        assert a.measured == b.measured and a.pose_estimate == b.pose_estimate
        assert a.true is None  # a rig of real frames does not know the truth
    assert "—" in again.report()


def test_a_source_rig_reports_truth_it_is_given_and_runs_dry_clearly(recorded):
    path, _, scenario = recorded
    scene = build_setup(scenario, "qp4").scene
    frames = [Frame(0, 0.0, np.zeros((480, 640), np.uint8), "f0")]
    rig = SourceRig(scene.cameras, scene.specs, [frames, path / "frames" / "camera-2"],
                    truth=scene.true_misalignment)
    pose = scene.target_pose
    assert rig.true_misalignment(pose) == scene.true_misalignment(pose)
    capture = rig.capture(pose)
    assert capture.names == ("f0", "look-00.png") and capture.t_frame >= 0
    with pytest.raises(InputError, match="camera 1: no frame left"):
        rig.capture(pose)
    for bad in (dict(sources=["only one"]), dict(specs=[1, 2]), dict(truth=3),
                dict(sources="ab")):
        args = dict(cameras=scene.cameras, specs=scene.specs,
                    sources=[path / "frames" / "camera-1"] * 2) | bad
        with pytest.raises(ParameterError):
            SourceRig(args.pop("cameras"), args.pop("specs"), args.pop("sources"), **args)
    with pytest.raises(InputError):
        SourceRig(scene.cameras, scene.specs, [path / "missing", path / "frames"])
    with pytest.raises(InputError, match="Frame objects"):
        SourceRig(scene.cameras, scene.specs, [[object()], [object()]])
    rig = SourceRig(scene.cameras, scene.specs, [iter([object()]), iter([object()])])
    with pytest.raises(InputError, match="not a Frame"):
        rig.capture(pose)


def test_bad_records_are_refused_before_the_first_capture(tmp_path):
    setup = build_setup(paper_world(0), "qp4")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    with pytest.raises(InputError, match="not an empty folder"):
        _align(setup, record=tmp_path / "full")
    with pytest.raises(ParameterError, match="keep_images"):
        _align(setup, record=tmp_path / "new", keep_images=False)
    assert setup.plant.state.t == 0.0  # nothing ran


def test_what_is_not_a_recorded_run_is_refused(recorded, tmp_path):
    import shutil

    with pytest.raises(InputError, match="no run.json"):
        load_run(tmp_path)
    for change, match in (({"format": "other"}, "not a visalign-run"),
                          ({"version": 99}, "version 99"), ({"cameras": [{"x": 1}]}, "malformed"),
                          ({"looks": [{"index": 0}]}, "malformed")):
        copy = tmp_path / f"c{len(list(tmp_path.iterdir()))}"
        shutil.copytree(recorded[0], copy)
        meta = json.loads((copy / "run.json").read_text()) | change
        (copy / "run.json").write_text(json.dumps(meta))
        with pytest.raises(InputError, match=match):
            load_run(copy)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "run.json").write_text("{not json")
    with pytest.raises(InputError, match="cannot read"):
        load_run(tmp_path / "bad")
    with pytest.raises(ParameterError):
        replay_run(recorded[0], detector=[detect_marks])
    with pytest.raises(InputError, match="no traces"):
        load_run(recorded[0]).traces("move-99")


def test_the_command_line_records_and_replays(tmp_path, capsys):
    path = tmp_path / "cli-run"
    assert main(["align", "--max-cycles", "3", "--record", str(path)]) == 0
    capsys.readouterr()
    assert main(["replay", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["reproduced"] and out["max_misalignment_diff"] == 0.0
    assert main(["replay", str(tmp_path / "nothing")]) == 2
    assert "not a recorded run" in capsys.readouterr().err
