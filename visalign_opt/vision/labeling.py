"""8-connected labelling of the segmented marks and the sorting of labels into ring / cross.

Label statistics are reported in full-resolution pixels whatever the segmentation scale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .marks import MarkSpec


@dataclass(frozen=True)
class Blob:
    """One connected component.

    Attributes:
        index: label number in the label image.
        area: area [px²] (full resolution).
        bbox: (x0, y0, width, height) [px] (full resolution).
        centroid: (x, y) [px] (full resolution, pixel centres at integers).
        at_border: the component touches the image border.
    """

    index: int
    area: float
    bbox: tuple[float, float, float, float]
    centroid: tuple[float, float]
    at_border: bool

    @property
    def size(self) -> float:
        """Larger side of the bounding box [px]."""
        return max(self.bbox[2], self.bbox[3])


def label(mask: np.ndarray, *, scale: int = 1,
          algorithm: int = cv2.CCL_DEFAULT) -> tuple[np.ndarray, list[Blob]]:
    """8-connected components of a 0/1 uint8 mask.

    Args:
        mask: (h, w) uint8 mask.
        scale: the mask's downsampling factor, to report statistics at full resolution.
        algorithm: OpenCV labelling algorithm (``cv2.CCL_BBDT`` is the fast one).

    Returns:
        (label image int32, list of :class:`Blob`, largest first).
    """
    n, labels, stats, cents = cv2.connectedComponentsWithStatsWithAlgorithm(
        mask, 8, cv2.CV_32S, algorithm)
    h, w = mask.shape
    blobs = []
    s = float(scale)
    off = 0.5 * (s - 1.0)  # centre of a block of s pixels, in full-resolution coordinates
    for k in range(1, n):
        x0, y0, bw, bh, area = (int(v) for v in stats[k])
        border = x0 == 0 or y0 == 0 or x0 + bw >= w or y0 + bh >= h
        blobs.append(Blob(k, area * s * s, (x0 * s, y0 * s, bw * s, bh * s),
                          (cents[k, 0] * s + off, cents[k, 1] * s + off), border))
    blobs.sort(key=lambda b: -b.area)
    return labels, blobs


def looks_like_ring(b: Blob, spec: MarkSpec, *, tol: float = 0.15) -> bool:
    """Area and size of ``b`` match the ring within ``tol`` (relative)."""
    d = 2.0 * spec.ring_outer_radius
    return (abs(b.area / spec.ring_area - 1.0) < tol
            and abs(b.bbox[2] / d - 1.0) < 0.12 and abs(b.bbox[3] / d - 1.0) < 0.12)


def looks_like_cross(b: Blob, spec: MarkSpec, *, tol: float = 0.3) -> bool:
    """Area and size of ``b`` match the cross (at any angle) within ``tol`` (relative)."""
    # the bounding box is smallest at 45°: sqrt(2) (L + W) / 2 per side
    lo = 0.8 * math.sqrt(0.5) * (spec.cross_length + spec.cross_width)
    hi = spec.cross_length * 1.25
    return (abs(b.area / spec.cross_area - 1.0) < tol
            and lo <= b.bbox[2] <= hi and lo <= b.bbox[3] <= hi)


def looks_merged(b: Blob, spec: MarkSpec) -> bool:
    """``b`` could be the ring with the cross touching it (one label)."""
    d = 2.0 * spec.ring_outer_radius
    return (spec.ring_area * 1.1 < b.area < (spec.ring_area + spec.cross_area) * 1.4
            and b.size > 0.85 * d and b.bbox[2] < d + 1.6 * spec.cross_length
            and b.bbox[3] < d + 1.6 * spec.cross_length
            and min(b.bbox[2], b.bbox[3]) > 0.8 * d)


def significant(blobs: list[Blob], spec: MarkSpec, *, frac: float = 0.25) -> list[Blob]:
    """Drop the small areas: keep blobs larger than ``frac`` of the cross area."""
    return [b for b in blobs if b.area >= frac * spec.cross_area]
