"""Synthetic camera frames of the ring and cross marks, with ground truth.

Marks are drawn by exact area coverage: each pixel's value is the fraction of its square
covered by the mark, computed in closed form for the ring (difference of two discs) and by
polygon clipping for the cross, only in a thin window around each edge (pixels farther than
half a pixel diagonal from every edge are fully in or out). Then, in this order: the mark
levels, dust, the illumination field (gradient and vignetting, multiplicative), Gaussian blur,
Gaussian noise and quantisation.

Grey levels are given on the 8-bit scale (0..255) whatever the output dtype: uint16 frames are
the same levels times 257, float frames the levels divided by 255 (not quantised).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from .._validate import as_array, finite, in_range, integer
from .._validate import rng as as_rng
from ..exceptions import InputError, ParameterError
from ._coverage import _cross_window, _ring_window, _window
from .marks import MarkSpec
from .preprocess import ACCEPTED_DTYPE_NAMES, ACCEPTED_DTYPES

#: largest frame side :func:`render_marks` draws [px]
MAX_SIDE = 8192
#: ranges of the rendering options (beyond them the frame is not a camera image: negative
#: light, noise or blur larger than the frame, levels that overflow the output)
MAX_LEVEL = 1e4  # grey levels (8-bit scale)
MAX_NOISE = 1e3  # grey levels (8-bit scale)
MAX_BLUR = 100.0  # px
MAX_DUST = 10_000

#: keyword presets for :func:`render_marks` (the benchmark's nominal and harsh conditions)
NOMINAL = {"gradient": (0.25, 0.10), "vignetting": 0.10, "blur_sigma": 1.0, "noise_sigma": 6.0}
HARSH = {"gradient": (0.60, 0.25), "vignetting": 0.25, "blur_sigma": 1.3, "noise_sigma": 10.0}


@dataclass(frozen=True)
class RenderTruth:
    """Ground truth of a rendered frame.

    Attributes:
        circle: true ring centre (x, y) [px], or None when the ring was not drawn.
        cross: true cross centre (x, y) [px], or None when the cross was not drawn.
        cross_angle: true cross angle [rad], reduced to [0, π/2).
        case: ``"separate"``, ``"in_hole"``, ``"touching"`` or ``"single"`` (one mark only)
            or ``"none"``.
        shape: image shape (H, W).
    """

    circle: tuple[float, float] | None
    cross: tuple[float, float] | None
    cross_angle: float
    case: str
    shape: tuple[int, int]


def coverage(spec: MarkSpec, *, circle: tuple[float, float] | None = None,
             cross: tuple[float, float] | None = None, cross_angle: float = 0.0,
             shape: tuple[int, int] = (480, 640)) -> tuple[np.ndarray, np.ndarray]:
    """Exact area coverage of each pixel by the ring and by the cross.

    Args:
        spec: the marks' geometry.
        circle: ring centre (x, y) [px] or None.
        cross: cross centre (x, y) [px] or None.
        cross_angle: cross rotation [rad], counter-clockwise on screen is negative y (image
            axes: x right, y down; the first bar points along (cos a, sin a)).
        shape: (H, W) of the frame.

    Returns:
        (ring, cross) float64 arrays of shape ``shape`` with values in [0, 1].
    """
    spec = _spec(spec)
    shape = _shape(shape)
    ang = _angle(cross_angle)
    ring = np.zeros(shape)
    crs = np.zeros(shape)
    if circle is not None:
        c = _point(circle, "circle")
        win = _window(c, spec.ring_outer_radius + 1.0, shape)
        if win is not None:
            i0, i1, j0, j1 = win
            _ring_window(ring[i0:i1, j0:j1], i0, j0, c[0], c[1], spec.ring_inner_radius,
                         spec.ring_outer_radius)
    if cross is not None:
        c = _point(cross, "cross")
        win = _window(c, spec.cross_extent + 1.0, shape)
        if win is not None:
            i0, i1, j0, j1 = win
            _cross_window(crs[i0:i1, j0:j1], i0, j0, c[0], c[1], ang, 0.5 * spec.cross_length,
                          0.5 * spec.cross_width)
    return ring, crs


def illumination(shape: tuple[int, int], gradient: float | tuple[float, float] = 0.0,
                 vignetting: float = 0.0) -> np.ndarray:
    """Multiplicative illumination field, 1 at the frame centre.

    Args:
        shape: (H, W).
        gradient: relative change of brightness across the full width (and height, when a pair
            (gx, gy) is given); 0.3 means the right edge is 30 % brighter than the left.
        vignetting: relative fall-off at the frame corners (quadratic in the radius).

    Returns:
        float32 array of shape ``shape``.

    Raises:
        ParameterError: a gradient with ``|gx|`` + ``|gy|`` >= 2 (the field would turn negative at a
            corner) or not finite, or ``vignetting`` outside [0, 1).
        InputError: a ``shape`` that is not two positive integers up to :data:`MAX_SIDE`.
    """
    shape = _shape(shape)
    gx, gy = _gradient(gradient)
    return _illumination(shape, gx, gy, _vignetting(vignetting))


def _gradient(gradient: Any) -> tuple[float, float]:
    """(gx, gy) of a scalar or pair gradient, with ``|gx|`` + ``|gy|`` < 2."""
    if isinstance(gradient, list | tuple | np.ndarray) and np.ndim(gradient) != 0:
        try:
            g = as_array(gradient, "gradient", (2,))
        except InputError as err:
            raise ParameterError(str(err), name="gradient", value=gradient) from None
        gx, gy = float(g[0]), float(g[1])
    else:
        gx, gy = finite(gradient, "gradient"), 0.0
    if not abs(gx) + abs(gy) < 2.0:
        raise ParameterError(f"gradient must have |gx| + |gy| < 2 (positive illumination "
                             f"everywhere), got {gradient!r}", name="gradient", value=gradient)
    return gx, gy


def _vignetting(vignetting: Any) -> float:
    return in_range(vignetting, "vignetting", 0.0, 1.0, hi_open=True)


@functools.lru_cache(maxsize=16)
def _illumination(shape: tuple[int, int], gx: float, gy: float, vignetting: float) -> np.ndarray:
    h, w = shape
    x = (np.arange(w, dtype=np.float32) - 0.5 * (w - 1)) / w
    y = (np.arange(h, dtype=np.float32) - 0.5 * (h - 1)) / h
    field = 1.0 + gx * x[None, :] + gy * y[:, None]
    if vignetting:
        r2 = (x[None, :] ** 2 * w * w + y[:, None] ** 2 * h * h) / (0.25 * (w * w + h * h))
        field = field * (1.0 - vignetting * r2)
    out = np.ascontiguousarray(field, dtype=np.float32)
    out.flags.writeable = False
    return out


def render_marks(
    spec: MarkSpec,
    *,
    circle: tuple[float, float] | None = None,
    cross: tuple[float, float] | None = None,
    cross_angle: float = 0.0,
    shape: tuple[int, int] = (480, 640),
    gradient: float | tuple[float, float] = 0.0,
    vignetting: float = 0.0,
    blur_sigma: float = 1.0,
    noise_sigma: float = 0.0,
    dust: int = 0,
    dtype: Any = np.uint8,
    rng: np.random.Generator | int | None = None,
    background: float | None = None,
    foreground: float | None = None,
) -> tuple[np.ndarray, RenderTruth]:
    """Render one camera frame of the marks.

    Args:
        spec: marks' geometry and polarity.
        circle: ring centre (x, y) [px], or None for no ring.
        cross: cross centre (x, y) [px], or None for no cross.
        cross_angle: cross angle [rad] (first bar along (cos a, sin a) in image axes).
        shape: (H, W) [px].
        gradient: illumination gradient, see :func:`illumination`.
        vignetting: illumination fall-off at the corners, see :func:`illumination`.
        blur_sigma: Gaussian optical blur [px] (0 for none).
        noise_sigma: additive Gaussian noise [8-bit grey levels].
        dust: number of small soft dark blobs scattered over the frame.
        dtype: uint8, uint16, float32 or float64 (see the module docstring for scales).
        rng: a Generator or seed for the noise and dust (a fresh one when None).
        background: background level [8-bit grey levels]; default 200 (dark marks) or 40.
        foreground: mark level [8-bit grey levels]; default 40 (dark marks) or 200.

    Returns:
        (image, truth): the frame, shape ``shape`` and the requested dtype, and its
        :class:`RenderTruth`.

    Raises:
        InputError: a bad ``shape`` (two positive integers up to :data:`MAX_SIDE`), ``dtype``,
            mark centre or ``cross_angle``.
        ParameterError: an option outside its range: ``blur_sigma`` in [0, :data:`MAX_BLUR`],
            ``noise_sigma`` in [0, :data:`MAX_NOISE`], ``vignetting`` in [0, 1), ``gradient``
            with ``|gx|`` + ``|gy|`` < 2, ``dust`` an integer in [0, :data:`MAX_DUST`], levels in
            [0, :data:`MAX_LEVEL`], ``rng`` a Generator or a seed >= 0.
    """
    spec = _spec(spec)
    shape = _shape(shape)
    try:
        dt = None if dtype is None else np.dtype(dtype)  # np.dtype(None) would be float64
    except (TypeError, ValueError):
        dt = None
    if dt is None or dt.type not in ACCEPTED_DTYPES:
        raise InputError(f"dtype must be {ACCEPTED_DTYPE_NAMES}, got {dtype!r}", name="dtype")
    blur_sigma = in_range(blur_sigma, "blur_sigma", 0.0, MAX_BLUR)
    noise_sigma = in_range(noise_sigma, "noise_sigma", 0.0, MAX_NOISE)
    vignetting = _vignetting(vignetting)
    gx, gy = _gradient(gradient)
    dust = integer(dust, "dust", minimum=0, maximum=MAX_DUST)
    rng = as_rng(rng, "rng")
    bg = ((200.0 if spec.dark else 40.0) if background is None
          else in_range(background, "background", 0.0, MAX_LEVEL))
    fg = ((40.0 if spec.dark else 200.0) if foreground is None
          else in_range(foreground, "foreground", 0.0, MAX_LEVEL))

    ring, crs = coverage(spec, circle=circle, cross=cross, cross_angle=cross_angle, shape=shape)
    union = ring + crs - ring * crs  # exact except at the few pixels crossed by both edges
    img = np.float32(fg - bg) * union.astype(np.float32) + np.float32(bg)
    if dust:
        img *= _dust_field(shape, int(dust), rng)
    if gx or gy or vignetting:
        img *= illumination(shape, gradient, vignetting)
    if blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma, borderType=cv2.BORDER_REPLICATE)
    if noise_sigma > 0:
        img += np.float32(noise_sigma) * rng.standard_normal(size=shape, dtype=np.float32)
    truth = RenderTruth(
        circle=None if circle is None else _point(circle, "circle"),
        cross=None if cross is None else _point(cross, "cross"),
        cross_angle=_angle(cross_angle) % (0.5 * math.pi),
        case=overlap_case(spec, circle, cross, cross_angle),
        shape=shape,
    )
    return _quantise(img, dt), truth


def overlap_case(spec: MarkSpec, circle: tuple[float, float] | None,
                 cross: tuple[float, float] | None, cross_angle: float = 0.0) -> str:
    """Which of the three overlap cases a ring and a cross are in.

    Returns:
        ``"separate"`` (the cross lies outside the ring's outer disc), ``"in_hole"`` (the
        cross lies inside the hole), ``"touching"`` (the cross meets the ring band),
        ``"single"`` when only one mark is given, ``"none"`` when neither.
    """
    spec = _spec(spec)
    if circle is None or cross is None:
        return "none" if circle is None and cross is None else "single"
    c = np.array(_point(circle, "circle"))
    p = np.array(_point(cross, "cross"))
    cross_angle = _angle(cross_angle)
    ca, sa = math.cos(cross_angle), math.sin(cross_angle)
    hl, hw = 0.5 * spec.cross_length, 0.5 * spec.cross_width
    d = c - p
    u, v = d[0] * ca + d[1] * sa, -d[0] * sa + d[1] * ca
    # distance from the ring centre to each bar (rectangles in the cross frame)
    near = min(math.hypot(max(abs(u) - hl, 0.0), max(abs(v) - hw, 0.0)),
               math.hypot(max(abs(u) - hw, 0.0), max(abs(v) - hl, 0.0)))
    corners = [(sl * hl, sw * hw) for sl in (-1, 1) for sw in (-1, 1)]
    corners += [(b, a) for a, b in corners]
    far = max(math.hypot(u - cu, v - cv) for cu, cv in corners)
    if far < spec.ring_inner_radius:
        return "in_hole"
    if near > spec.ring_outer_radius:
        return "separate"
    return "touching"


def _dust_field(shape: tuple[int, int], n: int, rng: np.random.Generator) -> np.ndarray:
    """A multiplicative field with ``n`` soft dark blobs of radius 1.5-4 px."""
    h, w = shape
    field = np.ones(shape, dtype=np.float32)
    for _ in range(n):
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        rad = rng.uniform(1.5, 4.0)
        depth = rng.uniform(0.3, 0.8)
        win = _window((x, y), 3 * rad, shape)
        if win is None:
            continue
        i0, i1, j0, j1 = win
        yy, xx = np.mgrid[i0:i1, j0:j1]
        blob = np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * (0.6 * rad) ** 2))
        field[i0:i1, j0:j1] *= (1.0 - depth * blob).astype(np.float32)
    return field


def _quantise(img: np.ndarray, dt: np.dtype) -> np.ndarray:
    if dt == np.uint8:
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)
    if dt == np.uint16:
        return np.clip(np.rint(img * 257.0), 0, 65535).astype(np.uint16)
    return (img / 255.0).astype(dt)


def _shape(shape: Any) -> tuple[int, int]:
    arr = as_array(shape, "shape", (2,))
    if np.any(arr < 1) or np.any(arr != np.round(arr)) or np.any(arr > MAX_SIDE):
        raise InputError(f"shape must be two positive integers up to {MAX_SIDE}, got "
                         f"{shape!r}", name="shape")
    return int(arr[0]), int(arr[1])


def _spec(spec: Any) -> MarkSpec:
    if not isinstance(spec, MarkSpec):
        raise ParameterError(f"spec must be a MarkSpec, got {type(spec).__name__}", name="spec",
                             value=spec)
    return spec


def _angle(value: Any, name: str = "cross_angle") -> float:
    try:
        return finite(value, name)
    except ParameterError as err:
        raise InputError(str(err), name=name) from None


def _point(p: Any, name: str) -> tuple[float, float]:
    arr = as_array(p, name, (2,))
    return float(arr[0]), float(arr[1])
