"""Tests of the camera model (px <-> m) and of calibration from known stage moves."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visalign_opt.exceptions import CalibrationError, InputError, ParameterError
from visalign_opt.vision import (
    NOMINAL,
    Camera,
    MarkSpec,
    calibrate_camera,
    calibrate_cameras,
    detect_marks,
    render_marks,
)


def test_image_centre_maps_to_position():
    """The image centre pixel maps to the camera position."""
    cam = Camera(position=(0.06, -0.002), rotation=0.3)
    assert np.allclose(cam.to_stage((319.5, 239.5)), (0.06, -0.002), atol=1e-15)


def test_round_trip_and_shapes():
    """to_pixel inverts to_stage for single points and (N, 2) arrays."""
    rng = np.random.default_rng(0)
    cam = Camera(position=(-0.06, 0.001), rotation=-0.02, pixel_pitch=9.8e-6)
    px = rng.uniform(0, 640, size=(20, 2))
    m = cam.to_stage(px)
    assert m.shape == (20, 2)
    assert np.allclose(cam.to_pixel(m), px, atol=1e-9)
    assert cam.to_stage(px[0]).shape == (2,)


def test_axes_orientation():
    """With flip_y, +x pixels are +x stage and +y pixels (down) are -y stage; the pitch scales."""
    cam = Camera(pixel_pitch=10e-6)
    d = cam.to_stage([[320.5, 239.5], [319.5, 240.5]]) - cam.to_stage((319.5, 239.5))
    assert np.allclose(d, [[10e-6, 0.0], [0.0, -10e-6]], atol=1e-15)
    cam = Camera(pixel_pitch=10e-6, flip_y=False, rotation=math.pi / 2)
    d = cam.to_stage((320.5, 239.5)) - cam.to_stage((319.5, 239.5))
    assert np.allclose(d, [0.0, 10e-6], atol=1e-15)


def test_camera_rejects_bad_parameters():
    """Bad pitch, shape or points raise the library's errors."""
    with pytest.raises(ParameterError):
        Camera(pixel_pitch=0)
    with pytest.raises(InputError):
        Camera(shape=(0, 5))
    with pytest.raises(InputError):
        Camera().to_stage([[1.0, 2.0, 3.0]])


def _moves(home=(0.06, 0.0)):
    """A 5x5 grid of translations (±1.5 mm x ±1 mm) at five rotations (up to ±1.5°).

    Each translation is offset by the swing of the rotation so the mark stays in view.
    """
    out = []
    c = np.array(home)
    for phi in np.deg2rad([-1.5, -0.75, 0.0, 0.75, 1.5]):
        rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        swing = rot @ c - c
        for dx in np.linspace(-1.5e-3, 1.5e-3, 5):
            for dy in np.linspace(-1e-3, 1e-3, 5):
                out.append((dx - swing[0], dy - swing[1], phi))
    return np.array(out)


def _observe(cam, mark_home, poses, rng, sigma_px):
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    pts = np.column_stack([poses[:, 0] + c * mark_home[0] - s * mark_home[1],
                           poses[:, 1] + s * mark_home[0] + c * mark_home[1]])
    return cam.to_pixel(pts) + rng.normal(0, sigma_px, size=(len(poses), 2))


def test_calibration_recovers_exact_camera_without_noise():
    """Noise-free observations give the camera and the mark position to round-off."""
    true = Camera(position=(0.0601, 0.0003), rotation=0.004, pixel_pitch=10.05e-6)
    home = np.array([0.06, 0.0])
    poses = _moves(home)
    px = _observe(true, home, poses, np.random.default_rng(0), 0.0)
    assert np.all((px > 0) & (px < [640, 480]))
    cal = calibrate_camera(poses, px)
    assert np.allclose(cal.camera.position, true.position, atol=1e-12)
    assert cal.camera.rotation == pytest.approx(true.rotation, abs=1e-12)
    assert cal.camera.pixel_pitch == pytest.approx(true.pixel_pitch, rel=1e-10)
    assert np.allclose(cal.mark_home, home, atol=1e-12)
    assert cal.residual_rms < 1e-12


def test_calibration_within_tolerance_with_pixel_noise_two_cameras():
    """With 0.005 px centre noise both cameras come within 1 µm and 20 µrad."""
    rng = np.random.default_rng(1)
    cams = [Camera(position=(-0.0599, 0.0002), rotation=-0.003, pixel_pitch=9.97e-6),
            Camera(position=(0.0602, -0.0001), rotation=0.002, pixel_pitch=10.02e-6)]
    homes = [np.array([-0.06, 0.0]), np.array([0.06, 0.0])]
    pix, poses = [], []
    for c, h in zip(cams, homes, strict=True):
        poses.append(_moves(h))
        pix.append(_observe(c, h, poses[-1], rng, 0.005))
        assert np.all((pix[-1] > 0) & (pix[-1] < [640, 480]))
    cals = [calibrate_camera(q, p) for q, p in zip(poses, pix, strict=True)]
    both = calibrate_cameras(poses[0], [pix[0], pix[0]])
    assert both[0] == both[1] == cals[0]
    for cal, cam in zip(cals, cams, strict=True):
        assert np.hypot(*np.subtract(cal.camera.position, cam.position)) < 1e-6
        assert abs(cal.camera.rotation - cam.rotation) < 20e-6
        assert cal.residual_rms == pytest.approx(0.005 * 10e-6 * math.sqrt(2), rel=0.3)


def test_known_mark_home_needs_no_rotation():
    """Pure translations suffice when the mark's home position is given."""
    true = Camera(position=(0.0601, 0.0003), rotation=0.004)
    poses = _moves()[_moves()[:, 2] == 0]
    px = _observe(true, (0.06, 0.0), poses, np.random.default_rng(2), 0.0)
    cal = calibrate_camera(poses, px, mark_home=(0.06, 0.0))
    assert np.allclose(cal.camera.position, true.position, atol=1e-12)
    with pytest.raises(CalibrationError):
        calibrate_camera(poses, px)  # translations only: camera and mark not separable


def test_calibration_skips_nan_rows_and_rejects_too_few():
    """Frames without a detection (NaN) are skipped; too few frames raise CalibrationError."""
    true = Camera(position=(0.0601, 0.0003))
    poses = _moves()
    px = _observe(true, (0.06, 0.0), poses, np.random.default_rng(3), 0.0)
    px[::2] = np.nan
    cal = calibrate_camera(poses, px)
    assert cal.n_images == len(poses) // 2
    with pytest.raises(CalibrationError):
        calibrate_camera(poses[:1], px[1:2])


def test_calibration_from_rendered_images():
    """Ring centres detected in rendered noisy frames calibrate within 1 µm and 20 µrad."""
    rng = np.random.default_rng(4)
    true = Camera(position=(0.0601, 0.0002), rotation=0.0025, pixel_pitch=10e-6)
    home = np.array([0.06, 0.0])
    poses = _moves(home)
    pix = _observe(true, home, poses, rng, 0.0)
    spec = MarkSpec.paper()
    found = []
    for p in pix:
        img, _ = render_marks(spec, circle=p, rng=rng, **NOMINAL)
        det = detect_marks(img, spec)
        assert det.status == "cross_missing"  # only the ring is in these frames
        found.append(det.circle)
    cal = calibrate_camera(poses, np.array(found))
    assert np.hypot(*np.subtract(cal.camera.position, true.position)) < 1e-6
    assert abs(cal.camera.rotation - true.rotation) < 20e-6
    assert cal.camera.pixel_pitch == pytest.approx(true.pixel_pitch, rel=1e-4)
    assert cal.residual_rms < 0.05 * 10e-6
