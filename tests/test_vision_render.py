"""Tests of the synthetic mark renderer: exact coverage, ground truth, conditions, dtypes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visalign_opt.exceptions import InputError, ParameterError
from visalign_opt.vision import MarkSpec, coverage, overlap_case, render_marks

SPEC = MarkSpec.paper()


def _supersampled(spec, circle, cross, angle, shape, s=16):
    """Independent reference: point samples of the analytic marks on an s x s grid per pixel."""
    h, w = shape
    off = (np.arange(s) + 0.5) / s - 0.5
    ring = np.zeros(shape)
    crs = np.zeros(shape)
    for oy in off:
        yy = np.arange(h)[:, None] + oy
        xx = np.arange(w)[None, :] + off[:, None, None]  # (s, 1, w)
        if circle is not None:
            d = np.hypot(xx - circle[0], yy - circle[1])
            ring += np.sum((d <= spec.ring_outer_radius) & (d >= spec.ring_inner_radius), axis=0)
        if cross is not None:
            dx, dy = xx - cross[0], yy - cross[1]
            u = dx * math.cos(angle) + dy * math.sin(angle)
            v = -dx * math.sin(angle) + dy * math.cos(angle)
            hl, hw = spec.cross_length / 2, spec.cross_width / 2
            au, av = np.abs(u), np.abs(v)
            inside = ((au <= hl) & (av <= hw)) | ((au <= hw) & (av <= hl))
            crs += np.sum(inside, axis=0)
    return ring / s**2, crs / s**2


def _centroid(img):
    yy, xx = np.indices(img.shape)
    m = img.sum()
    return np.array([(img * xx).sum() / m, (img * yy).sum() / m])


def test_ring_and_cross_areas_are_exact():
    """Summed coverage equals the analytic areas of the ring band and the cross."""
    ring, crs = coverage(SPEC, circle=(160.37, 140.81), cross=(400.6, 300.2), cross_angle=0.41)
    assert ring.sum() == pytest.approx(SPEC.ring_area, rel=1e-10)
    assert crs.sum() == pytest.approx(SPEC.cross_area, rel=1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_coverage_matches_supersampled_reference(seed):
    """Exact coverage agrees with a 16x16 supersampled render; centroids within 0.002 px."""
    rng = np.random.default_rng(seed)
    spec = MarkSpec(40.0, 8.0, 40.0, 8.0)  # smaller marks keep the reference cheap
    shape = (100, 200)
    circle = (50 + rng.uniform(0, 1), 50 + rng.uniform(0, 1))
    cross = (150 + rng.uniform(0, 1), 50 + rng.uniform(0, 1))
    angle = rng.uniform(0, math.pi / 2)
    ring, crs = coverage(spec, circle=circle, cross=cross, cross_angle=angle, shape=shape)
    ref_r, ref_c = _supersampled(spec, circle, cross, angle, shape)
    assert np.abs(ring - ref_r).max() < 0.1
    assert np.abs(crs - ref_c).max() < 0.1
    for cov, ref, true in ((ring, ref_r, circle), (crs, ref_c, cross)):
        assert np.abs(_centroid(cov) - _centroid(ref)).max() < 0.002
        assert np.abs(_centroid(cov) - np.array(true)).max() < 0.002


def test_coverage_symmetric_under_half_pixel_shift():
    """A ring centred on a pixel corner has a coverage image symmetric under flips."""
    ring, _ = coverage(SPEC, circle=(319.5, 239.5))
    assert np.abs(ring - ring[::-1, :]).max() < 1e-9
    assert np.abs(ring - ring[:, ::-1]).max() < 1e-9
    sub = ring[140:340, 220:420]  # square window centred on the corner: transpose symmetry
    assert np.abs(sub - sub.T).max() < 1e-9


def test_cross_angle_quarter_turn_is_identical():
    """Rotating the cross by π/2 draws the same picture (four-fold symmetry)."""
    _, a = coverage(SPEC, cross=(300.3, 200.7), cross_angle=0.2)
    _, b = coverage(SPEC, cross=(300.3, 200.7), cross_angle=0.2 + math.pi / 2)
    assert np.allclose(a, b, atol=1e-9)


@pytest.mark.parametrize(("cross", "case"), [
    ((450.0, 240.0), "separate"),
    ((215.0, 245.0), "in_hole"),
    ((290.0, 240.0), "touching"),
])
def test_overlap_cases(cross, case):
    """The truth names the overlap case, checked against the geometry of each layout."""
    _, truth = render_marks(SPEC, circle=(200.0, 240.0), cross=cross, blur_sigma=0)
    assert truth.case == case
    assert overlap_case(SPEC, (200.0, 240.0), None) == "single"


def test_mark_levels_and_background():
    """Without blur or noise, fully covered pixels have the mark level, far ones the background."""
    img, truth = render_marks(SPEC, circle=(200.0, 240.0), cross=(450.0, 240.0), blur_sigma=0)
    assert img[240, 110] == 40 and img[240, 450] == 40  # on the band / the cross centre
    assert img[240, 200] == 200 and img[20, 20] == 200  # in the hole / far away
    assert truth.circle == (200.0, 240.0)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
def test_dtypes_share_one_scale(dtype):
    """uint16 frames are the 8-bit levels times 257, float frames the levels over 255."""
    img, _ = render_marks(SPEC, circle=(200.0, 240.0), blur_sigma=0, dtype=dtype)
    assert img.dtype == dtype
    scale = {np.uint8: 1.0, np.uint16: 257.0, np.float32: 1 / 255}[dtype]
    assert float(img[20, 20]) == pytest.approx(200 * scale, rel=1e-6)


def test_noise_is_seeded_and_has_the_requested_sigma():
    """The same seed gives the same frame; the flat background's std is the noise sigma."""
    a, _ = render_marks(SPEC, noise_sigma=6.0, rng=3, dtype=np.float32)
    b, _ = render_marks(SPEC, noise_sigma=6.0, rng=3, dtype=np.float32)
    assert np.array_equal(a, b)
    assert np.std(a * 255.0) == pytest.approx(6.0, rel=0.02)


def test_gradient_and_vignetting_shape_the_background():
    """A positive x gradient brightens the right side; vignetting darkens the corners."""
    img, _ = render_marks(SPEC, gradient=(0.3, 0.0), blur_sigma=0, dtype=np.float32)
    assert img[240, 630] / img[240, 10] == pytest.approx((1 + 0.3 * 0.48) / (1 - 0.3 * 0.48),
                                                         rel=0.01)
    img, _ = render_marks(SPEC, vignetting=0.2, blur_sigma=0, dtype=np.float32)
    assert img[0, 0] == pytest.approx(img[240, 320] * 0.8, rel=0.01)


def test_dust_darkens_some_pixels():
    """Dust blobs darken the background somewhere and nowhere brighten it."""
    img, _ = render_marks(SPEC, dust=10, blur_sigma=0, rng=0, dtype=np.float32)
    assert img.min() < 0.9 * 200 / 255 and img.max() <= 200 / 255 + 1e-6


def test_bad_arguments_raise_library_errors():
    """Bad dtype, shape, blur or centres raise the library's own errors."""
    with pytest.raises(InputError):
        render_marks(SPEC, dtype=np.int32)
    with pytest.raises(InputError):
        render_marks(SPEC, shape=(0, 10))
    with pytest.raises(ParameterError):
        render_marks(SPEC, blur_sigma=-1)
    with pytest.raises(InputError):
        render_marks(SPEC, circle=(np.nan, 2.0))
    with pytest.raises(ParameterError):
        MarkSpec(ring_outer_radius=10, ring_width=20)
