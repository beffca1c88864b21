"""Property-based fuzzing of the vision front end: random frames, odd marks, corrupt files."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fuzzing import FEW, FUZZ, outcome, refused
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from visalign_opt import InputError, ParameterError
from visalign_opt.vision import METHODS, MarkSpec, detect_marks, read_image, render_marks

#: small marks on small frames keep every method fast (ring radius 30 px, cross 30 px)
SPEC = MarkSpec.paper().scaled(0.3)
SHAPE = (150, 200)
FAST_METHODS = tuple(m for m in METHODS if m != "ncc_rot")  # ncc_rot: 90 templates a frame

grey_dtypes = st.sampled_from([np.uint8, np.uint16, np.float32, np.float64])


def _elements(dtype: type) -> st.SearchStrategy:
    if np.dtype(dtype).kind == "u":
        return st.integers(0, np.iinfo(dtype).max)
    big = float(np.float32(1e30))  # representable in float32 and float64
    return st.floats(-big, big, width=32 if dtype is np.float32 else 64)


random_images = grey_dtypes.flatmap(lambda dt: hnp.arrays(
    dt, st.tuples(st.integers(1, 90), st.integers(1, 90)), elements=_elements(dt)))


@FUZZ
@given(image=random_images, method=st.sampled_from(FAST_METHODS))
def test_random_arrays_never_give_ok(image, method):
    """On noise, constant, tiny or extreme-valued frames a detector says why, never "ok"."""
    det, _ = outcome(lambda: detect_marks(image, SPEC, method=method))
    assert det is not None and not det.ok, det


@FUZZ
@given(image=st.one_of(
    hnp.arrays(st.sampled_from([np.bool_, np.int16, np.int64, np.complex64, np.float16]),
               (20, 20)),
    hnp.arrays(np.uint8, st.tuples(st.integers(1, 20), st.integers(1, 20),
                                   st.sampled_from([1, 3, 4]))),
    hnp.arrays(np.uint8, st.sampled_from([(0, 5), (5, 0), (0, 0), (7,), ()])),
    st.lists(st.lists(st.integers(0, 255), min_size=3, max_size=3), min_size=3, max_size=3),
    st.none(), st.text(max_size=3)))
def test_non_images_are_refused(image):
    """Colour stacks, bool/int16/complex arrays, empty arrays and lists are an InputError."""
    err = refused(lambda: detect_marks(image, SPEC))
    assert isinstance(err, InputError)


def _room(centre: tuple[float, float] | None, reach: float) -> float:
    """How far the mark's extent stays inside the frame [px] (negative: cut; None: -inf)."""
    if centre is None:
        return -math.inf
    h, w = SHAPE
    x, y = centre
    return min(x, w - 1 - x, y, h - 1 - y) - reach


anywhere = st.tuples(st.floats(-40, 240), st.floats(-40, 190))
inside = st.tuples(st.floats(35, 165), st.floats(35, 115))  # mostly whole marks


@settings(FUZZ, max_examples=150)
@given(ring=st.one_of(st.none(), anywhere, inside), cross=st.one_of(st.none(), anywhere, inside),
       angle=st.floats(0, math.pi), method=st.sampled_from(FAST_METHODS),
       dtype=grey_dtypes, noise=st.floats(0, 12), seed=st.integers(0, 2**16))
def test_ok_only_with_both_marks_whole_and_found_where_they_are(ring, cross, angle, method,
                                                                dtype, noise, seed):
    """A detector says "ok" only when both marks are whole in view, with centres near truth."""
    image, truth = render_marks(SPEC, circle=ring, cross=cross, cross_angle=angle,
                                shape=SHAPE, noise_sigma=noise, dtype=dtype, rng=seed)
    det, _ = outcome(lambda: detect_marks(image, SPEC, method=method))
    if not det.ok:
        return
    # a coarse baseline's own accuracy on these small rings: Hough ~0.15 r at worst
    tol = 0.2 * SPEC.ring_outer_radius if method == "hough" else 3.0
    marks = [("circle", SPEC.ring_outer_radius)]
    if method != "hough":  # the Hough baseline finds the ring only
        marks.append(("cross", SPEC.cross_extent))
    for key, reach in marks:
        room = _room(getattr(truth, key), reach)
        assert room > -2.0, (key, truth, det)  # not cut (a mark touching the border may be)
        if room > 2.0:  # clearly inside: found where it is
            assert math.dist(getattr(det, key), getattr(truth, key)) < tol, (key, truth, det)


@FEW
@given(ring=st.tuples(st.floats(-20, 20), st.floats(40, 110)), side=st.sampled_from("lrtb"))
def test_marks_cut_by_the_border_are_not_ok(ring, side):
    """A ring whose centre is within its radius of the border is never reported "ok"."""
    h, w = SHAPE
    x, y = ring
    centre = {"l": (x, y), "r": (w - 1 - x, y), "t": (y, x), "b": (y, h - 1 - x)}[side]
    image, _ = render_marks(SPEC, circle=centre, cross=(100.0, 75.0), shape=SHAPE,
                            noise_sigma=3.0, rng=1)
    for method in FAST_METHODS:
        det, _ = outcome(lambda m=method: detect_marks(image, SPEC, method=m))
        assert not det.ok, (method, centre, det)


@FUZZ
@given(outer=st.floats(0.5, 80), width_frac=st.floats(0.01, 0.99),
       length=st.floats(0.5, 120), cross_frac=st.floats(0.01, 0.99),
       method=st.sampled_from(FAST_METHODS))
def test_any_mark_geometry_gives_a_detector_or_a_parameter_error(outer, width_frac, length,
                                                                cross_frac, method):
    """Tiny or huge marks: a ParameterError when a method cannot work with them, or a result."""
    spec = MarkSpec(outer, outer * width_frac, length, length * cross_frac)
    image, _ = render_marks(spec, circle=(60.0, 60.0), cross=(140.0, 60.0), shape=(120, 200),
                            noise_sigma=2.0, rng=0)
    det, err = outcome(lambda: detect_marks(image, spec, method=method))
    assert err is None or isinstance(err, ParameterError)


@FUZZ
@given(data=st.binary(max_size=400), suffix=st.sampled_from([".png", ".tif", ".tiff", ".bmp"]),
       header=st.sampled_from([b"", b"\x89PNG\r\n\x1a\n", b"II*\x00", b"MM\x00*", b"BM"]))
def test_corrupt_files_are_an_input_error(tmp_path_factory, data, suffix, header):
    """Random bytes behind an image suffix or header are an InputError or a valid grey image."""
    path = tmp_path_factory.mktemp("img") / f"f{suffix}"
    path.write_bytes(header + data)
    img, err = outcome(lambda: read_image(path))
    if err is None:
        assert img.ndim == 2 and img.dtype in (np.uint8, np.uint16, np.float32)
    else:
        assert isinstance(err, InputError)


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_colour_and_deep_files_read_as_grey(tmp_path, channels, dtype):
    """Grey, BGR and BGRA PNGs of 8 or 16 bit are read as one grey image (alpha dropped)."""
    import cv2

    frame, _ = render_marks(SPEC, circle=(60.0, 60.0), cross=(140.0, 75.0), shape=SHAPE,
                            dtype=dtype, rng=0)
    stack = frame if channels == 1 else np.dstack([frame] * channels)
    path = tmp_path / "f.png"
    assert cv2.imwrite(str(path), stack)
    img = read_image(path)
    assert img.shape == SHAPE and img.dtype == dtype
    assert detect_marks(img, SPEC).ok
