"""The paper's method: hat transform, labelling, centroids, and template matching to split.

Each label's centroid is a mark centre when the marks are apart. When the ring and the cross
touch (one label), the paper's geometric template matching (:mod:`visalign_opt.vision.gtm`)
places the ring and the cross, and a dense outline check (not in the paper) confirms the
match. The cross angle comes from the cross label's fourth-order moment.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .. import labeling
from ..classify import classify
from ..edgefit import cross_angle_moments
from ..gtm import gtm_circle, gtm_cross
from ..labeling import Blob
from ..marks import MarkSpec
from ..preprocess import min_contrast, segment
from ..result import DetectionStop, RawMarks, Status, Timer
from .base import DetectionMethod


class PaperMethod(DetectionMethod):
    """The ``paper`` method (see the module docstring).

    Args:
        spec: the marks.
        factor: unused (the paper segments at full resolution).
        n_rays: unused.
    """

    name = "paper"

    def __init__(self, spec: MarkSpec, *, factor: int, n_rays: int) -> None:
        super().__init__(spec, factor=factor, n_rays=n_rays)
        d = 2 * int(math.ceil(max(spec.ring_width, spec.cross_width))) + 1
        self.kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))

    def detect(self, image: np.ndarray, frame: np.ndarray, timer: Timer,
               branch: list[str]) -> RawMarks:
        """Find the marks (see :meth:`DetectionMethod.detect`)."""
        # the paper's 8-bit flow: morphology on the integer image is ~6x faster
        img = image if image.dtype in (np.uint8, np.uint16) else frame
        spec = self.spec
        self.require_room(img)
        mask, _, _ = segment(img, self.kernel, dark=spec.dark, min_contrast=min_contrast(img))
        timer.lap("segment")
        labels, blobs = labeling.label(mask)
        timer.lap("label")
        ring, crs, merged = classify(blobs, spec, branch)
        if merged is None:
            branch.append("centroids")
            return RawMarks(None if ring is None else ring.centroid,
                            None if crs is None else crs.centroid,
                            None if crs is None else self._angle(labels, crs), None)
        branch.append("gtm")
        sel = labels == merged.index
        x0, y0, w, h = (int(v) for v in merged.bbox)
        c_ring, s_ring = gtm_circle(sel, spec, (x0, y0, w, h))
        ys, xs = np.nonzero(sel)
        cand = np.column_stack([xs, ys])[::4].astype(float)
        c_cross, angle, s_cross = gtm_cross(sel, spec, cand)
        timer.lap("gtm")
        if s_ring < 8 or s_cross < 5:
            raise DetectionStop(Status.ONE_LABEL_SPLIT, f"template match too weak (ring "
                                                        f"{s_ring}/8, cross {s_cross}/5)")
        # verification (not in the paper): a dense outline of each found mark must lie on
        # the label, else the 8- and 5-point matches were fooled by the other mark
        if min(self._on_label(sel, c_ring, None), self._on_label(sel, c_cross, angle)) < 0.9:
            raise DetectionStop(Status.ONE_LABEL_SPLIT,
                                "template match not confirmed by the label")
        return RawMarks((float(c_ring[0]), float(c_ring[1])),
                        (float(c_cross[0]), float(c_cross[1])), angle, None)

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
    def _angle(labels: np.ndarray, crs: Blob) -> float:
        """Cross angle [rad] from the fourth-order moment of the cross label's pixels."""
        x0, y0, w, h = (int(v) for v in crs.bbox)
        ys, xs = np.nonzero(labels[y0:y0 + h, x0:x0 + w] == crs.index)
        return cross_angle_moments(xs + float(x0), ys + float(y0))[1]
