"""Tests of detect_marks: accuracy against renderer ground truth, Fig. 10 branches, statuses."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visalign_opt.exceptions import InputError, MarkNotFound, ParameterError, VisalignError
from visalign_opt.vision import (
    HARSH,
    METHODS,
    NOMINAL,
    STATUSES,
    MarkSpec,
    Status,
    detect_marks,
    render_marks,
)
from visalign_opt.vision.methods import REGISTRY

SPEC = MarkSpec.paper()
LAYOUTS = {
    "separate": ((180.3, 230.6), (470.8, 250.2)),
    "in_hole": ((320.4, 240.7), (332.1, 228.9)),
    "touching": ((250.2, 240.3), (355.6, 262.4)),
}


def _err(a, b):
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _angle_err(a, b):
    return abs((a - b + math.pi / 4) % (math.pi / 2) - math.pi / 4)


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_subpixel_matches_ground_truth(layout):
    """Sub-pixel centres and angle agree with the renderer's truth in every overlap case."""
    rng = np.random.default_rng(7)
    circle, cross = LAYOUTS[layout]
    for k in range(4):
        jitter = rng.uniform(-0.5, 0.5, 2)
        angle = math.radians(rng.uniform(-3, 3) + 30 * k)
        img, truth = render_marks(SPEC, circle=np.add(circle, jitter), cross=cross,
                                  cross_angle=angle, rng=rng, **NOMINAL)
        assert truth.case == layout
        det = detect_marks(img, SPEC)
        assert det.ok, det.message
        assert _err(det.circle, truth.circle) < 0.05
        assert _err(det.cross, truth.cross) < 0.06
        assert math.degrees(_angle_err(det.cross_angle, truth.cross_angle)) < 0.1
        assert 0 <= det.cross_angle < math.pi / 2
        assert det.circle_radii == pytest.approx((100, 80), abs=0.1)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
def test_dtypes_give_the_same_answer(dtype):
    """uint8, uint16 and float32 frames of one scene give centres within 0.05 px of truth."""
    img, truth = render_marks(SPEC, circle=(200.2, 240.9), cross=(460.4, 230.3),
                              cross_angle=0.2, rng=3, dtype=dtype, **NOMINAL)
    for method, tol in (("subpixel", 0.05), ("paper", 1.0)):
        det = detect_marks(img, SPEC, method=method)
        assert det.ok and det.method == method
        assert _err(det.circle, truth.circle) < tol and _err(det.cross, truth.cross) < tol


def test_harsh_conditions_and_dust():
    """Noise σ 10, strong gradient, blur 1.3 and dust still give < 0.08 px."""
    img, truth = render_marks(SPEC, circle=(210.7, 250.1), cross=(470.3, 220.8),
                              cross_angle=0.7, rng=11, dust=8, **HARSH)
    det = detect_marks(img, SPEC)
    assert det.ok, det.message
    assert _err(det.circle, truth.circle) < 0.08 and _err(det.cross, truth.cross) < 0.08


@pytest.mark.parametrize("layout", ["separate", "touching"])
def test_half_size_marks(layout):
    """Marks half the paper's size (10-px strokes) are found within 0.05 px."""
    spec = MarkSpec(ring_outer_radius=50, ring_width=10, cross_length=50, cross_width=10)
    cross = (400.6, 230.1) if layout == "separate" else (255.2, 250.3)
    img, truth = render_marks(spec, circle=(200.3, 240.2), cross=cross, cross_angle=0.3,
                              rng=1, **NOMINAL)
    assert truth.case == layout
    det = detect_marks(img, spec)
    assert det.ok, det.message
    assert _err(det.circle, truth.circle) < 0.05 and _err(det.cross, truth.cross) < 0.05


def test_bright_polarity():
    """Bright marks on a dark background are found when the spec says so."""
    spec = MarkSpec(polarity="bright")
    img, truth = render_marks(spec, circle=(200.5, 240.5), cross=(450.5, 250.5),
                              cross_angle=0.1, rng=2, **NOMINAL)
    det = detect_marks(img, spec)
    assert det.ok, det.message
    assert _err(det.circle, truth.circle) < 0.05 and _err(det.cross, truth.cross) < 0.05


def test_subpixel_beats_paper_centroid_under_gradient():
    """With an illumination gradient the edge fit is > 10x closer than the binary centroid."""
    rng = np.random.default_rng(5)
    e_sub, e_pap = [], []
    for _ in range(4):
        img, truth = render_marks(SPEC, circle=(200 + rng.uniform(), 240 + rng.uniform()),
                                  cross=(470.0, 240.0), rng=rng, **NOMINAL)
        e_sub.append(_err(detect_marks(img, SPEC).circle, truth.circle))
        e_pap.append(_err(detect_marks(img, SPEC, method="paper").circle, truth.circle))
    assert np.sqrt(np.mean(np.square(e_pap))) > 10 * np.sqrt(np.mean(np.square(e_sub)))


# --- Fig. 10 branches -------------------------------------------------------------------


@pytest.mark.parametrize("method", ["paper", "subpixel"])
def test_branch_zero_labels_recapture(method):
    """A blank frame takes the 0-label branch: re-capture, status no_marks."""
    img, _ = render_marks(SPEC, rng=0, **NOMINAL)
    det = detect_marks(img, SPEC, method=method)
    assert det.status == "no_marks" and det.branch[-1] == "recapture"
    assert det.circle is None and det.cross is None


@pytest.mark.parametrize("method", ["paper", "subpixel"])
def test_branch_two_labels(method):
    """Separate marks take the 2-label branch."""
    img, _ = render_marks(SPEC, circle=(200, 240), cross=(460, 240), rng=0, **NOMINAL)
    det = detect_marks(img, SPEC, method=method)
    assert det.ok and det.branch == ("labels=2", "two_labels") + (
        ("centroids",) if method == "paper" else ())


@pytest.mark.parametrize("method", ["paper", "subpixel"])
def test_branch_more_labels_drop_small(method):
    """Extra small blobs take the >2-label branch: small areas are dropped, marks found."""
    img, truth = render_marks(SPEC, circle=(200, 240), cross=(460, 240), rng=0,
                              blur_sigma=1.0, noise_sigma=3.0)
    img[30:46, 560:576] = 20  # two dark specks, small against the marks
    img[420:436, 40:58] = 20
    det = detect_marks(img, SPEC, method=method)
    assert det.ok and "drop_small" in det.branch and "two_labels" in det.branch
    assert det.branch[0] == "labels=4"
    assert _err(det.circle, truth.circle) < 1.0


@pytest.mark.parametrize(("method", "step"), [("paper", "gtm"), ("subpixel", "split")])
def test_branch_one_label_template_split(method, step):
    """Touching marks take the 1-label branch and are split by template matching."""
    img, truth = render_marks(SPEC, circle=(250, 240), cross=(352.3, 250.6),
                              cross_angle=0.3, rng=0, **NOMINAL)
    det = detect_marks(img, SPEC, method=method)
    assert det.ok, det.message
    assert det.branch[:2] == ("labels=1", "one_label") and det.branch[-1] == step
    tol = 4.0 if method == "paper" else 0.06
    assert _err(det.circle, truth.circle) < tol and _err(det.cross, truth.cross) < tol


def test_branch_one_label_unexplained_is_ambiguous():
    """One mark-sized blob that is neither mark (a scratch, a square frame) gives no centre."""
    scratch = np.full((480, 640), 200, np.uint8)
    scratch[230:250, 150:450] = 40
    frame = np.full((480, 640), 200, np.uint8)
    frame[130:350, 210:430] = 40
    frame[150:330, 230:410] = 200
    for method in ("paper", "subpixel"):
        det = detect_marks(scratch, SPEC, method=method)
        assert det.status == "ambiguous" and det.circle is None and det.cross is None
        det = detect_marks(frame, SPEC, method=method)
        assert det.status in ("ambiguous", "one_label_split") and det.circle is None


# --- statuses and errors ------------------------------------------------------------------


def test_missing_marks_statuses():
    """Only the ring -> cross_missing (ring still reported); only the cross -> circle_missing."""
    img, truth = render_marks(SPEC, circle=(300.3, 240.6), rng=1, **NOMINAL)
    det = detect_marks(img, SPEC)
    assert det.status == "cross_missing" and det.cross is None
    assert _err(det.circle, truth.circle) < 0.05
    img, truth = render_marks(SPEC, cross=(300.2, 240.7), cross_angle=0.5, rng=1, **NOMINAL)
    det = detect_marks(img, SPEC)
    assert det.status == "circle_missing" and det.circle is None
    assert _err(det.cross, truth.cross) < 0.05
    with pytest.raises(MarkNotFound):
        detect_marks(img, SPEC, strict=True)


@pytest.mark.parametrize("method", ["paper", "subpixel"])
def test_mark_cut_by_border_is_out_of_fov(method):
    """A ring cut by the image border gives out_of_fov, and strict raises MarkNotFound."""
    img, _ = render_marks(SPEC, circle=(40, 240), cross=(400, 240), rng=1, **NOMINAL)
    det = detect_marks(img, SPEC, method=method)
    assert det.status == "out_of_fov"
    with pytest.raises(MarkNotFound) as info:
        detect_marks(img, SPEC, method=method, strict=True)
    assert info.value.status == "out_of_fov" and info.value.detection.status == "out_of_fov"


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
def test_constant_image_no_marks(dtype):
    """A constant frame of any accepted dtype gives no_marks; strict raises MarkNotFound."""
    img = np.full((480, 640), 100, dtype=dtype)
    for method in ("subpixel", "paper", "ncc", "hough"):
        assert detect_marks(img, SPEC, method=method).status == "no_marks"
    with pytest.raises(MarkNotFound):
        detect_marks(img, SPEC, strict=True)


@pytest.mark.parametrize("bad", [
    np.zeros((480, 640), np.int32),
    np.zeros((480, 640), bool),
    np.zeros((480, 640, 3), np.uint8),
    np.zeros((0, 640), np.uint8),
    np.full((48, 64), np.nan, np.float32),
    [[1, 2], [3, 4]],
])
def test_bad_input_raises_input_error(bad):
    """Wrong dtype, ndim, empty, non-finite or non-array input raises InputError."""
    with pytest.raises(InputError):
        detect_marks(bad, SPEC)


def test_bad_method_and_options():
    """An unknown method, option, option value or a non-MarkSpec spec raises ParameterError."""
    img = np.zeros((48, 64), np.uint8)
    with pytest.raises(ParameterError):
        detect_marks(img, SPEC, method="magic")
    with pytest.raises(ParameterError):
        detect_marks(img, SPEC, bogus=1)
    with pytest.raises(ParameterError):
        detect_marks(img, SPEC, factor="four")
    with pytest.raises(ParameterError):
        detect_marks(img, "paper")  # the spec, not the method


def test_timings_and_dict():
    """Per-stage timings are reported in ms and the result converts to a plain dict."""
    img, _ = render_marks(SPEC, circle=(200, 240), cross=(460, 240), rng=0, **NOMINAL)
    det = detect_marks(img, SPEC)
    assert {"segment", "label", "refine", "total"} <= set(det.timings)
    assert det.timings["total"] >= det.timings["refine"] > 0
    d = det.to_dict()
    assert d["status"] == "ok" and isinstance(d["branch"], list)


def test_status_is_a_string_enum():
    """Statuses are str-valued enum members: equal to, printed and serialised as the string."""
    det = detect_marks(np.full((480, 640), 100, np.uint8), SPEC)
    assert det.status is Status.NO_MARKS and det.status == "no_marks"
    assert f"{det.status}" == str(det.status) == "no_marks"
    d = det.to_dict()
    assert type(d["status"]) is str and json.loads(json.dumps(d))["status"] == "no_marks"
    assert STATUSES == tuple(s.value for s in Status) and STATUSES[0] == "ok"


def test_method_registry_matches_methods():
    """Every method name has exactly one registered class, named after it, in METHODS order."""
    assert tuple(REGISTRY) == METHODS
    assert all(cls.name == name for name, cls in REGISTRY.items())
    assert len(set(REGISTRY.values())) == len(METHODS)


# --- baselines ----------------------------------------------------------------------------


@pytest.mark.parametrize(("method", "tol"), [("ncc", 0.15), ("ncc_rot", 0.15), ("pc", 1.5),
                                             ("hough", 2.5)])
def test_baselines_find_the_marks(method, tol):
    """Each baseline finds the marks of a clean rotated frame within its accuracy class."""
    img, truth = render_marks(SPEC, circle=(200.4, 240.6), cross=(460.3, 230.8),
                              cross_angle=math.radians(2.0 if method == "ncc" else 37.0),
                              rng=0, **NOMINAL)
    det = detect_marks(img, SPEC, method=method)
    assert det.ok, det.message
    assert _err(det.circle, truth.circle) < tol
    if method == "hough":
        assert det.cross is None
    else:
        assert _err(det.cross, truth.cross) < tol
    if method in ("ncc_rot", "pc"):
        assert math.degrees(_angle_err(det.cross_angle, truth.cross_angle)) < 1.0


# --- fuzz ---------------------------------------------------------------------------------


def _fuzz_images(rng):
    yield rng.normal(128, 40, (480, 640)).clip(0, 255).astype(np.uint8)  # noise
    stripes = np.zeros((480, 640), np.uint8)
    stripes[:, ::25] = 255
    yield stripes
    yield np.tile(((np.arange(640) // 30) % 2 * 200).astype(np.uint8), (480, 1))
    yield np.full((480, 640), 255, np.uint8)  # saturated
    yield np.full((480, 640), 65535, np.uint16)
    yield rng.integers(0, 2, (480, 640)).astype(np.uint8) * 255  # salt and pepper
    yield np.zeros((1, 1), np.uint8)  # tiny
    yield rng.uniform(0, 1, (3, 7)).astype(np.float32)
    yield rng.uniform(-1e30, 1e30, (120, 160))  # huge values
    yield rng.normal(100, 5, (1200, 1600)).astype(np.float32)  # huge frame
    big, _ = render_marks(SPEC, circle=(200, 240), cross=(460, 240), rng=rng, **NOMINAL)
    yield np.where(rng.uniform(size=big.shape) < 0.05, 255, big).astype(np.uint8)
    yield big[::2, ::2].copy()  # marks at the wrong scale
    yield np.clip(big.astype(np.int32) * 3 - 300, 0, 255).astype(np.uint8)  # clipped contrast


@pytest.mark.parametrize("method", ["subpixel", "paper", "ncc", "hough"])
def test_fuzz_never_crashes_nor_returns_nan(method):
    """Arbitrary frames give a status or a library error, never a foreign error nor NaN."""
    rng = np.random.default_rng(2024)
    for img in _fuzz_images(rng):
        try:
            det = detect_marks(img, SPEC, method=method)
        except VisalignError:
            continue
        values = [v for p in (det.circle, det.cross) if p is not None for v in p]
        if det.cross_angle is not None:
            values.append(det.cross_angle)
        assert all(math.isfinite(v) for v in values)
        assert det.status in ("ok", "no_marks", "circle_missing", "cross_missing",
                              "out_of_fov", "ambiguous", "one_label_split")
        if det.ok:
            h, w = img.shape
            for p in (det.circle, det.cross):
                if p is not None:
                    assert 0 <= p[0] <= w - 1 and 0 <= p[1] <= h - 1


@settings(max_examples=40, deadline=None, derandomize=True, database=None)
@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(["noise", "blobs", "bars", "marks"]),
       dtype=st.sampled_from([np.uint8, np.uint16, np.float32]),
       h=st.integers(90, 520), w=st.integers(90, 700))
def test_fuzz_hypothesis_random_scenes(seed, kind, dtype, h, w):
    """Random scenes of any size and dtype.

    Each gives a known status, finite in-frame centres, or a library error.
    """
    rng = np.random.default_rng(seed)
    if kind == "marks":
        img, _ = render_marks(SPEC, circle=(rng.uniform(-50, w + 50), rng.uniform(-50, h + 50)),
                              cross=(rng.uniform(0, w), rng.uniform(0, h)),
                              cross_angle=rng.uniform(0, 2), shape=(h, w), rng=rng,
                              dtype=dtype, **NOMINAL)
    else:
        base = rng.normal(150, 20, (h, w))
        if kind == "blobs":
            for _ in range(rng.integers(1, 12)):
                y, x, r = rng.uniform(0, h), rng.uniform(0, w), rng.uniform(3, 120)
                yy, xx = np.ogrid[:h, :w]
                base[(yy - y) ** 2 + (xx - x) ** 2 < r * r] = rng.uniform(0, 255)
        elif kind == "bars":
            for _ in range(rng.integers(1, 8)):
                x0, ww = int(rng.uniform(0, w)), int(rng.uniform(2, 40))
                base[:, x0:x0 + ww] = rng.uniform(0, 255)
        scale = {np.uint8: 1.0, np.uint16: 257.0, np.float32: 1 / 255}[dtype]
        img = (np.clip(base, 0, 255) * scale).astype(dtype)
    try:
        det = detect_marks(img, SPEC)
    except VisalignError:
        return
    assert det.status in ("ok", "no_marks", "circle_missing", "cross_missing", "out_of_fov",
                          "ambiguous", "one_label_split")
    for p in (det.circle, det.cross):
        if p is not None:
            assert all(math.isfinite(v) for v in p)
            assert 0 <= p[0] <= w - 1 and 0 <= p[1] <= h - 1
