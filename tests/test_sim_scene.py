"""Scene: mark geometry, rendered frames against hand-computed positions, frame timing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visalign_opt import InputError, ParameterError, Pose2D, misalignment
from visalign_opt.sim import Scene, StagePlant
from visalign_opt.vision import Camera, MarkSpec

PANEL = Pose2D(30e-6, -12e-6, 2e-4)


def hand_pixel(point: tuple[float, float], centre: tuple[float, float]) -> tuple[float, float]:
    """Stage point [m] to pixel (x, y) of a default camera (10 µm/px, y flipped) at ``centre``."""
    return (319.5 + (point[0] - centre[0]) / 10e-6, 239.5 - (point[1] - centre[1]) / 10e-6)


def test_truth_centres_match_hand_computed_mark_positions():
    """Ring centres follow R(φ)m + t, crosses the panel offset, seen through each camera."""
    scene = Scene(panel_offset=PANEL, noise_sigma=0.0, rng=0)
    pose = Pose2D(-40e-6, 25e-6, -3e-4)
    cap = scene.capture(pose)
    for cam_x, truth in zip((-0.06, 0.06), cap.truth, strict=True):
        c, s = math.cos(pose.phi), math.sin(pose.phi)
        ring = (c * cam_x + pose.x, s * cam_x + pose.y)
        cp, sp = math.cos(PANEL.phi), math.sin(PANEL.phi)
        cross = (cp * cam_x + PANEL.x, sp * cam_x + PANEL.y)
        np.testing.assert_allclose(truth.circle, hand_pixel(ring, (cam_x, 0.0)), atol=1e-9)
        np.testing.assert_allclose(truth.cross, hand_pixel(cross, (cam_x, 0.0)), atol=1e-9)
        # image y is flipped: a stage angle +a is −a in the image, reduced to [0, π/2)
        assert truth.cross_angle == pytest.approx((-PANEL.phi) % (math.pi / 2), abs=1e-12)


def test_true_misalignment_agrees_with_the_rigid_fit_and_aligns_the_marks():
    """true_misalignment equals misalignment(panel, mask, centre = platform).

    Applied, it puts every ring on its cross.
    """
    scene = Scene(panel_offset=PANEL)
    pose = Pose2D(0.4e-3, -0.2e-3, 1.5e-3)
    corr = scene.true_misalignment(pose)
    fit = misalignment(scene.panel_marks, scene.mask_marks(pose), center=(pose.x, pose.y))
    np.testing.assert_allclose(corr.as_array(), fit.as_array(), atol=1e-12)
    moved = Pose2D(pose.x + corr.x, pose.y + corr.y, pose.phi + corr.phi)
    np.testing.assert_allclose(scene.mask_marks(moved), scene.panel_marks, atol=1e-15)


def test_image_darkness_centroid_matches_the_marks():
    """Without noise, blur and illumination, the darkness centroid is the marks' mean centre.

    The mean is area-weighted over the (separate) ring and cross centres of the frame.
    """
    spec = MarkSpec.paper()
    scene = Scene(panel_offset=Pose2D(1.7e-3, 0.3e-3, 0.0), noise_sigma=0.0,
                  render_options={"blur_sigma": 0.0}, rng=0)
    cap = scene.capture(Pose2D(-0.5e-3, 0.0, 0.0))
    image = cap.images[0].astype(float)
    dark = 200.0 - image  # background 200, dark marks at 40
    rows, cols = np.indices(image.shape)
    centroid = np.array([(dark * cols).sum(), (dark * rows).sum()]) / dark.sum()
    truth = cap.truth[0]
    a_ring, a_cross = spec.ring_area, spec.cross_area
    expected = (a_ring * np.array(truth.circle) + a_cross * np.array(truth.cross)) / (
        a_ring + a_cross)
    assert truth.case == "separate"
    np.testing.assert_allclose(centroid, expected, atol=0.02)  # 8-bit rounding of edges
    assert dark.sum() / 160.0 == pytest.approx(a_ring + a_cross, rel=2e-3)


def test_noise_level_is_as_configured():
    """The background of a frame without illumination effects has the configured noise σ."""
    scene = Scene(noise_sigma=5.0, render_options={"blur_sigma": 0.0}, rng=3)
    image = scene.capture(Pose2D()).images[1].astype(float)
    patch = image[:80, :120]  # far from the marks
    assert patch.std() == pytest.approx(math.sqrt(25.0 + 1.0 / 12.0), rel=0.05)
    assert patch.mean() == pytest.approx(200.0, abs=0.3)


def test_frame_timing_waits_for_the_next_frame_and_one_period():
    """At 15 fps a request at t = 10 ms waits to 66.7 ms, frames ready one period later."""
    scene = Scene(fps=15.0, noise_sigma=0.0)
    plant = StagePlant()
    for _ in range(10):
        state = plant.step(np.zeros(4))
    cap = scene.capture(state)
    assert cap.t_exposure == pytest.approx(1.0 / 15.0)
    assert cap.t_frame == pytest.approx((1.0 / 15.0 - 0.010) + 1.0 / 15.0)
    assert scene.capture(Pose2D()).t_frame == pytest.approx(1.0 / 15.0)
    assert scene.next_frame_time(2.0 / 15.0) == pytest.approx(2.0 / 15.0)
    assert Scene(fps=30.0).capture(Pose2D(), t=0.05).t_frame == pytest.approx(
        (2.0 / 30.0 - 0.05) + 1.0 / 30.0)


def test_camera_pitch_rescales_the_marks():
    """A camera with half the pixel pitch sees the ring twice as large."""
    scene = Scene(cameras=[Camera((-0.06, 0.0), pixel_pitch=5e-6, shape=(960, 1280)),
                           Camera((0.06, 0.0))], noise_sigma=0.0,
                  render_options={"blur_sigma": 0.0}, panel_offset=Pose2D(2.4e-3, 0, 0))
    cap = scene.capture(Pose2D())
    darkness = [float((200.0 - im.astype(float)).sum()) for im in cap.images]
    assert darkness[0] / darkness[1] == pytest.approx(4.0, rel=5e-3)


def test_bad_scene_arguments_are_rejected():
    """``fps`` ≤ 0, a camera count that does not match the marks and a non-pose raise."""
    with pytest.raises(ParameterError, match="fps"):
        Scene(fps=0.0)
    with pytest.raises(ParameterError, match="camera"):
        Scene(cameras=[Camera()])
    with pytest.raises(InputError):
        Scene().capture("home")
    with pytest.raises(InputError, match="marks"):
        Scene(marks=[1.0, 2.0])


@pytest.mark.parametrize("pose", [Pose2D(), Pose2D(-0.5e-3, 0.3e-3, 1e-3)])
def test_misalignment_measured_from_the_frames_matches_the_truth(pose):
    """Detection and a rigid fit about the platform centre recover true_misalignment.

    Marks detected in both frames give the correction to 0.3 µm and 5 µrad.
    """
    from visalign_opt.vision import detect_marks

    scene = Scene(panel_offset=PANEL, rng=5)
    cap = scene.capture(pose)
    mask, panel = [], []
    for cam, image in zip(scene.cameras, cap.images, strict=True):
        det = detect_marks(image, scene.spec)
        mask.append(cam.to_stage(det.circle))
        panel.append(cam.to_stage(det.cross))
    measured = misalignment(np.array(panel), np.array(mask), center=(pose.x, pose.y))
    true = scene.true_misalignment(pose)
    assert abs(measured.x - true.x) < 0.3e-6 and abs(measured.y - true.y) < 0.3e-6
    assert abs(measured.phi - true.phi) < 5e-6


def test_illumination_jitter_changes_the_gradient_between_frames():
    """With jitter the background brightness ratio across a frame differs frame to frame.

    Without it two frames of the same pose have the same noise-free illumination.
    """
    opts = {"gradient": (0.2, 0.0), "blur_sigma": 0.0}

    def edge_ratio(scene: Scene) -> float:
        image = scene.capture(Pose2D()).images[0].astype(float)
        return float(image[:, -20:].mean() / image[:, :20].mean())

    fixed = Scene(noise_sigma=0.0, render_options=opts, rng=1)
    assert edge_ratio(fixed) == pytest.approx(edge_ratio(fixed), abs=1e-12)
    # a 0.2 gradient over the width makes the right edge ~ (1.1 / 0.9) brighter than the left
    assert edge_ratio(fixed) == pytest.approx(1.1 / 0.9, rel=0.02)
    jittery = Scene(noise_sigma=0.0, render_options=opts, illumination_jitter=0.05, rng=1)
    ratios = [edge_ratio(jittery) for _ in range(4)]
    assert np.ptp(ratios) > 0.02
    with pytest.raises(ParameterError, match="illumination_jitter"):
        Scene(illumination_jitter=-0.1)
