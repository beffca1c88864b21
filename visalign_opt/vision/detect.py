"""``detect_marks``: find the ring (mask) and cross (panel) centres in one frame.

The coarse flow is the paper's (Fig. 10): hat transform, iterative threshold, 3x3 opening and
closing, 8-connected labelling, then by the number of labels:

- 0 labels: re-capture (status ``no_marks``);
- more than 2: drop the small areas (dust, speckle) and decide again;
- 2 labels: one ring and one cross (their centroids for ``method="paper"``);
- 1 label (the marks touch): split it — geometric template matching for ``"paper"``, a
  template correlation on the downsampled label for ``"subpixel"``.

Every label is checked against the mark geometry, so a missing mark, a mark cut by the image
border or an unexplained label gives a status, never a silent wrong centre:

======================  ==========================================================
status                  meaning
======================  ==========================================================
``ok``                  both marks found
``no_marks``            nothing mark-like (blank, constant or noise-only frame)
``circle_missing``      only the cross was found (``cross`` is set)
``cross_missing``       only the ring was found (``circle`` is set)
``out_of_fov``          a mark (or a mark-sized blob) is cut by the image border
``ambiguous``           labels that are not one ring and one cross, or a fit that
                        does not match the mark geometry
``one_label_split``     one label that could not be split into ring and cross
======================  ==========================================================

The ``hough`` baseline finds only the ring (``cross`` is None with status ``ok``).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any, cast

import cv2
import numpy as np

from ..exceptions import MarkNotFound, ParameterError
from . import labeling
from .gtm import TemplateSplitter, gtm_circle, gtm_cross
from .labeling import Blob
from .marks import MarkSpec
from .preprocess import as_float_image, downsample, noise_level, segment
from .subpixel import (
    NO_ZONE,
    CrossRefiner,
    EdgeSampler,
    Illumination,
    RingRefiner,
    cross_angle_moments,
    cross_zone,
    ring_zone,
)

METHODS = ("subpixel", "paper", "ncc", "ncc_rot", "pc", "hough")
STATUSES = ("ok", "no_marks", "circle_missing", "cross_missing", "out_of_fov", "ambiguous",
            "one_label_split")


@dataclass(frozen=True)
class MarkDetection:
    """Result of :func:`detect_marks`.

    Attributes:
        circle: ring (mask mark) centre (x, y) [px], or None.
        cross: cross (panel mark) centre (x, y) [px], or None.
        cross_angle: cross angle [rad] in [0, π/2), or None.
        status: one of :data:`STATUSES`.
        method: the method used.
        branch: the steps of the Fig. 10 flow taken, e.g. ``("labels=3", "drop_small",
            "two_labels")``; empty for the correlation baselines.
        timings: per-stage wall times [ms], with ``"total"``.
        circle_radii: fitted (outer, inner) ring radii [px] (``subpixel`` only), or None.
        message: a human-readable reason when the status is not ``ok``.
    """

    circle: tuple[float, float] | None
    cross: tuple[float, float] | None
    cross_angle: float | None
    status: str
    method: str
    branch: tuple[str, ...] = ()
    timings: dict[str, float] = field(default_factory=dict)
    circle_radii: tuple[float, float] | None = None
    message: str = ""

    @property
    def ok(self) -> bool:
        """True when the status is ``ok``."""
        return self.status == "ok"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        d = asdict(self)
        d["branch"] = list(self.branch)
        return d


class _Timer:
    def __init__(self) -> None:
        self.t0 = self.last = time.perf_counter()
        self.laps: dict[str, float] = {}

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.laps[name] = self.laps.get(name, 0.0) + (now - self.last) * 1e3
        self.last = now

    def done(self) -> dict[str, float]:
        self.laps["total"] = (time.perf_counter() - self.t0) * 1e3
        return self.laps


class _Stop(Exception):
    """Internal: end the flow with a status."""

    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


def _classify(blobs: list[Blob], spec: MarkSpec, branch: list[str]
              ) -> tuple[Blob | None, Blob | None, Blob | None]:
    """Fig. 10 decisions on the label list: (ring blob, cross blob, merged blob).

    Either the merged blob alone, or the ring and/or the cross blob (one of them None when
    only one mark is in view).

    Raises:
        _Stop: with the status when the labels are not one ring and one cross.
    """
    branch.append(f"labels={len(blobs)}")
    if not blobs:
        branch.append("recapture")
        raise _Stop("no_marks", "no labels: re-capture")
    big = labeling.significant(blobs, spec)
    if len(blobs) > 2 or len(big) < len(blobs):
        branch.append("drop_small")
    if not big:
        branch.append("recapture")
        raise _Stop("no_marks", "only small labels: re-capture")
    if len(big) > 2:
        if any(b.at_border for b in big):
            raise _Stop("out_of_fov", f"{len(big)} large labels, some at the border")
        raise _Stop("ambiguous", f"{len(big)} large labels, expected at most 2")
    if len(big) == 2:
        branch.append("two_labels")
        a, b = big
        for ring, crs in ((a, b), (b, a)):
            if labeling.looks_like_ring(ring, spec) and labeling.looks_like_cross(crs, spec):
                if ring.at_border or crs.at_border:
                    raise _Stop("out_of_fov", "a mark touches the image border")
                return ring, crs, None
        if a.at_border or b.at_border:
            raise _Stop("out_of_fov", "a mark-sized label is cut by the image border")
        raise _Stop("ambiguous", "two labels that are not a ring and a cross")
    (b,) = big
    branch.append("one_label")
    if b.at_border:
        raise _Stop("out_of_fov", "the only label is cut by the image border")
    if labeling.looks_like_ring(b, spec):
        return b, None, None
    if labeling.looks_like_cross(b, spec):
        return None, b, None
    if labeling.looks_merged(b, spec):
        return None, None, b
    raise _Stop("ambiguous", "one label that is neither mark nor the two touching")


class MarkDetector:
    """A detector built once for a mark geometry and method, reused frame after frame.

    Args:
        spec: the marks.
        method: one of :data:`METHODS`.
        factor: downsampling factor of the coarse segmentation (``subpixel``); default: the
            narrowest stroke over 5 px, within 1..4 (4 for the paper's 20-px strokes), so the
            3x3 opening of the coarse mask keeps the strokes.
        n_rays: number of rays across the ring (``subpixel``).
    """

    def __init__(self, spec: MarkSpec, method: str = "subpixel", *, factor: int | None = None,
                 n_rays: int = 360) -> None:
        if method not in METHODS:
            raise ParameterError(f"method must be one of {METHODS}, got {method!r}",
                                 name="method", value=method)
        if factor is None:
            factor = max(1, min(4, int(min(spec.ring_width, spec.cross_width) // 5)))
        if not isinstance(factor, int | np.integer) or not 1 <= factor <= 8:
            raise ParameterError(f"factor must be an integer in 1..8, got {factor!r}",
                                 name="factor", value=factor)
        if not isinstance(n_rays, int | np.integer) or n_rays < 36:
            raise ParameterError(f"n_rays must be an integer >= 36, got {n_rays!r}",
                                 name="n_rays", value=n_rays)
        self.spec = spec
        self.method = method
        self.factor = int(factor)
        stroke_px = min(spec.ring_width, spec.cross_width)
        # edge-profile windows and keep-out margins [px], scaled down for thin strokes
        self.halves = (min(6.0, 0.3 * stroke_px), min(3.5, 0.175 * stroke_px))
        self.final_half = min(2.0, 0.2 * stroke_px)
        self.margin = min(5.0, 0.25 * stroke_px)
        self.keep_off = min(3.5, 0.25 * stroke_px)
        stroke = math.sqrt(2.0) * max(spec.ring_width, spec.cross_width)
        if method == "subpixel":
            k = int(math.ceil(stroke / self.factor)) + 2
            k += 1 - k % 2
            self.kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k))
            self.ring = RingRefiner(spec, n_rays=n_rays)
            self.cross = CrossRefiner(spec)
            self.splitter = TemplateSplitter(spec, self.factor)
        elif method == "paper":
            d = 2 * int(math.ceil(max(spec.ring_width, spec.cross_width))) + 1
            self.kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))
        else:
            from .baselines import Baseline

            self.baseline = Baseline(spec, method)

    # ------------------------------------------------------------------------------------
    def detect(self, image: np.ndarray) -> MarkDetection:
        """Detect the marks in ``image`` (see :func:`detect_marks`)."""
        timer = _Timer()
        img = as_float_image(image)
        timer.lap("validate")
        branch: list[str] = []
        try:
            if self.method == "subpixel":
                out = self._subpixel(img, timer, branch)
            elif self.method == "paper":
                # the paper's 8-bit flow: morphology on the integer image is ~6x faster
                raw = image if image.dtype in (np.uint8, np.uint16) else img
                out = self._paper(raw, timer, branch)
            else:
                out = self.baseline.detect(img, timer)
        except _Stop as stop:
            return MarkDetection(None, None, None, stop.status, self.method, tuple(branch),
                                 timer.done(), message=stop.message)
        circle, cross, angle, radii = out
        status, message = "ok", ""
        if circle is None and self.method != "hough":
            status, message = "circle_missing", "only the cross was found"
        elif cross is None and self.method != "hough":
            status, message = "cross_missing", "only the ring was found"
        return MarkDetection(circle, cross, angle, status, self.method, tuple(branch),
                             timer.done(), radii, message)

    # ------------------------------------------------------------------------------------
    def _min_contrast(self, small: np.ndarray) -> float:
        sigma = noise_level(small)
        sample = np.abs(small.ravel()[:: max(1, small.size // 4000)])
        return max(6.0 * sigma, 0.04 * float(np.median(sample)), 1e-12)

    def _too_small(self, img: np.ndarray) -> None:
        if min(img.shape) < self.spec.ring_outer_radius:
            raise _Stop("no_marks", f"image {img.shape} is too small to hold the marks")

    def _paper(self, img: np.ndarray, timer: _Timer, branch: list[str]):
        spec = self.spec
        self._too_small(img)
        mask, _, _ = segment(img, self.kernel, dark=spec.dark,
                             min_contrast=self._min_contrast(img))
        timer.lap("segment")
        labels, blobs = labeling.label(mask)
        timer.lap("label")
        ring, crs, merged = _classify(blobs, spec, branch)
        if merged is None:
            branch.append("centroids")
            return (None if ring is None else ring.centroid,
                    None if crs is None else crs.centroid,
                    None if crs is None else self._paper_angle(labels, crs), None)
        branch.append("gtm")
        sel = labels == merged.index
        x0, y0, w, h = (int(v) for v in merged.bbox)
        c_ring, s_ring = gtm_circle(sel, spec, (x0, y0, w, h))
        ys, xs = np.nonzero(sel)
        cand = np.column_stack([xs, ys])[::4].astype(float)
        c_cross, angle, s_cross = gtm_cross(sel, spec, cand)
        timer.lap("gtm")
        if s_ring < 8 or s_cross < 5:
            raise _Stop("one_label_split",
                        f"template match too weak (ring {s_ring}/8, cross {s_cross}/5)")
        # verification (not in the paper): a dense outline of each found mark must lie on
        # the label, else the 8- and 5-point matches were fooled by the other mark
        if min(self._on_label(sel, c_ring, None), self._on_label(sel, c_cross, angle)) < 0.9:
            raise _Stop("one_label_split", "template match not confirmed by the label")
        return (float(c_ring[0]), float(c_ring[1])), (float(c_cross[0]), float(c_cross[1])), \
            angle, None

    def _on_label(self, sel: np.ndarray, center: np.ndarray, angle: float | None) -> float:
        """Fraction of a dense set of points inside the mark that fall on the label.

        The mark is the ring if ``angle`` is None, else the cross at that angle.
        """
        spec = self.spec
        if angle is None:
            th = np.linspace(0, 2 * math.pi, 64, endpoint=False)
            r = np.array([spec.ring_inner_radius + 4, spec.ring_mid_radius,
                          spec.ring_outer_radius - 4])
            px = center[0] + np.outer(r, np.cos(th)).ravel()
            py = center[1] + np.outer(r, np.sin(th)).ravel()
        else:
            t = np.linspace(-0.5 * spec.cross_length + 4, 0.5 * spec.cross_length - 4, 21)
            c, s = math.cos(angle), math.sin(angle)
            px = center[0] + np.concatenate([t * c, -t * s])
            py = center[1] + np.concatenate([t * s, t * c])
        h, w = sel.shape
        xi, yi = np.rint(px).astype(np.intp), np.rint(py).astype(np.intp)
        ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
        hit = np.zeros(px.size, dtype=bool)
        hit[ok] = sel[yi[ok], xi[ok]]
        return float(hit.mean())

    @staticmethod
    def _paper_angle(labels: np.ndarray, crs: Blob) -> float:
        x0, y0, w, h = (int(v) for v in crs.bbox)
        ys, xs = np.nonzero(labels[y0:y0 + h, x0:x0 + w] == crs.index)
        return cross_angle_moments(xs + float(x0), ys + float(y0))[1]

    # ------------------------------------------------------------------------------------
    def _subpixel(self, img: np.ndarray, timer: _Timer, branch: list[str]):
        spec, f = self.spec, self.factor
        self._too_small(img)
        small = downsample(img, f)
        mask, _, _ = segment(small, self.kernel, dark=spec.dark,
                             min_contrast=self._min_contrast(small), close=False)
        timer.lap("segment")
        labels, blobs = labeling.label(mask, scale=f, algorithm=cv2.CCL_BBDT)
        timer.lap("label")
        ring_b, crs_b, merged = _classify(blobs, spec, branch)
        if merged is None:
            ring_c = None if ring_b is None else np.array(ring_b.centroid)
            cross_c, angle = (None, 0.0) if crs_b is None else self._cross_coarse(labels, crs_b)
        else:
            branch.append("split")
            bb = cast("tuple[int, int, int, int]",  # Blob.bbox has 4 entries
                      tuple(int(round(v / f)) for v in merged.bbox))
            ring_c, cross_c, angle, s_ring, s_cross = self.splitter.split(
                labels, merged.index, bb)
            if s_ring < 0.5 or s_cross < 0.3:
                raise _Stop("one_label_split", f"template split too weak (ring {s_ring:.2f}, "
                                               f"cross {s_cross:.2f})")
        timer.lap("coarse")
        out = self._refine(img, ring_c, cross_c, angle)
        timer.lap("refine")
        return out

    def _cross_coarse(self, labels: np.ndarray, crs: Blob) -> tuple[np.ndarray, float]:
        f = self.factor
        x0, y0, w, h = (int(round(v / f)) for v in crs.bbox)
        ys, xs = np.nonzero(labels[y0:y0 + h, x0:x0 + w] == crs.index)
        c, a = cross_angle_moments((xs + x0) * float(f) + 0.5 * (f - 1),
                                   (ys + y0) * float(f) + 0.5 * (f - 1))
        return c, a

    def _refine(self, img: np.ndarray, ring_c: np.ndarray | None,
                cross_c: np.ndarray | None, angle: float):
        """Edge fits of the marks given (None = that mark is not in view)."""
        spec = self.spec
        sampler = EdgeSampler(img)
        ro, ri = spec.ring_outer_radius, spec.ring_inner_radius
        hl, hw = 0.5 * spec.cross_length, 0.5 * spec.cross_width
        m = self.margin  # margin around a mark's coarse outline [px]
        k = self.keep_off  # keep-out margin around the other mark's refined outline [px]
        ring = crs = None

        # ring: illumination and level around it, then edge fits avoiding the (coarse) cross
        near_cross = (NO_ZONE if cross_c is None
                      else cross_zone(cross_c, angle, hl + m + 3.0, hw + m + 3.0))
        if ring_c is not None:
            light_r = self._light(img, ring_c, ro + 14.0,
                                  np.vstack([ring_zone(ring_c, ri - m, ro + m), near_cross]))
            level_r = self._level(light_r, img, ro,
                                  np.vstack([ring_zone(ring_c, ri + m, ro - m), near_cross]))
            ring = self._need(self.ring.refine(sampler, ring_c, light_r, level_r, self.halves,
                                               near_cross), "ring")
        if cross_c is not None:
            near_ring = (NO_ZONE if ring is None
                         else ring_zone(ring.center, ri - m, ro + m))
            light_c = self._light(img, cross_c, spec.cross_extent + 14.0,
                                  np.vstack([cross_zone(cross_c, angle, hl + m, hw + m),
                                             near_ring]))
            level_c = self._level(light_c, img, spec.cross_extent,
                                  np.vstack([cross_zone(cross_c, angle, hl - m, hw - m),
                                             near_ring]))
            crs = self._need(self.cross.refine(sampler, cross_c, angle, light_c, level_c,
                                               self.halves, self._ring_band(ring, k)), "cross")
        # final narrow passes, each avoiding the other mark at its refined position
        if ring is not None:
            avoid = (NO_ZONE if crs is None
                     else cross_zone(crs.center, crs.angle, hl + k, hw + k))
            ring = self._need(self.ring.refine(sampler, ring.center, light_r, level_r,
                                               (self.final_half,), avoid, ring.r_out,
                                               ring.r_in), "ring")
        if crs is not None:
            crs = self._need(self.cross.refine(sampler, crs.center, crs.angle, light_c,
                                               level_c, (self.final_half,),
                                               self._ring_band(ring, k), crs.half_width,
                                               crs.half_length), "cross")
        self._check(img, ring, crs)
        return (None if ring is None else (float(ring.center[0]), float(ring.center[1])),
                None if crs is None else (float(crs.center[0]), float(crs.center[1])),
                None if crs is None else float(crs.angle),
                None if ring is None else (ring.r_out, ring.r_in))

    @staticmethod
    def _ring_band(ring, keep_off: float) -> np.ndarray:
        if ring is None:
            return NO_ZONE
        return ring_zone(ring.center, ring.r_in - keep_off, ring.r_out + keep_off)

    @staticmethod
    def _need(fit, name: str):
        if fit is None:
            raise _Stop("ambiguous", f"too few clean {name} edge profiles")
        return fit

    @staticmethod
    def _light(img: np.ndarray, center: np.ndarray, half: float,
               exclude: np.ndarray) -> Illumination:
        light = Illumination.fit(img, center, half, exclude)
        if light is None:
            raise _Stop("ambiguous", "no background around a mark to model the illumination")
        return light

    @staticmethod
    def _level(light: Illumination, img: np.ndarray, half: float, zones: np.ndarray) -> float:
        level = light.level(img, half, zones)
        if not np.isfinite(level) or abs(1.0 - level) < 0.1:
            raise _Stop("ambiguous", "mark and background contrast too low")
        return level

    def _check(self, img, ring, crs) -> None:
        spec = self.spec
        h, w = img.shape
        ro, ri = spec.ring_outer_radius, spec.ring_inner_radius
        if ring is not None:
            if not (abs(ring.r_out - ro) < 0.1 * ro + 1 and abs(ring.r_in - ri) < 0.1 * ri + 1
                    and ring.rms < 0.6):
                raise _Stop("ambiguous", f"ring fit does not match the spec (radii "
                                         f"{ring.r_out:.2f}, {ring.r_in:.2f} px, rms "
                                         f"{ring.rms:.2f} px)")
            cx, cy = ring.center
            if cx - ro < 0 or cy - ro < 0 or cx + ro > w - 1 or cy + ro > h - 1:
                raise _Stop("out_of_fov", "the ring is cut by the image border")
        if crs is not None:
            if not (abs(2 * crs.half_width - spec.cross_width) < 0.25 * spec.cross_width + 1
                    and crs.rms < 0.6):
                raise _Stop("ambiguous", f"cross fit does not match the spec (width "
                                         f"{2 * crs.half_width:.2f} px, rms {crs.rms:.2f} px)")
            e = spec.cross_extent
            px, py = crs.center
            if px - e < 0 or py - e < 0 or px + e > w - 1 or py + e > h - 1:
                raise _Stop("out_of_fov", "the cross is cut by the image border")


@functools.lru_cache(maxsize=32)
def _detector(spec: MarkSpec, method: str, options: tuple) -> MarkDetector:
    return MarkDetector(spec, method, **dict(options))


def detect_marks(image: np.ndarray, spec: MarkSpec | None = None, *, method: str = "subpixel",
                 strict: bool = False, **options: Any) -> MarkDetection:
    """Find the ring and cross centres in one frame.

    Args:
        image: (H, W) grey image, uint8, uint16, float32 or float64 (see
            :mod:`visalign_opt.vision.preprocess` for the dtype policy).
        spec: the marks; default :meth:`MarkSpec.paper`.
        method: ``"subpixel"`` (default), ``"paper"``, ``"ncc"``, ``"ncc_rot"``, ``"pc"`` or
            ``"hough"``.
        strict: raise :class:`~visalign_opt.exceptions.MarkNotFound` unless the status is
            ``ok``.
        **options: passed to :class:`MarkDetector` (``factor``, ``n_rays``); detectors are
            cached per (spec, method, options).

    Returns:
        The :class:`MarkDetection`. Pixel coordinates: the centre of pixel (row i, col j) is
        (x=j, y=i).

    Raises:
        InputError: the image is not a finite 2-D array of an accepted dtype, or is empty.
        ParameterError: unknown method or option.
        MarkNotFound: ``strict`` and the marks were not found.
    """
    spec = MarkSpec.paper() if spec is None else spec
    if not isinstance(spec, MarkSpec):
        raise ParameterError(f"spec must be a MarkSpec, got {type(spec).__name__}", name="spec")
    try:
        det = _detector(spec, method, tuple(sorted(options.items())))
    except TypeError as err:
        raise ParameterError(f"unknown detector option in {sorted(options)}: {err}",
                             name="options") from err
    result = det.detect(image)
    if strict and not result.ok:
        raise MarkNotFound(f"marks not found ({result.status}): {result.message}",
                           status=result.status, detection=result)
    return result


def detect_marks_strict(image: np.ndarray, spec: MarkSpec | None = None, *,
                        method: str = "subpixel", **options: Any) -> MarkDetection:
    """:func:`detect_marks` that raises :class:`MarkNotFound` unless both marks are found."""
    return detect_marks(image, spec, method=method, strict=True, **options)
