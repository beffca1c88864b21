"""Splitting one label into ring and cross.

- :func:`gtm_circle` / :func:`gtm_cross`: the paper's geometric template matching — a few
  feature pixels on the ring (8, on the band's centre line) and on the cross (5: centre and a
  point on each arm, rotated 1°..90°) scored by how many fall on the binary label; the centre
  (and angle) are the mean over the best-scoring placements.
- :class:`TemplateSplitter`: a faster coarse split used by the sub-pixel method — correlation
  of the label (+1 inside, -1 outside) with ±1 ring and cross templates on the downsampled
  label image, the ring band blanked (0) while the cross is searched.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .marks import MarkSpec
from .render import coverage


def _score_points(mask: np.ndarray, cx: np.ndarray, cy: np.ndarray, fx: np.ndarray,
                  fy: np.ndarray) -> np.ndarray:
    """How many feature offsets (fx, fy) land on ``mask`` for each candidate centre."""
    h, w = mask.shape
    xi = np.rint(cx[:, None] + fx[None, :]).astype(np.intp)
    yi = np.rint(cy[:, None] + fy[None, :]).astype(np.intp)
    ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    hit = np.zeros(xi.shape, dtype=bool)
    hit[ok] = mask[yi[ok], xi[ok]]
    return hit.sum(axis=1)


def gtm_circle(mask: np.ndarray, spec: MarkSpec, bbox: tuple[int, int, int, int]
               ) -> tuple[np.ndarray, int]:
    """Ring centre by matching 8 feature pixels on the band's centre line.

    Args:
        mask: boolean label mask (full resolution).
        spec: the marks.
        bbox: (x0, y0, w, h) of the label: the matching area.

    Returns:
        (centre (x, y) [px], best score out of 8).
    """
    th = np.arange(8) * (math.pi / 4)
    fx = spec.ring_mid_radius * np.cos(th)
    fy = spec.ring_mid_radius * np.sin(th)
    x0, y0, w, h = bbox
    cy, cx = np.mgrid[y0:y0 + h, x0:x0 + w]
    cx = cx.ravel().astype(float)
    cy = cy.ravel().astype(float)
    score = _score_points(mask, cx, cy, fx, fy)
    best = int(score.max())
    sel = score == best
    return np.array([cx[sel].mean(), cy[sel].mean()]), best


def gtm_cross(mask: np.ndarray, spec: MarkSpec, candidates: np.ndarray, *,
              angles_deg: np.ndarray | None = None) -> tuple[np.ndarray, float, int]:
    """Cross centre and angle by matching 5 feature pixels rotated over 1°..90°.

    Args:
        mask: boolean label mask (full resolution).
        spec: the marks.
        candidates: candidate centres (N, 2) [px] (the matching area).
        angles_deg: the trial angles [deg]; default 1, 2, ..., 90.

    Returns:
        (centre (x, y) [px], angle [rad] in [0, π/2), best score out of 5).
    """
    if angles_deg is None:
        angles_deg = np.arange(1, 91, dtype=float)
    arm = 0.5 * (spec.cross_length - spec.cross_width)
    sel_c: list[np.ndarray]
    sel_a: list[np.ndarray]
    best, sel_c, sel_a = -1, [], []
    for deg in angles_deg:
        a = math.radians(deg)
        fx = np.array([0.0, arm * math.cos(a), -arm * math.cos(a), -arm * math.sin(a),
                       arm * math.sin(a)])
        fy = np.array([0.0, arm * math.sin(a), -arm * math.sin(a), arm * math.cos(a),
                       -arm * math.cos(a)])
        score = _score_points(mask, candidates[:, 0], candidates[:, 1], fx, fy)
        s = int(score.max())
        if s > best:
            best, sel_c, sel_a = s, [], []
        if s == best:
            hit = candidates[score == s]
            sel_c.append(hit)
            sel_a.append(np.full(len(hit), a))
    pts = np.concatenate(sel_c)
    ang = np.concatenate(sel_a)
    angle = (float(np.angle(np.mean(np.exp(4j * ang)))) / 4.0) % (0.5 * math.pi)
    return pts.mean(axis=0), angle, best


def peak(score: np.ndarray) -> tuple[float, float, float]:
    """Location (x, y) of the maximum with a parabolic sub-pixel step, and the maximum."""
    _, mx, _, (j, i) = cv2.minMaxLoc(score)
    dx = dy = 0.0
    h, w = score.shape
    if 0 < j < w - 1:
        l, c, r = score[i, j - 1], score[i, j], score[i, j + 1]
        den = l - 2 * c + r
        dx = 0.5 * (l - r) / den if den < 0 else 0.0
    if 0 < i < h - 1:
        u, c, d = score[i - 1, j], score[i, j], score[i + 1, j]
        den = u - 2 * c + d
        dy = 0.5 * (u - d) / den if den < 0 else 0.0
    return j + float(np.clip(dx, -0.5, 0.5)), i + float(np.clip(dy, -0.5, 0.5)), float(mx)


class TemplateSplitter:
    """Coarse ring and cross positions inside one label, on a downsampled label image."""

    def __init__(self, spec: MarkSpec, factor: int, angle_step_deg: float = 5.0) -> None:
        self.spec = spec
        self.factor = factor
        small = spec.scaled(1.0 / factor)
        n = int(math.ceil(small.ring_outer_radius)) + 2
        ring, _ = coverage(small, circle=(n, n), shape=(2 * n + 1, 2 * n + 1))
        self.ring_t = (2.0 * (ring > 0.5) - 1.0).astype(np.float32)
        self.ring_half = n
        m = int(math.ceil(small.cross_extent)) + 2
        self.cross_half = m
        self.angles = np.deg2rad(np.arange(0.0, 90.0, angle_step_deg))
        self.cross_t = []
        for a in self.angles:
            _, crs = coverage(small, cross=(m, m), cross_angle=a, shape=(2 * m + 1, 2 * m + 1))
            self.cross_t.append((2.0 * (crs > 0.5) - 1.0).astype(np.float32))
        self.band = (small.ring_inner_radius - 1.5, small.ring_outer_radius + 1.5)

    def split(self, labels: np.ndarray, index: int, bbox_small: tuple[int, int, int, int]
              ) -> tuple[np.ndarray, np.ndarray, float, float, float]:
        """Ring centre, cross centre, cross angle and template scores for label ``index``.

        Centres are in full-resolution px, the angle in rad, and the two normalised template
        scores are 1 for a perfect match.
        """
        x0, y0, w, h = bbox_small
        pad = max(self.ring_half, self.cross_half) + 1
        H, W = labels.shape
        xa, ya = max(x0 - pad, 0), max(y0 - pad, 0)
        xb, yb = min(x0 + w + pad, W), min(y0 + h + pad, H)
        roi = np.where(labels[ya:yb, xa:xb] == index, 1.0, -1.0).astype(np.float32)
        f = self.factor
        off = 0.5 * (f - 1)
        if roi.shape[0] < self.ring_t.shape[0] or roi.shape[1] < self.ring_t.shape[1]:
            roi = np.pad(roi, ((0, max(self.ring_t.shape[0] - roi.shape[0], 0)),
                               (0, max(self.ring_t.shape[1] - roi.shape[1], 0))),
                         constant_values=-1.0)
        sc = cv2.matchTemplate(roi, self.ring_t, cv2.TM_CCORR)
        rx, ry, rs = peak(sc)
        ring_c = np.array([rx + self.ring_half, ry + self.ring_half])  # in ROI coords
        yy, xx = np.mgrid[0:roi.shape[0], 0:roi.shape[1]]
        d = np.hypot(xx - ring_c[0], yy - ring_c[1])
        blank = roi.copy()
        blank[(d >= self.band[0]) & (d <= self.band[1])] = 0.0
        best = (-np.inf, 0.0, 0.0, 0)
        scores = []
        for k, t in enumerate(self.cross_t):
            if blank.shape[0] < t.shape[0] or blank.shape[1] < t.shape[1]:
                break
            s = cv2.matchTemplate(blank, t, cv2.TM_CCORR)
            cx, cy, v = peak(s)
            scores.append(v)
            if v > best[0]:
                best = (v, cx, cy, k)
        v, cx, cy, k = best
        angle = float(self.angles[k])
        if len(scores) >= 3:
            sl, sr = scores[k - 1], scores[(k + 1) % len(scores)]
            den = sl - 2 * v + sr
            if den < 0:
                step = self.angles[1] - self.angles[0]
                angle += float(np.clip(0.5 * (sl - sr) / den, -0.5, 0.5)) * step
        cross_c = np.array([cx + self.cross_half, cy + self.cross_half])
        to_full = np.array([xa, ya])
        ring_full = (ring_c + to_full) * f + off
        cross_full = (cross_c + to_full) * f + off
        return (ring_full, cross_full, angle % (0.5 * math.pi), rs / self.ring_t.size,
                v / self.cross_t[0].size)
