"""The default method: the paper's coarse flow on a downsampled frame, then edge fits.

The frame is area-downsampled by ``factor`` and segmented and labelled as in the paper; a
label holding both marks is split by a template correlation on the downsampled label
(:class:`~visalign_opt.vision.gtm.TemplateSplitter`). Each mark is then refined from its
edges at full resolution (:mod:`visalign_opt.vision.edgefit`): the illumination around it is
modelled and divided out, and wide then narrow edge windows are fitted, each avoiding the
other mark. The fits are checked against the mark geometry and the image border.
"""

from __future__ import annotations

import math
from typing import TypeVar, cast

import cv2
import numpy as np

from .. import labeling
from ..classify import classify
from ..edgefit import (
    NO_ZONE,
    CrossFit,
    CrossRefiner,
    EdgeSampler,
    Illumination,
    RingFit,
    RingRefiner,
    cross_angle_moments,
    cross_zone,
    ring_zone,
)
from ..gtm import TemplateSplitter
from ..labeling import Blob
from ..marks import MarkSpec
from ..preprocess import downsample, min_contrast, segment
from ..result import DetectionStop, RawMarks, Status, Timer
from .base import DetectionMethod

_Fit = TypeVar("_Fit", RingFit, CrossFit)


class SubpixelMethod(DetectionMethod):
    """The ``subpixel`` method (see the module docstring).

    Args:
        spec: the marks.
        factor: downsampling factor of the coarse segmentation, 1..8.
        n_rays: number of rays across the ring.
    """

    name = "subpixel"

    def __init__(self, spec: MarkSpec, *, factor: int, n_rays: int) -> None:
        super().__init__(spec, factor=factor, n_rays=n_rays)
        self.factor = factor
        stroke_px = min(spec.ring_width, spec.cross_width)
        # edge-profile windows and keep-out margins [px], scaled down for thin strokes
        self.halves = (min(6.0, 0.3 * stroke_px), min(3.5, 0.175 * stroke_px))
        self.final_half = min(2.0, 0.2 * stroke_px)
        self.margin = min(5.0, 0.25 * stroke_px)
        self.keep_off = min(3.5, 0.25 * stroke_px)
        stroke = math.sqrt(2.0) * max(spec.ring_width, spec.cross_width)
        k = int(math.ceil(stroke / self.factor)) + 2
        k += 1 - k % 2
        self.kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k))
        self.ring = RingRefiner(spec, n_rays=n_rays)
        self.cross = CrossRefiner(spec)
        self.splitter = TemplateSplitter(spec, self.factor)

    def detect(self, image: np.ndarray, frame: np.ndarray, timer: Timer,
               branch: list[str]) -> RawMarks:
        """Find the marks (see :meth:`DetectionMethod.detect`)."""
        img = frame
        spec, f = self.spec, self.factor
        self.require_room(img)
        small = downsample(img, f)
        mask, _, _ = segment(small, self.kernel, dark=spec.dark,
                             min_contrast=min_contrast(small), close=False)
        timer.lap("segment")
        labels, blobs = labeling.label(mask, scale=f, algorithm=cv2.CCL_BBDT)
        timer.lap("label")
        ring_b, crs_b, merged = classify(blobs, spec, branch)
        ring_c: np.ndarray | None
        cross_c: np.ndarray | None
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
                raise DetectionStop(Status.ONE_LABEL_SPLIT, f"template split too weak (ring "
                                                            f"{s_ring:.2f}, cross {s_cross:.2f})")
        timer.lap("coarse")
        out = self._refine(img, ring_c, cross_c, angle)
        timer.lap("refine")
        return out

    def _cross_coarse(self, labels: np.ndarray, crs: Blob) -> tuple[np.ndarray, float]:
        """Coarse cross centre [px] and angle [rad] from the downsampled cross label."""
        f = self.factor
        x0, y0, w, h = (int(round(v / f)) for v in crs.bbox)
        ys, xs = np.nonzero(labels[y0:y0 + h, x0:x0 + w] == crs.index)
        c, a = cross_angle_moments((xs + x0) * float(f) + 0.5 * (f - 1),
                                   (ys + y0) * float(f) + 0.5 * (f - 1))
        return c, a

    def _refine(self, img: np.ndarray, ring_c: np.ndarray | None,
                cross_c: np.ndarray | None, angle: float) -> RawMarks:
        """Edge fits of the marks given (None = that mark is not in view)."""
        spec = self.spec
        sampler = EdgeSampler(img)
        ro, ri = spec.ring_outer_radius, spec.ring_inner_radius
        hl, hw = 0.5 * spec.cross_length, 0.5 * spec.cross_width
        m = self.margin  # margin around a mark's coarse outline [px]
        k = self.keep_off  # keep-out margin around the other mark's refined outline [px]
        ring: RingFit | None = None
        crs: CrossFit | None = None

        # ring: illumination and level around it, then edge fits avoiding the (coarse) cross
        near_cross = (NO_ZONE if cross_c is None
                      else cross_zone(cross_c, angle, hl + m + 3.0, hw + m + 3.0))
        if ring_c is not None:
            light_r = self._light(img, ring_c, ro + 14.0,
                                  np.vstack([ring_zone(ring_c, ri - m, ro + m), near_cross]))
            level_r = self._level(light_r, img, ro,
                                  np.vstack([ring_zone(ring_c, ri + m, ro - m), near_cross]))
            ring = _need(self.ring.refine(sampler, ring_c, light_r, level_r, self.halves,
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
            crs = _need(self.cross.refine(sampler, cross_c, angle, light_c, level_c,
                                          self.halves, _ring_band(ring, k)), "cross")
        # final narrow passes, each avoiding the other mark at its refined position
        if ring is not None:
            avoid = (NO_ZONE if crs is None
                     else cross_zone(crs.center, crs.angle, hl + k, hw + k))
            ring = _need(self.ring.refine(sampler, ring.center, light_r, level_r,
                                          (self.final_half,), avoid, ring.r_out,
                                          ring.r_in), "ring")
        if crs is not None:
            crs = _need(self.cross.refine(sampler, crs.center, crs.angle, light_c,
                                          level_c, (self.final_half,),
                                          _ring_band(ring, k), crs.half_width,
                                          crs.half_length), "cross")
        self._check(img, ring, crs)
        return RawMarks(
            None if ring is None else (float(ring.center[0]), float(ring.center[1])),
            None if crs is None else (float(crs.center[0]), float(crs.center[1])),
            None if crs is None else float(crs.angle),
            None if ring is None else (ring.r_out, ring.r_in))

    @staticmethod
    def _light(img: np.ndarray, center: np.ndarray, half: float,
               exclude: np.ndarray) -> Illumination:
        """Illumination model around a mark, or stop when no background is left to fit."""
        light = Illumination.fit(img, center, half, exclude)
        if light is None:
            raise DetectionStop(Status.AMBIGUOUS,
                                "no background around a mark to model the illumination")
        return light

    @staticmethod
    def _level(light: Illumination, img: np.ndarray, half: float, zones: np.ndarray) -> float:
        """The mark's relative level, or stop when the contrast is too low."""
        level = light.level(img, half, zones)
        if not np.isfinite(level) or abs(1.0 - level) < 0.1:
            raise DetectionStop(Status.AMBIGUOUS, "mark and background contrast too low")
        return level

    def _check(self, img: np.ndarray, ring: RingFit | None, crs: CrossFit | None) -> None:
        """Stop unless the fits match the mark geometry and lie inside the image."""
        spec = self.spec
        h, w = img.shape
        ro, ri = spec.ring_outer_radius, spec.ring_inner_radius
        if ring is not None:
            if not (abs(ring.r_out - ro) < 0.1 * ro + 1 and abs(ring.r_in - ri) < 0.1 * ri + 1
                    and ring.rms < 0.6):
                raise DetectionStop(Status.AMBIGUOUS,
                                    f"ring fit does not match the spec (radii "
                                    f"{ring.r_out:.2f}, {ring.r_in:.2f} px, rms "
                                    f"{ring.rms:.2f} px)")
            cx, cy = ring.center
            if cx - ro < 0 or cy - ro < 0 or cx + ro > w - 1 or cy + ro > h - 1:
                raise DetectionStop(Status.OUT_OF_FOV, "the ring is cut by the image border")
        if crs is not None:
            if not (abs(2 * crs.half_width - spec.cross_width) < 0.25 * spec.cross_width + 1
                    and crs.rms < 0.6):
                raise DetectionStop(Status.AMBIGUOUS,
                                    f"cross fit does not match the spec (width "
                                    f"{2 * crs.half_width:.2f} px, rms {crs.rms:.2f} px)")
            e = spec.cross_extent
            px, py = crs.center
            if px - e < 0 or py - e < 0 or px + e > w - 1 or py + e > h - 1:
                raise DetectionStop(Status.OUT_OF_FOV, "the cross is cut by the image border")


def _ring_band(ring: RingFit | None, keep_off: float) -> np.ndarray:
    """Zone of the refined ring band widened by ``keep_off`` [px] (none without a ring)."""
    if ring is None:
        return NO_ZONE
    return ring_zone(ring.center, ring.r_in - keep_off, ring.r_out + keep_off)


def _need(fit: _Fit | None, name: str) -> _Fit:
    """The fit, or stop when the refiner had too few clean profiles."""
    if fit is None:
        raise DetectionStop(Status.AMBIGUOUS, f"too few clean {name} edge profiles")
    return fit
